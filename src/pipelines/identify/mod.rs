//! The identification pipeline of `lathe-avc identify` (data -> fits -> outputs), on the
//! numerics of [`crate::identify`].
//!
//! Fits the chosen model and, for the comparison of figure 3, the other three with the
//! same orders; reports the fits on the held-out data; linearizes the chosen model at
//! its operating point into the eq. 28 form; writes the model file, the comparison
//! traces and the comparison plot (PNG + SVG).
//!
//! `--out` writes only what the controller can take: a model with more states than
//! [`MAX_FORCE_MODEL_STATES`](crate::config::MAX_FORCE_MODEL_STATES) (for example one with
//! input lags at the spindle period) or an unstable linearization is refused with an error
//! that says what to change, and the file text is read back as a [`ForceModelConfig`] before it is written, so its keys
//! are exactly the ones `check`, `design`, `simulate` and `run` read.

mod args;
mod checks;
mod figure;
pub mod report;

pub use args::{IdentifyArgs, parse_lags};
pub use checks::{check_linear_for_controller, check_orders_for_controller, predicted_states};
pub use figure::{comparison_panels, write_comparison_plot};

use std::path::Path;

use crate::cli_args::{check_output_file, check_output_stem};
use crate::config::ForceModelConfig;
use crate::identify::data::read_csv;
use crate::identify::output::{Provenance, model_toml};
use crate::identify::progress;
use crate::identify::{
    ComparisonSeries, ForceModel, IdentifyError, IoData, LinearArx, LinearModel, ModelKind,
    comparison_series as series_of, fit_model,
};

/// Everything [`run`] computed.
pub struct Identification {
    /// Estimation part of the data.
    pub estimation: IoData,
    /// Held-out part.
    pub validation: IoData,
    /// Fitted models; the chosen one first.
    pub models: Vec<Box<dyn ForceModel>>,
    /// Traces of all models on the validation data.
    pub series: ComparisonSeries,
    /// The chosen model's Jacobian at the operating point, as a difference equation.
    pub linear_arx: LinearArx,
    /// The same, realized in eq. 28 form.
    pub linear: LinearModel,
}

/// Loads, splits and fits (the chosen model first, then the others if `compare_all`).
pub fn identify(args: &IdentifyArgs) -> Result<Identification, IdentifyError> {
    let data = read_csv(&args.data)?;
    let (estimation, validation) = data.split(args.validation_fraction)?;
    let opts = args.fit_options();
    opts.orders.validate()?;
    let mut kinds = vec![args.model];
    if args.compare_all {
        kinds.extend(ModelKind::ALL.iter().copied().filter(|k| *k != args.model));
    }
    let mut models = Vec::new();
    // A progress bar on a terminal (indicatif draws nothing elsewhere); log lines for the rest.
    let bar_guard = args.progress.then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "identify: {msg} [{bar:30}] iteration {pos}/{len}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        progress::BarGuard::install(bar)
    });
    for kind in kinds {
        progress::suspend(|| {
            if args.progress {
                tracing::info!("identify: fitting {kind} on {} samples", estimation.len());
            } else {
                tracing::debug!("identify: fitting {kind} on {} samples", estimation.len());
            }
        });
        progress::start(kind.name(), 0);
        match fit_model(kind, &opts, &estimation) {
            Ok(m) => models.push(m),
            Err(e) if kind != args.model => {
                progress::suspend(|| tracing::warn!("identify: {kind} skipped: {e}"));
            }
            Err(e) => return Err(e),
        }
    }
    if bar_guard.is_some() {
        progress::finish();
    }
    drop(bar_guard);
    let refs: Vec<&dyn ForceModel> = models.iter().map(|m| m.as_ref()).collect();
    let series = series_of(&validation, &refs);
    let linear_arx = models[0].linearize();
    let linear = LinearModel::companion(&linear_arx);
    Ok(Identification {
        estimation,
        validation,
        models,
        series,
        linear_arx,
        linear,
    })
}

/// The traces of all models against the validation data, with their fits (for a plot
/// like figure 3).
pub fn comparison_series(args: &IdentifyArgs) -> Result<ComparisonSeries, IdentifyError> {
    Ok(identify(args)?.series)
}

/// Refuses, before any work, output paths that could not be written: `--out`, the comparison
/// traces and the plot (also the ones derived from `--out`).
pub fn check_outputs(args: &IdentifyArgs) -> Result<(), IdentifyError> {
    let invalid = |flag: &str, e: String| IdentifyError::InvalidOption(format!("{flag}: {e}"));
    if let Some(out) = &args.out {
        check_output_file(out).map_err(|e| invalid("--out", e))?;
    }
    if let Some(csv) = args.compare_csv_path() {
        check_output_file(&csv).map_err(|e| invalid("--compare-csv", e))?;
    }
    if let Some(stem) = args.plot_stem() {
        check_output_stem(&stem).map_err(|e| invalid("--plot", e))?;
    }
    Ok(())
}

/// Runs the identification: checks the outputs, fits, and writes the model file, the
/// comparison traces and the figure that `args` ask for; returns what it computed (for the
/// [`report`]).
pub fn run(args: &IdentifyArgs) -> Result<Identification, IdentifyError> {
    check_outputs(args)?;
    if args.out.is_some() {
        check_orders_for_controller(args.model, &args.fit_options())?;
    }
    let id = identify(args)?;
    let chosen = id.models[0].as_ref();
    let fit = id.series.traces[0].fit_percent;
    if let Some(out) = &args.out {
        check_linear_for_controller(chosen, &id.linear)?;
        let prov = Provenance {
            description: chosen.describe(),
            data_file: args.data.display().to_string(),
            fit_percent: fit,
            sample_rate_hz: id.estimation.sample_rate_hz,
            static_force_n: chosen.scaling().mean_force_n,
            mean_displacement_m: chosen.scaling().mean_displacement_m,
        };
        let text = model_toml(&id.linear, &prov)?;
        toml::from_str::<ForceModelConfig>(&text).map_err(|e| IdentifyError::ModelFile {
            path: out.clone(),
            message: e.message().to_string(),
        })?;
        write_file(out, &text)?;
    }
    if let Some(path) = args.compare_csv_path() {
        write_file(&path, &id.series.to_csv())?;
    }
    if let Some(stem) = args.plot_stem() {
        write_comparison_plot(&stem, &id.series, &args.data.display().to_string())
            .map_err(|e| IdentifyError::Output(Box::new(e)))?;
    }
    Ok(id)
}

fn write_file(path: &Path, text: &str) -> Result<(), IdentifyError> {
    std::fs::write(path, text).map_err(|source| IdentifyError::Io {
        what: "writing",
        path: path.to_path_buf(),
        source,
    })
}
