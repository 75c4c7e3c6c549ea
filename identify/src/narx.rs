//! Nonlinear ARX with a one-layer sigmoid network, eqs. 21-22.
//!
//! `F(v) = L'(v - r) + d + sum_k alpha_k phi(beta_k'(v - r) - c_k)` with
//! `phi(s) = 1 / (1 + e^-s)`, `v = [f(t-1)..f(t-na), x(t-l) for the input lags]` (normalized
//! units) and `r` the mean regressor of the estimation data.
//!
//! The paper writes `phi(s) = (e^s + 1)^-1 = 1 - 1/(1 + e^-s)`: the same function mirrored,
//! `phi_paper(s) = phi(-s)`. A unit `alpha phi_paper(beta'u - c)` is the unit
//! `alpha phi(-beta'u + c)` here, so both forms describe the same model set; only the signs
//! of `beta_k` and `c_k` differ. (Its `g(Q(v - r))` with projection `Q` is the identity here:
//! each unit has its own full `beta_k`.)
//!
//! Training minimizes the one-step-ahead prediction error with Levenberg-Marquardt and
//! the analytic Jacobian, from the ARX fit for `L, d`, `alpha = 0` and small random
//! `beta, c` from a seeded ChaCha RNG (reproducible). The reported fit is on the
//! SIMULATED output.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde_json::json;

use super::arx::ArxModel;
use super::error::IdentifyError;
use super::lm::{LmOptions, LmProblem, minimize};
use super::model::{ForceModel, LinearArx, ModelKind};
use super::regress::{Orders, Scaling, regressor, regressor_matrix};

/// The logistic sigmoid `1 / (1 + e^-s)`.
pub fn sigmoid(s: f64) -> f64 {
    if s >= 0.0 {
        1.0 / (1.0 + (-s).exp())
    } else {
        let e = s.exp();
        e / (1.0 + e)
    }
}

/// How to train a NARX model.
#[derive(Debug, Clone)]
pub struct NarxOptions {
    /// Regressor orders.
    pub orders: Orders,
    /// Number of sigmoid units.
    pub units: usize,
    /// Seed of the initialization RNG.
    pub seed: u64,
    /// Levenberg-Marquardt iterations.
    pub max_iterations: usize,
    /// Progress lines on stderr.
    pub progress: bool,
}

impl Default for NarxOptions {
    fn default() -> Self {
        Self {
            orders: Orders::default(),
            units: 10,
            seed: 1,
            max_iterations: 100,
            progress: false,
        }
    }
}

/// An identified sigmoid NARX model (normalized internally, see [`Scaling`]).
#[derive(Debug, Clone, PartialEq)]
pub struct NarxModel {
    /// Regressor orders.
    pub orders: Orders,
    /// Normalization (operating point).
    pub scaling: Scaling,
    /// Mean regressor `r` (normalized units).
    pub r: Vec<f64>,
    /// Linear weights `L`.
    pub l: Vec<f64>,
    /// Offset `d`.
    pub d: f64,
    /// Unit output weights `alpha_k`.
    pub alpha: Vec<f64>,
    /// Unit thresholds `c_k`.
    pub c: Vec<f64>,
    /// Unit directions `beta_k` (units x regressors).
    pub beta: Vec<Vec<f64>>,
    /// One-step-ahead RMS prediction error on the estimation data (normalized units).
    pub training_rms: f64,
}

impl NarxModel {
    /// Trains on displacement `x_m` and force `f_n`.
    pub fn fit(opts: &NarxOptions, x_m: &[f64], f_n: &[f64]) -> Result<Self, IdentifyError> {
        let arx = ArxModel::fit(&opts.orders, x_m, f_n)?;
        let scaling = arx.scaling;
        let (phi, target) =
            regressor_matrix(&opts.orders, &scaling.norm_f(f_n), &scaling.norm_x(x_m));
        let r: Vec<f64> = phi.column_iter().map(|c| c.mean()).collect();
        let centered = DMatrix::from_fn(phi.nrows(), phi.ncols(), |i, j| phi[(i, j)] - r[j]);
        let problem = NarxProblem {
            u: centered,
            y: target,
            units: opts.units,
        };
        let p0 = initial_params(&arx, &r, opts);
        let lm = LmOptions {
            max_iterations: opts.max_iterations,
            progress_label: opts
                .progress
                .then(|| format!("narx ({} units)", opts.units)),
            ..LmOptions::default()
        };
        let report = minimize(&problem, p0, &lm);
        if !report.cost.is_finite() {
            return Err(IdentifyError::Fit {
                model: "narx",
                message: "training diverged".into(),
            });
        }
        let n_rows = problem.y.len().max(1) as f64;
        let mut model = unpack(&report.params, opts.orders.n_regressors(), opts.units);
        model.orders = opts.orders.clone();
        model.scaling = scaling;
        model.r = r;
        model.training_rms = (2.0 * report.cost / n_rows).sqrt();
        Ok(model)
    }

    /// `F(v)` for a normalized regressor `v`.
    pub fn predict_normalized(&self, v: &[f64]) -> f64 {
        let u: Vec<f64> = v.iter().zip(&self.r).map(|(a, b)| a - b).collect();
        let mut y = dot(&self.l, &u) + self.d;
        for k in 0..self.alpha.len() {
            y += self.alpha[k] * sigmoid(dot(&self.beta[k], &u) - self.c[k]);
        }
        y
    }

    /// Analytic gradient `dF/dv` at a normalized regressor `v`:
    /// `L + sum_k alpha_k phi'(s_k) beta_k`, `phi' = phi (1 - phi)`.
    pub fn regressor_gradient(&self, v: &[f64]) -> Vec<f64> {
        let u: Vec<f64> = v.iter().zip(&self.r).map(|(a, b)| a - b).collect();
        let mut g = self.l.clone();
        for k in 0..self.alpha.len() {
            let p = sigmoid(dot(&self.beta[k], &u) - self.c[k]);
            let w = self.alpha[k] * p * (1.0 - p);
            for (gi, bi) in g.iter_mut().zip(&self.beta[k]) {
                *gi += w * bi;
            }
        }
        g
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Parameter layout: `[L (n), d, alpha (K), c (K), beta (K x n, row-major)]`.
fn initial_params(arx: &ArxModel, r: &[f64], opts: &NarxOptions) -> DVector<f64> {
    let (l, intercept) = arx.normalized_linear_part();
    let n = l.len();
    let k = opts.units;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let beta_sd = 1.0 / (n as f64).sqrt();
    let mut normal = move || -> f64 { rng.sample(StandardNormal) };
    let mut p = Vec::with_capacity(n + 1 + k * (n + 2));
    p.extend_from_slice(&l);
    p.push(intercept + dot(&l, r));
    p.extend(std::iter::repeat_n(0.0, k));
    p.extend((0..k).map(|_| 0.5 * normal()));
    p.extend((0..k * n).map(|_| beta_sd * normal()));
    DVector::from_vec(p)
}

fn unpack(p: &DVector<f64>, n: usize, k: usize) -> NarxModel {
    let s = p.as_slice();
    NarxModel {
        orders: Orders::default(),
        scaling: Scaling::from_signals(&[], &[]),
        r: vec![0.0; n],
        l: s[..n].to_vec(),
        d: s[n],
        alpha: s[n + 1..n + 1 + k].to_vec(),
        c: s[n + 1 + k..n + 1 + 2 * k].to_vec(),
        beta: (0..k)
            .map(|i| s[n + 1 + 2 * k + i * n..n + 1 + 2 * k + (i + 1) * n].to_vec())
            .collect(),
        training_rms: f64::NAN,
    }
}

/// One-step-ahead prediction error on centered regressors `u = v - r`.
struct NarxProblem {
    u: DMatrix<f64>,
    y: DVector<f64>,
    units: usize,
}

impl NarxProblem {
    /// Unit activations `s_k = beta_k'u - c_k` for all samples (rows) and units.
    fn activations(&self, p: &DVector<f64>) -> DMatrix<f64> {
        let n = self.u.ncols();
        let k = self.units;
        let beta = DMatrix::from_row_slice(k, n, &p.as_slice()[n + 1 + 2 * k..]);
        let mut s = &self.u * beta.transpose();
        for j in 0..k {
            let c = p[n + 1 + k + j];
            s.column_mut(j).add_scalar_mut(-c);
        }
        s
    }
}

impl LmProblem for NarxProblem {
    fn residuals(&self, p: &DVector<f64>) -> Option<DVector<f64>> {
        let n = self.u.ncols();
        let k = self.units;
        let s = self.activations(p);
        let lin = &self.u * p.rows(0, n);
        let r = DVector::from_fn(self.y.len(), |t, _| {
            let mut yhat = lin[t] + p[n];
            for j in 0..k {
                yhat += p[n + 1 + j] * sigmoid(s[(t, j)]);
            }
            yhat - self.y[t]
        });
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self, p: &DVector<f64>) -> DMatrix<f64> {
        let n = self.u.ncols();
        let k = self.units;
        let s = self.activations(p);
        let mut jac = DMatrix::zeros(self.y.len(), n + 1 + k * (n + 2));
        for t in 0..self.y.len() {
            for i in 0..n {
                jac[(t, i)] = self.u[(t, i)];
            }
            jac[(t, n)] = 1.0;
            for j in 0..k {
                let phi = sigmoid(s[(t, j)]);
                let w = p[n + 1 + j] * phi * (1.0 - phi);
                jac[(t, n + 1 + j)] = phi;
                jac[(t, n + 1 + k + j)] = -w;
                let base = n + 1 + 2 * k + j * n;
                for i in 0..n {
                    jac[(t, base + i)] = w * self.u[(t, i)];
                }
            }
        }
        jac
    }
}

/// Simulations that leave this band (normalized units) are declared diverged.
const DIVERGENCE_LIMIT: f64 = 1e6;

impl ForceModel for NarxModel {
    fn kind(&self) -> ModelKind {
        ModelKind::Narx
    }

    fn warmup(&self) -> usize {
        self.orders.max_lag()
    }

    fn simulate(&self, x_m: &[f64], f_measured_n: &[f64]) -> Vec<f64> {
        let s = &self.scaling;
        let u = s.norm_x(x_m);
        let start = self.warmup().min(x_m.len());
        let mut y = s.norm_f(&f_measured_n[..start]);
        let lags = self.orders.input_lags();
        for t in start..x_m.len() {
            let v = regressor(&self.orders, &lags, &y, &u, t);
            let next = self.predict_normalized(&v);
            if !next.is_finite() || next.abs() > DIVERGENCE_LIMIT {
                y.resize(x_m.len(), f64::NAN);
                break;
            }
            y.push(next);
        }
        y.iter().map(|&v| s.denorm_f(v)).collect()
    }

    /// The Jacobian of the one-step map at the mean regressor `r` (eq. A.4 with the
    /// regressors as state), converted to physical deviation units.
    fn linearize(&self) -> LinearArx {
        let g = self.regressor_gradient(&self.r);
        let na = self.orders.na;
        let gain = self.scaling.gain_n_per_m();
        let a = g[..na].iter().map(|v| -v).collect();
        LinearArx::with_lags(
            a,
            self.orders.input_lags(),
            g[na..].iter().map(|v| v * gain),
        )
    }

    fn scaling(&self) -> Scaling {
        self.scaling
    }

    fn to_json(&self) -> serde_json::Value {
        json!({
            "na": self.orders.na, "nb": self.orders.nb, "nk": self.orders.nk,
            "input_lags": self.orders.input_lags(),
            "units": self.alpha.len(),
            "sigmoid": "phi(s) = 1/(1+exp(-s)); paper's (exp(s)+1)^-1 = phi(-s)",
            "normalization": self.scaling.to_json(),
            "r": self.r, "L": self.l, "d": self.d,
            "alpha": self.alpha, "c": self.c, "beta": self.beta,
            "training_rms_normalized": self.training_rms,
        })
    }

    fn describe(&self) -> String {
        format!(
            "NARX (sigmoid network, {} units) na={} nb={} nk={} extra input lags {:?}",
            self.alpha.len(),
            self.orders.na,
            self.orders.nb,
            self.orders.nk,
            self.orders.extra_input_lags
        )
    }
}
