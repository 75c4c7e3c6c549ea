//! `lathe-avc identify --data FILE.csv [--model arx|narx|hw|ss] [orders] [--out MODEL.toml]
//! [--compare-csv FILE] [--plot STEM] [--json]`.
//!
//! Fits the chosen model and, for the comparison of figure 3, the other three with the
//! same orders; reports the fits on the held-out data; linearizes the chosen model at
//! its operating point into the eq. 28 form; writes the model file, the comparison
//! traces and the comparison plot (PNG + SVG).
//!
//! `--out` writes only what the controller can take: a model with more states than
//! [`MAX_FORCE_MODEL_STATES`] (for example one with input lags at the spindle period)
//! or an unstable linearization is refused with an error that says what to change, and
//! the file text is read back as a [`ForceModelConfig`] before it is written, so its keys
//! are exactly the ones `check`, `design`, `simulate` and `run` read.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::cli_args::{check_output_file, check_output_stem, output_file, output_stem};
use crate::config::{ForceModelConfig, MAX_FORCE_MODEL_STATES};
use crate::identify::data::read_csv;
use crate::identify::output::{Provenance, model_toml};
use crate::identify::progress;
use crate::identify::{
    ComparisonSeries, FitOptions, ForceModel, IdentifyError, IoData, LinearArx, LinearModel,
    ModelKind, Orders, comparison_series as series_of, fit_model, verify_linearization,
};
use crate::plot::{Panel, PanelSpec, PlotError, rms_label, write_figure};

/// Arguments of `lathe-avc identify` (flag names in the field docs).
#[derive(Debug, Clone)]
pub struct IdentifyArgs {
    /// `--data FILE.csv`: `time_s,displacement_m,force_N`.
    pub data: PathBuf,
    /// `--model arx|narx|hw|ss`: the model to linearize and write (default narx).
    pub model: ModelKind,
    /// `--na`: past forces (default 4).
    pub na: usize,
    /// `--nb`: displacement terms (default 4).
    pub nb: usize,
    /// `--nk`: input delay in samples (default 0: eq. 19 starts with x(t)).
    pub nk: usize,
    /// `--input-lags L1,L2,..`: extra displacement lags (for example the spindle period
    /// in samples, for the regenerative term).
    pub input_lags: Vec<usize>,
    /// `--units`: NARX sigmoid units (default 10).
    pub units: usize,
    /// `--degree`: Hammerstein-Wiener polynomial degree (default 3).
    pub degree: usize,
    /// `--states`: state-space order (default 4).
    pub states: usize,
    /// `--pem`: refine the state-space model by output-error PEM.
    pub pem: bool,
    /// `--validation-fraction`: held-out tail of the data (default 0.3).
    pub validation_fraction: f64,
    /// `--max-iterations`: Levenberg-Marquardt iterations (default 100).
    pub max_iterations: usize,
    /// `--seed`: NARX initialization seed (default 1).
    pub seed: u64,
    /// `--compare-all` (default true): also fit the other kinds for the comparison.
    pub compare_all: bool,
    /// `--out MODEL.toml`: write the linearized model.
    pub out: Option<PathBuf>,
    /// `--compare-csv FILE`: traces file (default `<out stem>-compare.csv` with `--out`).
    pub compare_csv: Option<PathBuf>,
    /// `--plot STEM`: comparison plot `STEM.png` + `STEM.svg` (default `<out stem>-compare`
    /// with `--out`).
    pub plot: Option<PathBuf>,
    /// `--json`: print JSON instead of text.
    pub json: bool,
    /// Progress: a bar on a terminal, and a log line per model fitted.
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
    fn fit_options(&self) -> FitOptions {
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

/// `--input-lags`, parsed while the command line is read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputLags(pub Vec<usize>);

/// [`parse_lags`] as a clap value parser.
fn parse_lags_arg(text: &str) -> Result<InputLags, String> {
    parse_lags(text).map(InputLags).map_err(|e| match e {
        IdentifyError::InvalidOption(m) => m.trim_start_matches("--input-lags: ").to_string(),
        other => other.to_string(),
    })
}

/// States that the eq. 28 realization of `kind` fitted with `opts` will have: the companion
/// form of `A(q) f = B(q) x` needs `max(na, largest input lag)` (at least 1) for the
/// input-output models, and `--states` for the state-space model.
pub fn predicted_states(kind: ModelKind, opts: &FitOptions) -> usize {
    match kind {
        ModelKind::Ss => opts.states,
        ModelKind::Arx | ModelKind::Narx | ModelKind::Hw => opts.orders.max_lag().max(1),
    }
}

/// What to change when a model is too large for the controller.
fn states_hint(kind: ModelKind) -> String {
    match kind {
        ModelKind::Ss => format!("lower --states to at most {MAX_FORCE_MODEL_STATES}"),
        ModelKind::Arx | ModelKind::Narx | ModelKind::Hw => format!(
            "lower the orders: the model has max(na, nk + nb - 1, largest --input-lags) states, \
             at most {MAX_FORCE_MODEL_STATES} (the paper's --na 4 --nb 4 --nk 0 give 4); input \
             lags at the spindle period (a regenerative record, `experiment --overlap` > 0) give \
             a model the controller cannot take without a model reduction, which this command \
             does not do; without --out such a model is fitted and reported only"
        ),
    }
}

/// Refuses, before any fitting, orders whose model could not be written with `--out`.
pub fn check_orders_for_controller(
    kind: ModelKind,
    opts: &FitOptions,
) -> Result<(), IdentifyError> {
    let states = predicted_states(kind, opts);
    if states > MAX_FORCE_MODEL_STATES {
        let lags = opts.orders.input_lags();
        return Err(IdentifyError::TooManyStates {
            model: match kind {
                ModelKind::Ss => format!("ss with --states {}", opts.states),
                _ => format!(
                    "{kind} with na = {}, nb = {}, nk = {}, input lags {}",
                    opts.orders.na,
                    opts.orders.nb,
                    opts.orders.nk,
                    lag_groups(&lags)
                        .iter()
                        .map(|g| format!("{}..={}", g.start(), g.end()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            },
            states,
            limit: MAX_FORCE_MODEL_STATES,
            hint: states_hint(kind),
        });
    }
    Ok(())
}

/// Refuses a linearized model the configuration check would refuse: more than
/// [`MAX_FORCE_MODEL_STATES`] states, or a pole on or outside the unit circle (the same
/// eigenvalue test on the same matrix as the check).
pub fn check_linear_for_controller(
    model: &dyn ForceModel,
    linear: &LinearModel,
) -> Result<(), IdentifyError> {
    if linear.order() > MAX_FORCE_MODEL_STATES {
        return Err(IdentifyError::TooManyStates {
            model: model.describe(),
            states: linear.order(),
            limit: MAX_FORCE_MODEL_STATES,
            hint: states_hint(model.kind()),
        });
    }
    let radius = linear
        .poles()
        .iter()
        .map(|p| p.norm())
        .fold(0.0_f64, f64::max);
    if radius.is_nan() || radius >= 1.0 {
        return Err(IdentifyError::UnstableModel {
            model: model.describe(),
            pole_modulus: radius,
        });
    }
    Ok(())
}

/// The command line of `lathe-avc identify`. The defaults are the paper's NARX orders
/// (tau = mu = 4 with the current displacement, section 3.1).
#[derive(Debug, Clone, clap::Args)]
pub struct IdentifyCli {
    /// Force-displacement record: CSV with the header `time_s,displacement_m,force_N`,
    /// uniformly sampled (time in s; tool displacement in m, positive into the workpiece;
    /// cutting force in N, pushing the tool out of the cut), as `experiment` writes it.
    #[arg(long, value_name = "FILE.csv")]
    pub data: PathBuf,
    /// Model to linearize and write: `arx` (eq. 19, least squares), `narx` (sigmoid network,
    /// eqs. 21-22, Levenberg-Marquardt; the paper's choice), `hw` (Hammerstein-Wiener,
    /// polynomial nonlinearities) or `ss` (state space by subspace identification, MOESP).
    #[arg(long, value_name = "arx|narx|hw|ss", default_value = "narx")]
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
    #[arg(long, value_name = "LAGS", value_parser = parse_lags_arg)]
    pub input_lags: Option<InputLags>,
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
    /// No progress bar, and the per-model log lines at debug level only.
    #[arg(long = "quiet", action = clap::ArgAction::SetFalse)]
    pub progress: bool,
}

impl TryFrom<&IdentifyCli> for IdentifyArgs {
    type Error = IdentifyError;
    fn try_from(c: &IdentifyCli) -> Result<Self, IdentifyError> {
        Ok(Self {
            data: c.data.clone(),
            model: c.model,
            na: c.na,
            nb: c.nb,
            nk: c.nk,
            input_lags: c.input_lags.clone().map(|l| l.0).unwrap_or_default(),
            units: c.units,
            degree: c.degree,
            states: c.states,
            pem: c.pem,
            validation_fraction: c.validation_fraction,
            max_iterations: c.max_iterations,
            seed: c.seed,
            compare_all: c.compare_all,
            out: c.out.clone(),
            compare_csv: c.compare_csv.clone(),
            plot: c.plot.clone(),
            json: c.json,
            progress: c.progress,
        })
    }
}

/// Runs `lathe-avc identify` from the command line; returns what to print.
pub fn run_cli(cli: &IdentifyCli) -> Result<String, IdentifyError> {
    run(&IdentifyArgs::try_from(cli)?)
}

/// Everything `run` computed, for callers that want more than the text.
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

/// Runs `lathe-avc identify`; returns what to print.
pub fn run(args: &IdentifyArgs) -> Result<String, IdentifyError> {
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
        write_comparison_plot(&stem, &id.series, &args.data.display().to_string())?;
    }
    if args.json {
        Ok(json_report(&id, chosen, fit).to_string())
    } else {
        Ok(text_report(args, &id))
    }
}

fn write_file(path: &Path, text: &str) -> Result<(), IdentifyError> {
    std::fs::write(path, text).map_err(|source| IdentifyError::Io {
        what: "writing",
        path: path.to_path_buf(),
        source,
    })
}

fn json_report(id: &Identification, chosen: &dyn ForceModel, fit: f64) -> serde_json::Value {
    let mut v = chosen.to_json();
    if let Some(obj) = v.as_object_mut() {
        obj.insert("model".into(), chosen.kind().name().into());
        obj.insert("fit_percent".into(), fit.into());
        let fits: serde_json::Map<String, serde_json::Value> = id
            .series
            .traces
            .iter()
            .map(|t| (t.kind.name().to_string(), t.fit_percent.into()))
            .collect();
        obj.insert("fit_percent_all".into(), fits.into());
        obj.insert(
            "static_force_N".into(),
            chosen.scaling().mean_force_n.into(),
        );
        obj.insert(
            "mean_displacement_m".into(),
            chosen.scaling().mean_displacement_m.into(),
        );
        obj.insert(
            "linearized_dc_gain_N_per_m".into(),
            id.linear.dc_gain().into(),
        );
        let poles: Vec<[f64; 2]> = id
            .linear_arx
            .ar_poles()
            .iter()
            .map(|p| [p.re, p.im])
            .collect();
        obj.insert("linearized_poles".into(), serde_json::json!(poles));
        let delays = id.linear.order().saturating_sub(poles.len());
        obj.insert("linearized_poles_at_zero".into(), delays.into());
        obj.insert("linearized_states".into(), id.linear.order().into());
    }
    v
}

fn text_report(args: &IdentifyArgs, id: &Identification) -> String {
    let chosen = id.models[0].as_ref();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "data {}: {} estimation + {} validation samples at {:.1} Hz",
        args.data.display(),
        id.estimation.len(),
        id.validation.len(),
        id.estimation.sample_rate_hz
    );
    let _ = writeln!(
        s,
        "fit on validation data (simulated output, first {} samples are initial conditions):",
        id.series.skip
    );
    for t in &id.series.traces {
        let mark = if t.kind == chosen.kind() {
            " <- chosen"
        } else {
            ""
        };
        let _ = writeln!(s, "  {:<5} {:8.2} %{mark}", t.kind.name(), t.fit_percent);
    }
    let _ = writeln!(s, "chosen: {}", chosen.describe());
    let sc = chosen.scaling();
    let _ = writeln!(
        s,
        "operating point: static force {:.4} N, mean displacement {:.4e} m",
        sc.mean_force_n, sc.mean_displacement_m
    );
    linear_summary(&mut s, chosen, &id.linear_arx, &id.linear);
    if let Some(out) = &args.out {
        let _ = writeln!(s, "model written to {}", out.display());
    }
    if let Some(p) = args.compare_csv_path() {
        let _ = writeln!(s, "comparison traces written to {}", p.display());
    }
    if let Some(p) = args.plot_stem() {
        let _ = writeln!(s, "comparison plot written to {}.png and .svg", p.display());
    }
    s
}

/// Fit (%) below which a simulated trace counts as diverged and is left out of the plot:
/// its error is more than twice the measured force's deviation from its mean.
const DIVERGED_FIT_PERCENT: f64 = -100.0;

/// Length of the zoomed panel of the comparison plot, s: a few periods of the slowest
/// excitation lines, short enough to tell the traces apart.
const PLOT_ZOOM_S: f64 = 0.025;

/// Writes the figure-3-like comparison ([`comparison_panels`]): the chosen model against
/// the measured force over the validation record and on a zoom of its first
/// [`PLOT_ZOOM_S`], then every model's simulation error in a panel of its own (small
/// multiples on one shared scale). The samples the fits skip (initial conditions) are left
/// out. Returns the PNG and SVG paths.
pub fn write_comparison_plot(
    stem: &Path,
    series: &ComparisonSeries,
    data_name: &str,
) -> Result<(PathBuf, PathBuf), PlotError> {
    let specs = comparison_panels(series);
    let panels: Vec<Panel<'_>> = specs.iter().map(PanelSpec::panel).collect();
    let title = format!("Force-model identification (figure 3): {data_name}");
    write_figure(stem, &title, &panels)
}

/// The panels of the comparison figure: the measured force and the chosen model over the
/// validation record, the same on the zoom, then one panel per model with its error
/// (model - measured, its RMS in the legend), all error panels on one y range. A diverged
/// model (fit below [`DIVERGED_FIT_PERCENT`]) keeps its panel but is not drawn, and does
/// not count for the shared range.
pub fn comparison_panels(series: &ComparisonSeries) -> Vec<PanelSpec> {
    let from = series.skip.min(series.time_s.len());
    let t = &series.time_s[from..];
    let measured = series.measured_force_n.get(from..).unwrap_or(&[]);
    let dt_s = match (t.first(), t.get(1)) {
        (Some(a), Some(b)) if b > a => b - a,
        _ => 1.0,
    };
    let zoom = ((PLOT_ZOOM_S / dt_s).round() as usize)
        .clamp(2, t.len().max(2))
        .min(t.len());
    let drawn = |fit: f64| fit.is_finite() && fit > DIVERGED_FIT_PERCENT;
    let model_force = |i: usize| series.traces[i].force_n.get(from..).unwrap_or(&[]);
    let chosen = series.traces.first().filter(|tr| drawn(tr.fit_percent));
    let traces = |n: usize| {
        let mut s = vec![("measured".to_owned(), measured[..n].to_vec())];
        if let Some(c) = chosen {
            s.push((
                format!("{} simulated (fit {:.2} %, chosen)", c.kind, c.fit_percent),
                model_force(0)[..n].to_vec(),
            ));
        }
        s
    };
    let chosen_name = series.traces.first().map_or_else(String::new, |tr| {
        format!(" and the chosen model, {}", tr.kind)
    });
    let mut panels = vec![
        PanelSpec {
            title: format!(
                "simulated (not one-step-ahead) force on the held-out validation data: measured{chosen_name}"
            ),
            x_label: "time [s]".into(),
            y_label: "cutting force [N]".into(),
            x: t.to_vec(),
            series: traces(t.len()),
            ..PanelSpec::default()
        },
        PanelSpec {
            title: format!("the first {:.0} ms of it", zoom as f64 * dt_s * 1e3),
            x_label: "time [s]".into(),
            y_label: "cutting force [N]".into(),
            x: t[..zoom].to_vec(),
            series: traces(zoom),
            ..PanelSpec::default()
        },
    ];
    let errors: Vec<Option<Vec<f64>>> = series
        .traces
        .iter()
        .enumerate()
        .map(|(i, tr)| {
            drawn(tr.fit_percent).then(|| {
                model_force(i)
                    .iter()
                    .zip(measured)
                    .map(|(m, y)| m - y)
                    .collect()
            })
        })
        .collect();
    let largest = errors
        .iter()
        .flatten()
        .flatten()
        .filter(|e| e.is_finite())
        .fold(0.0f64, |m, e| m.max(e.abs()));
    let shared = (largest > 0.0).then_some((-1.06 * largest, 1.06 * largest));
    for (i, (tr, error)) in series.traces.iter().zip(&errors).enumerate() {
        let chosen = if i == 0 { ", chosen" } else { "" };
        let mut p = PanelSpec {
            x_label: "time [s]".into(),
            y_label: "force error [N]".into(),
            y_fixed: shared,
            ..PanelSpec::default()
        };
        if let Some(e) = error {
            let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len().max(1) as f64).sqrt();
            p.title = format!(
                "{}: fit {:.2} %{chosen}: simulation error",
                tr.kind, tr.fit_percent
            );
            p.x = t[..e.len()].to_vec();
            p.series = vec![(
                rms_label(&format!("{} - measured", tr.kind), rms, "N"),
                e.clone(),
            )];
        } else {
            p.title = format!(
                "{}: fit {:.2} %{chosen}: diverged, not drawn",
                tr.kind, tr.fit_percent
            );
        }
        panels.push(p);
    }
    panels
}

fn linear_summary(s: &mut String, chosen: &dyn ForceModel, arx: &LinearArx, lin: &LinearModel) {
    let _ = writeln!(
        s,
        "linearized model: {} states, D = {:.6e} N/m, DC gain {:.6e} N/m",
        lin.order(),
        lin.d,
        lin.dc_gain()
    );
    let mut poles = arx.ar_poles();
    poles.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    let shown: Vec<String> = poles
        .iter()
        .map(|p| format!("{:.5}{:+.5}i (|p| {:.5})", p.re, p.im, p.norm()))
        .collect();
    let _ = writeln!(
        s,
        "  poles: {}; plus {} at z = 0 (input delays)",
        shown.join(", "),
        lin.order().saturating_sub(poles.len())
    );
    let lags: Vec<usize> = arx.b.iter().map(|(l, _)| *l).collect();
    let a_at_1 = 1.0 + arx.a.iter().sum::<f64>();
    for group in lag_groups(&lags) {
        let g = arx.input_gain_n_per_m(group.clone());
        let _ = writeln!(
            s,
            "  input coefficients at lags {}..={}: sum {:.6e} N/m, static gain of that path {:.6e} N/m",
            group.start(),
            group.end(),
            g,
            g / a_at_1
        );
    }
    check_summary(s, chosen, lin);
}

/// The small-signal verification lines.
fn check_summary(s: &mut String, chosen: &dyn ForceModel, lin: &LinearModel) {
    let len = (4 * chosen.warmup()).max(2000);
    let check = verify_linearization(chosen, lin, len);
    let _ = writeln!(
        s,
        "  small-signal check ({:.2e} m): step-response difference {:.3e} of peak (final gain nonlinear {:.6e} N/m); baseline drift {:.3e} N",
        check.step_m,
        check.step_relative_error,
        check.nonlinear_final_gain_n_per_m,
        check.baseline_drift_n
    );
    let freq: Vec<String> = check
        .frequency_relative_errors
        .iter()
        .map(|(w, e)| format!("{w} rad/sample: {e:.3e}"))
        .collect();
    let _ = writeln!(s, "  frequency-response difference: {}", freq.join(", "));
}

/// Contiguous runs of lags, e.g. `[0,1,2,3,271,272]` -> `0..=3, 271..=272`.
fn lag_groups(lags: &[usize]) -> Vec<std::ops::RangeInclusive<usize>> {
    let mut groups = Vec::new();
    let mut iter = lags.iter().copied();
    let Some(mut start) = iter.next() else {
        return groups;
    };
    let mut end = start;
    for l in iter {
        if l == end + 1 {
            end = l;
        } else {
            groups.push(start..=end);
            start = l;
            end = l;
        }
    }
    groups.push(start..=end);
    groups
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::ModelTrace;

    #[test]
    fn the_comparison_is_one_panel_per_model_each_with_its_own_error() {
        // 0.2 s at 10 kHz, 100 samples of initial conditions; three models, one diverged.
        let n = 2000;
        let time_s: Vec<f64> = (0..n).map(|k| k as f64 * 1e-4).collect();
        let measured: Vec<f64> = time_s.iter().map(|t| 100.0 + (900.0 * t).sin()).collect();
        let model = |offset: f64| -> Vec<f64> { measured.iter().map(|m| m + offset).collect() };
        let series = ComparisonSeries {
            time_s: time_s.clone(),
            measured_force_n: measured.clone(),
            traces: vec![
                ModelTrace {
                    kind: ModelKind::Narx,
                    force_n: model(0.01),
                    fit_percent: 98.0,
                },
                ModelTrace {
                    kind: ModelKind::Arx,
                    force_n: model(-0.02),
                    fit_percent: 96.0,
                },
                ModelTrace {
                    kind: ModelKind::Ss,
                    force_n: model(1e9),
                    fit_percent: -1e6,
                },
            ],
            skip: 100,
        };
        let panels = comparison_panels(&series);
        assert_eq!(
            panels.len(),
            2 + 3,
            "overview, zoom and one error panel per model"
        );
        let labels = |p: &PanelSpec| -> Vec<String> {
            p.series.iter().map(|(l, _)| l.clone()).collect::<Vec<_>>()
        };
        // The overview and the zoom: measured and the chosen model only, after the skip.
        for p in &panels[..2] {
            assert_eq!(
                labels(p),
                ["measured", "narx simulated (fit 98.00 %, chosen)"]
            );
            assert_eq!(p.x[0], time_s[100]);
        }
        assert_eq!(panels[0].x.len(), n - 100);
        assert_eq!(panels[1].x.len(), 250, "25 ms of 0.1 ms samples");
        // One panel per model with its own error and RMS, on one shared range.
        assert_eq!(labels(&panels[2]), ["narx - measured, RMS 0.0100 N"]);
        assert!(panels[2].title.starts_with("narx: fit 98.00 %, chosen"));
        assert_eq!(labels(&panels[3]), ["arx - measured, RMS 0.0200 N"]);
        assert!((panels[3].series[0].1[0] + 0.02).abs() < 1e-9);
        assert_eq!(panels[3].x.len(), n - 100);
        let shared = panels[2].y_fixed.expect("a shared range");
        assert!(shared.1 >= 0.02 && shared.1 < 0.03 && shared.0 == -shared.1);
        assert_eq!(panels[3].y_fixed, Some(shared));
        // The diverged one is named, not drawn, and does not set the range.
        assert!(panels[4].series.is_empty());
        assert!(panels[4].title.contains("diverged, not drawn"));
        for p in &panels {
            assert_eq!(p.x_label, "time [s]");
            assert!(p.series.iter().all(|(_, y)| y.len() == p.x.len()));
        }
    }
}
