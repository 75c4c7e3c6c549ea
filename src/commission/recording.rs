//! The recording runs of commissioning: the control loop (with the configuration's
//! supervisor) over the HAL, recording the probe and the commanded force of every cycle, in
//! simulated time on the simulated backend or in real time on a SCHED_FIFO thread.

use super::CommissionError;
use super::excitation::ExcitationPlan;
use crate::config::{HalBackend, LoadedConfig};
use crate::plant::{Spindle, sim_plant_spec_for};
use crate::realtime::daemon::{RunOptions, build_hal, period_ns, supervisor_for};
use lathe_control::Controller;
use lathe_control::log_ring::spawn_logger;
use lathe_control::{
    ControlLoop, ControllerState, CycleRecord, Excitation, LoopShared, LoopStats, TelemetrySink,
};
use lathe_hal::{AXES, Hal};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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
pub(super) struct Recorder {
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
pub(super) struct RecordingLoop {
    pub(super) control: ControlLoop<Box<dyn Hal + Send>, Recorder>,
    /// Cycles to run (the recorder's capacity).
    cycles: u64,
    shared: Arc<LoopShared>,
    log_stop: Arc<AtomicBool>,
    log_thread: std::thread::JoinHandle<()>,
}

/// What a recording run gives back.
pub(super) struct Recorded {
    pub(super) record: Record,
    pub(super) stats: LoopStats,
}

impl RecordingLoop {
    /// A loop over `hal` (configured and activated here) with `controller` and the
    /// configuration's supervisor, recording `cycles` cycles.
    pub(super) fn start(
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
    pub(super) fn run_simulated(
        mut self,
        period_ns: u64,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Recorded {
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
pub(super) fn run_excitation(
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
