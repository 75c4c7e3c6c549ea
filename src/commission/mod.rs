//! Commissioning on the machine (`lathe-avc commission`): through the same HAL backends and the
//! same control loop and supervisor as `run`, it arms the amplifiers, records the probe with
//! zero force (the noise floor), plays a designed excitation open loop (the force limit, the
//! stroke guard and every supervisor check still act), disarms, and from the record estimates
//! per axis the frequency response, fits m, k, b, the sample-to-actuation delay, the
//! amplifier's lag and a tool mode with their confidence intervals ([`fit`]: and what a single
//! mode leaves unexplained), and the probe noise floor. With `--closed-loop` it then runs the
//! configuration's law with the excitation added to its command and measures the controlled
//! holder's compliance ([`closed_loop`]); from a passive record (a cut with the controller
//! off) it fits the disturbance model. `output` writes the configuration fragment, the report
//! and the figures; [`lobes`] draws the stability lobes from a report (`lobes --frf`).
//!
//! The simulated backend runs faster than real time (simulated time, as `simulate`); SocketCAN
//! runs in real time on a SCHED_FIFO thread, and only with the spindle stopped.

pub mod closed_loop;
mod figures;
pub mod lobes;
pub mod output;
mod passive;
mod recording;

// The numerics are the lathe-commission crate; the app's modules name them here.
pub use lathe_commission::{compliance, excitation, fit, frf, noise};

use crate::config::{AxisConfig, Config, LoadedConfig};
use crate::config_design::design;
use crate::identify::disturbance::{DisturbanceFit, FitOptions, ToolCompliance, fit_disturbance};
use crate::pipelines::disturbance_fit::cutting_stiffness_n_per_m;
use closed_loop::ClosedLoopAxis;
use compliance::Deconvolution;
use excitation::{AxisExcitation, AxisLimits, Bound, ExcitationSignal};
use fit::PlantFit;
use frf::Frf;
use lathe_hal::{AXES, Axis};
use nalgebra::Complex;
use noise::NoiseEstimate;
use passive::{PassiveRecord, passive};
pub use recording::Record;
use recording::{Recorded, run_closed_loop, run_excitation};
use std::path::PathBuf;

/// Quiet record before the excitation, s.
pub const DEFAULT_QUIET_S: f64 = 2.0;
/// Periods measured by default.
pub const DEFAULT_PERIODS: usize = 8;

/// Where a passive record comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Passive {
    /// Record this many seconds of cutting with the controller off (the simulated backend).
    Seconds(f64),
    /// A record made earlier: a `monitor --csv` of a cut with `run --passive`, or a `simulate`
    /// trace (`traces-<axis>.csv`: give the radial one, the tangential is found beside it).
    File(PathBuf),
}

/// What to commission and how.
#[derive(Debug, Clone)]
pub struct CommissionOptions {
    /// Which axes (radial, tangential).
    pub axes: [bool; AXES],
    /// Peak excitation force, N (default a quarter of the force limit).
    pub amplitude_n: Option<f64>,
    /// Measured excitation time, s (default 8 periods).
    pub duration_s: Option<f64>,
    /// The operator confirms the spindle is stopped and the tool out of the cut.
    pub spindle_stopped: bool,
    /// A passive record for the disturbance model.
    pub passive: Option<Passive>,
    /// Quiet record, s.
    pub quiet_s: f64,
    /// Faults the simulated backend injects (`--sim-fault`: rehearsing the abort path), their
    /// cycles counted over the whole commissioning (the closed-loop run's after the open-loop
    /// run's).
    pub sim_faults: Vec<lathe_hal::sim::ScheduledFault>,
    /// After the open-loop run, run the law with the excitation added to its command and
    /// measure the controlled compliance (`--closed-loop`).
    pub closed_loop: bool,
}

impl Default for CommissionOptions {
    fn default() -> Self {
        Self {
            axes: [true; AXES],
            amplitude_n: None,
            duration_s: None,
            spindle_stopped: false,
            passive: None,
            quiet_s: DEFAULT_QUIET_S,
            sim_faults: Vec::new(),
            closed_loop: false,
        }
    }
}

/// Why commissioning failed.
#[derive(Debug, thiserror::Error)]
pub enum CommissionError {
    /// The backend may not excite the tool now.
    #[error(
        "commissioning excites the tool: on the SocketCAN backend it runs only with the spindle stopped and the tool out of the cut; confirm with --spindle-stopped"
    )]
    SpindleRunning,
    /// A passive record cannot be made here.
    #[error("{0}")]
    Passive(String),
    /// The excitation would not be safe.
    #[error(transparent)]
    Excitation(#[from] excitation::ExcitationError),
    /// The design for the estimator failed.
    #[error(transparent)]
    Design(#[from] crate::config_design::DesignError),
    /// The controller could not be built.
    #[error(transparent)]
    Control(#[from] lathe_control::ControlError),
    /// The plant or the backend could not be built.
    #[error(transparent)]
    Daemon(#[from] crate::realtime::DaemonError),
    /// The backend could not be built.
    #[error(transparent)]
    Backend(#[from] crate::config::backend::BackendError),
    /// The simulated plant could not be built.
    #[error(transparent)]
    Plant(#[from] crate::plant::PlantError),
    /// The backend failed.
    #[error("HAL {stage}: {source}")]
    Hal {
        /// What was being done.
        stage: &'static str,
        /// The error.
        source: lathe_hal::SetupError,
    },
    /// The supervisor stopped the run.
    #[error(
        "the supervisor latched a fault at cycle {cycle} of the {run} run ({reason}): the excitation stopped with zero force; the partial record is kept in the report"
    )]
    Aborted {
        /// "open-loop" or "closed-loop".
        run: &'static str,
        /// Cycle of the fault.
        cycle: u64,
        /// Its reason.
        reason: String,
        /// What was recorded up to then.
        partial: Box<Record>,
    },
    /// A model of the measured tool could not be evaluated.
    #[error("axis {axis}: {source}")]
    Model {
        /// Axis name.
        axis: &'static str,
        /// Why.
        source: lathe_design::model::ModelError,
    },
    /// A fit failed.
    #[error("axis {axis}: {source}")]
    Fit {
        /// Axis name.
        axis: &'static str,
        /// Why.
        source: fit::FitError,
    },
    /// A spectrum could not be estimated.
    #[error("axis {axis}: {what}: {source}")]
    Spectrum {
        /// Axis name.
        axis: &'static str,
        /// Which record.
        what: &'static str,
        /// Why.
        source: crate::spectrum::SpectrumError,
    },
    /// The passive record file could not be read.
    #[error(transparent)]
    Record(#[from] crate::pipelines::disturbance_fit::DisturbanceFitError),
    /// A thread could not be started.
    #[error("{0}")]
    Thread(String),
}

/// One axis's results.
#[derive(Debug, Clone)]
pub struct AxisCommissioning {
    /// The axis.
    pub axis: Axis,
    /// The model the configuration had (the fit's start): eq. 25 and the lag.
    pub configured: lathe_design::model::Structure,
    /// The measured response.
    pub frf: Frf,
    /// The fitted tool, delay, lag and tool mode.
    pub fit: PlantFit,
    /// The holder's passive compliance at the lines (a force on the holder to the probe, per
    /// commanded N: [`compliance`]), m/N.
    pub compliance: Vec<Complex<f64>>,
    /// With `--closed-loop`: the controlled compliance measured.
    pub closed_loop: Option<ClosedLoopAxis>,
    /// The probe's noise floor.
    pub noise: NoiseEstimate,
    /// The disturbance modes of a passive record, when one was given.
    pub disturbance: Option<DisturbanceFit>,
}

/// The results of a commissioning run.
#[derive(Debug, Clone)]
pub struct Commissioning {
    /// The backend it ran on.
    pub backend: &'static str,
    /// The excitation played.
    pub excitation: ExcitationSignal,
    /// The excitation added to the law's command (`--closed-loop`), and the cycles on which the
    /// force limit or the stroke guard cut the sum.
    pub closed_loop: Option<(ExcitationSignal, u64)>,
    /// Per axis commissioned.
    pub axes: Vec<AxisCommissioning>,
    /// Time the machine was busy (quiet records and excitations), s of machine time.
    pub machine_time_s: f64,
    /// The passive record's length, s (0 without).
    pub passive_s: f64,
    /// The record.
    pub record: Record,
}

impl Commissioning {
    /// The delay both axes measured, weighted by their precision: (value, 95 % half-width), s.
    pub fn delay_s(&self) -> (f64, f64) {
        let (mut num, mut den) = (0.0, 0.0);
        for a in &self.axes {
            let d = a.fit.delay_s;
            let w = if d.ci95 > 0.0 {
                1.0 / (d.ci95 * d.ci95)
            } else {
                1.0
            };
            num += w * d.value;
            den += w;
        }
        let value = num / den.max(f64::MIN_POSITIVE);
        (value, 1.0 / den.max(f64::MIN_POSITIVE).sqrt())
    }
}

/// Commissions `loaded`'s machine. `progress(done, total)` counts cycles.
pub fn commission(
    loaded: &LoadedConfig,
    options: &CommissionOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Commissioning, CommissionError> {
    let config = &loaded.config;
    if !crate::config::backend::of(config).simulated() && !options.spindle_stopped {
        return Err(CommissionError::SpindleRunning);
    }
    let rate_hz = config.controller.loop_rate_hz;
    let excitation = excitation::build(
        rate_hz,
        excitation_axes(config, options),
        options.amplitude_n,
        options.quiet_s,
        measured_periods(config, options),
    )?;
    // The configuration's controller (its estimator runs; the law's output is used only
    // where the demand says), for the excitation and the passive record alike.
    let designed = design(config)?;
    let controller = designed.controller()?;
    // Everything the closed-loop run needs, checked before anything moves: a design `run`
    // would refuse is refused here too.
    let closed = if options.closed_loop {
        crate::config_design::Robustness::assess(&designed, config)?.require_stable()?;
        Some(closed_loop::setup(config, &designed, options)?)
    } else {
        None
    };
    let Recorded { record, stats } = run_excitation(
        loaded,
        controller.clone(),
        &excitation,
        &options.sim_faults,
        progress,
    )?;
    abort_on_fault("open-loop", &stats, &record)?;
    let closed_record = closed
        .as_ref()
        .map(|setup| {
            closed_run(
                loaded,
                setup,
                controller.clone(),
                excitation.cycles(),
                options,
                progress,
            )
        })
        .transpose()?;
    let passive_record = passive(loaded, controller, options)?;
    let runs = Runs {
        excitation: &excitation,
        record: &record,
        closed: closed.as_ref().zip(closed_record.as_ref().map(|(r, _)| r)),
        passive: passive_record.as_ref(),
    };
    let axes = (0..AXES)
        .filter(|&i| options.axes[i])
        .map(|i| commission_axis(config, i, &runs))
        .collect::<Result<Vec<_>, _>>()?;
    let closed_loop = closed
        .zip(closed_record)
        .map(|(s, (_, limited))| (s.excitation, limited));
    let closed_cycles = closed_loop.as_ref().map_or(0, |(p, _)| p.cycles());
    Ok(Commissioning {
        backend: crate::config::backend::of(config).name(),
        machine_time_s: (excitation.cycles() + closed_cycles) as f64 / rate_hz,
        passive_s: passive_record
            .as_ref()
            .map_or(0.0, |p| p.y[0].len() as f64 / p.rate_hz),
        excitation,
        closed_loop,
        axes,
        record,
    })
}

/// The closed-loop run of `setup` after the open-loop run's `offset` cycles: its record and
/// the cycles on which the limits cut the sum.
fn closed_run(
    loaded: &LoadedConfig,
    setup: &closed_loop::Setup,
    controller: lathe_control::Controller,
    offset: usize,
    options: &CommissionOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(Record, u64), CommissionError> {
    let (recorded, limited) = run_closed_loop(
        loaded,
        controller,
        &setup.excitation,
        &faults_from(&options.sim_faults, offset as u64),
        progress,
    )?;
    abort_on_fault("closed-loop", &recorded.stats, &recorded.record)?;
    Ok((recorded.record, limited))
}

/// `Err(Aborted)` when the `run` latched a fault (the record so far kept).
fn abort_on_fault(
    run: &'static str,
    stats: &lathe_control::LoopStats,
    record: &Record,
) -> Result<(), CommissionError> {
    match stats.faults.first() {
        Some((cycle, fault)) => Err(CommissionError::Aborted {
            run,
            cycle: *cycle,
            reason: fault.to_string(),
            partial: Box::new(record.clone()),
        }),
        None => Ok(()),
    }
}

/// The simulated faults that fall in a run starting at cycle `offset` of the commissioning
/// (`--sim-fault` counts the closed-loop run's cycles after the open-loop run's), counted
/// from that run's start.
fn faults_from(
    faults: &[lathe_hal::sim::ScheduledFault],
    offset: u64,
) -> Vec<lathe_hal::sim::ScheduledFault> {
    faults
        .iter()
        .filter(|f| f.until_cycle.is_none_or(|end| end > offset))
        .map(|f| lathe_hal::sim::ScheduledFault {
            from_cycle: f.from_cycle.saturating_sub(offset),
            until_cycle: f.until_cycle.map(|end| end - offset),
            ..*f
        })
        .collect()
}

/// The records an axis's results come from.
struct Runs<'a> {
    excitation: &'a ExcitationSignal,
    record: &'a Record,
    closed: Option<(&'a closed_loop::Setup, &'a Record)>,
    passive: Option<&'a PassiveRecord>,
}

/// The open-loop excitation's axes, as `options` selects them, each with its tool model and
/// limits.
fn excitation_axes(
    config: &Config,
    options: &CommissionOptions,
) -> [Option<AxisExcitation<'static>>; AXES] {
    let [(rn, radial), (tn, tangential)] = config.axes.iter();
    let axis = |name: &'static str, a: &AxisConfig| AxisExcitation {
        name,
        limits: AxisLimits {
            mass_kg: a.tool.mass_kg,
            stiffness_n_per_m: a.tool.stiffness_n_per_m,
            damping_n_s_per_m: a.tool.damping_n_s_per_m,
            force_limit_n: a.actuator.force_limit_n,
            stroke_limit_m: a.actuator.stroke_limit_m(),
        },
        bound: Bound::Open,
    };
    [
        options.axes[0].then(|| axis(rn, radial)),
        options.axes[1].then(|| axis(tn, tangential)),
    ]
}

/// [`DEFAULT_PERIODS`] periods, or as many as fill `options.duration_s`.
fn measured_periods(config: &Config, options: &CommissionOptions) -> usize {
    let rate_hz = config.controller.loop_rate_hz;
    let period_guess = excitation::period_for(rate_hz) as f64 / rate_hz;
    options.duration_s.map_or(DEFAULT_PERIODS, |d| {
        ((d / period_guess).round() as usize).max(1)
    })
}

/// `y` with every reading that was not usable (NaN) as zero.
fn finite_or_zero(y: &[f64]) -> Vec<f64> {
    y.iter()
        .map(|v| if v.is_finite() { *v } else { 0.0 })
        .collect()
}

/// One axis's results from the records: the noise floor of the quiet part, the frequency
/// response, the fitted plant and its compliance from the excitation, the controlled
/// compliance from the closed-loop run, the disturbance from the passive record.
fn commission_axis(
    config: &Config,
    i: usize,
    runs: &Runs<'_>,
) -> Result<AxisCommissioning, CommissionError> {
    let axis = Axis::ALL[i];
    let rate_hz = config.controller.loop_rate_hz;
    let [(_, radial), (_, tangential)] = config.axes.iter();
    let cfg = if i == 0 { radial } else { tangential };
    let configured = crate::model_config::design_structure(cfg);
    let (excitation, y) = (runs.excitation, &runs.record.y[i]);
    let quiet: Vec<f64> = y[..excitation.quiet_cycles]
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let noise = noise::estimate_noise(
        &quiet,
        rate_hz,
        configured.tool.natural_frequency_hz(),
        cfg.probe.resolution_m,
        cfg.probe.relative_noise,
    )
    .map_err(|source| CommissionError::Spectrum {
        axis: axis.name(),
        what: "the quiet record",
        source,
    })?;
    let frf = frf::estimate(
        &finite_or_zero(y),
        &runs.record.u[i],
        excitation.measured_start(),
        excitation.period,
        excitation.measured_periods,
        &excitation.lines[i],
        rate_hz,
    );
    let fit = fit::fit_plant(&frf, 1.0 / rate_hz, &configured).map_err(|source| {
        CommissionError::Fit {
            axis: axis.name(),
            source,
        }
    })?;
    let compliance = Deconvolution::new(&fit, 1.0 / rate_hz, &frf.frequency_hz)
        .map_err(|source| CommissionError::Model {
            axis: axis.name(),
            source,
        })?
        .passive(&frf.h1);
    let closed_loop = runs
        .closed
        .map(|(setup, record)| closed_loop::closed_loop_axis(setup, axis, record, &fit))
        .transpose()?;
    let disturbance = runs
        .passive
        .map(|p| passive_disturbance(config, cfg, axis, &fit, &p.y[i], p.rate_hz))
        .transpose()?;
    Ok(AxisCommissioning {
        axis,
        configured,
        frf,
        fit,
        compliance,
        closed_loop,
        noise,
        disturbance,
    })
}

/// The disturbance modes of one axis's passive record `y` (at `rate_hz`), seen through the
/// fitted tool (with the cutting stiffness where the design has it).
fn passive_disturbance(
    config: &Config,
    cfg: &AxisConfig,
    axis: Axis,
    fit: &PlantFit,
    y: &[f64],
    rate_hz: f64,
) -> Result<DisturbanceFit, CommissionError> {
    let tool = ToolCompliance {
        mass_kg: fit.mass_kg.value,
        stiffness_n_per_m: fit.stiffness_N_per_m.value + cutting_stiffness_n_per_m(config, cfg),
        damping_n_s_per_m: fit.damping_N_s_per_m.value,
    };
    fit_disturbance(y, rate_hz, &tool, &FitOptions::default()).map_err(|source| {
        CommissionError::Spectrum {
            axis: axis.name(),
            what: "the passive record",
            source,
        }
    })
}
