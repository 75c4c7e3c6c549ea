//! Levenberg-Marquardt for nonlinear least squares, on nalgebra.
//!
//! Minimizes `0.5 ||r(p)||^2` with the problem's analytic Jacobian `J = dr/dp`. Each
//! step solves `(J'J + lambda (diag(J'J) + eps I)) dp = -J'r` by Cholesky; `lambda`
//! shrinks after a successful step and grows after a failed one (Marquardt's scaling,
//! so that parameters of very different sizes are damped alike).
//!
//! Why not the `levenberg-marquardt` crate (MINPACK's trust-region LM on nalgebra): it runs a
//! minimization to its end with no hook per step, and `identify` reports every accepted step
//! to its progress bar and its debug log (a NARX fit takes seconds to a minute); and it is
//! built against its own nalgebra release, which would put a second nalgebra into the build
//! beside this project's 0.35. This solver is about 150 lines, checked on Rosenbrock's valley
//! and an exponential fit with an inadmissible region (the tests below) and by every NARX and
//! Hammerstein-Wiener fit of tests/it/identify.rs, and the only one the project has.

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

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock's function as residuals: r = (10 (y - x^2), 1 - x); minimum 0 at (1, 1).
    struct Rosenbrock;

    impl LmProblem for Rosenbrock {
        fn residuals(&self, p: &DVector<f64>) -> Option<DVector<f64>> {
            Some(DVector::from_vec(vec![
                10.0 * (p[1] - p[0] * p[0]),
                1.0 - p[0],
            ]))
        }
        fn jacobian(&self, p: &DVector<f64>) -> DMatrix<f64> {
            DMatrix::from_row_slice(2, 2, &[-20.0 * p[0], 10.0, -1.0, 0.0])
        }
    }

    #[test]
    fn it_walks_rosenbrocks_valley_to_the_minimum() {
        let opts = LmOptions {
            max_iterations: 500,
            ..LmOptions::default()
        };
        let r = minimize(&Rosenbrock, DVector::from_vec(vec![-1.2, 1.0]), &opts);
        assert!(
            (r.params[0] - 1.0).abs() < 1e-6 && (r.params[1] - 1.0).abs() < 1e-6,
            "{:?}",
            r.params
        );
        assert!(r.cost < 1e-12, "cost {}", r.cost);
    }

    /// y = a exp(-b t) sampled without noise; b < 0 is not admissible (as a diverging
    /// simulation is not).
    struct Decay {
        t: Vec<f64>,
        y: Vec<f64>,
    }

    impl LmProblem for Decay {
        fn residuals(&self, p: &DVector<f64>) -> Option<DVector<f64>> {
            (p[1] >= 0.0).then(|| {
                DVector::from_iterator(
                    self.t.len(),
                    self.t
                        .iter()
                        .zip(&self.y)
                        .map(|(t, y)| p[0] * (-p[1] * t).exp() - y),
                )
            })
        }
        fn jacobian(&self, p: &DVector<f64>) -> DMatrix<f64> {
            DMatrix::from_fn(self.t.len(), 2, |i, j| {
                let e = (-p[1] * self.t[i]).exp();
                if j == 0 { e } else { -p[0] * self.t[i] * e }
            })
        }
    }

    #[test]
    fn it_fits_an_exponential_and_steps_around_the_inadmissible_region() {
        let t: Vec<f64> = (0..50).map(|k| k as f64 * 0.1).collect();
        let y = t.iter().map(|t| 3.0 * (-0.7 * t).exp()).collect();
        let problem = Decay { t, y };
        let r = minimize(
            &problem,
            DVector::from_vec(vec![1.0, 0.01]),
            &LmOptions::default(),
        );
        assert!(
            (r.params[0] - 3.0).abs() < 1e-8 && (r.params[1] - 0.7).abs() < 1e-8,
            "{:?}",
            r.params
        );
        let start_outside = minimize(
            &problem,
            DVector::from_vec(vec![1.0, -1.0]),
            &LmOptions::default(),
        );
        assert_eq!(start_outside.cost, f64::INFINITY);
        assert_eq!(start_outside.iterations, 0);
    }
}
