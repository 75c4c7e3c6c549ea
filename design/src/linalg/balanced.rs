//! Balanced truncation of a stable discrete model: the Hankel singular values, and the
//! realization without the states that carry almost none of the input-output behaviour.
//!
//! The Gramians Wc = A Wc A' + B B' and Wo = A' Wo A + C' C are never formed: their factors
//! Wc = Lc Lc', Wo = Lo Lo' are summed directly by Smith doubling in factored form,
//! L <- [L, A^(2^k) L] compressed back to n columns by a QR factorization at each step. A
//! Gramian formed first would carry its rounding (eps of its norm) into the square root, which
//! puts a floor of sqrt(eps) = 1.5e-8 of the largest under every Hankel singular value: a
//! near-cancelling pair's true 1e-9 would read 0 or 1e-8. The factors are accurate to eps of
//! their own norm, so the singular values are too. With the singular value decomposition
//! Lo' Lc = U S V', the Hankel singular values are S, and the square-root method
//! (Laub et al. 1987; Tombs and Postlethwaite 1987) keeps the first r:
//! T = Lc V_r S_r^-1/2, T_i = S_r^-1/2 U_r' Lo', with T_i T = I_r, so that
//! (T_i A T, T_i B, C T, D) is balanced. The states removed carry the Hankel singular values
//! s_(r+1).., and the frequency response changes by at most 2 (s_(r+1) + ... + s_n) at any
//! frequency (Enns, Glover; the bound holds for discrete time as well). An uncontrollable or
//! unobservable state has s = 0, so the truncation is then a Kalman decomposition.

use nalgebra::{DMatrix, SVD};

use super::{LinalgError, check, eig};

/// Sweeps of the singular value decomposition before giving up.
const MAX_SWEEPS: usize = 1000;
/// The factored doubling stops when the block it adds is this small against the factor.
const SMITH_RTOL: f64 = 1e-17;
/// At most this many doublings: 2^64 terms of the series.
const SMITH_MAX_ITERATIONS: usize = 64;

/// A balanced truncation: the reduced realization and what it removed.
#[derive(Debug, Clone, PartialEq)]
pub struct Truncation {
    /// T_i A T (r x r).
    pub a: DMatrix<f64>,
    /// T_i B (r x m).
    pub b: DMatrix<f64>,
    /// C T (p x r).
    pub c: DMatrix<f64>,
    /// Every Hankel singular value of the model as given, largest first.
    pub hankel_singular_values: Vec<f64>,
    /// The bound 2 (s_(r+1) + ... + s_n) on the change of the frequency response, in the
    /// model's own units (output per input).
    pub error_bound: f64,
}

impl Truncation {
    /// States kept.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }
}

/// Balanced truncation of the Schur-stable (A, B, C): the states whose Hankel singular value is
/// at most `rtol` times the largest are removed (a model without any response keeps one zero
/// state). Errors when A is
/// not stable or a decomposition does not converge.
pub fn balanced_truncation(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    rtol: f64,
) -> Result<Truncation, LinalgError> {
    let n = check::square(a, "A")?;
    check::shape(b, "B", n, b.ncols())?;
    check::shape(c, "C", c.nrows(), n)?;
    let radius = eig::max_modulus(&eig::eigenvalues_of(a, "A")?);
    if radius >= 1.0 {
        return Err(LinalgError::SteinUnsupported {
            n,
            spectral_radius: radius,
        });
    }
    let lc = gramian_factor(a, b, "controllability Gramian factor")?;
    let lo = gramian_factor(
        &a.transpose(),
        &c.transpose(),
        "observability Gramian factor",
    )?;
    let svd = SVD::try_new(lo.transpose() * &lc, true, true, f64::EPSILON, MAX_SWEEPS)
        .ok_or(not_converged("singular value decomposition (Hankel)"))?;
    // nalgebra does not sort the singular values: order them, largest first.
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let hsv: Vec<f64> = order.iter().map(|&i| svd.singular_values[i]).collect();
    let largest = hsv.first().copied().unwrap_or(0.0);
    if largest == 0.0 {
        // No input reaches an output: the response is zero, one zero state realizes it.
        let zero = |rows, cols| DMatrix::zeros(rows, cols);
        return Ok(Truncation {
            a: zero(1, 1),
            b: zero(1, b.ncols()),
            c: zero(c.nrows(), 1),
            hankel_singular_values: hsv,
            error_bound: 0.0,
        });
    }
    let r = hsv.iter().filter(|&&s| s > rtol * largest).count();
    let (Some(u), Some(v_t)) = (&svd.u, &svd.v_t) else {
        return Err(not_converged("singular value decomposition (Hankel)"));
    };
    let kept = &order[..r];
    let inv_sqrt = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        r,
        kept.iter().map(|&i| 1.0 / svd.singular_values[i].sqrt()),
    ));
    let t = &lc * v_t.select_rows(kept).transpose() * &inv_sqrt;
    let t_i = &inv_sqrt * u.select_columns(kept).transpose() * lo.transpose();
    Ok(Truncation {
        a: &t_i * a * &t,
        b: &t_i * b,
        c: c * &t,
        error_bound: 2.0 * hsv[r..].iter().sum::<f64>(),
        hankel_singular_values: hsv,
    })
}

/// L (n x at most n) with L L' = sum_k A^k B B' A'^k, for a Schur-stable A: Smith doubling in
/// factored form, L_(k+1) = [L_k, A^(2^k) L_k], each compressed to its R' factor (the QR
/// factorization keeps L L' exactly and L to eps of its norm).
fn gramian_factor(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    name: &'static str,
) -> Result<DMatrix<f64>, LinalgError> {
    let n = a.nrows();
    let mut l = compress(b.clone());
    let mut ak = a.clone();
    for _ in 0..SMITH_MAX_ITERATIONS {
        let added = &ak * &l;
        if added.norm() <= SMITH_RTOL * l.norm() {
            return Ok(l);
        }
        let mut both = DMatrix::zeros(n, l.ncols() + added.ncols());
        both.columns_mut(0, l.ncols()).copy_from(&l);
        both.columns_mut(l.ncols(), added.ncols()).copy_from(&added);
        l = compress(both);
        ak = &ak * &ak;
    }
    Err(not_converged(name))
}

/// A matrix with at most n columns and the same M M' (n the rows): R' of the QR of M'.
fn compress(m: DMatrix<f64>) -> DMatrix<f64> {
    if m.ncols() <= m.nrows() {
        return m;
    }
    m.transpose().qr().r().transpose()
}

fn not_converged(algorithm: &'static str) -> LinalgError {
    LinalgError::NotConverged {
        algorithm,
        iterations: MAX_SWEEPS,
        residual: f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nine_identical_modes_reduce_to_one() {
        let a = DMatrix::identity(9, 9) * 0.5;
        let b = DMatrix::from_element(9, 1, 1.0);
        let c = DMatrix::from_element(1, 9, 1.0);
        let t = balanced_truncation(&a, &b, &c, 1e-7).unwrap();
        assert_eq!(t.states(), 1);
        // 9 / (z - 0.5): the pole, and b c = 9.
        assert!((t.a[(0, 0)] - 0.5).abs() < 1e-15, "{}", t.a);
        assert!((t.b[(0, 0)] * t.c[(0, 0)] - 9.0).abs() < 1e-13);
        // Balanced: s_1 = b^2 / (1 - a^2) = 3^2 / 0.75 = 12 for b = c = 3.
        assert!((t.hankel_singular_values[0] - 12.0).abs() < 1e-12);
        assert!(t.error_bound < 1e-12, "{}", t.error_bound);
    }

    #[test]
    fn a_minimal_model_keeps_every_state() {
        use crate::linalg::stationary_covariance;
        let a = DMatrix::from_row_slice(2, 2, &[1.2, -0.5, 1.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.3]);
        let t = balanced_truncation(&a, &b, &c, 1e-7).unwrap();
        assert_eq!(t.states(), 2);
        assert_eq!(t.error_bound, 0.0);
        // Balanced: both Gramians of the result are diag(s).
        let wc = stationary_covariance(&t.a, &(&t.b * t.b.transpose())).unwrap();
        let wo = stationary_covariance(&t.a.transpose(), &(t.c.transpose() * &t.c)).unwrap();
        for (i, s) in t.hankel_singular_values.iter().enumerate() {
            assert!((wc[(i, i)] - s).abs() < 1e-12 * s && (wo[(i, i)] - s).abs() < 1e-12 * s);
        }
        assert!(wc[(0, 1)].abs() < 1e-12 && wo[(0, 1)].abs() < 1e-12);
    }

    #[test]
    fn an_unstable_model_is_refused() {
        let a = DMatrix::from_element(1, 1, 1.5);
        let err = balanced_truncation(&a, &a, &a, 1e-7).unwrap_err();
        assert!(matches!(err, LinalgError::SteinUnsupported { .. }), "{err}");
    }
}
