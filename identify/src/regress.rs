//! Model orders, signal normalization, regressors and linear least squares.
//!
//! All fitting runs on normalized signals (zero mean, unit standard deviation of the
//! estimation data): displacement is ~1e-6 m and force ~10 N, and without scaling the
//! regression would be badly conditioned and sigmoid inputs meaningless. Models convert
//! back to physical units (m, N) at their boundaries.

use nalgebra::{DMatrix, DVector};

use super::error::IdentifyError;

/// Orders of the input-output models (eq. 19 and its nonlinear and HW variants).
///
/// Output lags are `1..=na`; input lags are `nk, nk+1, ..., nk+nb-1` plus
/// `extra_input_lags` (custom regressors, for example the spindle period for the
/// regenerative chip-thickness term, which no low order reaches).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Orders {
    /// Number of past forces.
    pub na: usize,
    /// Number of consecutive displacement terms.
    pub nb: usize,
    /// Input delay in samples (0: the current displacement enters, as in eq. 19).
    pub nk: usize,
    /// Additional displacement lags (samples), sorted and de-duplicated on use.
    pub extra_input_lags: Vec<usize>,
}

impl Default for Orders {
    /// The paper's NARX orders (tau = 4, mu = 4, current displacement included).
    fn default() -> Self {
        Self {
            na: 4,
            nb: 4,
            nk: 0,
            extra_input_lags: Vec::new(),
        }
    }
}

impl Orders {
    /// All input lags, sorted, without duplicates.
    pub fn input_lags(&self) -> Vec<usize> {
        let mut lags: Vec<usize> = (self.nk..self.nk + self.nb).collect();
        lags.extend(self.extra_input_lags.iter().copied());
        lags.sort_unstable();
        lags.dedup();
        lags
    }

    /// Number of regressors (past forces + displacement terms).
    pub fn n_regressors(&self) -> usize {
        self.na + self.input_lags().len()
    }

    /// The largest lag: the first sample with a complete regressor.
    pub fn max_lag(&self) -> usize {
        let max_in = self.input_lags().last().copied().unwrap_or(0);
        self.na.max(max_in)
    }

    /// Rejects orders that describe no model.
    pub fn validate(&self) -> Result<(), IdentifyError> {
        if self.input_lags().is_empty() {
            return Err(IdentifyError::InvalidOption(
                "the model needs at least one displacement term (nb >= 1)".into(),
            ));
        }
        Ok(())
    }
}

/// Affine normalization of displacement and force, from the estimation data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// Mean displacement (m).
    pub mean_displacement_m: f64,
    /// Standard deviation of displacement (m).
    pub std_displacement_m: f64,
    /// Mean force (N).
    pub mean_force_n: f64,
    /// Standard deviation of force (N).
    pub std_force_n: f64,
}

impl Scaling {
    /// The normalization as reported in a model's JSON (units in the keys).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "mean_displacement_m": self.mean_displacement_m,
            "std_displacement_m": self.std_displacement_m,
            "mean_force_N": self.mean_force_n,
            "std_force_N": self.std_force_n,
        })
    }

    /// Means and standard deviations of `x_m` and `f_n`; a constant signal gets scale 1.
    pub fn from_signals(x_m: &[f64], f_n: &[f64]) -> Self {
        let (mx, sx) = mean_std(x_m);
        let (mf, sf) = mean_std(f_n);
        Self {
            mean_displacement_m: mx,
            std_displacement_m: if sx > 0.0 { sx } else { 1.0 },
            mean_force_n: mf,
            std_force_n: if sf > 0.0 { sf } else { 1.0 },
        }
    }

    /// Normalized displacement.
    pub fn norm_x(&self, x_m: &[f64]) -> Vec<f64> {
        x_m.iter()
            .map(|x| (x - self.mean_displacement_m) / self.std_displacement_m)
            .collect()
    }

    /// Normalized force.
    pub fn norm_f(&self, f_n: &[f64]) -> Vec<f64> {
        f_n.iter()
            .map(|f| (f - self.mean_force_n) / self.std_force_n)
            .collect()
    }

    /// Force (N) from a normalized force.
    pub fn denorm_f(&self, f: f64) -> f64 {
        self.mean_force_n + self.std_force_n * f
    }

    /// Ratio that turns a normalized input coefficient into N/m.
    pub fn gain_n_per_m(&self) -> f64 {
        self.std_force_n / self.std_displacement_m
    }
}

/// Mean and (population) standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The regressor vector at sample `t` (t >= max_lag):
/// `[y(t-1) .. y(t-na), u(t-l) for l in input_lags]` (no sign flip: eq. 21's F
/// arguments; ARX negates the output part to get eq. 19's a).
pub fn regressor(orders: &Orders, lags: &[usize], y: &[f64], u: &[f64], t: usize) -> Vec<f64> {
    let mut v = Vec::with_capacity(orders.na + lags.len());
    v.extend((1..=orders.na).map(|i| y[t - i]));
    v.extend(lags.iter().map(|&l| u[t - l]));
    v
}

/// Regressor matrix (one row per sample from `max_lag` on) and the matching targets.
pub fn regressor_matrix(orders: &Orders, y: &[f64], u: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
    let lags = orders.input_lags();
    let start = orders.max_lag();
    let rows = y.len().saturating_sub(start);
    let cols = orders.na + lags.len();
    let mut phi = DMatrix::zeros(rows, cols);
    let mut target = DVector::zeros(rows);
    for (r, t) in (start..y.len()).enumerate() {
        for (c, v) in regressor(orders, &lags, y, u, t).into_iter().enumerate() {
            phi[(r, c)] = v;
        }
        target[r] = y[t];
    }
    (phi, target)
}

/// Least-squares solution of `phi * theta = target` by SVD (not normal equations),
/// with column equilibration so that badly scaled regressors do not lose digits.
pub fn lstsq(
    phi: &DMatrix<f64>,
    target: &DVector<f64>,
    model: &'static str,
) -> Result<DVector<f64>, IdentifyError> {
    if phi.nrows() < phi.ncols() || phi.ncols() == 0 {
        return Err(IdentifyError::Fit {
            model,
            message: format!(
                "{} equations for {} parameters: not enough data for these orders",
                phi.nrows(),
                phi.ncols()
            ),
        });
    }
    let norms: Vec<f64> = phi
        .column_iter()
        .map(|c| {
            let n = c.norm();
            if n > 0.0 { n } else { 1.0 }
        })
        .collect();
    let mut scaled = phi.clone();
    for (j, n) in norms.iter().enumerate() {
        scaled.column_mut(j).scale_mut(1.0 / n);
    }
    let svd = scaled.svd(true, true);
    let smax = svd.singular_values.max();
    let eps = smax * 1e-12 * (phi.nrows().max(phi.ncols()) as f64);
    let sol = svd.solve(target, eps).map_err(|e| IdentifyError::Fit {
        model,
        message: format!("least squares failed: {e}"),
    })?;
    Ok(DVector::from_iterator(
        sol.len(),
        sol.iter().zip(&norms).map(|(s, n)| s / n),
    ))
}
