//! Real matrix logarithm, inverse zero-order-hold discretization, and sample-rate change.

use nalgebra::DMatrix;

use super::{LinalgError, balance, check, eig, expm};

/// Eigenvalues with modulus below this fraction of the spectral radius count as zero:
/// they are within a few thousand roundings of it, so their logarithm is meaningless.
const NEAR_ZERO_RTOL: f64 = 1e-12;
/// A negative eigenvalue whose imaginary part is below this fraction of its modulus counts
/// as on the negative real axis (the log's imaginary part would be ill-defined near +-pi).
const NEGATIVE_AXIS_RTOL: f64 = 1e-10;
/// Take square roots until ||A^(1/2^k) - I||_1 <= this. The 8-point Padé approximant below
/// is accurate to the unit roundoff up to 0.34 (Higham, Functions of Matrices, Table 11.1).
const THETA_8: f64 = 0.25;
/// At most this many square roots (each halves the log; 2^-100 is far beyond any need).
const MAX_ROOTS: usize = 100;
/// At most this many Denman-Beavers iterations per square root (typically 5-10).
const MAX_DB_ITERATIONS: usize = 60;
/// Determinant scaling of Denman-Beavers is switched off once ||M_k - I||_1 is below this,
/// where the iteration converges quadratically on its own.
const DB_SCALING_OFF: f64 = 1e-2;

/// 8-point Gauss-Legendre rule on [-1, 1]: positive nodes and their weights.
const GAUSS_LEGENDRE_8: [(f64, f64); 4] = [
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_5),
    (0.960_289_856_497_536_2, 0.101_228_536_290_376_3),
];

/// Real principal matrix logarithm log(A), the unique real X with e^X = A whose eigenvalues
/// have imaginary parts in (-pi, pi).
///
/// Refuses with [`LinalgError::NoRealLogarithm`] when an eigenvalue of A is zero or on the
/// closed negative real axis (then no real principal log exists), or too close to either.
///
/// Method: inverse scaling and squaring. After a power-of-two balancing (exact, used when it
/// lowers the 1-norm), square roots are taken by the scaled product-form Denman-Beavers
/// iteration until ||A^(1/2^k) - I||_1 <= 0.25; then log(I + E) is the [8/8] Padé
/// approximant in partial fractions, i.e. 8-point Gauss-Legendre quadrature of
/// log(I + E) = int_0^1 E (I + t E)^-1 dt, and log(A) = 2^k log(I + E).
pub fn logm(a: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    logm_of(a, "A")
}

/// [`logm`] with the caller's name for the matrix in errors.
pub(crate) fn logm_of(a: &DMatrix<f64>, matrix: &'static str) -> Result<DMatrix<f64>, LinalgError> {
    check::square(a, matrix)?;
    ensure_real_log_exists(a, matrix)?;
    let log = balance::apply_balanced(a, inverse_scaling_squaring)?;
    check::finite_result(log, "matrix logarithm", check::norm1(a))
}

/// Refuse matrices with an eigenvalue at zero or on the closed negative real axis.
fn ensure_real_log_exists(a: &DMatrix<f64>, matrix: &'static str) -> Result<(), LinalgError> {
    let eigs = eig::eigenvalues_of(a, matrix)?;
    let radius = eig::max_modulus(&eigs);
    let bad = eigs.iter().find(|l| {
        let near_zero = l.norm() <= NEAR_ZERO_RTOL * radius;
        let on_negative_axis = l.re < 0.0 && l.im.abs() <= NEGATIVE_AXIS_RTOL * l.norm();
        near_zero || on_negative_axis
    });
    match bad {
        Some(&eigenvalue) => Err(LinalgError::NoRealLogarithm { matrix, eigenvalue }),
        None => Ok(()),
    }
}

/// log(A) for a checked A with no eigenvalue on the closed negative real axis.
fn inverse_scaling_squaring(a: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    let n = a.nrows();
    let ident = DMatrix::<f64>::identity(n, n);
    let mut root = a.clone();
    let mut roots = 0;
    while check::norm1(&(&root - &ident)) > THETA_8 {
        if roots == MAX_ROOTS {
            return Err(LinalgError::NotConverged {
                algorithm: "inverse scaling and squaring",
                iterations: roots,
                residual: check::norm1(&(&root - &ident)),
            });
        }
        root = sqrtm_denman_beavers(&root)?;
        roots += 1;
    }
    let e = &root - &ident;
    let mut log = DMatrix::<f64>::zeros(n, n);
    for (node, weight) in GAUSS_LEGENDRE_8 {
        for t in [0.5 * (1.0 - node), 0.5 * (1.0 + node)] {
            let denominator = &ident + &e * t;
            let term = denominator.lu().solve(&e).ok_or(LinalgError::Singular {
                matrix: "I + t E (log Padé denominator)",
                operation: "matrix logarithm",
            })?;
            log += term * (0.5 * weight);
        }
    }
    Ok(log * 2f64.powi(roots as i32))
}

/// Principal square root by the scaled product-form Denman-Beavers iteration
/// (Cheng, Higham, Kenney, Laub 2001): M_0 = Y_0 = A,
/// Y_{k+1} = mu/2 Y_k (I + M_k^-1 / mu^2), M_{k+1} = (I + (mu^2 M_k + M_k^-1 / mu^2) / 2) / 2,
/// mu = |det M_k|^(-1/(2n)) while far from convergence, else 1. Y_k -> A^(1/2), M_k -> I.
fn sqrtm_denman_beavers(a: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    let n = a.nrows();
    let ident = DMatrix::<f64>::identity(n, n);
    let (mut m, mut y) = (a.clone(), a.clone());
    let mut distance = check::norm1(&(&m - &ident));
    let tolerance = 4.0 * n as f64 * f64::EPSILON;
    for iteration in 0..MAX_DB_ITERATIONS {
        let lu = m.clone().lu();
        let m_inv = lu.try_inverse().ok_or(LinalgError::Singular {
            matrix: "M_k (Denman-Beavers)",
            operation: "matrix square root",
        })?;
        let mu = if distance > DB_SCALING_OFF {
            lu.determinant().abs().powf(-0.5 / n as f64)
        } else {
            1.0
        };
        let mu = if mu.is_finite() && mu > 0.0 { mu } else { 1.0 };
        let mu2 = mu * mu;
        y = &y * (&ident + &m_inv / mu2) * (0.5 * mu);
        m = (&ident + (&m * mu2 + &m_inv / mu2) * 0.5) * 0.5;
        let next = check::norm1(&(&m - &ident));
        // Converged, or stagnating at rounding level after quadratic convergence.
        if next <= tolerance || (next <= 1e3 * tolerance && next >= distance && iteration > 0) {
            return check::finite_result(y, "matrix square root", check::norm1(a));
        }
        distance = next;
    }
    Err(LinalgError::NotConverged {
        algorithm: "Denman-Beavers square root",
        iterations: MAX_DB_ITERATIONS,
        residual: distance,
    })
}

/// Inverse of [`expm::zoh`]: the continuous-time model (A_c, B_c) whose zero-order-hold
/// discretization at `ts_s` seconds is (A_d, B_d), read off
/// log([[A_d, B_d], [0, I]]) / Ts = [[A_c, B_c], [0, 0]].
///
/// Uses the principal logarithm, so continuous poles are recovered when their imaginary parts
/// are below the Nyquist rate pi / Ts (rad/s); a faster pole aliases to its lowest-frequency
/// image. A discrete pole at zero or on the negative real axis has no continuous equivalent
/// of the same order: refused with [`LinalgError::NoRealLogarithm`] naming A_d.
pub fn d2c_zoh(
    a_d: &DMatrix<f64>,
    b_d: &DMatrix<f64>,
    ts_s: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), LinalgError> {
    let n = check::square(a_d, "A_d")?;
    let m = b_d.ncols();
    check::shape(b_d, "B_d", n, m)?;
    let ts = check::sample_time(ts_s, "ts_s")?;
    ensure_real_log_exists(a_d, "A_d")?;
    let mut block = DMatrix::<f64>::identity(n + m, n + m);
    block.view_mut((0, 0), (n, n)).copy_from(a_d);
    block.view_mut((0, n), (n, m)).copy_from(b_d);
    let log = logm_of(&block, "[[A_d, B_d], [0, I]]")?;
    Ok((log.view((0, 0), (n, n)) / ts, log.view((0, n), (n, m)) / ts))
}

/// Re-discretize a zero-order-hold model identified at `from_ts_s` seconds for a loop running
/// at `to_ts_s` seconds: zoh(d2c_zoh(A_d, B_d, from), to). Exact for models that really are
/// ZOH discretizations of a continuous system below the Nyquist rate of `from_ts_s`.
///
/// Going to a longer period folds every continuous pole with |Im| > pi / to_ts_s: the result
/// is still the exact ZOH model at the new rate, but it can no longer be resampled back.
/// Example: the published force model (eq. 28) read at 10 kHz has a pole pair at 1.584 rad
/// per sample, so periods beyond 1.98 x 100 us alias it.
pub fn resample_zoh(
    a_d: &DMatrix<f64>,
    b_d: &DMatrix<f64>,
    from_ts_s: f64,
    to_ts_s: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), LinalgError> {
    check::sample_time(from_ts_s, "from_ts_s")?;
    check::sample_time(to_ts_s, "to_ts_s")?;
    let (a_c, b_c) = d2c_zoh(a_d, b_d, from_ts_s)?;
    expm::zoh(&a_c, &b_c, to_ts_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_of_rotation_is_its_generator() {
        let t: f64 = 2.5;
        let r = DMatrix::from_row_slice(2, 2, &[t.cos(), -t.sin(), t.sin(), t.cos()]);
        let want = DMatrix::from_row_slice(2, 2, &[0.0, -t, t, 0.0]);
        let got = logm(&r).unwrap();
        assert!((&got - &want).norm() < 1e-14, "{got}");
    }

    #[test]
    fn log_of_diagonal_and_jordan_blocks() {
        let a = DMatrix::from_row_slice(2, 2, &[1e-3, 0.0, 0.0, 50.0]);
        let got = logm(&a).unwrap();
        assert!((got[(0, 0)] - 1e-3f64.ln()).abs() < 1e-14 * 7.0);
        assert!((got[(1, 1)] - 50f64.ln()).abs() < 1e-14 * 4.0);
        // log [[l, 1], [0, l]] = [[ln l, 1/l], [0, ln l]].
        let j = DMatrix::from_row_slice(2, 2, &[3.0, 1.0, 0.0, 3.0]);
        let got = logm(&j).unwrap();
        assert!((got[(0, 1)] - 1.0 / 3.0).abs() < 1e-15, "{got}");
    }

    #[test]
    fn refuses_negative_and_zero_eigenvalues() {
        let neg = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, 2.0]);
        assert!(matches!(
            logm(&neg),
            Err(LinalgError::NoRealLogarithm { matrix: "A", .. })
        ));
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(matches!(
            logm(&singular),
            Err(LinalgError::NoRealLogarithm { .. })
        ));
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        assert!(matches!(
            d2c_zoh(&neg, &b, 1e-3),
            Err(LinalgError::NoRealLogarithm { matrix: "A_d", .. })
        ));
        assert!(matches!(
            resample_zoh(&neg, &b, 1e-3, 0.0),
            Err(LinalgError::InvalidSampleTime {
                name: "to_ts_s",
                ..
            })
        ));
    }

    /// The tool-actuator plant (m = 0.53 kg, k = 14.6e6 N/m, b = 10 kg/s), state [x (m), v (m/s)].
    fn plant() -> (DMatrix<f64>, DMatrix<f64>) {
        let (m, k, b) = (0.53, 14.6e6, 10.0);
        (
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -b / m]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / m]),
        )
    }

    /// The published radial cutting-force model (eq. 28), a discrete-time model.
    fn force_model() -> (DMatrix<f64>, DMatrix<f64>) {
        (
            DMatrix::from_row_slice(
                4,
                4,
                &[
                    1.145, -0.7, 0.5651, -0.4435, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0,
                    0.5, 0.0,
                ],
            ),
            DMatrix::from_row_slice(4, 1, &[1024.0, 0.0, 0.0, 0.0]),
        )
    }

    fn rel(got: &DMatrix<f64>, want: &DMatrix<f64>) -> f64 {
        (got - want).norm() / want.norm()
    }

    #[test]
    fn plant_zoh_then_d2c_recovers_the_continuous_model() {
        let (a_c, b_c) = plant();
        let (a_d, b_d) = expm::zoh(&a_c, &b_c, 1e-4).unwrap();
        let (a_back, b_back) = d2c_zoh(&a_d, &b_d, 1e-4).unwrap();
        // Normwise, and on the small physical entries: the damping b/m (1/s, 3.6e-3 of the
        // natural frequency) and the zero in the position row.
        let damping_err = (a_back[(1, 1)] / a_c[(1, 1)] - 1.0).abs();
        println!(
            "A_c {:.1e}, B_c {:.1e}, damping {damping_err:.1e}, a11 {:.1e} 1/s",
            rel(&a_back, &a_c),
            rel(&b_back, &b_c),
            a_back[(0, 0)]
        );
        assert!(rel(&a_back, &a_c) < 1e-13);
        assert!(rel(&b_back, &b_c) < 1e-12);
        assert!(damping_err < 1e-9);
        assert!(a_back[(0, 0)].abs() < 1e-9);
    }

    #[test]
    fn force_model_d2c_then_zoh_and_resampling_round_trip() {
        let (a_r, b_r) = force_model();
        let ts = 1e-4;
        let (a_c, b_c) = d2c_zoh(&a_r, &b_r, ts).unwrap();
        let (a_d, b_d) = expm::zoh(&a_c, &b_c, ts).unwrap();
        println!(
            "round trip A {:.1e}, B {:.1e}",
            rel(&a_d, &a_r),
            rel(&b_d, &b_r)
        );
        assert!(rel(&a_d, &a_r) < 1e-13 && rel(&b_d, &b_r) < 1e-13);
        // At twice the period the model is A^2, (A + I) B exactly.
        let (a_slow, b_slow) = resample_zoh(&a_r, &b_r, ts, 2.0 * ts).unwrap();
        assert!(rel(&a_slow, &(&a_r * &a_r)) < 1e-13, "A(2 Ts) = A(Ts)^2");
        assert!(
            rel(&b_slow, &(&a_r * &b_r + &b_r)) < 1e-13,
            "B(2 Ts) = (A + I) B"
        );
        // Its lightly damped pair sits at 1.584 rad per sample, so only periods below
        // pi / 1.584 = 1.98 Ts can be brought back: 1.5 Ts (2.38 rad) round trips.
        let (a_slow, b_slow) = resample_zoh(&a_r, &b_r, ts, 1.5 * ts).unwrap();
        let (a_again, b_again) = resample_zoh(&a_slow, &b_slow, 1.5 * ts, ts).unwrap();
        println!(
            "via 1.5 Ts A {:.1e}, B {:.1e}",
            rel(&a_again, &a_r),
            rel(&b_again, &b_r)
        );
        assert!(rel(&a_again, &a_r) < 1e-12 && rel(&b_again, &b_r) < 1e-12);
    }

    #[test]
    fn sqrt_squares_back() {
        let a = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.0, 0.5, 3.0, 0.2, 0.0, -0.3, 9.0]);
        let s = sqrtm_denman_beavers(&a).unwrap();
        assert!((&s * &s - &a).norm() < 1e-13 * a.norm());
    }
}
