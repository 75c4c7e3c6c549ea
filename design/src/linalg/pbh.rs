//! Popov-Belevitch-Hautus (PBH) rank tests: which mode of A an input or a weight misses.
//!
//! The DARE A'XA - X - A'XB (R + B'XB)^-1 B'XA + Q = 0 (Q >= 0, R > 0) has a stabilizing
//! solution exactly when (A, B) is stabilizable and (A, Q) has no unobservable mode on the unit
//! circle. A mode z is out of B's reach when [A - zI, B] loses rank, unseen by Q when
//! [A - zI; Q] does; [`super::dare`] runs these tests when it finds no stabilizing solution, to
//! say which assumption failed and at which mode.

use nalgebra::{Complex, DMatrix, SVD};

use super::{LinalgError, eig};

/// A stacked matrix counts as rank deficient when its smallest singular value is at most this
/// fraction of the data's Frobenius norm: an input that reaches a mode with a gain 1e8 times
/// smaller than the plant's own entries is not one a regulator can use.
pub(crate) const PBH_RTOL: f64 = 1e-8;
/// Sweeps of the singular value decomposition before giving up.
const SVD_MAX_ITERATIONS: usize = 1000;

/// A mode of A that fails a PBH test, and how nearly: the smallest singular value of the
/// stacked matrix relative to the data's norm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MissedMode {
    pub(crate) eigenvalue: Complex<f64>,
    pub(crate) residual: f64,
}

/// The first eigenvalue z of `a` with |z| >= `min_modulus` that `b` does not reach.
pub(crate) fn unreachable_mode(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    min_modulus: f64,
) -> Result<Option<MissedMode>, LinalgError> {
    first_unreached(a, b, |z| z.norm() >= min_modulus)
}

/// The first eigenvalue z of `a` within `band` of the unit circle that the weight `q` does not
/// see. By duality: [A - zI; Q] loses rank exactly when [A' - conj(z) I, Q'] does, and the
/// spectrum of A' is that of A.
pub(crate) fn unweighted_circle_mode(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
    band: f64,
) -> Result<Option<MissedMode>, LinalgError> {
    first_unreached(&a.transpose(), &q.transpose(), |z| {
        (z.norm() - 1.0).abs() <= band
    })
}

/// The first eigenvalue z of `a` that `considered` selects and at which [A - zI, B] is rank
/// deficient (its smallest singular value at most [`PBH_RTOL`] of the norm of [A, B]).
fn first_unreached(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    considered: impl Fn(Complex<f64>) -> bool,
) -> Result<Option<MissedMode>, LinalgError> {
    let (n, m) = (a.nrows(), b.ncols());
    let scale = a.norm().hypot(b.norm());
    for eigenvalue in eig::eigenvalues_of(a, "A")? {
        if !considered(eigenvalue) {
            continue;
        }
        let stacked = DMatrix::from_fn(n, n + m, |i, j| {
            if j >= n {
                Complex::new(b[(i, j - n)], 0.0)
            } else if i == j {
                Complex::new(a[(i, j)], 0.0) - eigenvalue
            } else {
                Complex::new(a[(i, j)], 0.0)
            }
        });
        let residual = ratio(smallest_singular_value(stacked)?, scale);
        if residual <= PBH_RTOL {
            return Ok(Some(MissedMode {
                eigenvalue,
                residual,
            }));
        }
    }
    Ok(None)
}

/// s / scale, 0 when the data are all zero (then nothing reaches or sees anything).
fn ratio(s: f64, scale: f64) -> f64 {
    if scale > 0.0 { s / scale } else { 0.0 }
}

/// Scaled by its largest entry first, so that huge data do not overflow the decomposition.
fn smallest_singular_value(m: DMatrix<Complex<f64>>) -> Result<f64, LinalgError> {
    let largest = m.iter().map(|z| z.norm()).fold(0.0, f64::max);
    if largest == 0.0 {
        return Ok(0.0);
    }
    let svd = SVD::try_new(
        m.unscale(largest),
        false,
        false,
        f64::EPSILON,
        SVD_MAX_ITERATIONS,
    )
    .ok_or(LinalgError::NotConverged {
        algorithm: "singular value decomposition (PBH test)",
        iterations: SVD_MAX_ITERATIONS,
        residual: f64::NAN,
    })?;
    let smallest = svd
        .singular_values
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    Ok(smallest * largest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_mode_the_input_misses() {
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let missed = unreachable_mode(&a, &b, 1.0).unwrap().unwrap();
        assert_eq!(missed.eigenvalue, Complex::new(2.0, 0.0));
        assert!(missed.residual < 1e-15, "{missed:?}");
        // Reached, however weakly within the tolerance's reach.
        let b = DMatrix::from_row_slice(2, 1, &[1e-6, 1.0]);
        assert_eq!(unreachable_mode(&a, &b, 1.0).unwrap(), None);
        // A stable mode out of reach is no obstruction.
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        assert_eq!(unreachable_mode(&a, &b, 1.0).unwrap(), None);
    }

    #[test]
    fn finds_the_circle_mode_the_weight_misses() {
        // An undamped rotation (z = +/- i) beside a stable mode; Q sees only the stable one.
        let a = DMatrix::from_row_slice(3, 3, &[0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.5]);
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.0, 0.0, 1.0]));
        let missed = unweighted_circle_mode(&a, &q, 1e-6).unwrap().unwrap();
        assert!((missed.eigenvalue.norm() - 1.0).abs() < 1e-14, "{missed:?}");
        let q = DMatrix::identity(3, 3);
        assert_eq!(unweighted_circle_mode(&a, &q, 1e-6).unwrap(), None);
    }
}
