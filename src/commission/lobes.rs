//! `lathe-avc lobes --frf REPORT.json`: the lobes from a commissioned machine's measured
//! compliances (`commission`'s report.json) instead of a model's.
//!
//! - passive: the holder's compliance measured open loop. A probe on the holder measures the
//!   holder, not the cutting edge: this takes the probe's FRF as the edge's compliance, an
//!   assumption (it leaves out the tool's shank beyond the holder: its static compliance, and
//!   how much more the tip moves than the holder in the modes);
//! - controlled: the compliance measured with the loop closed (`commission --closed-loop`)
//!   when the report has it and its law is the one `--config` designs; otherwise the
//!   configuration's law closed around the commissioned plant, the fitted model with its tool
//!   mode (a prediction: the law closed around the measured lines themselves would carry
//!   their noise, amplified where the loop does most, into the floor).
//!
//! Both are per commanded N, as commissioning measures them. The lines are sampled; between
//! them the compliance is the fitted model's times the measured-over-model ratio interpolated
//! linearly (`lathe_design::chatter::MeasuredCompliance`), on the lines of coherence at least
//! [`MIN_COHERENCE`], and the chatter frequencies are searched over the lines' band only
//! (up to 0.45 of the loop rate: nothing above it is measured).

use super::output::{Report, ReportAxis};
use crate::chatter::{AxisLobes, LobeOptions, cut_dynamics, lobes_of};
use crate::config::{AxisConfig, Config};
use crate::config_design::{AxisDesign, Design};
use lathe_design::chatter::{
    CompliancePoint, ControlledLoop, EdgeCompliance, LawResponse, LobeCurve, MeasuredCompliance,
};
use lathe_design::model::ModelError;
use nalgebra::Complex;
use std::path::{Path, PathBuf};

/// Lines less coherent than this are left out (near the resonance the open-loop excitation
/// is weak on purpose); the model carries the compliance between the others.
pub const MIN_COHERENCE: f64 = 0.9;
/// The closed-loop record's law is `--config`'s when they agree to this, relative, at every
/// line.
const SAME_LAW: f64 = 1e-6;

/// What `--frf` assumes of the passive compliance, in the report.
pub const ASSUMPTION: &str = "the probe's FRF (a force on the holder to the probe on the holder, per commanded N) taken as the cutting edge's compliance: the tool's shank beyond the holder is left out";
/// The controlled compliance measured with the loop closed.
pub const MEASURED: &str = "measured with the loop closed (commission --closed-loop)";
/// The configuration's law on the commissioned plant.
pub const PREDICTED: &str = "the configuration's law closed around the commissioned plant (the fit with its tool mode: a prediction)";

/// Why lobes from a report could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum FrfLobesError {
    /// The report could not be read.
    #[error("--frf {path}: {message}")]
    Read {
        /// The report.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The report and the configuration do not belong together.
    #[error("--frf {path}: {message}")]
    Mismatch {
        /// The report.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A model of the measured tool could not be evaluated.
    #[error("--frf, axis {axis}: {source}")]
    Model {
        /// Axis name.
        axis: &'static str,
        /// Why.
        source: ModelError,
    },
}

/// Reads a commissioning report.
pub fn read(path: &Path) -> Result<Report, FrfLobesError> {
    let read_err = |message: String| FrfLobesError::Read {
        path: path.to_path_buf(),
        message,
    };
    let text = crate::record_csv::read_bounded(path).map_err(|e| read_err(e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| read_err(format!("not a commission report.json: {e}")))
}

/// One axis's measured compliances, ready for the lobes.
pub struct FrfCompliances {
    /// The passive tool's.
    pub passive: MeasuredCompliance,
    /// The controlled tool's.
    pub controlled: MeasuredCompliance,
    /// [`MEASURED`] or [`PREDICTED`].
    pub controlled_from: &'static str,
}

/// The lines of `values` at least [`MIN_COHERENCE`] coherent: frequencies and values.
fn coherent(
    f_hz: &[f64],
    values: &[Complex<f64>],
    coherence: &[f64],
) -> (Vec<f64>, Vec<Complex<f64>>) {
    (0..f_hz.len())
        .filter(|&j| coherence.get(j).is_some_and(|c| *c >= MIN_COHERENCE))
        .map(|j| (f_hz[j], values[j]))
        .unzip()
}

/// The compliances of `axis` (named `name`, designed as `d`) from its report `r`, the lines
/// at `tick_s`.
fn axis_compliances(
    path: &Path,
    name: &'static str,
    r: &ReportAxis,
    d: &AxisDesign,
    tick_s: f64,
) -> Result<FrfCompliances, FrfLobesError> {
    let model_err = |source| FrfLobesError::Model { axis: name, source };
    let lines_err = || FrfLobesError::Mismatch {
        path: path.to_path_buf(),
        message: format!(
            "axis {name}: no usable lines (none at least {MIN_COHERENCE} coherent, in order)"
        ),
    };
    let structure = r.fit.structure();
    let controller = d.law().controller();
    let law = LawResponse::new(&controller, tick_s);
    let lp = ControlledLoop {
        controller: &controller,
        delay_s: r.fit.delay_s.value,
    };
    let point = CompliancePoint::Probe;
    let passive_model = EdgeCompliance::passive_at(&structure, tick_s, point).map_err(model_err)?;
    let controlled_model =
        EdgeCompliance::controlled_at(&structure, tick_s, &lp, point).map_err(model_err)?;
    let c = &r.compliance;
    let (f, g) = coherent(&c.frequency_hz, &c.values(), &c.coherence);
    let passive = MeasuredCompliance::new(passive_model, &f, &g).ok_or_else(lines_err)?;
    let measured = r.closed_loop.as_ref().filter(|cl| {
        let f = &cl.frequency_response.frequency_hz;
        let same = cl.law().iter().zip(f).all(|(k, &f)| {
            let ours = law.at(f);
            (ours - k).norm() <= SAME_LAW * k.norm().max(f64::MIN_POSITIVE)
        });
        same && cl.law_real_N_per_m.len() == f.len()
    });
    let (controlled_from, (f, g)) = match measured {
        Some(cl) => {
            let c = &cl.compliance;
            (
                MEASURED,
                coherent(&c.frequency_hz, &c.values(), &c.coherence),
            )
        }
        // The model over the open-loop lines' band: its ratio to itself is 1.
        None => {
            let f = &r.frequency_response.frequency_hz;
            let g: Vec<Complex<f64>> = f.iter().map(|&f| controlled_model.at(f)).collect();
            (PREDICTED, (f.clone(), g))
        }
    };
    let controlled = MeasuredCompliance::new(controlled_model, &f, &g).ok_or_else(lines_err)?;
    Ok(FrfCompliances {
        passive,
        controlled,
        controlled_from,
    })
}

/// The lobes of `config`'s axes (designed as `design`) from the report `report` read from
/// `path`, on `opts`' speeds and overlap, with the compliances they come from.
pub fn frf_lobes(
    config: &Config,
    design: &Design,
    report: &Report,
    path: &Path,
    opts: &LobeOptions,
) -> Result<Vec<(AxisLobes, FrfCompliances)>, FrfLobesError> {
    let rate_hz = config.controller.loop_rate_hz;
    let mismatch = |message: String| FrfLobesError::Mismatch {
        path: path.to_path_buf(),
        message,
    };
    if (report.loop_rate_hz - rate_hz).abs() > 1e-9 * rate_hz {
        return Err(mismatch(format!(
            "measured at {} Hz, the configuration's loop runs at {rate_hz} Hz: commission it at its rate",
            report.loop_rate_hz
        )));
    }
    let speeds = opts.speeds();
    let [(rn, r), (tn, t)] = config.axes.iter();
    [(rn, r), (tn, t)]
        .into_iter()
        .zip(&design.axes)
        .map(|((name, axis), d): ((&'static str, &AxisConfig), _)| {
            let entry = report.axes.iter().find(|a| a.axis == name).ok_or_else(|| {
                mismatch(format!(
                    "axis {name} was not commissioned (commission --axis both)"
                ))
            })?;
            let g = axis_compliances(path, name, entry, d, 1.0 / rate_hz)?;
            let cut = cut_dynamics(config, axis, d, opts.overlap);
            let passive = LobeCurve::of(|f| g.passive.at(f), &cut, g.passive.band_hz());
            let controlled = LobeCurve::of(|f| g.controlled.at(f), &cut, g.controlled.band_hz());
            let mut lobes = lobes_of(
                config,
                name,
                axis,
                cut.overlap,
                [&passive, &controlled],
                g.controlled.model().loop_spectral_radius().unwrap_or(0.0),
                &speeds,
            );
            lobes.controlled_from = Some(g.controlled_from);
            Ok((lobes, g))
        })
        .collect()
}
