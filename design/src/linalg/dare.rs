//! The discrete algebraic Riccati equation (DARE) for LQR and steady-state Kalman design.
//!
//! Convention (that of `tests/reference/dare_cases.json`, MATLAB `idare`, scipy
//! `solve_discrete_are`):
//!
//! A'XA - X - (A'XB + S)(R + B'XB)^-1 (B'XA + S') + Q = 0,
//! K = (R + B'XB)^-1 (B'XA + S'),
//!
//! and X is the stabilizing solution: every eigenvalue of A - BK strictly inside the unit
//! circle. For LQR, u = -K x minimizes sum x'Qx + 2x'Su + u'Ru. For the Kalman filter of
//! x+ = A x + w, y = C x + v (cov w = W, cov v = V), solve the dual equation with
//! (A', C', W, V): X is the a-priori error covariance P, K' = A P C'(C P C' + V)^-1 is the
//! predictor gain A M, and M = P C'(C P C' + V)^-1 is the filter gain.

use nalgebra::{Cholesky, Complex, DMatrix, DVector};

use super::{DareAssumptions, LinalgError, balance, check, eig, pbh, stein};

/// The SDA stops when ||H_{k+1} - H_k||_F <= SDA_RTOL ||H_{k+1}||_F (scaled coordinates).
const SDA_RTOL: f64 = 1e-15;
/// SDA converges quadratically: error ~ rho^(2^k) for closed-loop spectral radius rho, so 100
/// doublings cover rho up to 1 - 1e-28, i.e. anything distinguishable from 1 in f64.
const SDA_MAX_ITERATIONS: usize = 100;
/// When SDA from H_0 = Q gives no stabilizing X, it is rerun from Q + delta I with delta this
/// fraction of the natural scale of X (see [`stabilizing_start`]).
const REGULARIZATION: f64 = 1e-8;
/// Newton polishing stops once the componentwise relative residual is this small (a few
/// rounding errors: an exact solution rounded to f64 gives about 1e-16).
const NEWTON_TARGET: f64 = 1e-14;
/// At most this many Newton (Hewer) polishing steps; typically 1 or 2 are taken.
const NEWTON_MAX_ITERATIONS: usize = 10;
/// A solution is accepted when its componentwise relative residual (see
/// [`DareSolution::relative_residual`]) is at most this. An exact solution rounded to f64
/// gives about 1e-16.
pub const RESIDUAL_TOL: f64 = 1e-10;
/// An unconverged solution whose closed loop is within this of the unit circle is reported as
/// having no stabilizing solution (the typical case: an unobservable mode on the circle).
const MARGINAL_RADIUS: f64 = 1e-6;
/// Q - S R^-1 S' counts as positive semidefinite when its equilibrated smallest eigenvalue
/// is at least -PSD_CLASSIFY_RTOL; then X must be positive semidefinite too.
const PSD_CLASSIFY_RTOL: f64 = 1e-12;
/// X counts as positive semidefinite when its equilibrated smallest eigenvalue is at least
/// -X_PSD_RTOL (rounding in an exactly singular X, e.g. DAREX #1, gives about -1e-16).
const X_PSD_RTOL: f64 = 1e-9;

/// The stabilizing solution of a DARE, verified.
#[derive(Debug, Clone, PartialEq)]
pub struct DareSolution {
    /// The stabilizing solution X (n x n, symmetric).
    pub x: DMatrix<f64>,
    /// The gain K = (R + B'XB)^-1 (B'XA + S') (m x n); the control law is u = -K x.
    pub k: DMatrix<f64>,
    /// Eigenvalues of A - BK, all of modulus < 1.
    pub closed_loop_eigenvalues: Vec<Complex<f64>>,
    /// Componentwise relative residual max_ij |Res|_ij / Den_ij of
    /// Res = A'XA - X - (A'XB + S) K + Q with
    /// Den = |Q| + |X| + |A'| |X| |A| + (|A'| |X| |B| + |S|) |K| (absolute values taken
    /// entrywise, 0/0 read as 0). It is the size of the residual relative to the size of the
    /// terms it is computed from, entry by entry, so unlike a normwise measure it does not
    /// let the large entries of a badly scaled X (metres vs m/s) hide errors in the small
    /// ones, and a diagonal state scaling leaves it unchanged. About 1e-16 for a correctly
    /// rounded exact solution; solutions above [`RESIDUAL_TOL`] are refused.
    pub relative_residual: f64,
    /// Iterations spent: SDA doublings (of the run that gave the starting point) plus Newton
    /// steps.
    pub iterations: usize,
}

/// Solve the DARE above for its stabilizing solution, with optional cross weight S (n x m).
///
/// Shapes: A n x n, B n x m, Q n x n symmetric, R m x m symmetric positive definite,
/// S n x m. All entries finite.
///
/// Method: (1) validate; (2) scale the inputs by powers of two so that R has a unit-order
/// diagonal; (3) remove the cross term (A <- A - B R^-1 S', Q <- Q - S R^-1 S'); (4) balance
/// the states by a power-of-two diagonal similarity of the symplectic data (A, G = B R^-1 B',
/// H = Q), which also equilibrates G against H (the same as scaling Q and R together); all
/// of this is exact in floating point; (5) run the structure-preserving doubling algorithm
/// (SDA, Chu, Fan, Lin 2005) to convergence, rerun from Q + delta I when (A, Q) is not
/// detectable enough for SDA to find the stabilizing solution (see `stabilizing_start`);
/// (6) polish by Newton (Hewer) steps, each solving a Stein equation for the correction,
/// while the residual decreases; (7) unscale and compute K from the original data; (8) verify: closed loop spectral radius < 1, relative residual
/// <= [`RESIDUAL_TOL`], and X positive semidefinite whenever Q - S R^-1 S' is (with an
/// indefinite Q the stabilizing X may be indefinite; that is accepted).
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    s: Option<&DMatrix<f64>>,
) -> Result<DareSolution, LinalgError> {
    let data = Data { a, b, q, r, s };
    data.validate()?;
    let scaled = Scaled::new(&data)?;
    solve_scaled(&data, &scaled).map_err(|e| match e {
        LinalgError::NoStabilizingSolution {
            spectral_radius, ..
        } => diagnose(&scaled, spectral_radius),
        other => other,
    })
}

/// Steps 5 to 8 of [`solve_dare`].
fn solve_scaled(data: &Data<'_>, scaled: &Scaled) -> Result<DareSolution, LinalgError> {
    let (x_hat, sda_iterations) = stabilizing_start(scaled)?;
    let (x_hat, newton_iterations) = newton_polish(scaled, x_hat);
    let d_inv = scaled.d.map(|v| 1.0 / v);
    let x = balance::scale_rows_cols(&x_hat, &d_inv, &d_inv);
    verify(data, x, sda_iterations + newton_iterations, &scaled.q)
}

/// Why no stabilizing solution was found: the equation's assumptions checked by PBH tests on
/// the scaled data with the cross term removed (A - B R^-1 S' has the same unreachable modes
/// as A, and Q - S R^-1 S' is the weight of that problem). An error of the tests themselves
/// is returned as it is.
fn diagnose(p: &Scaled, spectral_radius: f64) -> LinalgError {
    let no_solution = |assumptions| LinalgError::NoStabilizingSolution {
        spectral_radius,
        assumptions,
    };
    match pbh::unreachable_mode(&p.a, &p.b, 1.0 - MARGINAL_RADIUS) {
        Ok(Some(m)) => {
            return LinalgError::NotStabilizable {
                eigenvalue: m.eigenvalue,
                pbh_residual: m.residual,
            };
        }
        Ok(None) => {}
        Err(e) => return e,
    }
    match eig::equilibrated_min_eigenvalue_of(&p.q, "Q - S R^-1 S'") {
        Ok(min) if min >= -PSD_CLASSIFY_RTOL => {}
        Ok(_) => return no_solution(DareAssumptions::IndefiniteWeight),
        Err(e) => return e,
    }
    match pbh::unweighted_circle_mode(&p.a, &p.q, MARGINAL_RADIUS) {
        Ok(Some(m)) => LinalgError::UnweightedUnitCircleMode {
            eigenvalue: m.eigenvalue,
            pbh_residual: m.residual,
        },
        Ok(None) => no_solution(DareAssumptions::Hold),
        Err(e) => e,
    }
}

/// The data of one DARE (S = None: no cross term).
struct Data<'a> {
    a: &'a DMatrix<f64>,
    b: &'a DMatrix<f64>,
    q: &'a DMatrix<f64>,
    r: &'a DMatrix<f64>,
    s: Option<&'a DMatrix<f64>>,
}

impl Data<'_> {
    /// Shapes, finiteness, symmetry of Q and R.
    fn validate(&self) -> Result<(), LinalgError> {
        let n = check::square(self.a, "A")?;
        let m = self.b.ncols();
        if m == 0 {
            return Err(LinalgError::Empty {
                matrix: "B",
                rows: self.b.nrows(),
                cols: m,
            });
        }
        check::shape(self.b, "B", n, m)?;
        check::shape(self.q, "Q", n, n)?;
        check::shape(self.r, "R", m, m)?;
        if let Some(s) = self.s {
            check::shape(s, "S", n, m)?;
        }
        check::symmetric(self.q, "Q")?;
        check::symmetric(self.r, "R")
    }

    /// The gain K = (R + B'XB)^-1 (B'XA + S').
    fn gain(&self, x: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
        let bt_x = self.b.transpose() * x;
        let lhs = check::symmetrize(&(self.r + &bt_x * self.b));
        let mut rhs = bt_x * self.a;
        if let Some(s) = self.s {
            rhs += s.transpose();
        }
        lhs.lu().solve(&rhs).ok_or(LinalgError::Singular {
            matrix: "R + B'XB",
            operation: "Riccati gain",
        })
    }

    /// The residual matrix and the componentwise relative residual documented on
    /// [`DareSolution::relative_residual`], given X and its gain K.
    fn residual(&self, x: &DMatrix<f64>, k: &DMatrix<f64>) -> (DMatrix<f64>, f64) {
        let (a, b, q) = (self.a, self.b, self.q);
        let at_x = a.transpose() * x;
        let mut cross = &at_x * b;
        if let Some(s) = self.s {
            cross += s;
        }
        let res = check::symmetrize(&(&at_x * a - x - &cross * k + q));
        let (a_abs, x_abs) = (a.abs(), x.abs());
        let at_x_abs = a_abs.transpose() * &x_abs;
        let mut cross_abs = &at_x_abs * b.abs();
        if let Some(s) = self.s {
            cross_abs += s.abs();
        }
        let den = q.abs() + &x_abs + &at_x_abs * &a_abs + cross_abs * k.abs();
        let rel = res
            .iter()
            .zip(den.iter())
            .map(|(&r, &d)| {
                if r == 0.0 {
                    0.0
                } else if d > 0.0 {
                    r.abs() / d
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0, f64::max);
        (res, rel)
    }
}

/// The DARE data after input scaling, cross-term removal and state balancing, plus the
/// state scale factors: x = D x_hat, u = E u_hat.
struct Scaled {
    /// D^-1 (A - B R^-1 S') D.
    a: DMatrix<f64>,
    /// D^-1 B E.
    b: DMatrix<f64>,
    /// D (Q - S R^-1 S') D.
    q: DMatrix<f64>,
    /// E R E.
    r: DMatrix<f64>,
    /// B_hat R_hat^-1 B_hat' = D^-1 B R^-1 B' D^-1.
    g: DMatrix<f64>,
    /// State scale factors (powers of two).
    d: DVector<f64>,
}

impl Scaled {
    fn new(data: &Data<'_>) -> Result<Self, LinalgError> {
        let (n, m) = data.b.shape();
        let (ones_n, ones_m) = (DVector::from_element(n, 1.0), DVector::from_element(m, 1.0));
        let e = input_scaling(data.r);
        let r_e = balance::scale_rows_cols(&check::symmetrize(data.r), &e, &e);
        let b_e = balance::scale_rows_cols(data.b, &ones_n, &e);
        let chol = Cholesky::new(r_e.clone()).ok_or_else(|| LinalgError::RNotPositiveDefinite {
            min_eigenvalue: eig::min_symmetric_eigenvalue_of(data.r, "R").unwrap_or(f64::NAN),
        })?;
        let (a_t, q_t) = match data.s {
            Some(s) => {
                let s_e = balance::scale_rows_cols(s, &ones_n, &e);
                let r_inv_st = chol.solve(&s_e.transpose());
                (
                    data.a - &b_e * &r_inv_st,
                    check::symmetrize(&(data.q - &s_e * &r_inv_st)),
                )
            }
            None => (data.a.clone(), check::symmetrize(data.q)),
        };
        // G = (L^-1 B')' (L^-1 B') with R = L L': symmetric positive semidefinite by
        // construction. L has a positive diagonal, so the triangular solve succeeds.
        let l_inv_bt =
            chol.l()
                .solve_lower_triangular(&b_e.transpose())
                .ok_or(LinalgError::Singular {
                    matrix: "Cholesky factor of R",
                    operation: "Riccati data B R^-1 B'",
                })?;
        let g = l_inv_bt.transpose() * &l_inv_bt;
        let d = balance::symplectic(&a_t, &g, &q_t);
        let d_inv = d.map(|v| 1.0 / v);
        Ok(Self {
            a: balance::similarity(&a_t, &d),
            b: balance::scale_rows_cols(&b_e, &d_inv, &ones_m),
            q: balance::scale_rows_cols(&q_t, &d, &d),
            r: r_e,
            g: balance::scale_rows_cols(&g, &d_inv, &d_inv),
            d,
        })
    }

    /// The scaled problem as DARE data (no cross term left).
    fn data(&self) -> Data<'_> {
        Data {
            a: &self.a,
            b: &self.b,
            q: &self.q,
            r: &self.r,
            s: None,
        }
    }

    /// Spectral radius of A - B K(X); an error when the gain or the eigenvalues cannot be
    /// computed (never a made-up radius).
    fn closed_loop_radius(&self, x: &DMatrix<f64>) -> Result<f64, LinalgError> {
        let k = self.data().gain(x)?;
        eig::eigenvalues_of(&(&self.a - &self.b * k), "A - BK").map(|e| eig::max_modulus(&e))
    }

    /// The error for a doubling that broke down or diverged at iterate `h`: no stabilizing
    /// solution with the closed loop of `h`, or of the open loop when no finite closed loop can
    /// be formed from it; an eigenvalue failure of the open loop as itself.
    fn no_stabilizing_solution(&self, h: &DMatrix<f64>) -> LinalgError {
        let radius = match self.closed_loop_radius(h) {
            Ok(r) if r.is_finite() => Ok(r),
            _ => eig::eigenvalues_of(&self.a, "A").map(|e| eig::max_modulus(&e)),
        };
        match radius {
            Ok(spectral_radius) => unchecked(spectral_radius),
            Err(e) => e,
        }
    }
}

/// Powers of two e_i ~ r_ii^-1/2 so that E R E has a diagonal of order one.
fn input_scaling(r: &DMatrix<f64>) -> DVector<f64> {
    DVector::from_iterator(
        r.nrows(),
        r.diagonal().iter().map(|&v| {
            if v > 0.0 {
                2f64.powi(-(v.log2() / 2.0).round() as i32)
            } else {
                1.0
            }
        }),
    )
}

/// A stabilizing approximation of X (scaled coordinates) and the SDA doublings it took.
///
/// SDA from H_0 = Q converges to the stabilizing solution when (A, Q) is detectable; without
/// that it may not: with Q = 0 every iterate H_k stays 0, yet an unstable but controllable A
/// has a stabilizing X (the minimum-energy one, mirroring the unstable poles). Then SDA is run
/// from Q + delta I (delta = [`REGULARIZATION`] times ||Q||, or 1 / ||G|| when Q = 0), whose
/// solution is stabilizing and within O(delta) of X; the Newton polish then converges to X
/// itself. If even that gives no stabilizing X, none exists: its error is returned.
fn stabilizing_start(p: &Scaled) -> Result<(DMatrix<f64>, usize), LinalgError> {
    if let Ok((x, iterations)) = sda(p, &p.q)
        && p.closed_loop_radius(&x).is_ok_and(|r| r < 1.0)
    {
        return Ok((x, iterations));
    }
    let n = p.a.nrows();
    let scale = if p.q.norm() > 0.0 {
        p.q.norm()
    } else if p.g.norm() > 0.0 {
        1.0 / p.g.norm()
    } else {
        1.0
    };
    let h0 = &p.q + DMatrix::<f64>::identity(n, n) * (REGULARIZATION * scale);
    let (x, iterations) = sda(p, &h0)?;
    let spectral_radius = p.closed_loop_radius(&x)?;
    if spectral_radius < 1.0 {
        Ok((x, iterations))
    } else {
        Err(unchecked(spectral_radius))
    }
}

/// Structure-preserving doubling in scaled coordinates, from A_0 = A, G_0 = G, H_0 = h0:
/// W = I + G_k H_k, A_{k+1} = A_k W^-1 A_k, G_{k+1} = G_k + A_k W^-1 G_k A_k',
/// H_{k+1} = H_k + A_k' H_k W^-1 A_k (using (I + H G)^-1 H = H (I + G H)^-1); H_k -> X for
/// the weight h0 (normally Q).
/// Returns X and the number of doublings. On breakdown or divergence the error reports the
/// closed loop of the last finite iterate.
fn sda(p: &Scaled, h0: &DMatrix<f64>) -> Result<(DMatrix<f64>, usize), LinalgError> {
    let n = p.a.nrows();
    let ident = DMatrix::<f64>::identity(n, n);
    let (mut a, mut g, mut h) = (p.a.clone(), p.g.clone(), h0.clone());
    for iteration in 1..=SDA_MAX_ITERATIONS {
        let w_lu = (&ident + &g * &h).lu();
        let (Some(w_inv_a), Some(w_inv_g)) = (w_lu.solve(&a), w_lu.solve(&g)) else {
            return Err(p.no_stabilizing_solution(&h));
        };
        let h_next = check::symmetrize(&(&h + a.transpose() * &h * &w_inv_a));
        let g_next = check::symmetrize(&(&g + &a * w_inv_g * a.transpose()));
        let a_next = &a * w_inv_a;
        let finite = h_next.iter().chain(g_next.iter()).chain(a_next.iter());
        if !finite.copied().all(f64::is_finite) {
            return Err(p.no_stabilizing_solution(&h));
        }
        let change = (&h_next - &h).norm();
        h = h_next;
        if change <= SDA_RTOL * h.norm() {
            return Ok((h, iteration));
        }
        (a, g) = (a_next, g_next);
    }
    // Not converged to full accuracy: still usable if it stabilizes (Newton then finishes).
    let spectral_radius = p.closed_loop_radius(&h)?;
    if spectral_radius < 1.0 {
        Ok((h, SDA_MAX_ITERATIONS))
    } else {
        Err(unchecked(spectral_radius))
    }
}

/// No stabilizing solution, its assumptions still to check ([`diagnose`] does).
fn unchecked(spectral_radius: f64) -> LinalgError {
    LinalgError::NoStabilizingSolution {
        spectral_radius,
        assumptions: DareAssumptions::Unchecked,
    }
}

/// An iterate of the Newton polish with its gain and residual.
struct NewtonState {
    x: DMatrix<f64>,
    k: DMatrix<f64>,
    res: DMatrix<f64>,
    rel: f64,
}

impl NewtonState {
    /// Evaluate gain and residual at X (scaled coordinates); `None` if the gain does not
    /// exist.
    fn at(p: &Scaled, x: DMatrix<f64>) -> Option<Self> {
        let data = p.data();
        let k = data.gain(&x).ok()?;
        let (res, rel) = data.residual(&x, &k);
        Some(Self { x, k, res, rel })
    }
}

/// Newton (Hewer) steps in scaled coordinates: with K = K(X) and A_K = A - B K, solve the
/// Stein equation D = A_K' D A_K + Res(X) and move to X + D, as long as the componentwise
/// residual decreases. Returns the best X and the number of accepted steps.
fn newton_polish(p: &Scaled, x0: DMatrix<f64>) -> (DMatrix<f64>, usize) {
    let Some(mut best) = NewtonState::at(p, x0.clone()) else {
        return (x0, 0);
    };
    let mut steps = 0;
    while steps < NEWTON_MAX_ITERATIONS && best.rel > NEWTON_TARGET {
        let a_k = &p.a - &p.b * &best.k;
        let Ok(correction) = stein::solve_stein_stable(&a_k, &best.res) else {
            break;
        };
        match NewtonState::at(p, check::symmetrize(&(&best.x + correction))) {
            Some(next) if next.rel < best.rel => {
                best = next;
                steps += 1;
            }
            _ => break,
        }
    }
    (best.x, steps)
}

/// Final checks in the caller's coordinates (see [`solve_dare`], step 8). `q_reduced` is
/// Q - S R^-1 S' (in any diagonal scaling: definiteness does not depend on it).
fn verify(
    data: &Data<'_>,
    x: DMatrix<f64>,
    iterations: usize,
    q_reduced: &DMatrix<f64>,
) -> Result<DareSolution, LinalgError> {
    let k = data.gain(&x)?;
    let closed_loop_eigenvalues = eig::eigenvalues_of(&(data.a - data.b * &k), "A - BK")?;
    let spectral_radius = eig::max_modulus(&closed_loop_eigenvalues);
    if spectral_radius.is_nan() || spectral_radius >= 1.0 {
        return Err(unchecked(spectral_radius));
    }
    let (_, relative_residual) = data.residual(&x, &k);
    if relative_residual.is_nan() || relative_residual > RESIDUAL_TOL {
        // Iterates whose closed loop creeps up to the unit circle while the residual stalls
        // are the signature of a mode on the circle that no gain can move.
        if 1.0 - spectral_radius < MARGINAL_RADIUS {
            return Err(unchecked(spectral_radius));
        }
        return Err(LinalgError::NotConverged {
            algorithm: "SDA + Newton (Riccati)",
            iterations,
            residual: relative_residual,
        });
    }
    let q_psd = eig::equilibrated_min_eigenvalue_of(q_reduced, "Q - S R^-1 S'")?;
    if q_psd >= -PSD_CLASSIFY_RTOL {
        eig::ensure_positive_semidefinite(&x, "X", X_PSD_RTOL)?;
    }
    Ok(DareSolution {
        x,
        k,
        closed_loop_eigenvalues,
        relative_residual,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m1(v: f64) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, v)
    }

    #[test]
    fn zero_weight_on_an_unstable_plant_mirrors_its_pole() {
        // a = 2, b = r = 1, q = 0: x = a^2 - 1 = 3, K = a x / (1 + x) = 1.5, closed loop 1/2.
        // SDA from H_0 = Q = 0 stays at 0; the regularized restart must find it.
        let sol = solve_dare(&m1(2.0), &m1(1.0), &m1(0.0), &m1(1.0), None).unwrap();
        assert!((sol.x[(0, 0)] - 3.0).abs() < 1e-14, "{}", sol.x);
        assert!((sol.k[(0, 0)] - 1.5).abs() < 1e-14, "{}", sol.k);
        assert!((sol.closed_loop_eigenvalues[0].re - 0.5).abs() < 1e-14);
    }

    #[test]
    fn unstable_mode_unseen_by_q_is_still_stabilized() {
        let a = DMatrix::from_row_slice(2, 2, &[1.2, 1.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 1.0]);
        let sol = solve_dare(&a, &b, &q, &m1(1.0), None).unwrap();
        assert!(sol.relative_residual < 1e-14, "{}", sol.relative_residual);
        let radius = eig::max_modulus(&sol.closed_loop_eigenvalues);
        assert!(radius < 1.0, "{radius}");
    }

    #[test]
    fn mode_on_the_unit_circle_that_nothing_moves_is_named() {
        // a = 1, q = 0: the only solution is x = 0 with closed loop 1; the weight misses z = 1.
        let err = solve_dare(&m1(1.0), &m1(1.0), &m1(0.0), &m1(1.0), None).unwrap_err();
        match err {
            LinalgError::UnweightedUnitCircleMode { eigenvalue, .. } => {
                assert!(
                    (eigenvalue - Complex::new(1.0, 0.0)).norm() < 1e-12,
                    "{err}"
                )
            }
            other => panic!("expected an unweighted unit-circle mode, got {other}"),
        }
        // An undamped rotation that Q does not see, though B reaches it.
        let rot = DMatrix::from_row_slice(2, 2, &[0.0, -1.0, 1.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let err = solve_dare(&rot, &b, &DMatrix::zeros(2, 2), &m1(1.0), None).unwrap_err();
        assert!(
            matches!(err, LinalgError::UnweightedUnitCircleMode { eigenvalue, .. }
                if (eigenvalue.norm() - 1.0).abs() < 1e-12 && eigenvalue.im.abs() > 0.99),
            "{err}"
        );
        assert!(
            err.to_string().contains("not seen by the weight Q"),
            "{err}"
        );
    }

    #[test]
    fn an_unstable_mode_the_input_misses_is_named() {
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let err = solve_dare(&a, &b, &DMatrix::identity(2, 2), &m1(1.0), None).unwrap_err();
        assert!(
            matches!(err, LinalgError::NotStabilizable { eigenvalue, pbh_residual }
                if (eigenvalue.re - 2.0).abs() < 1e-12 && pbh_residual < 1e-12),
            "{err}"
        );
        let text = err.to_string();
        assert!(
            text.contains("(A, B) is not stabilizable") && text.contains("z = 2.000000"),
            "{text}"
        );
    }

    #[test]
    fn a_kalman_filter_that_cannot_see_an_unstable_mode_is_named_undetectable() {
        // x+ = A x + w, y = C x + v with C blind to the mode at 1.5: the dual (A', C', W, V).
        let a = DMatrix::from_row_slice(2, 2, &[1.5, 0.0, 0.0, 0.5]);
        let c = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
        let err = solve_dare(
            &a.transpose(),
            &c.transpose(),
            &DMatrix::identity(2, 2),
            &m1(1.0),
            None,
        )
        .unwrap_err();
        assert!(
            matches!(err, LinalgError::NotStabilizable { eigenvalue, .. } if (eigenvalue.re - 1.5).abs() < 1e-12),
            "{err}"
        );
        assert!(
            err.to_string().contains("(A, C) is not detectable"),
            "{err}"
        );
    }

    #[test]
    fn an_overflowing_plant_is_refused_readably() {
        // b = 1 reaches a = 1e200 only with 1e-200 of the data's norm: numerically out of
        // reach (the relative distance to an uncontrollable pair), and the numbers stay short.
        let err = solve_dare(&m1(1e200), &m1(1.0), &m1(1.0), &m1(1.0), None).unwrap_err();
        assert!(
            matches!(err, LinalgError::NotStabilizable { pbh_residual, .. } if pbh_residual < 1e-190),
            "{err}"
        );
        let text = err.to_string();
        assert!(
            text.contains("z = 1.000000e200") && text.len() < 600,
            "{text}"
        );
    }

    #[test]
    fn a_stabilizable_weighted_problem_the_iteration_misses_says_the_assumptions_hold() {
        let err = diagnose(
            &Scaled::new(&Data {
                a: &m1(0.5),
                b: &m1(1.0),
                q: &m1(1.0),
                r: &m1(1.0),
                s: None,
            })
            .unwrap(),
            1.5,
        );
        assert!(
            matches!(
                err,
                LinalgError::NoStabilizingSolution {
                    assumptions: DareAssumptions::Hold,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("ill-conditioned"), "{err}");
    }

    #[test]
    fn no_real_solution_is_an_error_not_a_panic() {
        // x^2 + x/2 + 1/2 = 0 has no real root.
        let err = solve_dare(&m1(1.0), &m1(1.0), &m1(-0.5), &m1(1.0), None).unwrap_err();
        assert!(
            matches!(
                err,
                LinalgError::NotConverged { .. } | LinalgError::NoStabilizingSolution { .. }
            ),
            "{err}"
        );
    }
}
