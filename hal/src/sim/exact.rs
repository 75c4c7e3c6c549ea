//! Exact zero-order-hold steps of the tool holder's structure for step lengths other than the
//! truth step (the pieces of a step that a command splits), without allocating: the exponential
//! of [[A, B], [0, 0]] h by scaling and squaring of a Taylor series, on states balanced by the
//! holder's natural frequency.

use super::spec::{MAX_STRUCTURE_STATES, STRUCTURE_INPUTS, StructureSpec};

const N: usize = MAX_STRUCTURE_STATES + STRUCTURE_INPUTS;

/// e^(A h) and int_0^h e^(A s) ds B of `s` for the step `h_s`.
pub type Step = (
    [[f64; MAX_STRUCTURE_STATES]; MAX_STRUCTURE_STATES],
    [[f64; MAX_STRUCTURE_STATES]; STRUCTURE_INPUTS],
);

/// The exact step of `s` over `h_s`.
pub fn step(s: &StructureSpec, h_s: f64) -> Step {
    let n = s.states;
    let m = n + STRUCTURE_INPUTS;
    // Balanced states: velocities and forces scaled so that every entry of A h is of the order
    // of w h (x, v / w, F / (w^2 kg)). The scale of state i is scale[i].
    let w = s.natural_frequency_rad_s.max(1.0);
    let scale: [f64; N] = std::array::from_fn(|i| {
        if i >= n {
            1.0
        } else if Some(i) == s.actuator_state {
            w * w
        } else if i % 2 == 1 {
            w
        } else {
            1.0
        }
    });
    let mut block = [[0.0; N]; N];
    for i in 0..n {
        for j in 0..n {
            block[i][j] = s.a_c[i][j] * scale[j] / scale[i] * h_s;
        }
        for k in 0..STRUCTURE_INPUTS {
            // Inputs stay in N; the input columns take the row scale only.
            block[i][n + k] = s.b_c[k][i] / scale[i] * h_s;
        }
    }
    let e = expm(&block, m);
    let mut a = [[0.0; MAX_STRUCTURE_STATES]; MAX_STRUCTURE_STATES];
    let mut b = [[0.0; MAX_STRUCTURE_STATES]; STRUCTURE_INPUTS];
    for i in 0..n {
        for j in 0..n {
            a[i][j] = e[i][j] * scale[i] / scale[j];
        }
        for (k, col) in b.iter_mut().enumerate() {
            col[i] = e[i][n + k] * scale[i];
        }
    }
    (a, b)
}

/// e^M of the leading `m` x `m` block: scale by 2^-j to a norm below 1/4, Taylor to degree 16
/// (error below 1e-22 relative), square j times.
fn expm(mat: &[[f64; N]; N], m: usize) -> [[f64; N]; N] {
    let norm = mat[..m]
        .iter()
        .map(|r| r[..m].iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.25 && squarings < 80 {
        scale *= 0.5;
        squarings += 1;
    }
    let mut ms = [[0.0; N]; N];
    for i in 0..m {
        for j in 0..m {
            ms[i][j] = mat[i][j] * scale;
        }
    }
    let mut sum = identity(m);
    let mut term = identity(m);
    for k in 1..=16 {
        term = mul(&term, &ms, m);
        let inv = 1.0 / f64::from(k);
        for i in 0..m {
            for j in 0..m {
                term[i][j] *= inv;
                sum[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..squarings {
        sum = mul(&sum, &sum, m);
    }
    sum
}

fn identity(m: usize) -> [[f64; N]; N] {
    let mut e = [[0.0; N]; N];
    for (i, row) in e.iter_mut().enumerate().take(m) {
        row[i] = 1.0;
    }
    e
}

fn mul(a: &[[f64; N]; N], b: &[[f64; N]; N], m: usize) -> [[f64; N]; N] {
    let mut out = [[0.0; N]; N];
    for i in 0..m {
        for k in 0..m {
            let aik = a[i][k];
            if aik != 0.0 {
                for j in 0..m {
                    out[i][j] += aik * b[k][j];
                }
            }
        }
    }
    out
}

/// A small cache of exact steps for lengths other than the truth step.
#[derive(Debug, Clone)]
pub struct PieceCache {
    entries: [(u64, Step); 4],
    next: usize,
}

impl PieceCache {
    /// An empty cache.
    pub fn new() -> Self {
        let empty = (
            [[0.0; MAX_STRUCTURE_STATES]; MAX_STRUCTURE_STATES],
            [[0.0; MAX_STRUCTURE_STATES]; STRUCTURE_INPUTS],
        );
        Self {
            entries: [(u64::MAX, empty); 4],
            next: 0,
        }
    }

    /// The step of `s` over `h_s`, computed once per length.
    pub fn get(&mut self, s: &StructureSpec, h_s: f64) -> &Step {
        let key = h_s.to_bits();
        let i = match self.entries.iter().position(|e| e.0 == key) {
            Some(i) => i,
            None => {
                let i = self.next;
                self.entries[i] = (key, step(s, h_s));
                self.next = (self.next + 1) % self.entries.len();
                i
            }
        };
        &self.entries[i].1
    }
}

impl Default for PieceCache {
    fn default() -> Self {
        Self::new()
    }
}
