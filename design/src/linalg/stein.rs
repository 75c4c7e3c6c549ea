//! The Stein (discrete Lyapunov) equation X = A' X A + Q.

use nalgebra::{Complex, DMatrix};

use super::{LinalgError, balance, check, eig};

/// Largest order solved by the Kronecker (vectorized) form: an n^2 x n^2 LU, 256 x 256 at
/// n = 16 (about 6e6 flops). Larger orders use Smith doubling.
const KRONECKER_MAX_ORDER: usize = 16;
/// The equation counts as singular when some eigenvalue pair has |1 - lambda_i lambda_j|
/// below this (then the solution is not unique, or unboundedly sensitive).
const SINGULAR_DISTANCE: f64 = 1e-10;
/// Smith doubling stops when the added term is below this fraction of X.
const SMITH_RTOL: f64 = 1e-16;
/// At most this many doublings: 2^64 terms of the series.
const SMITH_MAX_ITERATIONS: usize = 64;

/// Solve X = A' X A + Q for X (n x n), given A (n x n) and Q (n x n, usually symmetric).
///
/// Unique iff no two eigenvalues of A (a value with itself included) multiply to 1; otherwise
/// refused with [`LinalgError::SingularStein`] naming the pair. For n <= 16 the vectorized
/// system (I - A' kron A') vec X = vec Q is solved by LU with partial pivoting, for any A
/// meeting that condition. For n > 16 Smith doubling X = sum_k (A')^(2^k..) Q A^(..) is used,
/// which needs a Schur-stable A ([`LinalgError::SteinUnsupported`] otherwise). In both cases
/// A is balanced first by a power-of-two diagonal similarity (exact): with x = D x_hat the
/// equation keeps its form for A_hat = D^-1 A D, Q_hat = D Q D, X_hat = D X D.
pub fn solve_stein(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    let n = check::square(a, "A")?;
    check::shape(q, "Q", n, n)?;
    let eigs = eig::eigenvalues_of(a, "A")?;
    ensure_unique_solution(&eigs)?;
    let d = balance::balance(a);
    let a_hat = balance::similarity(a, &d);
    let q_hat = balance::scale_rows_cols(q, &d, &d);
    let x_hat = if n <= KRONECKER_MAX_ORDER {
        kronecker(&a_hat, &q_hat)?
    } else {
        smith(&a_hat, &q_hat, eig::max_modulus(&eigs))?
    };
    let d_inv = d.map(|v| 1.0 / v);
    let x = balance::scale_rows_cols(&x_hat, &d_inv, &d_inv);
    check::finite_result(x, "Stein equation", check::norm1(q))
}

/// Solve X = A' X A + Q for a Schur-stable A by Smith doubling on the balanced matrices, with
/// no eigenvalue-pair check (the caller knows A is stable): the fast path of the Riccati
/// solver's Newton corrections, where the vectorized solve would take an (n^2 x n^2) LU.
/// Falls back to [`solve_stein`] when A is not stable or the doubling does not converge.
pub(crate) fn solve_stein_stable(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> Result<DMatrix<f64>, LinalgError> {
    let n = check::square(a, "A")?;
    check::shape(q, "Q", n, n)?;
    let d = balance::balance(a);
    let a_hat = balance::similarity(a, &d);
    let q_hat = balance::scale_rows_cols(q, &d, &d);
    // ||A_hat^(2^k)|| shrinking is the doubling's own convergence test.
    match smith(&a_hat, &q_hat, 0.0) {
        Ok(x_hat) => {
            let d_inv = d.map(|v| 1.0 / v);
            let x = balance::scale_rows_cols(&x_hat, &d_inv, &d_inv);
            check::finite_result(x, "Stein equation", check::norm1(q))
        }
        Err(_) => solve_stein(a, q),
    }
}

/// Refuse when two eigenvalues multiply to (nearly) 1.
fn ensure_unique_solution(eigs: &[Complex<f64>]) -> Result<(), LinalgError> {
    let one = Complex::new(1.0, 0.0);
    let mut worst: Option<(f64, Complex<f64>, Complex<f64>)> = None;
    for (i, &li) in eigs.iter().enumerate() {
        for &lj in &eigs[i..] {
            let distance = (one - li * lj).norm();
            if worst.is_none_or(|(w, _, _)| distance < w) {
                worst = Some((distance, li, lj));
            }
        }
    }
    match worst {
        Some((distance, lambda_i, lambda_j)) if distance <= SINGULAR_DISTANCE => {
            Err(LinalgError::SingularStein {
                lambda_i,
                lambda_j,
                distance,
            })
        }
        _ => Ok(()),
    }
}

/// (I - A' kron A') vec X = vec Q, column-major vec (nalgebra's storage order).
fn kronecker(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    let n = a.nrows();
    let at = a.transpose();
    let system = DMatrix::<f64>::identity(n * n, n * n) - at.kronecker(&at);
    let rhs = DMatrix::from_column_slice(n * n, 1, q.as_slice());
    let vec_x = system.lu().solve(&rhs).ok_or(LinalgError::Singular {
        matrix: "I - A' kron A'",
        operation: "Stein equation",
    })?;
    Ok(DMatrix::from_column_slice(n, n, vec_x.as_slice()))
}

/// The stationary covariance S of x[k+1] = A x\[k\] + w\[k\], cov w = W: the solution of
/// S = A S A' + W, for a Schur-stable A and a positive semidefinite W.
///
/// By Smith doubling, S = sum_k A^k W A'^k summed in blocks of 2^k terms, on A balanced by a
/// power-of-two diagonal similarity (exact). Every term is positive semidefinite, so the
/// diagonal (the variances) is a sum of non-negative numbers, accurate to a few rounding
/// errors relative to each variance however badly the states are scaled (metres against
/// newtons): the vectorized solve of [`solve_stein`] can lose the small variances entirely in
/// such a system. Stops when every variance has stopped changing (componentwise relative).
pub fn stationary_covariance(
    a: &DMatrix<f64>,
    w: &DMatrix<f64>,
) -> Result<DMatrix<f64>, LinalgError> {
    let n = check::square(a, "A")?;
    check::shape(w, "W", n, n)?;
    let eigs = eig::eigenvalues_of(a, "A")?;
    let radius = eig::max_modulus(&eigs);
    if radius >= 1.0 {
        return Err(LinalgError::SteinUnsupported {
            n,
            spectral_radius: radius,
        });
    }
    // x = D x_hat: A_hat = D^-1 A D, W_hat = D^-1 W D^-1, S = D S_hat D.
    let d = balance::balance(a);
    let d_inv = d.map(|v| 1.0 / v);
    let mut ak = balance::similarity(a, &d);
    let mut s = check::symmetrize(&balance::scale_rows_cols(w, &d_inv, &d_inv));
    let mut change = f64::INFINITY;
    for _ in 0..SMITH_MAX_ITERATIONS {
        let term = &ak * &s * ak.transpose();
        s += &term;
        ak = &ak * &ak;
        change = (0..n)
            .map(|i| {
                let v = s[(i, i)].abs();
                if v > 0.0 { term[(i, i)].abs() / v } else { 0.0 }
            })
            .fold(0.0, f64::max);
        if change <= SMITH_RTOL || !change.is_finite() {
            break;
        }
    }
    if change > SMITH_RTOL {
        return Err(LinalgError::NotConverged {
            algorithm: "Smith doubling (stationary covariance)",
            iterations: SMITH_MAX_ITERATIONS,
            residual: change,
        });
    }
    let s = balance::scale_rows_cols(&s, &d, &d);
    check::finite_result(
        check::symmetrize(&s),
        "stationary covariance",
        check::norm1(w),
    )
}

/// Largest n m solved for X = A X B + C (the vectorized system is (n m) x (n m)).
const SYLVESTER_MAX_UNKNOWNS: usize = 400;

/// Solve the Stein-Sylvester equation X = A X B + C for X (n x m), given A (n x n), B (m x m)
/// and C (n x m), by the vectorized system (I - B' kron A) vec X = vec C with LU and partial
/// pivoting, after balancing A and B by power-of-two diagonal similarities (exact). Unique iff
/// no eigenvalue of A times one of B is 1; refused otherwise with
/// [`LinalgError::SingularStein`]. Used for the disturbance feedforward of the regulator, where
/// A is a stable closed loop and B an exogenous (possibly marginal) disturbance model.
pub fn solve_stein_sylvester(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<DMatrix<f64>, LinalgError> {
    let n = check::square(a, "A")?;
    let m = check::square(b, "B")?;
    check::shape(c, "C", n, m)?;
    if n * m > SYLVESTER_MAX_UNKNOWNS {
        return Err(LinalgError::SteinUnsupported {
            n: n * m,
            spectral_radius: f64::NAN,
        });
    }
    let eig_a = eig::eigenvalues_of(a, "A")?;
    let eig_b = eig::eigenvalues_of(b, "B")?;
    let one = Complex::new(1.0, 0.0);
    for &la in &eig_a {
        for &lb in &eig_b {
            let distance = (one - la * lb).norm();
            if distance <= SINGULAR_DISTANCE {
                return Err(LinalgError::SingularStein {
                    lambda_i: la,
                    lambda_j: lb,
                    distance,
                });
            }
        }
    }
    // x = Da x_hat, w = Db w_hat: X_hat = Da^-1 X Db solves X_hat = A_hat X_hat B_hat + C_hat
    // with A_hat = Da^-1 A Da, B_hat = Db^-1 B Db, C_hat = Da^-1 C Db.
    let da = balance::balance(a);
    let db = balance::balance(b);
    let a_hat = balance::similarity(a, &da);
    let b_hat = balance::similarity(b, &db);
    let da_inv = da.map(|v| 1.0 / v);
    let c_hat = balance::scale_rows_cols(c, &da_inv, &db);
    let system = DMatrix::<f64>::identity(n * m, n * m) - b_hat.transpose().kronecker(&a_hat);
    let rhs = DMatrix::from_column_slice(n * m, 1, c_hat.as_slice());
    let vec_x = system.lu().solve(&rhs).ok_or(LinalgError::Singular {
        matrix: "I - B' kron A",
        operation: "Stein-Sylvester equation",
    })?;
    let x_hat = DMatrix::from_column_slice(n, m, vec_x.as_slice());
    let db_inv = db.map(|v| 1.0 / v);
    let x = balance::scale_rows_cols(&x_hat, &da, &db_inv);
    check::finite_result(x, "Stein-Sylvester equation", check::norm1(c))
}

/// The regulator equations of output regulation (Francis 1977, discrete time): find Pi
/// (n x m) and Gamma (1 x m) with
///
///   Pi S = A Pi + E + B Gamma,   C Pi = 0,
///
/// for the plant x+ = A x + B u + E w, y = C x (one input, one regulated output) and the
/// exogenous system w+ = S w. Then x = Pi w, u = Gamma w keeps y = 0 for every w. Solvable
/// uniquely when no eigenvalue of S is a transmission zero of (A, B, C). Solved as one
/// vectorized system by LU with partial pivoting after a power-of-two equilibration of its
/// rows and columns (the plant mixes metres and newtons); the result is checked by its
/// residual.
pub fn solve_regulator_equations(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    e: &DMatrix<f64>,
    s: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), LinalgError> {
    let n = check::square(a, "A")?;
    let m = check::square(s, "S")?;
    check::shape(b, "B", n, 1)?;
    check::shape(c, "C", 1, n)?;
    check::shape(e, "E", n, m)?;
    let unknowns = n * m + m;
    if unknowns > SYLVESTER_MAX_UNKNOWNS {
        return Err(LinalgError::SteinUnsupported {
            n: unknowns,
            spectral_radius: f64::NAN,
        });
    }
    // Unknowns: vec(Pi) (column-major, n m), then Gamma (m).
    // Rows 0..n m: (S' kron I - I kron A) vec Pi - (I kron B) Gamma = vec E.
    // Rows n m..: (I kron C) vec Pi = 0.
    let mut sys = DMatrix::<f64>::zeros(unknowns, unknowns);
    let mut rhs = DMatrix::<f64>::zeros(unknowns, 1);
    for j in 0..m {
        for i in 0..n {
            let row = j * n + i;
            // (Pi S)_{ij} = sum_l Pi_{il} S_{lj}
            for l in 0..m {
                sys[(row, l * n + i)] += s[(l, j)];
            }
            // -(A Pi)_{ij} = -sum_k A_{ik} Pi_{kj}
            for k in 0..n {
                sys[(row, j * n + k)] -= a[(i, k)];
            }
            // -(B Gamma)_{ij} = -B_i Gamma_j
            sys[(row, n * m + j)] -= b[(i, 0)];
            rhs[(row, 0)] = e[(i, j)];
        }
        // (C Pi)_j = sum_k C_k Pi_{kj} = 0
        for k in 0..n {
            sys[(n * m + j, j * n + k)] = c[(0, k)];
        }
    }
    let (row_scale, col_scale) = equilibrate(&sys);
    let scaled = balance::scale_rows_cols(&sys, &row_scale, &col_scale);
    let scaled_rhs = DMatrix::from_fn(unknowns, 1, |i, _| rhs[(i, 0)] * row_scale[i]);
    let y = scaled
        .clone()
        .lu()
        .solve(&scaled_rhs)
        .ok_or(LinalgError::Singular {
            matrix: "the regulator equations (a disturbance mode is a zero of the plant)",
            operation: "output regulation",
        })?;
    // Normwise backward error in the equilibrated system (where rows and columns are of one
    // size, so no small row hides behind a large one).
    let res = &scaled * &y - &scaled_rhs;
    let norm_inf = |v: &DMatrix<f64>| v.row_iter().map(|r| r.abs().sum()).fold(0.0, f64::max);
    let worst = norm_inf(&res)
        / (norm_inf(&scaled) * norm_inf(&y) + norm_inf(&scaled_rhs)).max(f64::MIN_POSITIVE);
    if worst.is_nan() || worst > 1e-12 {
        return Err(LinalgError::NotConverged {
            algorithm: "output regulation (regulator equations)",
            iterations: 1,
            residual: worst,
        });
    }
    let x = DMatrix::from_fn(unknowns, 1, |i, _| y[(i, 0)] * col_scale[i]);
    let pi = DMatrix::from_column_slice(n, m, &x.as_slice()[..n * m]);
    let gamma = DMatrix::from_row_slice(1, m, &x.as_slice()[n * m..]);
    check::finite_result(pi.clone(), "output regulation", check::norm1(e))?;
    Ok((pi, gamma))
}

/// Power-of-two row and column scalings that bring every row's and column's largest entry
/// near 1 (a few alternating passes).
fn equilibrate(m: &DMatrix<f64>) -> (nalgebra::DVector<f64>, nalgebra::DVector<f64>) {
    let (rows, cols) = m.shape();
    let mut r = nalgebra::DVector::from_element(rows, 1.0);
    let mut c = nalgebra::DVector::from_element(cols, 1.0);
    let pow2 = |x: f64| {
        if x > 0.0 && x.is_finite() {
            2f64.powi(-(x.log2().round() as i32))
        } else {
            1.0
        }
    };
    for _ in 0..4 {
        for i in 0..rows {
            let big = (0..cols)
                .map(|j| (m[(i, j)] * r[i] * c[j]).abs())
                .fold(0.0, f64::max);
            r[i] *= pow2(big);
        }
        for j in 0..cols {
            let big = (0..rows)
                .map(|i| (m[(i, j)] * r[i] * c[j]).abs())
                .fold(0.0, f64::max);
            c[j] *= pow2(big);
        }
    }
    (r, c)
}

/// Smith doubling: X_{k+1} = X_k + A_k' X_k A_k, A_{k+1} = A_k^2, from X_0 = Q, A_0 = A.
fn smith(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
    spectral_radius: f64,
) -> Result<DMatrix<f64>, LinalgError> {
    if spectral_radius >= 1.0 {
        return Err(LinalgError::SteinUnsupported {
            n: a.nrows(),
            spectral_radius,
        });
    }
    let (mut ak, mut x) = (a.clone(), q.clone());
    let mut change = f64::INFINITY;
    for _ in 0..SMITH_MAX_ITERATIONS {
        let term = ak.transpose() * &x * &ak;
        x += &term;
        ak = &ak * &ak;
        change = term.norm() / x.norm().max(f64::MIN_POSITIVE);
        if change <= SMITH_RTOL || !change.is_finite() {
            break;
        }
    }
    if change <= SMITH_RTOL {
        Ok(x)
    } else {
        Err(LinalgError::NotConverged {
            algorithm: "Smith doubling",
            iterations: SMITH_MAX_ITERATIONS,
            residual: change,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual(a: &DMatrix<f64>, q: &DMatrix<f64>, x: &DMatrix<f64>) -> f64 {
        (a.transpose() * x * a + q - x).norm() / x.norm()
    }

    fn test_matrix(n: usize, scale: f64) -> DMatrix<f64> {
        DMatrix::from_fn(n, n, |i, j| {
            scale * (((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.45) / (n as f64).sqrt()
        })
    }

    #[test]
    fn kronecker_and_smith_agree_and_solve() {
        for n in [1, 3, 16, 20] {
            let a = test_matrix(n, 0.9);
            let q = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 + i as f64 } else { 0.1 });
            let x = solve_stein(&a, &q).unwrap();
            assert!(residual(&a, &q, &x) < 1e-14, "n = {n}");
            if n <= KRONECKER_MAX_ORDER {
                let via_smith = smith(&a, &q, 0.9).unwrap();
                assert!((&via_smith - &x).norm() < 1e-13 * x.norm(), "n = {n}");
            }
        }
    }

    #[test]
    fn stationary_covariance_keeps_tiny_variances_of_a_badly_scaled_system() {
        // A lightly damped tool (metres, m/s) driven by a large force resonator (N, N/s):
        // variances from 1e-14 m^2 to 1e5 (N/s)^2. Against the scalar closed form of each
        // decoupled block.
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.8655, 9.538e-5, 9.2e-9, 0.0, -2627.5, 0.8637, 1.8e-4, 0.0, 0.0, 0.0, 0.9999,
                1e-4, 0.0, 0.0, -9.0, 0.9990,
            ],
        );
        let mut w = DMatrix::zeros(4, 4);
        w[(3, 3)] = 100.0;
        let s = stationary_covariance(&a, &w).unwrap();
        let res = (&a * &s * a.transpose() + &w - &s).abs();
        for i in 0..4 {
            assert!(s[(i, i)] > 0.0, "variance {i} = {}", s[(i, i)]);
            assert!(
                res[(i, i)] <= 1e-12 * s[(i, i)],
                "state {i}: residual {} of {}",
                res[(i, i)],
                s[(i, i)]
            );
        }
        // Smith and the vectorized solve agree on a well-scaled case.
        let a = test_matrix(6, 0.9);
        let w = DMatrix::from_fn(6, 6, |i, j| if i == j { 1.0 } else { 0.0 });
        let s = stationary_covariance(&a, &w).unwrap();
        let x = solve_stein(&a.transpose(), &w).unwrap();
        assert!((&s - &x).norm() < 1e-12 * x.norm());
        assert!(
            stationary_covariance(
                &DMatrix::identity(2, 2),
                &w.view((0, 0), (2, 2)).into_owned()
            )
            .is_err()
        );
    }

    #[test]
    fn regulator_equations_hold_the_output_at_zero() {
        // A damped oscillator (metres) pushed by a constant and a sinusoidal disturbance.
        let a = DMatrix::from_row_slice(2, 2, &[0.86, 9.5e-5, -2600.0, 0.86]);
        let b = DMatrix::from_row_slice(2, 1, &[9.2e-9, 1.8e-4]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let e = &b * DMatrix::from_row_slice(1, 3, &[1.0, 1.0, 0.0]);
        let (cw, sw) = (0.03f64.cos(), 0.03f64.sin());
        let s = DMatrix::from_row_slice(3, 3, &[1.0, 0.0, 0.0, 0.0, cw, sw, 0.0, -sw, cw]);
        let (pi, gamma) = solve_regulator_equations(&a, &b, &c, &e, &s).unwrap();
        assert!((&c * &pi).abs().max() < 1e-20);
        let res = &pi * &s - &a * &pi - &e - &b * &gamma;
        assert!(res.abs().max() < 1e-14 * e.abs().max(), "{res}");
        // Holding x = 0 against a constant force takes exactly that force back.
        assert!((gamma[(0, 0)] + 1.0).abs() < 1e-9, "{gamma}");
    }

    #[test]
    fn stein_sylvester_solves_rectangular_and_marginal_cases() {
        let a = test_matrix(5, 0.9);
        // B with an eigenvalue exactly 1 (an integrator) and a lightly damped pair.
        let b = DMatrix::from_row_slice(3, 3, &[1.0, 0.0, 0.0, 0.0, 0.99, 0.05, 0.0, -0.05, 0.99]);
        let c = DMatrix::from_fn(5, 3, |i, j| 1e3 * (i as f64 + 1.0) - 1e-3 * j as f64);
        let x = solve_stein_sylvester(&a, &b, &c).unwrap();
        let res = (&a * &x * &b + &c - &x).norm() / x.norm();
        assert!(res < 1e-13, "residual {res}");
        let unit = DMatrix::identity(2, 2);
        assert!(matches!(
            solve_stein_sylvester(&unit, &unit, &DMatrix::zeros(2, 2)),
            Err(LinalgError::SingularStein { .. })
        ));
    }

    #[test]
    fn unstable_a_is_fine_when_no_pair_multiplies_to_one() {
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 0.0, 0.3]);
        let q = DMatrix::identity(2, 2);
        let x = solve_stein(&a, &q).unwrap();
        assert!(residual(&a, &q, &x) < 1e-14);
    }

    #[test]
    fn refuses_reciprocal_eigenvalues() {
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]);
        let q = DMatrix::identity(2, 2);
        assert!(matches!(
            solve_stein(&a, &q),
            Err(LinalgError::SingularStein { .. })
        ));
        let rotation = DMatrix::from_row_slice(2, 2, &[0.6, -0.8, 0.8, 0.6]);
        assert!(matches!(
            solve_stein(&rotation, &q),
            Err(LinalgError::SingularStein { .. })
        ));
        let big = DMatrix::from_fn(17, 17, |i, j| if i == j { 1.5 } else { 0.0 });
        let q17 = DMatrix::identity(17, 17);
        assert!(matches!(
            solve_stein(&big, &q17),
            Err(LinalgError::SteinUnsupported { n: 17, .. })
        ));
    }
}
