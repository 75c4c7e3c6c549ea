//! Linear ARX model, eq. 19, fitted by linear least squares (SVD).
//!
//! `f(t) + a1 f(t-1) + ... + a_na f(t-na) = b1 x(t-nk) + ... + b_nb x(t-nk-nb+1) + e(t)`,
//! written in deviation variables about the estimation data's means, with a small
//! intercept that absorbs the static mismatch `mean_f (1 + sum a) != mean_x sum b`.

use serde_json::json;

use super::error::IdentifyError;
use super::model::{ForceModel, LinearArx, ModelKind};
use super::regress::{Orders, Scaling, lstsq, regressor_matrix};

/// An identified ARX model (physical units).
#[derive(Debug, Clone, PartialEq)]
pub struct ArxModel {
    /// Orders (and extra input lags).
    pub orders: Orders,
    /// Normalization of the estimation data (the operating point).
    pub scaling: Scaling,
    /// `a1..a_na` (dimensionless, eq. 19's sign).
    pub a: Vec<f64>,
    /// Coefficients (N/m) of the displacement lags `orders.input_lags()`.
    pub b: Vec<f64>,
    /// Intercept (N) of the deviation equation.
    pub offset_n: f64,
}

impl ArxModel {
    /// Least-squares fit on `x_m` (input) and `f_n` (output).
    pub fn fit(orders: &Orders, x_m: &[f64], f_n: &[f64]) -> Result<Self, IdentifyError> {
        orders.validate()?;
        let scaling = Scaling::from_signals(x_m, f_n);
        let (theta, lags) = fit_normalized(orders, &scaling.norm_x(x_m), &scaling.norm_f(f_n))?;
        let a = theta[..orders.na].iter().map(|v| -v).collect();
        let b = theta[orders.na..orders.na + lags.len()]
            .iter()
            .map(|v| v * scaling.gain_n_per_m())
            .collect();
        let offset_n = theta[orders.na + lags.len()] * scaling.std_force_n;
        Ok(Self {
            orders: orders.clone(),
            scaling,
            a,
            b,
            offset_n,
        })
    }

    /// Coefficients in normalized units: `[L (past f, then x lags), intercept]` as used
    /// by the NARX and HW initializations.
    pub fn normalized_linear_part(&self) -> (Vec<f64>, f64) {
        let mut l: Vec<f64> = self.a.iter().map(|a| -a).collect();
        l.extend(self.b.iter().map(|b| b / self.scaling.gain_n_per_m()));
        (l, self.offset_n / self.scaling.std_force_n)
    }
}

/// Normalized ARX least squares: returns `[-a.., b.., intercept]` and the input lags.
fn fit_normalized(
    orders: &Orders,
    u: &[f64],
    y: &[f64],
) -> Result<(Vec<f64>, Vec<usize>), IdentifyError> {
    let (phi, target) = regressor_matrix(orders, y, u);
    let cols = phi.ncols();
    let phi = phi.insert_column(cols, 1.0);
    let theta = lstsq(&phi, &target, "arx")?;
    Ok((theta.iter().copied().collect(), orders.input_lags()))
}

impl ForceModel for ArxModel {
    fn kind(&self) -> ModelKind {
        ModelKind::Arx
    }

    fn warmup(&self) -> usize {
        self.orders.max_lag()
    }

    fn simulate(&self, x_m: &[f64], f_measured_n: &[f64]) -> Vec<f64> {
        let s = &self.scaling;
        let lags = self.orders.input_lags();
        let start = self.warmup().min(x_m.len());
        let mut df: Vec<f64> = f_measured_n[..start]
            .iter()
            .map(|f| f - s.mean_force_n)
            .collect();
        for t in start..x_m.len() {
            let mut v = self.offset_n;
            for (i, a) in self.a.iter().enumerate() {
                v -= a * df[t - 1 - i];
            }
            for (l, b) in lags.iter().zip(&self.b) {
                v += b * (x_m[t - l] - s.mean_displacement_m);
            }
            df.push(v);
        }
        df.iter().map(|d| d + s.mean_force_n).collect()
    }

    fn linearize(&self) -> LinearArx {
        LinearArx::with_lags(
            self.a.clone(),
            self.orders.input_lags(),
            self.b.iter().copied(),
        )
    }

    fn scaling(&self) -> Scaling {
        self.scaling
    }

    fn to_json(&self) -> serde_json::Value {
        let lags = self.orders.input_lags();
        json!({
            "a": self.a,
            "b": self.b,
            "nk": self.orders.nk,
            "input_lags": lags,
            "offset_N": self.offset_n,
        })
    }

    fn describe(&self) -> String {
        format!(
            "ARX na={} nb={} nk={} extra input lags {:?}",
            self.orders.na, self.orders.nb, self.orders.nk, self.orders.extra_input_lags
        )
    }
}
