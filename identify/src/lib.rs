//! Black-box identification of the cutting-force model (paper section 3, eqs. 19-24,
//! figure 3, appendix A.1-A.5): tool displacement (m) in, cutting force (N) out.
//!
//! Pipeline: [`data::read_csv`] -> [`data::IoData::split`] (estimation / held-out
//! validation) -> fit one of [`arx`], [`narx`], [`hw`], [`subspace`] -> [`fit::fit_percent`]
//! of the simulated output on the validation part -> [`model::ForceModel::linearize`]
//! at the operating point -> [`linear::LinearModel::companion`] (eq. 28 form) ->
//! [`output::model_toml`]. [`experiment`] makes synthetic data with a known truth.
//!
//! Besides: [`disturbance`] (the disturbance-model fit from a passive record), [`spectrum`]
//! (Welch PSDs) and [`record_csv`] (the DAQ CSV reader). Numerics only: the figures, the
//! command line and the files' place in the app are the app's (`lathe-avc`).

pub mod arx;
pub mod data;
pub mod disturbance;
pub mod error;
pub mod experiment;
pub mod fit;
pub mod hw;
pub mod linear;
pub mod lm;
pub mod model;
pub mod narx;
pub mod output;
pub mod progress;
pub mod record_csv;
pub mod regress;
pub mod spectrum;
pub mod subspace;

pub use data::IoData;
pub use error::IdentifyError;
pub use linear::LinearModel;
pub use model::{ForceModel, LinearArx, ModelKind};
pub use regress::Orders;

use std::fmt::Write as _;

/// Options shared by all model kinds (each uses the ones that apply to it).
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// ARX/NARX/HW orders.
    pub orders: Orders,
    /// NARX sigmoid units.
    pub units: usize,
    /// HW polynomial degree.
    pub degree: usize,
    /// State-space order.
    pub states: usize,
    /// Refine the subspace model by output-error PEM.
    pub pem: bool,
    /// NARX initialization seed.
    pub seed: u64,
    /// Levenberg-Marquardt iterations (NARX, HW).
    pub max_iterations: usize,
    /// Progress on stderr.
    pub progress: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            orders: Orders::default(),
            units: 10,
            degree: 3,
            states: 4,
            pem: false,
            seed: 1,
            max_iterations: 100,
            progress: false,
        }
    }
}

/// Fits a model of `kind` on `estimation`.
pub fn fit_model(
    kind: ModelKind,
    opts: &FitOptions,
    estimation: &IoData,
) -> Result<Box<dyn ForceModel>, IdentifyError> {
    let x = &estimation.displacement_m;
    let f = &estimation.force_n;
    Ok(match kind {
        ModelKind::Arx => Box::new(arx::ArxModel::fit(&opts.orders, x, f)?),
        ModelKind::Narx => {
            let o = narx::NarxOptions {
                orders: opts.orders.clone(),
                units: opts.units,
                seed: opts.seed,
                max_iterations: opts.max_iterations,
                progress: opts.progress,
            };
            Box::new(narx::NarxModel::fit(&o, x, f)?)
        }
        ModelKind::Hw => {
            let o = hw::HwOptions {
                orders: opts.orders.clone(),
                degree: opts.degree,
                max_iterations: opts.max_iterations,
                progress: opts.progress,
            };
            Box::new(hw::HwModel::fit(&o, x, f)?)
        }
        ModelKind::Ss => {
            let o = subspace::SsOptions {
                states: opts.states,
                horizon: 0,
            };
            let ss = subspace::SsModel::fit(&o, x, f)?;
            if opts.pem {
                Box::new(ss.refine_pem(opts.max_iterations, opts.progress, x, f)?)
            } else {
                Box::new(ss)
            }
        }
    })
}

/// Fit (%) of `model`'s simulated force on `data`, skipping its initial conditions.
pub fn validation_fit(model: &dyn ForceModel, data: &IoData) -> f64 {
    let sim = model.simulate(&data.displacement_m, &data.force_n);
    fit::fit_percent(&data.force_n, &sim, model.warmup())
}

/// One model's simulated force on the validation data.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelTrace {
    /// Which model.
    pub kind: ModelKind,
    /// Simulated force (N), one per validation sample.
    pub force_n: Vec<f64>,
    /// Fit (%) over the common range (after every model's initial conditions).
    pub fit_percent: f64,
}

/// Everything a figure-3-like plot needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ComparisonSeries {
    /// Time (s) of the validation samples.
    pub time_s: Vec<f64>,
    /// Measured force (N).
    pub measured_force_n: Vec<f64>,
    /// One trace per model.
    pub traces: Vec<ModelTrace>,
    /// Samples at the start excluded from the fits (initial conditions).
    pub skip: usize,
}

/// Simulates every model on `validation` and computes the fits over a common range.
pub fn comparison_series(validation: &IoData, models: &[&dyn ForceModel]) -> ComparisonSeries {
    let skip = models.iter().map(|m| m.warmup()).max().unwrap_or(0);
    let traces = models
        .iter()
        .map(|m| {
            let force_n = m.simulate(&validation.displacement_m, &validation.force_n);
            let fit_percent = fit::fit_percent(&validation.force_n, &force_n, skip);
            ModelTrace {
                kind: m.kind(),
                force_n,
                fit_percent,
            }
        })
        .collect();
    ComparisonSeries {
        time_s: validation.time_s.clone(),
        measured_force_n: validation.force_n.clone(),
        traces,
        skip,
    }
}

impl ComparisonSeries {
    /// CSV: `time_s,measured_force_N,<kind>_force_N...`, preceded by one `#` comment
    /// line with the fits.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("# fit_percent (simulated output, validation data):");
        for t in &self.traces {
            let _ = write!(s, " {}={:.3}", t.kind, t.fit_percent);
        }
        s.push_str("\ntime_s,measured_force_N");
        for t in &self.traces {
            let _ = write!(s, ",{}_force_N", t.kind);
        }
        s.push('\n');
        for i in 0..self.time_s.len() {
            let _ = write!(s, "{:?},{:?}", self.time_s[i], self.measured_force_n[i]);
            for t in &self.traces {
                let _ = write!(s, ",{:?}", t.force_n[i]);
            }
            s.push('\n');
        }
        s
    }
}

/// Agreement of a linearized model with its nonlinear model's small-signal response.
#[derive(Debug, Clone, PartialEq)]
pub struct SmallSignalCheck {
    /// Step (and sine) amplitude used (m): 1e-3 standard deviations of the displacement.
    pub step_m: f64,
    /// `max |nonlinear - linear| / max |linear|` over the step responses.
    pub step_relative_error: f64,
    /// Linear model's static gain (N/m).
    pub linear_dc_gain_n_per_m: f64,
    /// Nonlinear model's final small-signal step value (N/m).
    pub nonlinear_final_gain_n_per_m: f64,
    /// How far the unperturbed nonlinear simulation (constant mean displacement, started at
    /// the mean force) drifts from the mean force (N): nonzero when the operating point `r`
    /// is not an equilibrium of the nonlinear model, which limits the agreement.
    pub baseline_drift_n: f64,
    /// `(omega rad/sample, |G_nl - G_lin| / |G_lin|)` from small sine responses.
    pub frequency_relative_errors: Vec<(f64, f64)>,
}

/// Frequencies (rad/sample) of the sine part of [`verify_linearization`].
pub const CHECK_FREQUENCIES_RAD_PER_SAMPLE: [f64; 3] = [0.02, 0.1, 0.5];

/// Compares `linear` with the nonlinear model's response to a step and to sines of
/// 1e-3 standard deviations about the operating point (difference of two simulations,
/// with and without the perturbation, divided by its amplitude). `len` samples follow
/// the model's initial conditions.
pub fn verify_linearization(
    model: &dyn ForceModel,
    linear: &LinearModel,
    len: usize,
) -> SmallSignalCheck {
    let s = model.scaling();
    let step_m = 1e-3 * s.std_displacement_m;
    let w = model.warmup();
    let base_x = vec![s.mean_displacement_m; w + len];
    let base = model.simulate_at_rest(&base_x);
    let response = |input: &dyn Fn(usize) -> f64| -> Vec<f64> {
        let x: Vec<f64> = (0..w + len)
            .map(|t| s.mean_displacement_m + if t >= w { step_m * input(t - w) } else { 0.0 })
            .collect();
        let y = model.simulate_at_rest(&x);
        (w..w + len).map(|t| (y[t] - base[t]) / step_m).collect()
    };
    let nonlinear = response(&|_| 1.0);
    let lin = linear.step_response(len);
    let peak = lin
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    let err = lin
        .iter()
        .zip(&nonlinear)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let frequency_relative_errors = CHECK_FREQUENCIES_RAD_PER_SAMPLE
        .iter()
        .map(|&omega| {
            let y = response(&|t| (omega * t as f64).sin());
            let g_nl = sine_gain(&y, omega, len / 2);
            let g_lin = linear.frequency_response(omega);
            (
                omega,
                (g_nl - g_lin).norm() / g_lin.norm().max(f64::MIN_POSITIVE),
            )
        })
        .collect();
    SmallSignalCheck {
        step_m,
        step_relative_error: err / peak,
        linear_dc_gain_n_per_m: linear.dc_gain(),
        nonlinear_final_gain_n_per_m: nonlinear.last().copied().unwrap_or(f64::NAN),
        baseline_drift_n: base
            .iter()
            .fold(0.0f64, |m, v| m.max((v - s.mean_force_n).abs())),
        frequency_relative_errors,
    }
}

/// Complex gain of the response `y` to `sin(omega t)`, by least squares on
/// `sin, cos` over the samples from `from` on (after the transient).
fn sine_gain(y: &[f64], omega: f64, from: usize) -> nalgebra::Complex<f64> {
    let rows = y.len().saturating_sub(from);
    let phi = nalgebra::DMatrix::from_fn(rows, 2, |i, j| {
        let t = (from + i) as f64 * omega;
        if j == 0 { t.sin() } else { t.cos() }
    });
    let target = nalgebra::DVector::from_fn(rows, |i, _| y[from + i]);
    match regress::lstsq(&phi, &target, "verify") {
        // y = g_s sin + g_c cos = Im(G e^{j w t}) with G = g_s + j g_c.
        Ok(g) => nalgebra::Complex::new(g[0], g[1]),
        Err(_) => nalgebra::Complex::new(f64::NAN, f64::NAN),
    }
}
