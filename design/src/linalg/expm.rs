//! Matrix exponential and exact zero-order-hold discretization.

use nalgebra::DMatrix;

use super::{LinalgError, balance, check};

/// Padé degrees of Higham (2005), Table 2.3, with the largest 1-norm theta_m for which the
/// [m/m] approximant of exp has backward error below the unit roundoff 2^-53.
const THETA: [(usize, f64); 5] = [
    (3, 1.495_585_217_958_292e-2),
    (5, 2.539_398_330_063_23e-1),
    (7, 9.504_178_996_162_932e-1),
    (9, 2.097_847_961_257_068e0),
    (13, 5.371_920_351_148_152e0),
];

/// Coefficients b_0..b_m of the [m/m] Padé numerator p_m(x) = sum b_k x^k (Higham 2005).
fn pade_coefficients(m: usize) -> &'static [f64] {
    match m {
        3 => &[120.0, 60.0, 12.0, 1.0],
        5 => &[30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0],
        7 => &[
            17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0,
        ],
        9 => &[
            17643225600.0,
            8821612800.0,
            2075673600.0,
            302702400.0,
            30270240.0,
            2162160.0,
            110880.0,
            3960.0,
            90.0,
            1.0,
        ],
        _ => &[
            64764752532480000.0,
            32382376266240000.0,
            7771770303897600.0,
            1187353796428800.0,
            129060195264000.0,
            10559470521600.0,
            670442572800.0,
            33522128640.0,
            1323241920.0,
            40840800.0,
            960960.0,
            16380.0,
            182.0,
            1.0,
        ],
    }
}

/// Matrix exponential e^A by scaling and squaring (Higham 2005, "The scaling and squaring
/// method for the matrix exponential revisited", Algorithm 2.3): the lowest Padé degree
/// m in {3, 5, 7, 9, 13} whose theta_m bounds ||A||_1, otherwise the [13/13] approximant of
/// A / 2^s squared s times.
///
/// A is first balanced by a power-of-two diagonal similarity (exact, no rounding) whenever
/// that lowers its 1-norm: e^(D^-1 A D) = D^-1 e^A D. For the tool plant (entries 1 and
/// -2.75e7 per s^2) this cuts ||A Ts|| from 2.8e3 to about 0.5, i.e. from 9 squarings to
/// none, which is what makes every entry of e^(A Ts) accurate to ~1e-15 relative.
pub fn expm(a: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    expm_of(a, "A")
}

/// [`expm`] with the caller's name for the matrix in errors.
pub(crate) fn expm_of(a: &DMatrix<f64>, matrix: &'static str) -> Result<DMatrix<f64>, LinalgError> {
    check::square(a, matrix)?;
    let result = balance::apply_balanced(a, scaling_and_squaring)?;
    check::finite_result(result, "matrix exponential", check::norm1(a))
}

/// Higham's algorithm on an already checked (square, finite) matrix.
fn scaling_and_squaring(a: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    let norm = check::norm1(a);
    if let Some(&(m, _)) = THETA.iter().find(|&&(_, theta)| norm <= theta) {
        return pade(a, m);
    }
    let theta13 = THETA[THETA.len() - 1].1;
    // norm is finite (checked input) so s is at most ~1024 and 2^-s is a normal number.
    let s = (norm / theta13).log2().ceil().max(0.0) as i32;
    let mut e = pade(&(a * 2f64.powi(-s)), 13)?;
    for _ in 0..s {
        e = &e * &e;
    }
    Ok(e)
}

/// The [m/m] Padé approximant r_m(A) = (V - U)^-1 (V + U), U odd and V even in A.
fn pade(a: &DMatrix<f64>, m: usize) -> Result<DMatrix<f64>, LinalgError> {
    let b = pade_coefficients(m);
    let n = a.nrows();
    let ident = DMatrix::<f64>::identity(n, n);
    let a2 = a * a;
    let (u, v) = if m == 13 {
        let a4 = &a2 * &a2;
        let a6 = &a4 * &a2;
        let u_high = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9]);
        let u = a * (u_high + &a6 * b[7] + &a4 * b[5] + &a2 * b[3] + &ident * b[1]);
        let v_high = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8]);
        let v = v_high + &a6 * b[6] + &a4 * b[4] + &a2 * b[2] + &ident * b[0];
        (u, v)
    } else {
        let mut u_sum = DMatrix::<f64>::zeros(n, n);
        let mut v = DMatrix::<f64>::zeros(n, n);
        let mut power = ident.clone(); // A^(2j)
        for j in 0..=m / 2 {
            u_sum += &power * b[2 * j + 1];
            v += &power * b[2 * j];
            power = &power * &a2;
        }
        (a * u_sum, v)
    };
    (&v - &u)
        .lu()
        .solve(&(&v + &u))
        .ok_or(LinalgError::Singular {
            matrix: "V - U (Padé denominator)",
            operation: "matrix exponential",
        })
}

/// Exact zero-order-hold discretization of x' = A_c x + B_c u (states in SI units, time in
/// seconds) at sample time `ts_s` seconds: A_d = e^(A_c Ts), B_d = int_0^Ts e^(A_c t) dt B_c,
/// both read off the block exponential e^([[A_c, B_c], [0, 0]] Ts) (Van Loan 1978), which is
/// exact also for a singular A_c.
pub fn zoh(
    a_c: &DMatrix<f64>,
    b_c: &DMatrix<f64>,
    ts_s: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), LinalgError> {
    let n = check::square(a_c, "A_c")?;
    let m = b_c.ncols();
    check::shape(b_c, "B_c", n, m)?;
    let ts = check::sample_time(ts_s, "ts_s")?;
    let mut block = DMatrix::<f64>::zeros(n + m, n + m);
    block.view_mut((0, 0), (n, n)).copy_from(&(a_c * ts));
    block.view_mut((0, n), (n, m)).copy_from(&(b_c * ts));
    let e = expm_of(&block, "[[A_c, B_c], [0, 0]] Ts")?;
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn max_rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
        a.iter()
            .zip(b.iter())
            .map(|(x, y)| (x - y).abs() / y.abs().max(f64::MIN_POSITIVE))
            .fold(0.0, f64::max)
    }

    #[test]
    fn rotation_generator_exponentiates_to_a_rotation() {
        for t in [1e-3_f64, 0.5, 3.0, 40.0] {
            let a = DMatrix::from_row_slice(2, 2, &[0.0, -t, t, 0.0]);
            let want = DMatrix::from_row_slice(2, 2, &[t.cos(), -t.sin(), t.sin(), t.cos()]);
            let got = expm(&a).unwrap();
            assert!((&got - &want).norm() < 1e-14 * t.max(1.0), "t = {t}: {got}");
        }
    }

    #[test]
    fn nilpotent_and_diagonal_cases_are_exact() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 7.0, 0.0, 0.0]);
        let want = DMatrix::from_row_slice(2, 2, &[1.0, 7.0, 0.0, 1.0]);
        assert!(max_rel(&expm(&a).unwrap(), &want) < 1e-15);
        let a = DMatrix::from_row_slice(2, 2, &[-30.0, 0.0, 0.0, 2.0]);
        let want = DMatrix::from_row_slice(2, 2, &[(-30f64).exp(), 0.0, 0.0, 2f64.exp()]);
        let got = expm(&a).unwrap();
        assert!((got[(0, 0)] / want[(0, 0)] - 1.0).abs() < 1e-13);
        assert!((got[(1, 1)] / want[(1, 1)] - 1.0).abs() < 1e-14);
    }

    #[test]
    fn integrator_zoh_is_textbook() {
        // Double integrator: A_d = [[1, T], [0, 1]], B_d = [[T^2/2], [T]].
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let t = 0.01;
        let (ad, bd) = zoh(&a, &b, t).unwrap();
        assert!(max_rel(&ad, &DMatrix::from_row_slice(2, 2, &[1.0, t, 0.0, 1.0])) < 1e-15);
        assert!(max_rel(&bd, &DMatrix::from_row_slice(2, 1, &[t * t / 2.0, t])) < 1e-15);
    }

    #[test]
    fn refuses_bad_input_and_reports_overflow() {
        let a = DMatrix::from_row_slice(1, 1, &[1.0]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
        assert!(matches!(
            zoh(&a, &b, 1e-4),
            Err(LinalgError::ShapeMismatch { matrix: "B_c", .. })
        ));
        assert!(matches!(
            zoh(&a, &a, -1.0),
            Err(LinalgError::InvalidSampleTime { name: "ts_s", .. })
        ));
        assert!(matches!(
            zoh(&a, &a, f64::NAN),
            Err(LinalgError::InvalidSampleTime { .. })
        ));
        let huge = DMatrix::from_row_slice(1, 1, &[1e6]);
        assert!(matches!(expm(&huge), Err(LinalgError::Overflow { .. })));
        let inf = DMatrix::from_row_slice(1, 1, &[f64::INFINITY]);
        assert!(matches!(expm(&inf), Err(LinalgError::NotFinite { .. })));
    }
}
