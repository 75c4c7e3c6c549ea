//! Levenberg-Marquardt for nonlinear least squares, on nalgebra.
//!
//! Minimizes `0.5 ||r(p)||^2` with the problem's analytic Jacobian `J = dr/dp`. Each
//! step solves `(J'J + lambda (diag(J'J) + eps I)) dp = -J'r` by Cholesky; `lambda`
//! shrinks after a successful step and grows after a failed one (Marquardt's scaling,
//! so that parameters of very different sizes are damped alike).

use nalgebra::{DMatrix, DVector};

/// A nonlinear least-squares problem.
pub trait LmProblem {
    /// Residuals (prediction minus target), or `None` when `p` is not admissible
    /// (for example an output-error model whose simulation diverges).
    fn residuals(&self, p: &DVector<f64>) -> Option<DVector<f64>>;
    /// `d residuals / d p`, rows = residuals, columns = parameters.
    fn jacobian(&self, p: &DVector<f64>) -> DMatrix<f64>;
}

/// Stopping rules and reporting.
#[derive(Debug, Clone)]
pub struct LmOptions {
    /// Maximum number of accepted steps.
    pub max_iterations: usize,
    /// Stop when the relative cost decrease of a step is below this.
    pub relative_tolerance: f64,
    /// Label of the fit for progress reports ([`super::progress`]: debug log lines and the
    /// progress bar of the command); `None` for silence.
    pub progress_label: Option<String>,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            relative_tolerance: 1e-10,
            progress_label: None,
        }
    }
}

/// Result of a minimization.
#[derive(Debug, Clone)]
pub struct LmReport {
    /// The parameters found.
    pub params: DVector<f64>,
    /// `0.5 ||r||^2` at `params`.
    pub cost: f64,
    /// Accepted steps taken.
    pub iterations: usize,
}

/// Runs Levenberg-Marquardt from `p0`. If `p0` itself is not admissible the start is
/// returned unchanged with an infinite cost.
pub fn minimize(problem: &dyn LmProblem, p0: DVector<f64>, opts: &LmOptions) -> LmReport {
    let mut p = p0;
    let Some(mut r) = problem.residuals(&p) else {
        return LmReport {
            params: p,
            cost: f64::INFINITY,
            iterations: 0,
        };
    };
    let mut cost = 0.5 * r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    if let Some(label) = &opts.progress_label {
        super::progress::start(label, opts.max_iterations);
    }
    while iterations < opts.max_iterations {
        let j = problem.jacobian(&p);
        let jtj = j.tr_mul(&j);
        let g = j.tr_mul(&r);
        let Some((p_new, r_new, cost_new)) = try_steps(problem, &p, &jtj, &g, &mut lambda, cost)
        else {
            break;
        };
        let decrease = (cost - cost_new) / cost.max(f64::MIN_POSITIVE);
        p = p_new;
        r = r_new;
        cost = cost_new;
        iterations += 1;
        report(opts, iterations, cost, lambda);
        if decrease < opts.relative_tolerance {
            break;
        }
    }
    LmReport {
        params: p,
        cost,
        iterations,
    }
}

type Step = (DVector<f64>, DVector<f64>, f64);

/// Tries increasingly damped steps until one lowers the cost (at most 12 tries).
fn try_steps(
    problem: &dyn LmProblem,
    p: &DVector<f64>,
    jtj: &DMatrix<f64>,
    g: &DVector<f64>,
    lambda: &mut f64,
    cost: f64,
) -> Option<Step> {
    let diag_max = jtj.diagonal().max().max(f64::MIN_POSITIVE);
    for _ in 0..12 {
        let mut a = jtj.clone();
        for i in 0..a.nrows() {
            a[(i, i)] += *lambda * (jtj[(i, i)] + 1e-9 * diag_max);
        }
        let Some(chol) = a.cholesky() else {
            *lambda *= 10.0;
            continue;
        };
        let p_new = p - chol.solve(g);
        if let Some(r_new) = problem.residuals(&p_new) {
            let cost_new = 0.5 * r_new.norm_squared();
            if cost_new.is_finite() && cost_new < cost {
                *lambda = (*lambda / 3.0).max(1e-12);
                return Some((p_new, r_new, cost_new));
            }
        }
        *lambda *= 4.0;
    }
    None
}

fn report(opts: &LmOptions, iteration: usize, cost: f64, lambda: f64) {
    if let Some(label) = &opts.progress_label {
        super::progress::iteration(label, iteration, cost, lambda);
    }
}
