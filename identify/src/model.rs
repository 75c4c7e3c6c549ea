//! What every identified model offers: simulation, fit, linearization.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Complex, DMatrix};

use super::error::IdentifyError;
use super::regress::Scaling;

/// The model structures of section 3 (figure 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModelKind {
    /// Linear ARX, eq. 19 (the paper's LinMod1).
    Arx,
    /// Nonlinear ARX with a sigmoid network, eqs. 21-22 (Narx1).
    Narx,
    /// Hammerstein-Wiener (Nhw1).
    Hw,
    /// State space by subspace identification (LinMod3/4).
    Ss,
}

impl ModelKind {
    /// All kinds, in the order figure 3 lists them.
    pub const ALL: [ModelKind; 4] = [
        ModelKind::Arx,
        ModelKind::Narx,
        ModelKind::Hw,
        ModelKind::Ss,
    ];

    /// The CLI name (`arx`, `narx`, `hw`, `ss`).
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Arx => "arx",
            ModelKind::Narx => "narx",
            ModelKind::Hw => "hw",
            ModelKind::Ss => "ss",
        }
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ModelKind {
    type Err = IdentifyError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "arx" => Ok(ModelKind::Arx),
            "narx" => Ok(ModelKind::Narx),
            "hw" => Ok(ModelKind::Hw),
            "ss" => Ok(ModelKind::Ss),
            other => Err(IdentifyError::InvalidOption(format!(
                "unknown model `{other}` (expected arx, narx, hw or ss)"
            ))),
        }
    }
}

/// A linear difference equation in physical deviation variables (N, m), in the sign
/// convention of eq. 19:
/// `df(t) + a1 df(t-1) + ... + a_na df(t-na) = sum_j b_j dx(t - lag_j)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearArx {
    /// `a1..a_na` (dimensionless).
    pub a: Vec<f64>,
    /// `(lag in samples, coefficient in N/m)`.
    pub b: Vec<(usize, f64)>,
}

impl LinearArx {
    /// Pairs each input lag with its coefficient (N/m).
    pub fn with_lags(a: Vec<f64>, lags: Vec<usize>, b: impl IntoIterator<Item = f64>) -> Self {
        Self {
            a,
            b: lags.into_iter().zip(b).collect(),
        }
    }

    /// Numerator coefficients `n_0..n_m` of `B(q^-1)` (index = lag).
    pub fn numerator(&self) -> Vec<f64> {
        let m = self.b.iter().map(|(l, _)| *l).max().unwrap_or(0);
        let mut num = vec![0.0; m + 1];
        for &(lag, c) in &self.b {
            num[lag] += c;
        }
        num
    }

    /// Static gain `B(1) / A(1)` (N/m); infinite for a pole at z = 1.
    pub fn dc_gain_n_per_m(&self) -> f64 {
        let num: f64 = self.b.iter().map(|(_, c)| c).sum();
        let den: f64 = 1.0 + self.a.iter().sum::<f64>();
        num / den
    }

    /// Roots of `z^na + a1 z^(na-1) + .. + a_na` (the non-trivial poles), computed from the
    /// small `na x na` companion matrix. A realization with more states than `na` (input
    /// lags beyond `na`) has its other poles exactly at `z = 0` (pure delays); computing
    /// those as eigenvalues of the big companion matrix would smear them onto a circle of
    /// radius ~eps^(1/n) (a nilpotent Jordan block), so they are not computed here.
    pub fn ar_poles(&self) -> Vec<Complex<f64>> {
        let n = self.a.len();
        if n == 0 {
            return Vec::new();
        }
        let m = DMatrix::from_fn(n, n, |i, j| {
            if i == 0 {
                -self.a[j]
            } else if i == j + 1 {
                1.0
            } else {
                0.0
            }
        });
        m.complex_eigenvalues().iter().copied().collect()
    }

    /// Sum of the input coefficients (N/m) whose lags lie in `lags` (for example the
    /// instantaneous group `0..4` against the regenerative group around the spindle period).
    pub fn input_gain_n_per_m(&self, lags: std::ops::RangeInclusive<usize>) -> f64 {
        self.b
            .iter()
            .filter(|(l, _)| lags.contains(l))
            .map(|(_, c)| c)
            .sum()
    }
}

/// An identified force model: input displacement (m), output cutting force (N).
pub trait ForceModel {
    /// Which structure this is.
    fn kind(&self) -> ModelKind;

    /// Samples at the start of a record that the simulation takes from the measured
    /// force (initial conditions), and that fits therefore skip.
    fn warmup(&self) -> usize;

    /// Simulated (not one-step-ahead) force (N) for the displacement `x_m`; the first
    /// [`ForceModel::warmup`] samples are initial conditions from `f_measured_n`.
    fn simulate(&self, x_m: &[f64], f_measured_n: &[f64]) -> Vec<f64>;

    /// Simulated force starting at rest at the operating point: initial forces equal
    /// the mean force (and, for state-space models, a zero initial state).
    fn simulate_at_rest(&self, x_m: &[f64]) -> Vec<f64> {
        let f0 = vec![self.scaling().mean_force_n; x_m.len()];
        self.simulate(x_m, &f0)
    }

    /// The Jacobian of the model at its operating point, as a linear difference
    /// equation in deviation variables (appendix, eqs. A.1-A.4).
    fn linearize(&self) -> LinearArx;

    /// The normalization (operating point: mean displacement and force).
    fn scaling(&self) -> Scaling;

    /// Parameters as JSON (for `--json`).
    fn to_json(&self) -> serde_json::Value;

    /// Orders and options, for the model-file comment.
    fn describe(&self) -> String;
}
