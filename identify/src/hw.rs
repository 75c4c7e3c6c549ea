//! Hammerstein-Wiener model: static input polynomial, linear output-error block,
//! static output polynomial (all in normalized units):
//!
//! ```text
//! w(t) = u(t) + p2 u(t)^2 + ... + p_m u(t)^m                 input nonlinearity
//! z(t) + f1 z(t-1) + ... + f_nf z(t-nf) = sum_j b_j w(t - l_j)   linear block (OE)
//! y(t) = z(t) + q2 z(t)^2 + ... + q_m z(t)^m + d0            output nonlinearity
//! ```
//!
//! The linear coefficients of both polynomials are fixed to 1 (the gain lives in `B`),
//! which removes the scale ambiguity between the three blocks. The fit minimizes the
//! output (= prediction, for output error) error by Levenberg-Marquardt with the
//! analytic Jacobian (sensitivities filtered through `1/F(q)`), started from ARX.

use nalgebra::{DMatrix, DVector};
use serde_json::json;

use super::arx::ArxModel;
use super::error::IdentifyError;
use super::lm::{LmOptions, LmProblem, minimize};
use super::model::{ForceModel, LinearArx, ModelKind};
use super::regress::{Orders, Scaling};

/// How to fit a Hammerstein-Wiener model.
#[derive(Debug, Clone)]
pub struct HwOptions {
    /// `na` = order of `F`, input lags = those of `B`.
    pub orders: Orders,
    /// Degree of both polynomials (1 = linear OE model).
    pub degree: usize,
    /// Levenberg-Marquardt iterations.
    pub max_iterations: usize,
    /// Progress lines on stderr.
    pub progress: bool,
}

impl Default for HwOptions {
    fn default() -> Self {
        Self {
            orders: Orders::default(),
            degree: 3,
            max_iterations: 100,
            progress: false,
        }
    }
}

/// An identified Hammerstein-Wiener model.
#[derive(Debug, Clone, PartialEq)]
pub struct HwModel {
    /// Orders.
    pub orders: Orders,
    /// Normalization (operating point).
    pub scaling: Scaling,
    /// `f1..f_nf`.
    pub f: Vec<f64>,
    /// `b_j` for `orders.input_lags()` (normalized).
    pub b: Vec<f64>,
    /// Input polynomial `p2..p_m`.
    pub p: Vec<f64>,
    /// Output polynomial `q2..q_m`.
    pub q: Vec<f64>,
    /// Output offset `d0`.
    pub d0: f64,
}

/// Simulations that leave this band (normalized units) are declared diverged.
const DIVERGENCE_LIMIT: f64 = 1e6;

/// Everything the simulation and its sensitivities need.
struct Shape {
    nf: usize,
    lags: Vec<usize>,
    extra: usize,
    start: usize,
}

impl Shape {
    fn new(orders: &Orders, degree: usize) -> Self {
        Self {
            nf: orders.na,
            lags: orders.input_lags(),
            extra: degree.saturating_sub(1),
            start: orders.max_lag(),
        }
    }
    fn n_params(&self) -> usize {
        self.nf + self.lags.len() + 2 * self.extra + 1
    }
}

/// Polynomial `v + c2 v^2 + ...` and its derivative.
fn poly(v: f64, c: &[f64]) -> (f64, f64) {
    let (mut y, mut dy, mut pk) = (v, 1.0, v);
    for (i, ci) in c.iter().enumerate() {
        let k = (i + 2) as f64;
        dy += k * ci * pk;
        pk *= v;
        y += ci * pk;
    }
    (y, dy)
}

/// Simulates the linear block's state `z` (normalized); `None` if it diverges.
fn simulate_z(shape: &Shape, p: &[f64], u: &[f64], z_init: &[f64]) -> Option<Vec<f64>> {
    let (f, rest) = p.split_at(shape.nf);
    let (b, rest) = rest.split_at(shape.lags.len());
    let pin = &rest[..shape.extra];
    let w: Vec<f64> = u.iter().map(|&v| poly(v, pin).0).collect();
    let start = shape.start.min(u.len());
    let mut z = z_init[..start].to_vec();
    for t in start..u.len() {
        let mut v: f64 = shape.lags.iter().zip(b).map(|(&l, bj)| bj * w[t - l]).sum();
        for (i, fi) in f.iter().enumerate() {
            v -= fi * z[t - 1 - i];
        }
        if !v.is_finite() || v.abs() > DIVERGENCE_LIMIT {
            return None;
        }
        z.push(v);
    }
    Some(z)
}

/// Output nonlinearity applied to `z`.
fn output(shape: &Shape, p: &[f64], z: &[f64]) -> Vec<f64> {
    let q = &p[shape.nf + shape.lags.len() + shape.extra..p.len() - 1];
    let d0 = p[p.len() - 1];
    z.iter().map(|&v| poly(v, q).0 + d0).collect()
}

/// Output-error problem. The first `burn` simulated samples after the initial
/// conditions are left out of the cost: the initial state taken from noisy measured
/// outputs starts a transient (amplified for lightly damped poles) that would otherwise
/// bias the model towards hiding it.
struct HwProblem {
    shape: Shape,
    u: Vec<f64>,
    y: Vec<f64>,
    burn: usize,
}

impl HwProblem {
    fn first_row(&self) -> usize {
        (self.shape.start + self.burn).min(self.y.len())
    }
}

/// Samples excluded from the output-error cost after the initial conditions.
fn burn_in(n_samples: usize, nf: usize) -> usize {
    (20 * nf).max(50).min(n_samples / 5)
}

impl LmProblem for HwProblem {
    fn residuals(&self, p: &DVector<f64>) -> Option<DVector<f64>> {
        let z = simulate_z(&self.shape, p.as_slice(), &self.u, &self.y)?;
        let yhat = output(&self.shape, p.as_slice(), &z);
        let s = self.first_row();
        Some(DVector::from_iterator(
            self.y.len() - s,
            (s..self.y.len()).map(|t| yhat[t] - self.y[t]),
        ))
    }

    fn jacobian(&self, p: &DVector<f64>) -> DMatrix<f64> {
        let sh = &self.shape;
        let ps = p.as_slice();
        let (n, first) = (self.y.len(), self.first_row());
        let mut jac = DMatrix::zeros(n - first, sh.n_params());
        let Some(z) = simulate_z(sh, ps, &self.u, &self.y) else {
            return jac;
        };
        let q = &ps[sh.nf + sh.lags.len() + sh.extra..ps.len() - 1];
        let dout: Vec<f64> = z.iter().map(|&v| poly(v, q).1).collect();
        let lin_params = sh.nf + sh.lags.len() + sh.extra;
        for col in 0..lin_params {
            let sens = self.sensitivity(ps, &z, col);
            for t in first..n {
                jac[(t - first, col)] = dout[t] * sens[t];
            }
        }
        for k in 0..sh.extra {
            for t in first..n {
                jac[(t - first, lin_params + k)] = z[t].powi(k as i32 + 2);
            }
        }
        jac.column_mut(sh.n_params() - 1).fill(1.0);
        jac
    }
}

impl HwProblem {
    /// `dz(t)/dp_col` for a parameter of the input polynomial or the linear block:
    /// the parameter's direct effect filtered by `1 / F(q)`.
    fn sensitivity(&self, ps: &[f64], z: &[f64], col: usize) -> Vec<f64> {
        let sh = &self.shape;
        let (f, rest) = ps.split_at(sh.nf);
        let (b, rest) = rest.split_at(sh.lags.len());
        let pin = &rest[..sh.extra];
        let direct = |t: usize| -> f64 {
            if col < sh.nf {
                -z[t - 1 - col]
            } else if col < sh.nf + sh.lags.len() {
                poly(self.u[t - sh.lags[col - sh.nf]], pin).0
            } else {
                let k = (col - sh.nf - sh.lags.len() + 2) as i32;
                let terms = sh.lags.iter().zip(b);
                terms.map(|(&l, bj)| bj * self.u[t - l].powi(k)).sum()
            }
        };
        let mut sens = vec![0.0; self.y.len()];
        for t in sh.start..self.y.len() {
            let feedback: f64 = f
                .iter()
                .enumerate()
                .map(|(i, fi)| fi * sens[t - 1 - i])
                .sum();
            sens[t] = direct(t) - feedback;
        }
        sens
    }
}

impl HwModel {
    /// Fits on displacement `x_m` and force `f_n`, starting from ARX.
    pub fn fit(opts: &HwOptions, x_m: &[f64], f_n: &[f64]) -> Result<Self, IdentifyError> {
        if opts.degree == 0 {
            return Err(IdentifyError::InvalidOption(
                "hw degree must be >= 1".into(),
            ));
        }
        let arx = ArxModel::fit(&opts.orders, x_m, f_n)?;
        let (l, intercept) = arx.normalized_linear_part();
        let na = opts.orders.na;
        let f0: Vec<f64> = l[..na].iter().map(|v| -v).collect();
        let a_sum: f64 = 1.0 + f0.iter().sum::<f64>();
        let d0 = if a_sum.abs() > 1e-6 {
            intercept / a_sum
        } else {
            0.0
        };
        Self::fit_from_linear(opts, arx.scaling, (&f0, &l[na..], d0), x_m, f_n)
    }

    /// Fits starting from a given linear block `(f, b, d0)` in normalized units (the
    /// polynomials start linear). With `degree = 1` this is the output-error PEM
    /// refinement of a linear model.
    pub fn fit_from_linear(
        opts: &HwOptions,
        scaling: Scaling,
        (f0, b0, d0): (&[f64], &[f64], f64),
        x_m: &[f64],
        f_n: &[f64],
    ) -> Result<Self, IdentifyError> {
        let shape = Shape::new(&opts.orders, opts.degree);
        let mut p0: Vec<f64> = f0.to_vec();
        p0.extend_from_slice(b0);
        p0.extend(std::iter::repeat_n(0.0, 2 * shape.extra));
        p0.push(d0);
        if p0.len() != shape.n_params() {
            return Err(IdentifyError::Fit {
                model: "hw",
                message: "initial linear block does not match the orders".into(),
            });
        }
        let burn = burn_in(f_n.len(), shape.nf);
        let problem = HwProblem {
            shape,
            u: scaling.norm_x(x_m),
            y: scaling.norm_f(f_n),
            burn,
        };
        let p0 = stable_start(&problem, DVector::from_vec(p0));
        let lm = LmOptions {
            max_iterations: opts.max_iterations,
            progress_label: opts.progress.then(|| "hw".to_string()),
            ..LmOptions::default()
        };
        let report = minimize(&problem, p0, &lm);
        if !report.cost.is_finite() {
            return Err(IdentifyError::Fit {
                model: "hw",
                message: "the output-error simulation diverges from the initial model".into(),
            });
        }
        Ok(Self::unpack(
            opts,
            scaling,
            &problem.shape,
            report.params.as_slice(),
        ))
    }

    fn unpack(opts: &HwOptions, scaling: Scaling, sh: &Shape, p: &[f64]) -> Self {
        let nb = sh.lags.len();
        Self {
            orders: opts.orders.clone(),
            scaling,
            f: p[..sh.nf].to_vec(),
            b: p[sh.nf..sh.nf + nb].to_vec(),
            p: p[sh.nf + nb..sh.nf + nb + sh.extra].to_vec(),
            q: p[sh.nf + nb + sh.extra..sh.nf + nb + 2 * sh.extra].to_vec(),
            d0: p[p.len() - 1],
        }
    }

    fn params(&self) -> Vec<f64> {
        let mut p = self.f.clone();
        p.extend_from_slice(&self.b);
        p.extend_from_slice(&self.p);
        p.extend_from_slice(&self.q);
        p.push(self.d0);
        p
    }

    fn shape(&self) -> Shape {
        Shape::new(&self.orders, self.p.len() + 1)
    }
}

/// If the ARX denominator makes the output-error simulation diverge, start from a
/// FIR (no feedback) model instead.
fn stable_start(problem: &HwProblem, p0: DVector<f64>) -> DVector<f64> {
    if problem.residuals(&p0).is_some() {
        return p0;
    }
    let mut p = p0;
    for i in 0..problem.shape.nf {
        p[i] = 0.0;
    }
    p
}

impl ForceModel for HwModel {
    fn kind(&self) -> ModelKind {
        ModelKind::Hw
    }

    fn warmup(&self) -> usize {
        self.orders.max_lag()
    }

    fn simulate(&self, x_m: &[f64], f_measured_n: &[f64]) -> Vec<f64> {
        let s = &self.scaling;
        let shape = self.shape();
        let p = self.params();
        let u = s.norm_x(x_m);
        let start = shape.start.min(x_m.len());
        let z_init = s.norm_f(&f_measured_n[..start]);
        match simulate_z(&shape, &p, &u, &z_init) {
            Some(z) => {
                let mut y = output(&shape, &p, &z);
                y[..start].copy_from_slice(&z_init);
                y.iter().map(|&v| s.denorm_f(v)).collect()
            }
            None => vec![f64::NAN; x_m.len()],
        }
    }

    /// Linearization at the equilibrium for a constant displacement equal to the mean:
    /// there `u = 0`, `w = 0`, `z = 0`, and both polynomial slopes are 1, so the small-signal
    /// model is the linear block `B/F` scaled to N/m.
    fn linearize(&self) -> LinearArx {
        let gain = self.scaling.gain_n_per_m();
        LinearArx::with_lags(
            self.f.clone(),
            self.orders.input_lags(),
            self.b.iter().map(|v| v * gain),
        )
    }

    fn scaling(&self) -> Scaling {
        self.scaling
    }

    fn to_json(&self) -> serde_json::Value {
        json!({
            "na": self.orders.na, "nb": self.orders.nb, "nk": self.orders.nk,
            "input_lags": self.orders.input_lags(),
            "f": self.f, "b_normalized": self.b,
            "input_poly_p2_up": self.p, "output_poly_q2_up": self.q, "d0": self.d0,
            "normalization": self.scaling.to_json(),
        })
    }

    fn describe(&self) -> String {
        format!(
            "Hammerstein-Wiener (polynomials of degree {}, OE block nf={} nb={} nk={}, extra input lags {:?})",
            self.p.len() + 1,
            self.orders.na,
            self.orders.nb,
            self.orders.nk,
            self.orders.extra_input_lags
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_jacobian_matches_finite_differences() {
        let orders = Orders {
            na: 2,
            nb: 2,
            nk: 1,
            extra_input_lags: vec![4],
        };
        let shape = Shape::new(&orders, 3);
        let u: Vec<f64> = (0..200)
            .map(|t| ((t as f64) * 0.37).sin() + 0.3 * ((t as f64) * 1.3).cos())
            .collect();
        let y: Vec<f64> = (0..200).map(|t| ((t as f64) * 0.21).cos()).collect();
        let problem = HwProblem {
            shape,
            u,
            y,
            burn: 7,
        };
        let p = DVector::from_vec(vec![-0.9, 0.3, 0.8, 0.2, -0.1, 0.15, -0.05, 0.1, 0.02, 0.3]);
        let jac = problem.jacobian(&p);
        for k in 0..p.len() {
            let h = 1e-6;
            let mut pp = p.clone();
            let mut pm = p.clone();
            pp[k] += h;
            pm[k] -= h;
            let (rp, rm) = (
                problem.residuals(&pp).unwrap(),
                problem.residuals(&pm).unwrap(),
            );
            let fd = (rp - rm) / (2.0 * h);
            let err = (fd - jac.column(k)).amax();
            assert!(
                err < 1e-6 * jac.column(k).amax().max(1.0),
                "param {k}: {err}"
            );
        }
    }
}
