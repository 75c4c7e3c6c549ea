//! The recording runs of commissioning: the control loop (with the configuration's
//! supervisor) over the HAL, recording the probe and the commanded force of every cycle, in
//! simulated time on the simulated backend or in real time on a SCHED_FIFO thread.

use super::CommissionError;
use super::excitation::ExcitationSignal;
use crate::config::LoadedConfig;
use crate::config::backend::{self, BuildRequest};
use crate::realtime::daemon::{period_ns, supervisor_for};
use lathe_control::Controller;
use lathe_control::log_ring::spawn_logger;
use lathe_control::{
    ControlLoop, ControllerState, CycleRecord, Excitation, LoopShared, LoopStats, TelemetrySink,
};
use lathe_hal::{AXES, Hal};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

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
    let request = BuildRequest {
        seed: config.sim.seed,
        cutting: false,
        sim_faults,
        truth: &crate::plant::TruthPlants,
    };
    Ok(backend::of(config).build(config, &request)?)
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

/// Plays the excitation open loop (instead of the law) and records; a latched fault ends it
/// early.
pub(super) fn run_excitation(
    loaded: &LoadedConfig,
    controller: Controller,
    excitation: &ExcitationSignal,
    sim_faults: &[lathe_hal::sim::ScheduledFault],
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Recorded, CommissionError> {
    let hal = stopped_hal(loaded, sim_faults)?;
    let mut recording = RecordingLoop::start(loaded, controller, hal, excitation.cycles())?;
    recording
        .control
        .set_excitation(Excitation::new(excitation.samples.clone()));
    run(loaded, recording, progress)
}

/// Runs the law with the excitation added to its command ([`ExcitedHal`]) and records; a
/// latched fault ends it early. Returns the record and the cycles on which the force limit
/// or the stroke guard cut the sum.
pub(super) fn run_closed_loop(
    loaded: &LoadedConfig,
    controller: Controller,
    excitation: &ExcitationSignal,
    sim_faults: &[lathe_hal::sim::ScheduledFault],
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(Recorded, u64), CommissionError> {
    let limited = Arc::new(AtomicU64::new(0));
    let hal = Box::new(ExcitedHal::new(
        &loaded.config,
        stopped_hal(loaded, sim_faults)?,
        excitation.samples.clone(),
        Arc::clone(&limited),
    ));
    let recording = RecordingLoop::start(loaded, controller, hal, excitation.cycles())?;
    let recorded = run(loaded, recording, progress)?;
    Ok((recorded, limited.load(Ordering::Acquire)))
}

/// Runs a recording to its end: in simulated time on the simulated backend, in real time
/// otherwise.
fn run(
    loaded: &LoadedConfig,
    recording: RecordingLoop,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Recorded, CommissionError> {
    if backend::of(&loaded.config).simulated() {
        Ok(recording.run_simulated(period_ns(&loaded.config), progress))
    } else {
        realtime_run(loaded, recording, progress)
    }
}

/// A backend that adds an excitation to each command the loop writes while the amplifiers are
/// enabled (the closed-loop run: the law's command plus the multisine, sample k on the k-th
/// write), the sum within each axis's force limit and stroke guard (the law limits only its
/// own part); a disabled command (zero force: a fault, the stop) goes out unchanged. Allocates
/// nothing after it is built.
struct ExcitedHal {
    inner: Box<dyn Hal + Send>,
    samples: Vec<[f64; AXES]>,
    next: usize,
    force_limit_n: [f64; AXES],
    stroke_limit_m: [f64; AXES],
    /// The last usable reading per axis, m.
    position_m: [f64; AXES],
    /// Cycles on which the limits cut the sum.
    limited: Arc<AtomicU64>,
}

impl ExcitedHal {
    fn new(
        config: &crate::config::Config,
        inner: Box<dyn Hal + Send>,
        samples: Vec<[f64; AXES]>,
        limited: Arc<AtomicU64>,
    ) -> Self {
        let [(_, r), (_, t)] = config.axes.iter();
        Self {
            inner,
            samples,
            next: 0,
            force_limit_n: [r.actuator.force_limit_n, t.actuator.force_limit_n],
            stroke_limit_m: [r.actuator.stroke_limit_m(), t.actuator.stroke_limit_m()],
            position_m: [0.0; AXES],
            limited,
        }
    }

    /// The sum on axis `i` within the limits (as the law limits its own command).
    fn limit(&self, i: usize, force_n: f64) -> f64 {
        let f = if force_n.is_finite() { force_n } else { 0.0 };
        let f = f.clamp(-self.force_limit_n[i], self.force_limit_n[i]);
        let x = self.position_m[i];
        let pushing_out =
            (x >= self.stroke_limit_m[i] && f > 0.0) || (x <= -self.stroke_limit_m[i] && f < 0.0);
        if pushing_out { 0.0 } else { f }
    }
}

impl Hal for ExcitedHal {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn configure(&mut self) -> Result<(), lathe_hal::SetupError> {
        self.inner.configure()
    }
    fn activate(&mut self) -> Result<(), lathe_hal::SetupError> {
        self.inner.activate()
    }
    fn read(&mut self, out: &mut lathe_hal::Reading) -> Result<(), lathe_hal::RtError> {
        let result = self.inner.read(out);
        for (p, a) in self.position_m.iter_mut().zip(&out.axes) {
            if a.fresh && a.displacement_m.is_finite() {
                *p = a.displacement_m;
            }
        }
        result
    }
    fn write(&mut self, command: &lathe_hal::Command) -> Result<(), lathe_hal::RtError> {
        let e = self.samples.get(self.next).copied().unwrap_or([0.0; AXES]);
        self.next += 1;
        if !command.enable {
            return self.inner.write(command);
        }
        let mut out = *command;
        for (i, f) in out.force_n.iter_mut().enumerate() {
            let wanted = command.force_n[i] + e[i];
            *f = self.limit(i, wanted);
            if *f != wanted {
                self.limited.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.inner.write(&out)
    }
    fn safe_stop(&mut self) -> Result<(), lathe_hal::RtError> {
        self.inner.safe_stop()
    }
    fn deactivate(&mut self) -> Result<(), lathe_hal::SetupError> {
        self.inner.deactivate()
    }
    fn device_paced(&self) -> bool {
        self.inner.device_paced()
    }
    fn sample_to_command_ns(&self) -> Option<u64> {
        self.inner.sample_to_command_ns()
    }
    fn backend_stats(&self) -> Option<lathe_hal::BackendStats> {
        self.inner.backend_stats()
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

#[cfg(test)]
mod tests {
    use super::*;
    use lathe_hal::{Command, Reading, RtError, SetupError};
    use std::sync::Mutex;

    /// A backend that keeps every command written and reads a fixed position.
    struct Spy {
        written: Arc<Mutex<Vec<Command>>>,
        position_m: f64,
    }

    impl Hal for Spy {
        fn name(&self) -> &'static str {
            "spy"
        }
        fn configure(&mut self) -> Result<(), SetupError> {
            Ok(())
        }
        fn activate(&mut self) -> Result<(), SetupError> {
            Ok(())
        }
        fn read(&mut self, out: &mut Reading) -> Result<(), RtError> {
            for a in &mut out.axes {
                a.displacement_m = self.position_m;
                a.fresh = true;
            }
            Ok(())
        }
        fn write(&mut self, command: &Command) -> Result<(), RtError> {
            if let Ok(mut w) = self.written.lock() {
                w.push(*command);
            }
            Ok(())
        }
        fn safe_stop(&mut self) -> Result<(), RtError> {
            Ok(())
        }
        fn deactivate(&mut self) -> Result<(), SetupError> {
            Ok(())
        }
    }

    #[test]
    fn the_excitation_is_added_while_enabled_within_the_limits_and_never_when_disabled() {
        let config = crate::config::embedded_default()
            .unwrap_or_else(|e| panic!("{e}"))
            .config;
        let limit = config.axes.radial.actuator.force_limit_n;
        let stroke = config.axes.radial.actuator.stroke_limit_m();
        let written = Arc::new(Mutex::new(Vec::new()));
        let spy = Spy {
            written: Arc::clone(&written),
            position_m: 0.0,
        };
        let limited = Arc::new(AtomicU64::new(0));
        let samples = vec![[5.0, -2.0], [limit, 0.0], [7.0, 7.0], [1.0, 1.0]];
        let mut hal = ExcitedHal::new(&config, Box::new(spy), samples, Arc::clone(&limited));
        let mut reading = Reading::default();
        let law = |f: [f64; AXES]| Command {
            force_n: f,
            enable: true,
        };
        let mut cycle = |hal: &mut ExcitedHal, c: Command| {
            let _ = hal.read(&mut reading);
            let _ = hal.write(&c);
        };
        cycle(&mut hal, law([1.0, 1.0]));
        cycle(&mut hal, law([10.0, 0.0]));
        cycle(&mut hal, Command::ZERO);
        // At the end stop nothing that pushes further out.
        hal.position_m = [stroke, 0.0];
        let _ = hal.write(&law([0.0, 0.0]));
        let w = written.lock().map(|w| w.clone()).unwrap_or_default();
        assert_eq!(w[0].force_n, [6.0, -1.0]);
        assert_eq!(
            w[1].force_n,
            [limit, 0.0],
            "the sum held at the force limit"
        );
        assert_eq!(w[2], Command::ZERO, "a disabled command goes out unchanged");
        assert_eq!(w[3].force_n, [0.0, 1.0], "the stroke guard");
        assert_eq!(limited.load(Ordering::Acquire), 2);
    }
}
