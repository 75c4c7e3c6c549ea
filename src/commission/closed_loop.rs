//! `commission --closed-loop`: with the configuration's P-LQG law driving (the daemon's
//! control loop and supervisor, a design `run` would accept), the multisine is added to the
//! law's command (`recording::ExcitedHal`), and the probe's response to it gives the
//! controlled holder's compliance ([`super::compliance`]).
//!
//! Its excitation is the open-loop run's lines, scaled for the loop: at each line the
//! controlled tool may have [`MODEL_MARGIN`] times the design model's controlled compliance,
//! the stroke rule of the open-loop run holds, and the displacement's RMS stays within
//! [`RMS_OF_VIBRATION_LIMIT`] of the supervisor's vibration limit (which watches the law's
//! loop, and so this run).

use super::compliance::{Deconvolution, plant_in_loop};
use super::excitation::{self, AxisExcitation, Bound, ExcitationSignal};
use super::fit::PlantFit;
use super::frf::{self, Frf};
use super::{CommissionError, CommissionOptions, Record};
use crate::chatter::{LobeSource, compliances};
use crate::config::Config;
use crate::config_design::Design;
use lathe_design::chatter::{CompliancePoint, EdgeCompliance, LawResponse};
use lathe_hal::{AXES, Axis};
use nalgebra::Complex;

/// The controlled tool's compliance may be this many times the model's at any line.
pub const MODEL_MARGIN: f64 = 2.0;
/// The displacement's RMS at most, as a fraction of `supervisor.vibration_limit_m`.
pub const RMS_OF_VIBRATION_LIMIT: f64 = 0.5;

/// What the closed-loop run needs, made before anything moves.
pub(super) struct Setup {
    /// The excitation added to the law's command.
    pub(super) excitation: ExcitationSignal,
    /// Per axis, the law K(z).
    laws: [LawResponse; AXES],
    /// Per axis, the design model's controlled compliance at the probe.
    predicted: [EdgeCompliance; AXES],
}

/// One axis measured with the loop closed.
#[derive(Debug, Clone)]
pub struct ClosedLoopAxis {
    /// The probe's response to the excitation added to the command, M, m/N (H1, with its
    /// coherence).
    pub frf: Frf,
    /// The law K at the lines, N/m.
    pub law: Vec<Complex<f64>>,
    /// The holder's compliance with the loop closed, measured, m per commanded N.
    pub compliance: Vec<Complex<f64>>,
    /// The design model's prediction of it (eq. 25 and the lag of the configuration, its law
    /// and delay), m/N.
    pub predicted: Vec<Complex<f64>>,
}

/// The lines at least this coherent count in [`ClosedLoopAxis::agreement`].
pub const COHERENT: f64 = 0.9;

/// The measured against the predicted controlled compliance on the coherent lines.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Agreement {
    /// Lines with a coherence of at least [`COHERENT`].
    pub lines: usize,
    /// The median of |measured / predicted - 1| over them.
    pub median_error: f64,
    /// The largest.
    pub max_error: f64,
    /// Where the largest is, Hz.
    pub max_error_hz: f64,
}

impl ClosedLoopAxis {
    /// The measured compliance against `predicted` (m/N at each line: the model's, or any
    /// other) on the lines at least [`COHERENT`].
    pub fn agreement(&self, predicted: &[Complex<f64>]) -> Agreement {
        let mut errors: Vec<(f64, f64)> = (0..self.compliance.len())
            .filter(|&j| self.frf.coherence[j] >= COHERENT)
            .map(|j| {
                let e = (self.compliance[j] / predicted[j] - 1.0).norm();
                (e, self.frf.frequency_hz[j])
            })
            .collect();
        errors.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (max_error, max_error_hz) = errors.last().copied().unwrap_or((f64::NAN, f64::NAN));
        Agreement {
            lines: errors.len(),
            median_error: errors.get(errors.len() / 2).map_or(f64::NAN, |e| e.0),
            max_error,
            max_error_hz,
        }
    }
}

/// The closed-loop run's excitation and models for `config` designed as `design`, with the
/// open-loop run's axes and amplitude.
pub(super) fn setup(
    config: &Config,
    design: &Design,
    options: &CommissionOptions,
) -> Result<Setup, CommissionError> {
    let model_err = |axis: &'static str| move |source| CommissionError::Model { axis, source };
    let [(rn, r), (tn, t)] = config.axes.iter();
    let tick_s = 1.0 / config.controller.loop_rate_hz;
    let predicted_of = |name: &'static str, a, i: usize| {
        compliances(
            config,
            design,
            a,
            &design.axes[i],
            LobeSource::Model,
            CompliancePoint::Probe,
        )
        .map(|(_, controlled)| controlled)
        .map_err(model_err(name))
    };
    let predicted = [predicted_of(rn, r, 0)?, predicted_of(tn, t, 1)?];
    let laws = [0, 1].map(|i| LawResponse::new(&design.axes[i].law().controller(), tick_s));
    let limit = config.supervisor.vibration_limit_m;
    let rms_limit_m = if limit > 0.0 {
        RMS_OF_VIBRATION_LIMIT * limit
    } else {
        f64::INFINITY
    };
    let bounds: [Box<dyn Fn(f64) -> f64>; AXES] = [0, 1].map(|i| {
        let g = predicted[i].clone();
        Box::new(move |f: f64| MODEL_MARGIN * g.at(f).norm()) as Box<dyn Fn(f64) -> f64>
    });
    let open = super::excitation_axes(config, options);
    let axes: [Option<AxisExcitation<'_>>; AXES] = std::array::from_fn(|i| {
        open[i].map(|a| AxisExcitation {
            name: a.name,
            limits: a.limits,
            bound: Bound::Closed {
                compliance: bounds[i].as_ref(),
                rms_limit_m,
            },
        })
    });
    let excitation = excitation::build(
        config.controller.loop_rate_hz,
        axes,
        options.amplitude_n,
        options.quiet_s,
        super::measured_periods(config, options),
    )?;
    Ok(Setup {
        excitation,
        laws,
        predicted,
    })
}

/// Axis `axis`'s closed-loop results from the run's `record`, through the open-loop `fit`.
pub(super) fn closed_loop_axis(
    setup: &Setup,
    axis: Axis,
    record: &Record,
    fit: &PlantFit,
) -> Result<ClosedLoopAxis, CommissionError> {
    let i = axis.index();
    let excitation = &setup.excitation;
    let e: Vec<f64> = excitation.samples.iter().map(|s| s[i]).collect();
    let frf = frf::estimate(
        &super::finite_or_zero(&record.y[i]),
        &e,
        excitation.measured_start(),
        excitation.period,
        excitation.measured_periods,
        &excitation.lines[i],
        excitation.rate_hz,
    );
    let law: Vec<Complex<f64>> = frf
        .frequency_hz
        .iter()
        .map(|&f| setup.laws[i].at(f))
        .collect();
    let plant = plant_in_loop(&frf.h1, &law);
    let compliance = Deconvolution::new(fit, 1.0 / excitation.rate_hz, &frf.frequency_hz)
        .map_err(|source| CommissionError::Model {
            axis: axis.name(),
            source,
        })?
        .controlled(&plant, &law);
    let predicted = frf
        .frequency_hz
        .iter()
        .map(|&f| setup.predicted[i].at(f))
        .collect();
    Ok(ClosedLoopAxis {
        frf,
        law,
        compliance,
        predicted,
    })
}
