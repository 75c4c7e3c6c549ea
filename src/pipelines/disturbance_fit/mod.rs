//! The disturbance-model fit of `lathe-avc disturbance-fit` (also used by commissioning):
//! fills `[axes.<axis>.disturbance_model]` from a recorded passive
//! probe signal (a `simulate` trace, or a `monitor --csv` record of a cut with the controller
//! off): the narrow-band modes found in its spectrum, and the hardness force and bias from the
//! configuration.

mod figure;
mod record;
mod table;

pub use figure::plot_fit;
pub use record::{Record, read_record, record_from_text};
pub use table::{ModelTableOptions, model_table};

use crate::cli_args::ConfigArg;
use crate::config::{Augmentation, AxisConfig, Config, ConfigError, LoadedConfig};
use crate::identify::disturbance::{DisturbanceFit, FitOptions, ToolCompliance, fit_disturbance};
use crate::spectrum::SpectrumError;
use figure::plot;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `disturbance-fit`.
#[derive(Debug, Clone, clap::Args)]
pub struct DisturbanceFitArgs {
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// The record: a CSV with a time column (`time_s`, or `timestamp_ns` as `monitor --csv`
    /// writes) and the probe's displacement in m (see --column).
    #[arg(long, value_name = "FILE.csv")]
    pub record: PathBuf,
    /// The axis the record is of.
    #[arg(long, value_enum, default_value = "radial")]
    pub axis: AxisArg,
    /// The displacement column (default: `measured_open_m` of a simulate trace, else
    /// `<axis>_measured_m` of a monitor record).
    #[arg(long, value_name = "NAME")]
    pub column: Option<String>,
    /// Most resonators kept (the controller takes at most 6).
    #[arg(long, default_value_t = 4)]
    pub max_modes: usize,
    /// Least height of a peak above the spectrum's baseline, dB.
    #[arg(long, default_value_t = 10.0)]
    pub min_prominence_db: f64,
    /// The damping the controller's resonators get at least (a wider model than the mode
    /// keeps the filter robust to a frequency error; the fitted value is reported beside it).
    #[arg(long, default_value_t = 0.05)]
    pub min_damping: f64,
    /// Drift intensity of the bias state written, N/sqrt(s).
    #[arg(long, default_value_t = 0.5)]
    pub bias_drift_n_per_sqrt_s: f64,
    /// Write the TOML fragment here too (it is always printed).
    #[arg(long, value_name = "FILE.toml")]
    pub out: Option<PathBuf>,
    /// Draw the displacement PSD with the modes marked: STEM.png and STEM.svg.
    #[arg(long, value_name = "STEM")]
    pub plot: Option<PathBuf>,
    /// Print the fit as JSON instead of the fragment.
    #[arg(long)]
    pub json: bool,
}

/// An axis on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AxisArg {
    /// x, depth of cut.
    Radial,
    /// y, cutting direction.
    Tangential,
}

impl AxisArg {
    /// The axis's name in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            AxisArg::Radial => "radial",
            AxisArg::Tangential => "tangential",
        }
    }
}

/// Why the fit failed.
#[derive(Debug, thiserror::Error)]
pub enum DisturbanceFitError {
    /// The configuration did not load.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The record's file or CSV could not be used ([`crate::record_csv`]).
    #[error(transparent)]
    Csv(#[from] crate::record_csv::RecordError),
    /// The record's signal cannot be used (a gap, a step, too few samples, no such column).
    #[error("{path}: {message}")]
    Record {
        /// The file.
        path: String,
        /// What is wrong, with the row where there is one.
        message: String,
    },
    /// The spectrum could not be estimated.
    #[error("{path}: {source}")]
    Spectrum {
        /// The file.
        path: String,
        /// Why.
        source: SpectrumError,
    },
    /// An output could not be written.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
}

/// Fits the disturbance model of `args.record`; writes the fragment and the figure that
/// `args` ask for; returns what to print (the fragment, or the fit as JSON).
pub fn run(args: &DisturbanceFitArgs) -> Result<String, DisturbanceFitError> {
    let loaded = args.config.load()?;
    let record = read_record(&args.record, args.column.as_deref(), args.axis.name())?;
    let axis = args.axis.name();
    let tool = compliance(&loaded, axis);
    let options = FitOptions {
        max_modes: args.max_modes.clamp(1, crate::config::MAX_RESONATORS),
        min_prominence_db: args.min_prominence_db,
        ..FitOptions::default()
    };
    let fit =
        fit_disturbance(&record.values, record.rate_hz, &tool, &options).map_err(|source| {
            DisturbanceFitError::Spectrum {
                path: args.record.display().to_string(),
                source,
            }
        })?;
    let fragment = fragment(&loaded, args, &record, &fit);
    if let Some(out) = &args.out {
        std::fs::write(out, &fragment).map_err(|e| DisturbanceFitError::Write {
            path: out.display().to_string(),
            message: e.to_string(),
        })?;
    }
    if let Some(stem) = &args.plot {
        plot(stem, axis, &args.record, &fit).map_err(|message| DisturbanceFitError::Write {
            path: stem.display().to_string(),
            message,
        })?;
    }
    if args.json {
        Ok(serde_json::to_string_pretty(&serde_json::json!({
            "record": args.record.display().to_string(),
            "column": record.column,
            "samples": record.values.len(),
            "rate_hz": record.rate_hz,
            "resolution_hz": fit.psd.resolution_hz,
            "segments": fit.psd.segments,
            "tool_mode_hz": fit.tool_mode_hz,
            "modes": fit.modes,
        }))
        .unwrap_or_default())
    } else {
        Ok(fragment)
    }
}

/// The tool's compliance as the design sees it: with the cutting stiffness when the cutting
/// force acts on the tool (the coupled augmentation), without it for the literal one.
fn compliance(loaded: &LoadedConfig, axis: &str) -> ToolCompliance {
    let [(_, r), (_, t)] = loaded.config.axes.iter();
    let a = if axis == "radial" { r } else { t };
    ToolCompliance {
        mass_kg: a.tool.mass_kg,
        stiffness_n_per_m: a.tool.stiffness_n_per_m + cutting_stiffness_n_per_m(&loaded.config, a),
        damping_n_s_per_m: a.tool.damping_n_s_per_m,
    }
}

/// The static stiffness the cutting force adds to the tool of `axis`, N/m: that of its force
/// model under the coupled augmentation (where the design lets the force act on the tool),
/// else 0.
pub fn cutting_stiffness_n_per_m(config: &Config, axis: &AxisConfig) -> f64 {
    axis.force_model()
        .filter(|_| config.controller.augmentation == Augmentation::Coupled)
        .and_then(|fm| crate::model_config::force_model(fm, config.controller.loop_rate_hz).ok())
        .and_then(|f| f.static_stiffness_n_per_m())
        .unwrap_or(0.0)
}

/// The TOML fragment of the disturbance model (every value with its unit and source).
fn fragment(
    loaded: &LoadedConfig,
    args: &DisturbanceFitArgs,
    record: &Record,
    fit: &DisturbanceFit,
) -> String {
    let axis = args.axis.name();
    let date = crate::identify::output::today_utc();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Filled by `lathe-avc disturbance-fit` on {date} from {} (column {}, {} samples at {:.1} Hz,\n\
         # PSD resolution {:.3} Hz over {} segments); the tool mode at {:.1} Hz was left out (the\n\
         # tool model has it). It replaces the configuration's [axes.{axis}.disturbance_model].",
        args.record.display(),
        record.column,
        record.values.len(),
        record.rate_hz,
        fit.psd.resolution_hz,
        fit.psd.segments,
        fit.tool_mode_hz
    );
    s.push_str(&model_table(
        loaded,
        axis,
        fit,
        &ModelTableOptions {
            source: format!("disturbance-fit: {}, {date}", args.record.display()),
            tag: "fitted".into(),
            min_damping: args.min_damping,
            bias_drift_n_per_sqrt_s: args.bias_drift_n_per_sqrt_s,
        },
    ));
    s
}
