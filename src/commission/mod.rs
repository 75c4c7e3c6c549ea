//! Commissioning on the machine (`lathe-avc commission`): through the same HAL backends and the
//! same control loop and supervisor as `run`, it arms the amplifiers, records the probe with
//! zero force (the noise floor), plays a designed excitation open loop (the force limit, the
//! stroke guard and every supervisor check still act), disarms, and from the record estimates
//! per axis the frequency response, fits m, k, b and the sample-to-actuation delay with their
//! confidence intervals, and the probe noise floor; from a passive record (a cut with the
//! controller off) it fits the disturbance model. `output` writes the configuration fragment,
//! the report and the figures.
//!
//! The simulated backend runs faster than real time (simulated time, as `simulate`); SocketCAN
//! runs in real time on a SCHED_FIFO thread, and only with the spindle stopped.

pub mod excitation;
pub mod fit;
pub mod frf;
pub mod noise;
pub mod output;

use crate::config::{Augmentation, HalBackend, LoadedConfig};
use crate::design::design;
use crate::identify::disturbance::{DisturbanceFit, FitOptions, ToolCompliance, fit_disturbance};
use crate::plant::{Spindle, sim_plant_spec_for};
use crate::realtime::daemon::{RunOptions, build_hal, period_ns, supervisor_for};
use excitation::{AxisLimits, ExcitationPlan};
use fit::PlantFit;
use frf::Frf;
use lathe_control::Controller;
use lathe_control::log_ring::spawn_logger;
use lathe_control::{
    ControlLoop, ControllerState, CycleRecord, Excitation, LoopShared, LoopStats, TelemetrySink,
};
use lathe_hal::{AXES, Axis, Hal};
use noise::NoiseEstimate;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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
    /// Faults the simulated backend injects (`--sim-fault`: rehearsing the abort path).
    pub sim_faults: Vec<lathe_hal::sim::ScheduledFault>,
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
    Design(#[from] crate::design::DesignError),
    /// The controller could not be built.
    #[error(transparent)]
    Control(#[from] lathe_control::ControlError),
    /// The plant or the backend could not be built.
    #[error(transparent)]
    Daemon(#[from] crate::realtime::DaemonError),
    /// The simulated plant could not be built.
    #[error(transparent)]
    Plant(#[from] crate::plant::PlantError),
    /// The backend failed.
    #[error("HAL {stage}: {source}")]
    Hal {
        /// What was being done.
        stage: &'static str,
        /// The error.
        source: lathe_hal::HalError,
    },
    /// The supervisor stopped the run.
    #[error(
        "the supervisor latched a fault at cycle {cycle} ({reason}): the excitation stopped with zero force; the partial record is kept in the report"
    )]
    Aborted {
        /// Cycle of the fault.
        cycle: u64,
        /// Its reason.
        reason: String,
        /// What was recorded up to then.
        partial: Box<Record>,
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
    Record(#[from] crate::disturbance_table::DisturbanceFitError),
    /// A thread could not be started.
    #[error("{0}")]
    Thread(String),
}

/// The probe readings and the forces commanded, one per cycle.
#[derive(Debug, Clone, Default)]
pub struct Record {
    /// Probe reading per axis, m (NaN when none was usable).
    pub y: [Vec<f64>; AXES],
    /// Force commanded (after the limit and the guard) per axis, N.
    pub u: [Vec<f64>; AXES],
    /// The controller state per cycle.
    pub faulted_at: Option<u64>,
}

/// A telemetry sink that records into vectors reserved before the loop (no allocation until
/// they are full, then it stops recording).
struct Recorder {
    record: Record,
    capacity: usize,
}

impl Recorder {
    fn new(capacity: usize) -> Self {
        let v = || Vec::with_capacity(capacity);
        Self {
            record: Record {
                y: [v(), v()],
                u: [v(), v()],
                faulted_at: None,
            },
            capacity,
        }
    }
}

impl TelemetrySink for Recorder {
    fn push(&mut self, r: &CycleRecord<'_>) {
        if r.state == ControllerState::Faulted && self.record.faulted_at.is_none() {
            self.record.faulted_at = Some(r.cycle);
        }
        if self.record.y[0].len() >= self.capacity {
            return;
        }
        for i in 0..AXES {
            self.record.y[i].push(r.outputs[i].measured_m);
            self.record.u[i].push(if r.command.enable {
                r.command.force_n[i]
            } else {
                0.0
            });
        }
    }
}

/// One axis's results.
#[derive(Debug, Clone)]
pub struct AxisCommissioning {
    /// The axis.
    pub axis: Axis,
    /// The model the configuration had (the fit's start).
    pub configured: lathe_design::model::ToolActuator,
    /// The measured response.
    pub frf: Frf,
    /// The fitted tool and delay.
    pub fit: PlantFit,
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
    pub plan: ExcitationPlan,
    /// Per axis commissioned.
    pub axes: Vec<AxisCommissioning>,
    /// Time the machine was busy (quiet record and excitation), s of machine time.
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
    if config.hal.backend == HalBackend::Socketcan && !options.spindle_stopped {
        return Err(CommissionError::SpindleRunning);
    }
    let rate_hz = config.controller.loop_rate_hz;
    let [(_, radial), (_, tangential)] = config.axes.iter();
    let limits = |a: &crate::config::AxisConfig| AxisLimits {
        mass_kg: a.tool.mass_kg,
        stiffness_n_per_m: a.tool.stiffness_n_per_m,
        damping_n_s_per_m: a.tool.damping_n_s_per_m,
        force_limit_n: a.actuator.force_limit_n,
        stroke_limit_m: a.actuator.stroke_limit_m(),
    };
    let axes = [
        options.axes[0].then(|| ("radial", limits(radial))),
        options.axes[1].then(|| ("tangential", limits(tangential))),
    ];
    let period_guess = excitation::period_for(rate_hz) as f64 / rate_hz;
    let periods = options.duration_s.map_or(DEFAULT_PERIODS, |d| {
        ((d / period_guess).round() as usize).max(1)
    });
    let plan = excitation::plan(rate_hz, axes, options.amplitude_n, options.quiet_s, periods)?;
    // The configuration's controller (its estimator runs; the law's output is used only
    // where the demand says), for the excitation and the passive record alike.
    let controller = design(config)?.controller()?;
    let Recorded { record, stats } = run_excitation(
        loaded,
        controller.clone(),
        &plan,
        &options.sim_faults,
        progress,
    )?;
    if let Some((cycle, fault)) = stats.faults.first() {
        return Err(CommissionError::Aborted {
            cycle: *cycle,
            reason: fault.to_string(),
            partial: Box::new(record),
        });
    }
    let passive_records = passive(loaded, controller, options)?;
    let passive_s = passive_records
        .as_ref()
        .map_or(0.0, |p| p.y[0].len() as f64 / p.rate_hz);
    let tick_s = 1.0 / rate_hz;
    let mut results = Vec::new();
    for (i, axis) in Axis::ALL.iter().enumerate() {
        if !options.axes[i] {
            continue;
        }
        let cfg = if i == 0 { radial } else { tangential };
        let configured = crate::model_config::tool_actuator(&cfg.tool);
        let y = &record.y[i];
        let quiet: Vec<f64> = y[..plan.quiet_cycles]
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        let noise = noise::estimate_noise(
            &quiet,
            rate_hz,
            configured.natural_frequency_hz(),
            cfg.probe.resolution_m,
            cfg.probe.relative_noise,
        )
        .map_err(|source| CommissionError::Spectrum {
            axis: axis.name(),
            what: "the quiet record",
            source,
        })?;
        let y_clean: Vec<f64> = y
            .iter()
            .map(|v| if v.is_finite() { *v } else { 0.0 })
            .collect();
        let frf = frf::estimate(
            &y_clean,
            &record.u[i],
            plan.measured_start(),
            plan.period,
            plan.measured_periods,
            &plan.lines[i],
            rate_hz,
        );
        let fit =
            fit::fit_plant(&frf, tick_s, &configured).map_err(|source| CommissionError::Fit {
                axis: axis.name(),
                source,
            })?;
        let disturbance = match &passive_records {
            Some(p) => {
                let cutting = cfg
                    .force_model()
                    .filter(|_| config.controller.augmentation == Augmentation::Coupled)
                    .and_then(|fm| crate::model_config::force_model(fm, rate_hz).ok())
                    .and_then(|f| f.static_stiffness_n_per_m())
                    .unwrap_or(0.0);
                let tool = ToolCompliance {
                    mass_kg: fit.mass_kg.value,
                    stiffness_n_per_m: fit.stiffness_N_per_m.value + cutting,
                    damping_n_s_per_m: fit.damping_N_s_per_m.value,
                };
                Some(
                    fit_disturbance(&p.y[i], p.rate_hz, &tool, &FitOptions::default()).map_err(
                        |source| CommissionError::Spectrum {
                            axis: axis.name(),
                            what: "the passive record",
                            source,
                        },
                    )?,
                )
            }
            None => None,
        };
        results.push(AxisCommissioning {
            axis: *axis,
            configured,
            frf,
            fit,
            noise,
            disturbance,
        });
    }
    Ok(Commissioning {
        backend: match config.hal.backend {
            HalBackend::Sim => "sim",
            HalBackend::Socketcan => "socketcan",
        },
        machine_time_s: plan.cycles() as f64 / rate_hz,
        plan,
        axes: results,
        passive_s,
        record,
    })
}

/// The backend with the spindle stopped: the simulated lathe out of the cut, or the bus.
fn stopped_hal(
    loaded: &LoadedConfig,
    sim_faults: &[lathe_hal::sim::ScheduledFault],
) -> Result<Box<dyn Hal + Send>, CommissionError> {
    let config = &loaded.config;
    Ok(match config.hal.backend {
        HalBackend::Sim => {
            let spec = sim_plant_spec_for(config, config.sim.seed, Spindle::Stopped)?;
            Box::new(lathe_hal::sim::SimHal::new(spec, sim_faults.to_vec()))
        }
        HalBackend::Socketcan => build_hal(loaded, &RunOptions::default())?,
    })
}

/// A control loop recording into a [`Recorder`], with its logger thread.
struct RecordingLoop {
    control: ControlLoop<Box<dyn Hal + Send>, Recorder>,
    /// Cycles to run (the recorder's capacity).
    cycles: u64,
    shared: Arc<LoopShared>,
    log_stop: Arc<AtomicBool>,
    log_thread: std::thread::JoinHandle<()>,
}

/// What a recording run gives back.
struct Recorded {
    record: Record,
    stats: LoopStats,
}

impl RecordingLoop {
    /// A loop over `hal` (configured and activated here) with `controller` and the
    /// configuration's supervisor, recording `cycles` cycles.
    fn start(
        loaded: &LoadedConfig,
        controller: Controller,
        mut hal: Box<dyn Hal + Send>,
        cycles: usize,
    ) -> Result<Self, CommissionError> {
        let config = &loaded.config;
        hal.configure().map_err(|source| CommissionError::Hal {
            stage: "configure",
            source,
        })?;
        hal.activate().map_err(|source| CommissionError::Hal {
            stage: "activate",
            source,
        })?;
        let log_stop = Arc::new(AtomicBool::new(false));
        let (log, log_thread) = spawn_logger(1024, Arc::clone(&log_stop))
            .map_err(|e| CommissionError::Thread(format!("starting the logger thread: {e}")))?;
        let shared = Arc::new(LoopShared::default());
        let control = ControlLoop::new(
            hal,
            controller,
            supervisor_for(config),
            Recorder::new(cycles),
            log,
            Arc::clone(&shared),
            period_ns(config),
            64,
        );
        Ok(Self {
            control,
            cycles: cycles as u64,
            shared,
            log_stop,
            log_thread,
        })
    }

    /// Runs `total` cycles in simulated time (the simulated backend), stopping at a fault.
    fn run_simulated(mut self, period_ns: u64, progress: &mut dyn FnMut(u64, u64)) -> Recorded {
        let total = self.cycles;
        for k in 0..total {
            self.control.cycle(k.saturating_mul(period_ns), 0);
            if k % 4096 == 0 {
                progress(k, total);
            }
            if self.control.state() == ControllerState::Faulted {
                break;
            }
        }
        progress(total, total);
        let ((mut hal, sink), stats) = self.control.stop_with_sink();
        let _ = hal.deactivate();
        Self::stop_logger(self.log_stop, self.log_thread);
        Recorded {
            record: sink.record,
            stats,
        }
    }

    fn stop_logger(stop: Arc<AtomicBool>, thread: std::thread::JoinHandle<()>) {
        stop.store(true, Ordering::Release);
        let _ = thread.join();
    }
}

/// Plays the excitation and records; a latched fault ends it early.
fn run_excitation(
    loaded: &LoadedConfig,
    controller: Controller,
    plan: &ExcitationPlan,
    sim_faults: &[lathe_hal::sim::ScheduledFault],
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Recorded, CommissionError> {
    let hal = stopped_hal(loaded, sim_faults)?;
    let mut recording = RecordingLoop::start(loaded, controller, hal, plan.cycles())?;
    recording
        .control
        .set_excitation(Excitation::new(plan.samples.clone()));
    if loaded.config.hal.backend == HalBackend::Sim {
        Ok(recording.run_simulated(period_ns(&loaded.config), progress))
    } else {
        realtime_run(loaded, recording, progress)
    }
}

/// Runs the loop in real time on a SCHED_FIFO thread, as the daemon does, until the recorder
/// is full (or a fault); progress from here.
fn realtime_run(
    loaded: &LoadedConfig,
    recording: RecordingLoop,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Recorded, CommissionError> {
    let rt = loaded.config.realtime.clone();
    let RecordingLoop {
        control,
        cycles: total,
        shared,
        log_stop,
        log_thread,
    } = recording;
    let thread = std::thread::Builder::new()
        .name("lathe-avc-rt".into())
        .stack_size(8 << 20)
        .spawn(move || {
            let status =
                lathe_control::sched::setup_current_thread(rt.priority, rt.cpu, rt.lock_memory);
            for problem in &status.problems {
                tracing::warn!("commission: real-time: {problem}");
            }
            control.run_with_sink(Some(total))
        })
        .map_err(|e| CommissionError::Thread(format!("starting the control thread: {e}")))?;
    while !thread.is_finished() {
        progress(shared.cycles.load(Ordering::Acquire), total);
        if shared.fault_code.load(Ordering::Acquire) != 0 {
            shared.stop.store(true, Ordering::Release);
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    progress(total, total);
    let joined = thread.join();
    RecordingLoop::stop_logger(log_stop, log_thread);
    let ((mut hal, sink), stats) =
        joined.map_err(|_| CommissionError::Thread("the control thread panicked".into()))?;
    let _ = hal.deactivate();
    Ok(Recorded {
        record: sink.record,
        stats,
    })
}

/// A passive record: the probe per axis, m, at `rate_hz`.
struct PassiveRecord {
    y: [Vec<f64>; AXES],
    rate_hz: f64,
}

/// The passive record per axis, and its rate: recorded now (simulated backend: the cut with
/// the controller off) or read from a file.
fn passive(
    loaded: &LoadedConfig,
    controller: Controller,
    options: &CommissionOptions,
) -> Result<Option<PassiveRecord>, CommissionError> {
    let config = &loaded.config;
    match &options.passive {
        None => Ok(None),
        Some(Passive::Seconds(s)) => {
            if config.hal.backend != HalBackend::Sim {
                return Err(CommissionError::Passive(
                    "--passive-record SECONDS records a cut with the controller off, which needs the spindle running: on the machine run `lathe-avc run --passive` during a cut, record it with `lathe-avc monitor --csv FILE`, and give the FILE to --passive-record".into(),
                ));
            }
            let rate = config.controller.loop_rate_hz;
            let cycles = (s * rate).round() as u64;
            let spec =
                sim_plant_spec_for(config, config.sim.seed.wrapping_add(1), Spindle::Cutting)?;
            let hal = Box::new(lathe_hal::sim::SimHal::new(spec, Vec::new()));
            let mut recording = RecordingLoop::start(loaded, controller, hal, cycles as usize)?;
            recording.control.set_output_enabled(false);
            let recorded = recording.run_simulated(period_ns(config), &mut |_, _| {});
            let y = recorded.record.y.map(|v| {
                v.into_iter()
                    .map(|x| if x.is_finite() { x } else { 0.0 })
                    .collect()
            });
            Ok(Some(PassiveRecord { y, rate_hz: rate }))
        }
        Some(Passive::File(path)) => {
            use crate::disturbance_table::{DisturbanceFitError, read_record, record_from_text};
            // A monitor record holds both axes (read once); a simulate trace one, named
            // after its axis.
            let text = crate::record_csv::read_bounded(path).map_err(DisturbanceFitError::from)?;
            let radial = record_from_text(&text, path, None, "radial")?;
            let tangential = if radial.column == "measured_open_m" {
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().replace("radial", "tangential"))
                    .unwrap_or_default();
                read_record(&path.with_file_name(name), None, "tangential")?
            } else {
                record_from_text(&text, path, None, "tangential")?
            };
            Ok(Some(PassiveRecord {
                y: [radial.values, tangential.values],
                rate_hz: radial.rate_hz,
            }))
        }
    }
}
