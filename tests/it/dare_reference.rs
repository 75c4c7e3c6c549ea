//! The DARE solver and the ZOH discretization against the 50-digit references in
//! `tests/reference/dare_cases.json` (read at run time), plus the solver's error cases.
//!
//! Accuracy measures: relative error ||X - X_ref||_F / ||X_ref||_F, the same for K, and the
//! largest distance between matched closed-loop eigenvalues.

use crate::common;

use lathe_design::linalg::{Complex, LinalgError, solve_dare, zoh};
use nalgebra::DMatrix;
use serde_json::Value;

/// Required relative accuracy of X and K.
const REL_TOL: f64 = 1e-10;
/// Required absolute accuracy of each closed-loop eigenvalue (they are O(1)).
const EIG_TOL: f64 = 1e-9;
/// Required relative accuracy of each entry of the ZOH model.
const ZOH_ENTRY_TOL: f64 = 1e-12;

fn reference() -> Value {
    common::reference_json()
}

fn matrix(v: &Value, key: &str) -> DMatrix<f64> {
    let rows = v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is not a list of rows"));
    let rows: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap_or_else(|| panic!("{key}: row is not a list"))
                .iter()
                .map(|x| x.as_f64().unwrap_or_else(|| panic!("{key}: not a number")))
                .collect()
        })
        .collect();
    let ncols = rows.first().map_or(0, Vec::len);
    DMatrix::from_fn(rows.len(), ncols, |i, j| rows[i][j])
}

fn eigen_pairs(v: &Value, key: &str) -> Vec<Complex<f64>> {
    let m = matrix(v, key);
    (0..m.nrows())
        .map(|i| Complex::new(m[(i, 0)], m[(i, 1)]))
        .collect()
}

fn rel_err(got: &DMatrix<f64>, want: &DMatrix<f64>) -> f64 {
    (got - want).norm() / want.norm()
}

/// Largest distance after matching each reference eigenvalue to its nearest unused one.
fn eig_err(got: &[Complex<f64>], want: &[Complex<f64>]) -> f64 {
    assert_eq!(got.len(), want.len());
    let mut unused: Vec<Complex<f64>> = got.to_vec();
    want.iter()
        .map(|w| {
            let (idx, dist) = unused
                .iter()
                .enumerate()
                .map(|(i, g)| (i, (g - w).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("as many eigenvalues as expected");
            unused.swap_remove(idx);
            dist
        })
        .fold(0.0, f64::max)
}

/// All reference DARE cases: the `dare_cases` list, the plant's dlqr and dlqe.
fn all_cases(r: &Value) -> Vec<Value> {
    let mut cases: Vec<Value> = r["dare_cases"].as_array().expect("dare_cases").clone();
    let zoh = &r["tool_actuator_plant"]["zoh_10kHz"];
    cases.push(zoh["dlqr"].clone());
    cases.push(zoh["dlqe"].clone());
    cases
}

struct Measured {
    x: f64,
    k: f64,
    eig: f64,
    residual: f64,
    iterations: usize,
}

fn measure(case: &Value) -> Measured {
    let (a, b, q, r) = (
        matrix(case, "A"),
        matrix(case, "B"),
        matrix(case, "Q"),
        matrix(case, "R"),
    );
    let name = case["name"].as_str().unwrap_or("?");
    let sol = solve_dare(&a, &b, &q, &r, None).unwrap_or_else(|e| panic!("{name}: {e}"));
    let (x_ref, k_ref) = (matrix(case, "X_expected"), matrix(case, "K_expected"));
    let k = if k_ref.norm() > 0.0 {
        rel_err(&sol.k, &k_ref)
    } else {
        // The reference K is exactly zero (integrator case: A = 0 makes B'XA = 0), so there
        // is no scale to be relative to. Measure it against what K would be for a unit-norm
        // A instead, ||(R + B'XB)^-1 B'X||_F, i.e. an absolute bound in natural units.
        let scale = (&r + b.transpose() * &sol.x * &b)
            .lu()
            .solve(&(b.transpose() * &sol.x))
            .expect("R + B'XB invertible")
            .norm();
        sol.k.norm() / scale
    };
    Measured {
        x: rel_err(&sol.x, &x_ref),
        k,
        eig: eig_err(
            &sol.closed_loop_eigenvalues,
            &eigen_pairs(case, "closed_loop_eigs_expected"),
        ),
        residual: sol.relative_residual,
        iterations: sol.iterations,
    }
}

#[test]
fn every_reference_case_matches_x_k_and_closed_loop() {
    let r = reference();
    let cases = all_cases(&r);
    assert_eq!(cases.len(), 10, "8 peer cases + plant dlqr + dlqe");
    let mut failures = Vec::new();
    for case in &cases {
        let name = case["name"].as_str().unwrap_or("?");
        let m = measure(case);
        println!(
            "{name:<28} rel err X {:.2e}  K {:.2e}  eig {:.2e}  residual {:.1e}  iterations {}",
            m.x, m.k, m.eig, m.residual, m.iterations
        );
        if !(m.x <= REL_TOL && m.k <= REL_TOL && m.eig <= EIG_TOL) {
            failures.push(name.to_string());
        }
    }
    assert!(failures.is_empty(), "out of tolerance: {failures:?}");
}

/// The dual DARE solved for dlqe is (A', C', G Qn G', Rn) with C = [1 0]: its X is the
/// a-priori (predicted) error covariance P and its K satisfies K' = A P C'(C P C' + Rn)^-1,
/// the PREDICTOR gain A M (x_hat(k+1|k) = A x_hat(k|k-1) + A M (y - C x_hat(k|k-1))). The
/// FILTER gain M = P C'(C P C' + Rn)^-1 (x_hat(k|k) = x_hat(k|k-1) + M (y - C x_hat(k|k-1)))
/// is what control.dlqe calls L; this checks both forms against each other and the reference.
#[test]
fn dlqe_gives_both_kalman_forms() {
    let r = reference();
    let case = &r["tool_actuator_plant"]["zoh_10kHz"]["dlqe"];
    let a_dual = matrix(case, "A");
    let a = a_dual.transpose(); // the plant's A_d
    let c = matrix(case, "B").transpose();
    assert_eq!(c, matrix(&r["tool_actuator_plant"]["zoh_10kHz"], "C_d"));
    let (q, rn) = (matrix(case, "Q"), matrix(case, "R"));
    let sol = solve_dare(&a_dual, &c.transpose(), &q, &rn, None).expect("dlqe solves");
    let p = &sol.x;
    let innovation = &c * p * c.transpose() + &rn;
    let m = p * c.transpose() * innovation.try_inverse().expect("C P C' + Rn > 0");
    let predictor = &a * &m;
    let k_ref = matrix(case, "K_expected");
    println!(
        "filter gain M = {m}predictor A M vs K': {:.2e}, vs K_ref': {:.2e}",
        rel_err(&predictor, &sol.k.transpose()),
        rel_err(&predictor, &k_ref.transpose())
    );
    assert!(rel_err(&predictor, &sol.k.transpose()) <= REL_TOL);
    assert!(rel_err(&predictor, &k_ref.transpose()) <= REL_TOL);
    // The filter form, recovered from the reference predictor gain: M = A^-1 K_ref'.
    let m_ref = a
        .clone()
        .lu()
        .solve(&k_ref.transpose())
        .expect("A_d invertible");
    assert!(rel_err(&m, &m_ref) <= REL_TOL, "M {m} vs {m_ref}");
}

/// With S, (A + B R^-1 S', B, Q + S R^-1 S', R, S) reduces exactly to (A, B, Q, R), so it has
/// the reference X and the gain K_ref + R^-1 S'.
#[test]
fn cross_term_reduces_to_the_reference_case() {
    let r = reference();
    for case in all_cases(&r) {
        let name = case["name"].as_str().unwrap_or("?");
        let (a, b, q, rr) = (
            matrix(&case, "A"),
            matrix(&case, "B"),
            matrix(&case, "Q"),
            matrix(&case, "R"),
        );
        let (n, m) = b.shape();
        // A cross weight of the size of sqrt(Q R) entries, deterministic.
        let s = DMatrix::from_fn(n, m, |i, j| {
            0.3 * (q[(i, i)].abs() * rr[(j, j)]).sqrt() * if (i + j) % 2 == 0 { 1.0 } else { -0.5 }
        });
        let r_inv_st = rr.clone().lu().solve(&s.transpose()).expect("R invertible");
        let a_s = &a + &b * &r_inv_st;
        let q_s = &q + &s * &r_inv_st;
        let sol =
            solve_dare(&a_s, &b, &q_s, &rr, Some(&s)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let x_ref = matrix(&case, "X_expected");
        let k_ref = matrix(&case, "K_expected") + &r_inv_st;
        let (ex, ek) = (rel_err(&sol.x, &x_ref), rel_err(&sol.k, &k_ref));
        println!("{name:<28} with S: rel err X {ex:.2e}  K {ek:.2e}");
        assert!(ex <= REL_TOL && ek <= REL_TOL, "{name}: X {ex:e}, K {ek:e}");
    }
}

#[test]
fn plant_zoh_matches_reference_entry_by_entry() {
    let r = reference();
    let plant = &r["tool_actuator_plant"];
    let (m, k, b) = (
        plant["m_kg"].as_f64().unwrap(),
        plant["k_N_per_m"].as_f64().unwrap(),
        plant["b_kg_per_s"].as_f64().unwrap(),
    );
    let a_c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -b / m]);
    let b_c = DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / m]);
    assert_eq!(a_c, matrix(plant, "A_c"));
    assert_eq!(b_c, matrix(plant, "B_c"));
    let z = &plant["zoh_10kHz"];
    let (a_d, b_d) = zoh(&a_c, &b_c, z["Ts_s"].as_f64().unwrap()).expect("zoh");
    for (got, want, name) in [
        (&a_d, matrix(z, "A_d"), "A_d"),
        (&b_d, matrix(z, "B_d"), "B_d"),
    ] {
        for (g, w) in got.iter().zip(want.iter()) {
            let rel = (g - w).abs() / w.abs();
            println!("{name}: {g:.17e} vs {w:.17e}: rel {rel:.1e}");
            assert!(rel <= ZOH_ENTRY_TOL, "{name}: {g} vs {w}");
        }
    }
}

fn m1(v: f64) -> DMatrix<f64> {
    DMatrix::from_element(1, 1, v)
}

#[test]
fn unstabilizable_unstable_mode_is_reported_not_solved() {
    let err = solve_dare(&m1(2.0), &m1(0.0), &m1(1.0), &m1(1.0), None).unwrap_err();
    match err {
        LinalgError::NotStabilizable { eigenvalue, .. } => {
            assert!((eigenvalue.re - 2.0).abs() < 1e-12, "{eigenvalue}")
        }
        other => panic!("expected NotStabilizable, got {other}"),
    }
    // A mode on the unit circle that the input cannot move: no strictly stable loop either.
    let err = solve_dare(&m1(1.0), &m1(0.0), &m1(1.0), &m1(1.0), None).unwrap_err();
    assert!(
        matches!(err, LinalgError::NotStabilizable { eigenvalue, .. } if eigenvalue.re == 1.0),
        "{err}"
    );
}

#[test]
fn singular_or_indefinite_r_is_refused() {
    let a = DMatrix::identity(2, 2) * 0.5;
    let b = DMatrix::identity(2, 2);
    let q = DMatrix::identity(2, 2);
    for r in [
        DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]),
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]),
        DMatrix::zeros(2, 2),
    ] {
        let err = solve_dare(&a, &b, &q, &r, None).unwrap_err();
        assert!(
            matches!(err, LinalgError::RNotPositiveDefinite { .. }),
            "{err}"
        );
    }
}

#[test]
fn non_finite_entries_are_located() {
    let mut a = DMatrix::identity(2, 2) * 0.5;
    a[(1, 0)] = f64::NAN;
    let (b, q, r) = (
        DMatrix::from_element(2, 1, 1.0),
        DMatrix::identity(2, 2),
        m1(1.0),
    );
    let err = solve_dare(&a, &b, &q, &r, None).unwrap_err();
    assert!(
        matches!(
            err,
            LinalgError::NotFinite {
                matrix: "A",
                row: 1,
                col: 0,
                ..
            }
        ),
        "{err}"
    );
    let err = solve_dare(&DMatrix::identity(2, 2), &b, &q, &m1(f64::INFINITY), None).unwrap_err();
    assert!(
        matches!(err, LinalgError::NotFinite { matrix: "R", .. }),
        "{err}"
    );
}

#[test]
fn shape_mismatches_name_the_matrix() {
    let a = DMatrix::identity(2, 2);
    let b = DMatrix::from_element(2, 1, 1.0);
    let q = DMatrix::identity(2, 2);
    let r = m1(1.0);
    let bad_b = DMatrix::from_element(3, 1, 1.0);
    let err = solve_dare(&a, &bad_b, &q, &r, None).unwrap_err();
    assert!(
        matches!(
            err,
            LinalgError::ShapeMismatch {
                matrix: "B",
                rows: 3,
                cols: 1,
                expected_rows: 2,
                expected_cols: 1
            }
        ),
        "{err}"
    );
    let err = solve_dare(&a, &b, &DMatrix::identity(3, 3), &r, None).unwrap_err();
    assert!(
        matches!(err, LinalgError::ShapeMismatch { matrix: "Q", .. }),
        "{err}"
    );
    let err = solve_dare(&a, &b, &q, &DMatrix::identity(2, 2), None).unwrap_err();
    assert!(
        matches!(err, LinalgError::ShapeMismatch { matrix: "R", .. }),
        "{err}"
    );
    let s = DMatrix::zeros(1, 2);
    let err = solve_dare(&a, &b, &q, &r, Some(&s)).unwrap_err();
    assert!(
        matches!(err, LinalgError::ShapeMismatch { matrix: "S", .. }),
        "{err}"
    );
    let err = solve_dare(&DMatrix::zeros(2, 3), &b, &q, &r, None).unwrap_err();
    assert!(
        matches!(err, LinalgError::NotSquare { matrix: "A", .. }),
        "{err}"
    );
    let err = solve_dare(&DMatrix::zeros(0, 0), &b, &q, &r, None).unwrap_err();
    assert!(
        matches!(err, LinalgError::Empty { matrix: "A", .. }),
        "{err}"
    );
    let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
    let err = solve_dare(&a, &b, &asym, &r, None).unwrap_err();
    assert!(
        matches!(err, LinalgError::NotSymmetric { matrix: "Q", .. }),
        "{err}"
    );
}
