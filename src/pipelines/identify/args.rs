//! The arguments of the identification: one clap-derived struct, read by the command line and
//! built in code (tests, other pipelines) from its [`Default`].

use std::path::PathBuf;

use crate::cli_args::{output_file, output_stem};
use crate::identify::{FitOptions, IdentifyError, ModelKind, Orders};

/// The arguments of `lathe-avc identify`, from the command line or built in code from
/// [`IdentifyArgs::default`] (the same defaults: the paper's NARX orders, tau = mu = 4 with
/// the current displacement, section 3.1).
#[derive(Debug, Clone, clap::Args)]
pub struct IdentifyArgs {
    /// Force-displacement record: CSV with the header `time_s,displacement_m,force_N`,
    /// uniformly sampled (time in s; tool displacement in m, positive into the workpiece;
    /// cutting force in N, pushing the tool out of the cut), as `experiment` writes it.
    #[arg(long, value_name = "FILE.csv")]
    pub data: PathBuf,
    /// Model to linearize and write: `arx` (eq. 19, least squares), `narx` (sigmoid network,
    /// eqs. 21-22, Levenberg-Marquardt; the paper's choice), `hw` (Hammerstein-Wiener,
    /// polynomial nonlinearities) or `ss` (state space by subspace identification, MOESP).
    #[arg(long, value_name = "arx|narx|hw|ss", default_value_t = IdentifyArgs::default().model)]
    pub model: ModelKind,
    /// Past forces in the regressor (tau of eq. 19), samples.
    #[arg(long, value_name = "N", default_value_t = IdentifyArgs::default().na)]
    pub na: usize,
    /// Consecutive displacement terms x(t - nk) .. x(t - nk - nb + 1) (mu of eq. 19), samples.
    #[arg(long, value_name = "N", default_value_t = IdentifyArgs::default().nb)]
    pub nb: usize,
    /// Input delay: the first displacement lag, samples (0: x(t) enters, as in eq. 19).
    #[arg(long, value_name = "N", default_value_t = IdentifyArgs::default().nk)]
    pub nk: usize,
    /// Extra displacement lags, samples: a comma list of lags and inclusive ranges
    /// (`271..274` = 271,272,273,274), e.g. around the spindle period for a regenerative
    /// record (`experiment --overlap` > 0; `experiment` prints the lags). The linearized
    /// model has as many states as the largest lag, so with --out the largest lag must stay
    /// at or below the controller's limit of 9 states. Default: none.
    // The full path keeps clap from taking a `Vec` for a repeated flag: this is one value,
    // a list parsed by `parse_lags`.
    #[arg(long, value_name = "LAGS", value_parser = parse_lags_arg, default_value = "",
          hide_default_value = true)]
    pub input_lags: ::std::vec::Vec<usize>,
    /// NARX sigmoid units (n of eq. 22's g).
    #[arg(long, value_name = "N", default_value_t = IdentifyArgs::default().units)]
    pub units: usize,
    /// Hammerstein-Wiener polynomial degree of the input and output nonlinearities.
    #[arg(long, value_name = "N", default_value_t = IdentifyArgs::default().degree)]
    pub degree: usize,
    /// State-space model order for `--model ss`, states (at most 9 with --out).
    #[arg(long, value_name = "N", default_value_t = IdentifyArgs::default().states)]
    pub states: usize,
    /// Refine the state-space model by output-error prediction-error minimization (PEM,
    /// the paper's LinMod3).
    #[arg(long)]
    pub pem: bool,
    /// Fraction of the record, at its end, held out for validation (dimensionless, in
    /// (0, 1)); the fits are computed on it.
    #[arg(long, value_name = "FRACTION", default_value_t = IdentifyArgs::default().validation_fraction)]
    pub validation_fraction: f64,
    /// Levenberg-Marquardt iterations (NARX, Hammerstein-Wiener, PEM).
    #[arg(long, value_name = "N", default_value_t = IdentifyArgs::default().max_iterations)]
    pub max_iterations: usize,
    /// Seed of the NARX network's initialization.
    #[arg(long, value_name = "N", default_value_t = IdentifyArgs::default().seed)]
    pub seed: u64,
    /// Fit only the chosen model (by default all four are fitted with the same orders, for
    /// the comparison).
    #[arg(long = "no-compare", action = clap::ArgAction::SetFalse)]
    pub compare_all: bool,
    /// Write the chosen model, linearized at its operating point in the eq. 28 form, as a
    /// force-model file: the keys of `[axes.<name>.force_model]`, for `force_model_file = ..`
    /// in a configuration. Refused (nothing written) when the model has more states than the
    /// controller supports (9) or is not stable. Every output path is checked before fitting.
    #[arg(long, value_name = "MODEL.toml", value_parser = output_file)]
    pub out: Option<PathBuf>,
    /// Write the comparison traces (time s, measured and simulated force N per model) as CSV
    /// (default with --out: `<out stem>-compare.csv`).
    #[arg(long, value_name = "FILE.csv", value_parser = output_file)]
    pub compare_csv: Option<PathBuf>,
    /// Write the comparison plot (figure 3) as STEM.png and STEM.svg (default with --out:
    /// `<out stem>-compare`).
    #[arg(long, value_name = "STEM", value_parser = output_stem)]
    pub plot: Option<PathBuf>,
    /// Print JSON (coefficients in eq. 19 signs, fits %, operating point, linearized model)
    /// instead of text.
    #[arg(long)]
    pub json: bool,
    // By default: a bar on a terminal, and a log line per model fitted.
    /// No progress bar, and the per-model log lines at debug level only.
    #[arg(long = "quiet", action = clap::ArgAction::SetFalse)]
    pub progress: bool,
}

impl Default for IdentifyArgs {
    fn default() -> Self {
        Self {
            data: PathBuf::new(),
            model: ModelKind::Narx,
            na: 4,
            nb: 4,
            nk: 0,
            input_lags: Vec::new(),
            units: 10,
            degree: 3,
            states: 4,
            pem: false,
            validation_fraction: 0.3,
            max_iterations: 100,
            seed: 1,
            compare_all: true,
            out: None,
            compare_csv: None,
            plot: None,
            json: false,
            progress: true,
        }
    }
}

impl IdentifyArgs {
    /// The fitting options the arguments describe.
    pub fn fit_options(&self) -> FitOptions {
        FitOptions {
            orders: Orders {
                na: self.na,
                nb: self.nb,
                nk: self.nk,
                extra_input_lags: self.input_lags.clone(),
            },
            units: self.units,
            degree: self.degree,
            states: self.states,
            pem: self.pem,
            seed: self.seed,
            max_iterations: self.max_iterations,
            progress: self.progress,
        }
    }

    /// Where the comparison traces go, if anywhere.
    pub fn compare_csv_path(&self) -> Option<PathBuf> {
        self.compare_csv
            .clone()
            .or_else(|| self.out_sibling("-compare.csv"))
    }

    /// The comparison plot's stem (`.png` and `.svg` are added), if any.
    pub fn plot_stem(&self) -> Option<PathBuf> {
        self.plot.clone().or_else(|| self.out_sibling("-compare"))
    }

    /// `<dir of --out>/<stem of --out><suffix>`.
    fn out_sibling(&self, suffix: &str) -> Option<PathBuf> {
        self.out.as_ref().map(|out| {
            let stem = out
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            out.with_file_name(format!("{stem}{suffix}"))
        })
    }
}

/// Parses `--input-lags`: a comma list of lags in samples, each a number or an inclusive
/// range (`"271..274"` or `"271..=274"` = 271, 272, 273, 274); spaces allowed, empty = none.
pub fn parse_lags(text: &str) -> Result<Vec<usize>, IdentifyError> {
    let number = |s: &str| -> Result<usize, IdentifyError> {
        s.trim().parse().map_err(|_| {
            IdentifyError::InvalidOption(format!(
                "--input-lags: `{}` is not a lag in samples (a non-negative integer)",
                s.trim()
            ))
        })
    };
    let mut lags = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match item.split_once("..") {
            Some((lo, hi)) => {
                let (lo, hi) = (number(lo)?, number(hi.trim_start_matches('='))?);
                if hi < lo {
                    return Err(IdentifyError::InvalidOption(format!(
                        "--input-lags: range `{item}` is empty (the first lag is above the last)"
                    )));
                }
                lags.extend(lo..=hi);
            }
            None => lags.push(number(item)?),
        }
    }
    Ok(lags)
}

/// [`parse_lags`] as a clap value parser (`--input-lags` is parsed while the command line is
/// read).
fn parse_lags_arg(text: &str) -> Result<Vec<usize>, String> {
    parse_lags(text).map_err(|e| match e {
        IdentifyError::InvalidOption(m) => m.trim_start_matches("--input-lags: ").to_string(),
        other => other.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Command {
        #[command(flatten)]
        args: IdentifyArgs,
    }

    #[test]
    fn the_command_line_defaults_are_the_default_arguments() {
        let parsed = Command::parse_from(["identify", "--data", "cut.csv"]).args;
        let default = IdentifyArgs {
            data: "cut.csv".into(),
            ..IdentifyArgs::default()
        };
        assert_eq!(format!("{parsed:?}"), format!("{default:?}"));
        let lags = Command::parse_from(["identify", "--data", "x", "--input-lags", "3,5..6"]);
        assert_eq!(lags.args.input_lags, [3, 5, 6]);
    }
}
