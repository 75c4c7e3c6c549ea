//! Property tests of the linear-algebra module on random data: DARE on random stabilizable
//! systems, exp/log round trips, and ZOH against a fine Runge-Kutta integration.

use lathe_design::linalg::{
    Complex, expm, logm, min_symmetric_eigenvalue, solve_dare, spectral_radius, zoh,
};
use nalgebra::DMatrix;
use proptest::prelude::*;

/// Pool of uniform numbers in [-1, 1]; matrices are cut from it.
fn pool(len: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-1.0..1.0f64, len)
}

/// An r x c matrix from the pool, starting at `offset` (wrapping around).
fn cut(pool: &[f64], offset: usize, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |i, j| pool[(offset + i * c + j) % pool.len()])
}

/// Smallest singular value of the PBH matrix [A - lambda I, B] over the eigenvalues lambda of
/// A with |lambda| >= 1 - margin: how far (A, B) is from losing stabilizability.
fn stabilizability_margin(a: &DMatrix<f64>, b: &DMatrix<f64>, margin: f64) -> f64 {
    let (n, m) = b.shape();
    lathe_design::linalg::eigenvalues(a)
        .expect("eigenvalues")
        .into_iter()
        .filter(|l| l.norm() >= 1.0 - margin)
        .map(|l| {
            let pbh = DMatrix::from_fn(n, n + m, |i, j| {
                if j < n {
                    Complex::new(a[(i, j)], 0.0) - if i == j { l } else { Complex::new(0.0, 0.0) }
                } else {
                    Complex::new(b[(i, j - n)], 0.0)
                }
            });
            pbh.singular_values().min()
        })
        .fold(f64::INFINITY, f64::min)
}

/// A random system with spectral radius `rho`, B, Q = C'C + eps I and R positive definite.
struct System {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
}

fn system(values: &[f64], n: usize, m: usize, p: usize, rho: f64, eps: f64) -> System {
    let raw = cut(values, 0, n, n);
    let radius = spectral_radius(&raw).expect("finite");
    let a = if radius > 1e-3 {
        raw * (rho / radius)
    } else {
        raw
    };
    let b = cut(values, 64, n, m);
    let c = cut(values, 88, p, n);
    let q = c.transpose() * &c + DMatrix::identity(n, n) * eps;
    let l = cut(values, 152, m, m);
    let r = &l * l.transpose() + DMatrix::identity(m, m) * 0.1;
    System { a, b, q, r }
}

/// Normwise residual, computed here independently of the solver's own measure:
/// ||Res||_F / (||Q|| + ||A'XA|| + ||X|| + ||K'(R + B'XB)K||).
fn normwise_residual(s: &System, x: &DMatrix<f64>, k: &DMatrix<f64>) -> f64 {
    let atxa = s.a.transpose() * x * &s.a;
    let quad = k.transpose() * (&s.r + s.b.transpose() * x * &s.b) * k;
    let res = &atxa - x - &quad + &s.q;
    res.norm() / (s.q.norm() + atxa.norm() + x.norm() + quad.norm())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn dare_on_random_stabilizable_systems(
        values in pool(160),
        n in 1usize..=8,
        m in 1usize..=3,
        p in 1usize..=8,
        rho in 0.0..1.5f64,
        log_eps in -6.0..0.0f64,
    ) {
        let s = system(&values, n, m, p.min(n), rho, 10f64.powf(log_eps));
        prop_assume!(stabilizability_margin(&s.a, &s.b, 0.05) > 1e-2);
        let sol = solve_dare(&s.a, &s.b, &s.q, &s.r, None)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(sol.relative_residual < 1e-9, "componentwise {:e}", sol.relative_residual);
        let normwise = normwise_residual(&s, &sol.x, &sol.k);
        prop_assert!(normwise < 1e-12, "normwise {normwise:e}");
        let closed = spectral_radius(&(&s.a - &s.b * &sol.k)).expect("finite");
        prop_assert!(closed < 1.0, "closed loop radius {closed}");
        prop_assert!(min_symmetric_eigenvalue(&sol.x).expect("symmetric") > 0.0, "Q > 0 gives X > 0");
    }

    /// A state scaling x = T x_s over 8 orders of magnitude (as metres vs micrometres) must
    /// not change the answer: X_s = T X T, K_s = K T.
    #[test]
    fn dare_is_invariant_under_state_scaling(
        values in pool(160),
        n in 2usize..=6,
        m in 1usize..=2,
        rho in 0.0..1.3f64,
        exponents in prop::collection::vec(-4.0..4.0f64, 6),
    ) {
        let s = system(&values, n, m, n, rho, 1e-2);
        prop_assume!(stabilizability_margin(&s.a, &s.b, 0.05) > 5e-2);
        let t: Vec<f64> = exponents.iter().take(n).map(|e| 10f64.powf(*e)).collect();
        let scaled = System {
            a: DMatrix::from_fn(n, n, |i, j| s.a[(i, j)] * t[j] / t[i]),
            b: DMatrix::from_fn(n, m, |i, j| s.b[(i, j)] / t[i]),
            q: DMatrix::from_fn(n, n, |i, j| s.q[(i, j)] * t[i] * t[j]),
            r: s.r.clone(),
        };
        let plain = solve_dare(&s.a, &s.b, &s.q, &s.r, None)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        let sol = solve_dare(&scaled.a, &scaled.b, &scaled.q, &scaled.r, None)
            .map_err(|e| TestCaseError::fail(format!("scaled: {e}")))?;
        let x_back = DMatrix::from_fn(n, n, |i, j| sol.x[(i, j)] / (t[i] * t[j]));
        let k_back = DMatrix::from_fn(m, n, |i, j| sol.k[(i, j)] / t[j]);
        let ex = (&x_back - &plain.x).norm() / plain.x.norm();
        let ek = (&k_back - &plain.k).norm() / plain.k.norm().max(1e-300);
        prop_assert!(ex < 1e-8 && ek < 1e-8, "X {ex:e}, K {ek:e}");
    }

    /// log(exp(A)) = A when the eigenvalues of A have |Im| < pi (here ||A||_2 <= 2.5).
    #[test]
    fn logm_inverts_expm(values in pool(36), n in 1usize..=6, size in 0.01..2.5f64) {
        let raw = cut(&values, 0, n, n);
        let norm2 = raw.clone().singular_values().max();
        prop_assume!(norm2 > 1e-6);
        let a = raw * (size / norm2);
        let back = logm(&expm(&a).expect("expm")).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let err = (&back - &a).norm() / a.norm();
        prop_assert!(err < 1e-12, "log(exp(A)) error {err:e}");
    }

    /// exp(log(M)) = M for M with positive real eigenvalues or complex pairs away from the
    /// negative axis: M = I + E with ||E||_2 < 0.9.
    #[test]
    fn expm_inverts_logm(values in pool(36), n in 1usize..=6, size in 0.0..0.9f64) {
        let raw = cut(&values, 0, n, n);
        let norm2 = raw.clone().singular_values().max().max(1e-300);
        let m = DMatrix::identity(n, n) + raw * (size / norm2);
        let back = expm(&logm(&m).map_err(|e| TestCaseError::fail(e.to_string()))?).expect("expm");
        let err = (&back - &m).norm() / m.norm();
        prop_assert!(err < 1e-13, "exp(log(M)) error {err:e}");
    }

}

proptest! {
    // Fewer cases: the reference integration takes up to ~2e4 steps per case.
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// ZOH against classical Runge-Kutta on the augmented system d/dt [x; u] = [[A, B], [0, 0]] [x; u].
    #[test]
    fn zoh_matches_runge_kutta(
        values in pool(40),
        n in 1usize..=5,
        m in 1usize..=2,
        log_ts in -3.0..0.0f64,
        stiffness in 0.1..3.0f64,
    ) {
        let a = cut(&values, 0, n, n) * stiffness;
        let b = cut(&values, 25, n, m);
        let ts = 10f64.powf(log_ts);
        let (ad, bd) = zoh(&a, &b, ts).map_err(|e| TestCaseError::fail(e.to_string()))?;
        // RK4's relative error is about (||M|| ts) (h ||M||)^4 / 120. With h ||M|| <= 1/1200
        // and ||M||_inf ts <= 17 here that is below 1e-13, under the 1e-11 tolerance also after
        // the rounding of up to ~2e4 steps.
        let block_norm = a.abs().row_sum().max() + b.abs().row_sum().max();
        let steps = ((1200.0 * block_norm * ts).ceil() as usize).max(50);
        let (ad_rk, bd_rk) = rk4_zoh(&a, &b, ts, steps);
        let ea = (&ad - &ad_rk).norm() / ad_rk.norm();
        let eb = (&bd - &bd_rk).norm() / bd_rk.norm().max(1e-300);
        prop_assert!(ea < 1e-11 && eb < 1e-11, "A_d {ea:e}, B_d {eb:e}");
    }
}

/// A_d, B_d by integrating the block system from the identity with `steps` RK4 steps.
fn rk4_zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    ts: f64,
    steps: usize,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = b.shape();
    let mut block = DMatrix::<f64>::zeros(n + m, n + m);
    block.view_mut((0, 0), (n, n)).copy_from(a);
    block.view_mut((0, n), (n, m)).copy_from(b);
    let h = ts / steps as f64;
    let mut y = DMatrix::<f64>::identity(n + m, n + m);
    for _ in 0..steps {
        let k1 = &block * &y;
        let k2 = &block * (&y + &k1 * (h / 2.0));
        let k3 = &block * (&y + &k2 * (h / 2.0));
        let k4 = &block * (&y + &k3 * h);
        y += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    (
        y.view((0, 0), (n, n)).into_owned(),
        y.view((0, n), (n, m)).into_owned(),
    )
}
