//! Diagonal balancing (state scaling) by powers of two.
//!
//! Physical state vectors mix units (tool displacement in metres, velocity in m/s), so the
//! entries of A, Q and B R^-1 B' can differ by 10 or more orders of magnitude. A diagonal
//! similarity x = D x_hat with D made of powers of two costs no rounding at all, yet brings
//! the entries to comparable size so that norms, pivoting and convergence tests see every
//! state. This is the Parlett-Reinsch algorithm (EISPACK `balanc`, LAPACK `dgebal` without
//! permutations), plus a structure-preserving variant for Riccati data.

use nalgebra::{DMatrix, DVector};

use super::LinalgError;
use super::check::norm1;

/// Stop after this many sweeps even if some factor still changes (it converges in a few).
const MAX_SWEEPS: usize = 100;
/// Scale factors stay within 2^-LIMIT_EXP ..= 2^LIMIT_EXP so that scaled entries cannot
/// overflow or underflow.
const LIMIT_EXP: i32 = 256;
/// Apply a factor only if it shrinks the row plus column norm by at least 5 %.
const IMPROVEMENT: f64 = 0.95;
/// Riccati balancing stops when a sweep leaves the total norm above this fraction of the
/// previous sweep's.
const SETTLED: f64 = 0.99;

/// The power-of-two factor f that balances a norm `grow` (multiplied by f) against a norm
/// `shrink` (divided by f), or `None` when balancing does not improve their sum enough.
fn balancing_factor(grow: f64, shrink: f64) -> Option<f64> {
    if grow == 0.0 || shrink == 0.0 || !grow.is_finite() || !shrink.is_finite() {
        return None;
    }
    let (mut c, mut f) = (grow, 1.0_f64);
    while c < shrink / 2.0 && f < 2f64.powi(LIMIT_EXP) {
        f *= 2.0;
        c *= 4.0;
    }
    while c >= shrink * 2.0 && f > 2f64.powi(-LIMIT_EXP) {
        f /= 2.0;
        c /= 4.0;
    }
    ((c + shrink) / f < IMPROVEMENT * (grow + shrink)).then_some(f)
}

/// Whether an accumulated scale factor stays within 2^-LIMIT_EXP ..= 2^LIMIT_EXP.
fn within_limits(d: f64) -> bool {
    (2f64.powi(-LIMIT_EXP)..=2f64.powi(LIMIT_EXP)).contains(&d)
}

/// Off-diagonal 1-norms of column i and row i of a square matrix.
fn offdiag_norms(a: &DMatrix<f64>, i: usize) -> (f64, f64) {
    let col: f64 = a.column(i).iter().map(|v| v.abs()).sum::<f64>() - a[(i, i)].abs();
    let row: f64 = a.row(i).iter().map(|v| v.abs()).sum::<f64>() - a[(i, i)].abs();
    (col, row)
}

/// Scale factors d (powers of two) such that D^-1 A D has rows and columns of comparable
/// 1-norm (D = diag(d)). A row or column that is zero off the diagonal is left alone.
pub(crate) fn balance(a: &DMatrix<f64>) -> DVector<f64> {
    let n = a.nrows();
    let mut work = a.clone();
    let mut d = DVector::from_element(n, 1.0);
    for _ in 0..MAX_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            let (c, r) = offdiag_norms(&work, i);
            if let Some(f) = balancing_factor(c, r).filter(|f| within_limits(d[i] * f)) {
                d[i] *= f;
                work.column_mut(i).scale_mut(f);
                work.row_mut(i).scale_mut(1.0 / f);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    d
}

/// Scale factors d (powers of two) for Riccati data: with x = D x_hat the data become
/// A_hat = D^-1 A D, G_hat = D^-1 G D^-1, H_hat = D H D (G = B R^-1 B', H = Q).
///
/// This is Parlett-Reinsch balancing of the 2n x 2n matrix [[A, G], [H, A']] restricted to
/// the symplectic similarity diag(D^-1, D), which maps that block structure onto itself, so
/// that A, G and H are balanced together. A uniform factor d scales the cost (Q, R) by
/// 1/d^2, so the relative size of G and H is equilibrated too.
pub(crate) fn symplectic(a: &DMatrix<f64>, g: &DMatrix<f64>, h: &DMatrix<f64>) -> DVector<f64> {
    let n = a.nrows();
    let (mut a, mut g, mut h) = (a.clone(), g.clone(), h.clone());
    let mut d = DVector::from_element(n, 1.0);
    let abs_sum = |v: nalgebra::DVectorView<'_, f64>| v.iter().map(|x| x.abs()).sum::<f64>();
    let mut previous = f64::INFINITY;
    for _ in 0..MAX_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            let (a_col, a_row) = offdiag_norms(&a, i);
            let grow = 2.0 * (a_col + abs_sum(h.column(i)));
            let shrink = 2.0 * (a_row + abs_sum(g.column(i)));
            if let Some(f) = balancing_factor(grow, shrink).filter(|f| within_limits(d[i] * f)) {
                d[i] *= f;
                a.column_mut(i).scale_mut(f);
                a.row_mut(i).scale_mut(1.0 / f);
                h.column_mut(i).scale_mut(f);
                h.row_mut(i).scale_mut(f);
                g.column_mut(i).scale_mut(1.0 / f);
                g.row_mut(i).scale_mut(1.0 / f);
                changed = true;
            }
        }
        // The factors of i and n + i are tied (h_ii scales by f^2), so the sweeps need not
        // settle: stop once a sweep no longer lowers the total norm by 1 %.
        let total: f64 = a
            .iter()
            .chain(g.iter())
            .chain(h.iter())
            .map(|v| v.abs())
            .sum();
        if !changed || total > SETTLED * previous {
            break;
        }
        previous = total;
    }
    d
}

/// f(A) for a primary matrix function f (one with f(D^-1 A D) = D^-1 f(A) D, such as exp,
/// log, square root), evaluated on the balanced D^-1 A D when balancing lowers the 1-norm
/// (norm-based degree and scaling choices then see every state), on A itself otherwise.
pub(crate) fn apply_balanced(
    a: &DMatrix<f64>,
    f: impl Fn(&DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError>,
) -> Result<DMatrix<f64>, LinalgError> {
    let d = balance(a);
    let balanced = similarity(a, &d);
    if norm1(&balanced) < norm1(a) {
        Ok(unsimilarity(&f(&balanced)?, &d))
    } else {
        f(a)
    }
}

/// D^-1 A D for D = diag(d): entry (i, j) times d_j / d_i.
pub(crate) fn similarity(a: &DMatrix<f64>, d: &DVector<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] * d[j] / d[i])
}

/// D A D^-1 for D = diag(d), the inverse of [`similarity`].
pub(crate) fn unsimilarity(a: &DMatrix<f64>, d: &DVector<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] * d[i] / d[j])
}

/// diag(left) M diag(right): entry (i, j) times left_i right_j.
pub(crate) fn scale_rows_cols(
    m: &DMatrix<f64>,
    left: &DVector<f64>,
    right: &DVector<f64>,
) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)] * left[i] * right[j])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balances_the_tool_plant_to_comparable_entries() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.75e7, -18.9]);
        let d = balance(&a);
        let ab = similarity(&a, &d);
        let ratio = (ab[(1, 0)] / ab[(0, 1)]).abs();
        assert!((0.25..=4.0).contains(&ratio), "ratio {ratio}, d {d}");
        assert_eq!(unsimilarity(&ab, &d), a, "power-of-two scaling is exact");
    }

    #[test]
    fn leaves_zero_rows_alone() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 5.0, 0.0, 0.0]);
        assert_eq!(balance(&a), DVector::from_element(2, 1.0));
    }
}
