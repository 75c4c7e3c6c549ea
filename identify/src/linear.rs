//! Discrete linear state-space force models in the scaled companion form of eq. 28.
//!
//! A difference equation `f(t) + a1 f(t-1) + .. + a_n f(t-n) = n0 x(t) + .. + n_n x(t-n)`
//! has the controllable canonical realization
//!
//! ```text
//! X(t+1) = Ac X(t) + e1 x(t),   Ac = [-a1 -a2 .. -an; 1 0 .. 0; 0 1 .. 0; ..]
//! f(t)   = Cc X(t) + n0 x(t),   Cc_k = n_k - n0 a_k
//! ```
//!
//! (the state is the input filtered by `1/A`, delayed 1..n samples). Like MATLAB's `ss`
//! of a transfer function (which gave the paper eq. 28, with subdiagonal 2, 1, 0.5 and
//! `B = [1024; 0; 0; 0]`), the realization is then scaled by a diagonal similarity
//! `T = gamma diag(s_1..s_n)` with powers of two (exact in floating point): `diag(s)`
//! balances the rows and columns of `A` (Parlett-Reinsch), `gamma` balances `|B|` against
//! `|C|`. So the first row is `-a_j s_j / s_1`, the subdiagonal `s_j / s_(j+1)`,
//! `B = [1 / (gamma s_1); 0; ..]` and `C_j = Cc_j gamma s_j`: the same structure as eq. 28,
//! and with `s = 1`, `gamma = 1` exactly the companion form of eq. 19's coefficients.

use nalgebra::{Complex, DMatrix, DVector};

use super::model::LinearArx;

/// `X(t+1) = A X(t) + B x(t)`, `f(t) = output_scale (C X(t) + D x(t))` (per sample).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    /// n x n.
    pub a: DMatrix<f64>,
    /// n x 1.
    pub b: DVector<f64>,
    /// 1 x n (stored as a column).
    pub c: DVector<f64>,
    /// Feedthrough (N/m before `output_scale`).
    pub d: f64,
    /// Common output factor (eq. 28's 1500); 1 here.
    pub output_scale: f64,
}

impl LinearModel {
    /// The scaled companion realization of `arx` (see the module doc).
    pub fn companion(arx: &LinearArx) -> Self {
        let num = arx.numerator();
        let n = arx.a.len().max(num.len() - 1).max(1);
        let a_pad: Vec<f64> = (0..n)
            .map(|i| arx.a.get(i).copied().unwrap_or(0.0))
            .collect();
        let n_pad: Vec<f64> = (0..=n)
            .map(|i| num.get(i).copied().unwrap_or(0.0))
            .collect();
        let mut a = DMatrix::zeros(n, n);
        for j in 0..n {
            a[(0, j)] = -a_pad[j];
        }
        for i in 1..n {
            a[(i, i - 1)] = 1.0;
        }
        let mut b = DVector::zeros(n);
        b[0] = 1.0;
        let c = DVector::from_fn(n, |k, _| n_pad[k + 1] - n_pad[0] * a_pad[k]);
        let mut model = Self {
            a,
            b,
            c,
            d: n_pad[0],
            output_scale: 1.0,
        };
        model.balance();
        model
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// Applies the power-of-two diagonal similarity described in the module doc.
    fn balance(&mut self) {
        let s = balancing_scales(&self.a);
        let n = self.order();
        for i in 0..n {
            for j in 0..n {
                self.a[(i, j)] *= s[j] / s[i];
            }
            self.b[i] /= s[i];
            self.c[i] *= s[i];
        }
        let bn = self.b.amax();
        let cn = self.c.amax();
        if bn > 0.0 && cn > 0.0 {
            let gamma = pow2((bn / cn).sqrt());
            self.b /= gamma;
            self.c *= gamma;
        }
    }

    /// Output for input sequence `x` from the zero state.
    pub fn simulate(&self, x: &[f64]) -> Vec<f64> {
        let mut state = DVector::zeros(self.order());
        x.iter()
            .map(|&u| {
                let y = self.output_scale * (self.c.dot(&state) + self.d * u);
                state = &self.a * &state + &self.b * u;
                y
            })
            .collect()
    }

    /// Unit-step response (N per m of step), `len` samples.
    pub fn step_response(&self, len: usize) -> Vec<f64> {
        self.simulate(&vec![1.0; len])
    }

    /// Frequency response at `omega` rad/sample: `scale (D + C (e^jw I - A)^-1 B)`.
    pub fn frequency_response(&self, omega: f64) -> Complex<f64> {
        let n = self.order();
        let z = Complex::from_polar(1.0, omega);
        let m = DMatrix::from_fn(n, n, |i, j| {
            let id = if i == j { z } else { Complex::new(0.0, 0.0) };
            id - Complex::new(self.a[(i, j)], 0.0)
        });
        let rhs = DVector::from_fn(n, |i, _| Complex::new(self.b[i], 0.0));
        let x = m
            .lu()
            .solve(&rhs)
            .unwrap_or_else(|| DVector::from_element(n, Complex::new(f64::NAN, 0.0)));
        let cx: Complex<f64> = (0..n).map(|i| x[i] * self.c[i]).sum();
        (cx + self.d) * self.output_scale
    }

    /// Static gain (N/m): `scale (D + C (I - A)^-1 B)`.
    pub fn dc_gain(&self) -> f64 {
        self.frequency_response(0.0).re
    }

    /// Eigenvalues of `A` (discrete poles).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        self.a.complex_eigenvalues().iter().copied().collect()
    }
}

/// Nearest power of two of `v > 0`.
fn pow2(v: f64) -> f64 {
    2f64.powi(v.log2().round() as i32)
}

/// Parlett-Reinsch balancing factors (powers of two) for `A`: `D^-1 A D` with rows and
/// columns of comparable norm. Zero rows/columns keep factor 1.
fn balancing_scales(a: &DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut s = vec![1.0; n];
    for _sweep in 0..100 {
        let mut changed = false;
        for i in 0..n {
            let (mut col, mut row) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    col += (a[(j, i)] * s[i] / s[j]).abs();
                    row += (a[(i, j)] * s[j] / s[i]).abs();
                }
            }
            if col == 0.0 || row == 0.0 {
                continue;
            }
            let mut f = 1.0;
            let target = row / col;
            while f * f * 4.0 <= target {
                f *= 2.0;
            }
            while f * f >= target * 4.0 {
                f /= 2.0;
            }
            if (col * f + row / f) < 0.95 * (col + row) {
                s[i] *= f;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    s
}
