//! The daemon (`lathe-avc run`): design, HAL lifecycle, the real-time control thread, the
//! non-real-time supervisor thread (systemd notification, watchdog, duration, fault reset),
//! signals, and the summary at the end.

use crate::config::{HalBackend, LoadedConfig};
use crate::design::design;
use crate::plant::sim_plant_spec;
use lathe_control::log_ring::spawn_logger;
use lathe_control::sched::{RealtimeStatus, setup_current_thread};
use lathe_control::{
    AxisLimits, ControlLoop, Controller, ControllerState, LoopShared, LoopStats, NoTelemetry,
    Supervisor, SupervisorSettings, TelemetrySink,
};
use lathe_hal::can::SocketCanHal;
use lathe_hal::sim::{ScheduledFault, SimHal};
use lathe_hal::{AXES, Hal, HalError};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Exit code when the run ended with a latched fault.
pub const EXIT_FAULTED: u8 = 2;

/// How to run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Stop by itself after this long, s.
    pub duration_s: Option<f64>,
    /// Write the JSON summary here at the end.
    pub summary: Option<PathBuf>,
    /// Faults the simulated devices show (testing).
    pub sim_faults: Vec<ScheduledFault>,
    /// Observe only: the loop, the estimator, the supervisor and telemetry run, the command
    /// stays zero (a passive record of a cut, for `commission --passive-record FILE`).
    pub passive: bool,
}

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The design failed.
    #[error(transparent)]
    Design(#[from] crate::design::DesignError),
    /// The controller could not be built.
    #[error(transparent)]
    Control(#[from] lathe_control::ControlError),
    /// The simulated plant could not be built.
    #[error(transparent)]
    Plant(#[from] crate::plant::PlantError),
    /// The HAL failed to configure or activate.
    #[error("HAL {backend}: {stage} failed: {source}")]
    Hal {
        /// Backend name.
        backend: &'static str,
        /// Lifecycle step.
        stage: &'static str,
        /// The error.
        source: HalError,
    },
    /// The chosen backend is not available in this build.
    #[error("hal.backend = {0:?} is not available: {1}")]
    Backend(HalBackend, &'static str),
    /// Real time was demanded and not granted.
    #[error("realtime.require_realtime = true, but real-time scheduling was not granted: {0}")]
    RealtimeRefused(String),
    /// A thread could not be started or died.
    #[error("{0}")]
    Thread(String),
    /// The duration is not usable.
    #[error("--duration {0}: expected seconds, finite and > 0")]
    Duration(f64),
    /// Signal handlers could not be installed.
    #[error("installing signal handlers: {0}")]
    Signals(String),
    /// Another daemon already runs on this CAN interface or telemetry service.
    #[error("{0}")]
    AlreadyRunning(String),
    /// The summary could not be written.
    #[error("writing the summary {path}: {source}")]
    Summary {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
}

/// The `--summary` document.
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct RunSummary {
    /// Configuration source.
    pub config: String,
    /// HAL backend.
    pub backend: &'static str,
    /// Loop rate, Hz.
    pub loop_rate_hz: f64,
    /// Wall time of the loop, s.
    pub duration_s: f64,
    /// Cycles run.
    pub cycles: u64,
    /// Deadlines missed.
    pub missed_deadlines: u64,
    /// Wake latency percentiles, us.
    pub wake_latency_us: lathe_control::histogram::Percentiles,
    /// Compute time percentiles, us.
    pub compute_time_us: lathe_control::histogram::Percentiles,
    /// Per cycle, the real time from the sampling instant to the command going out, us
    /// (p50/p99/max; absent where the backend cannot measure it: the simulated one). On CAN:
    /// from the TPDO's kernel receive timestamp less its wire time (probe-timed cycle), or the
    /// SYNC plus its wire time, to the RPDO's send. `controller.actuation_delay_s = "measured"`
    /// designs with its p99 (README, "Measured delay").
    pub sample_to_command_us: Option<lathe_control::histogram::Percentiles>,
    /// What was granted.
    pub realtime: RealtimeStatus,
    /// Whether the run was real time (FIFO and locked memory).
    pub realtime_granted: bool,
    /// Faults latched.
    pub faults: Vec<FaultRecord>,
    /// State when the stop came: `faulted` when a fault was still latched.
    pub state_at_stop: ControllerState,
    /// The last command written, per axis (radial, tangential), N.
    pub final_command_N: [f64; AXES],
    /// Whether the last command had the amplifiers enabled.
    pub final_command_enabled: bool,
    /// What the telemetry publisher did (absent when telemetry was off or failed).
    pub telemetry: Option<TelemetrySummary>,
    /// Per axis (radial, tangential), what the loop measured while it drove the actuators.
    pub axes: Vec<AxisRunSummary>,
}

/// One axis of the run summary: measured by the loop, so it holds for every backend.
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct AxisRunSummary {
    /// "radial" or "tangential".
    pub name: &'static str,
    /// Probe readings the law used.
    pub readings: u64,
    /// Mean of the probe reading, m.
    pub displacement_mean_m: f64,
    /// RMS of the probe reading about its mean (dynamic displacement, probe noise included), m.
    pub displacement_rms_m: f64,
    /// RMS of the force commanded, N.
    pub force_rms_N: f64,
    /// Largest force magnitude commanded, N.
    pub force_peak_N: f64,
    /// Share of commands clipped by the force limit or the stroke guard.
    pub saturated_fraction: f64,
}

/// Telemetry figures of a run.
#[derive(Debug, Clone, Serialize)]
pub struct TelemetrySummary {
    /// Samples handed to iceoryx2.
    pub published: u64,
    /// Samples dropped because the ring was full.
    pub ring_dropped: u64,
    /// Loans or sends that failed.
    pub send_failures: u64,
}

/// One latched fault in the summary.
#[derive(Debug, Clone, Serialize)]
pub struct FaultRecord {
    /// Cycle it was latched in.
    pub cycle: u64,
    /// Its code.
    pub code: u32,
    /// What happened.
    pub reason: String,
}

/// SIGUSR1 asks for a fault reset; the handler only stores a flag.
static RESET_SIGNAL: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigusr1(_: libc::c_int) {
    RESET_SIGNAL.store(true, Ordering::Release);
}

/// Runs the daemon until a signal, the duration, or forever. Returns the summary.
pub fn run(loaded: &LoadedConfig, options: &RunOptions) -> Result<RunSummary, DaemonError> {
    if let Some(d) = options.duration_s
        && !(d.is_finite() && d > 0.0)
    {
        return Err(DaemonError::Duration(d));
    }
    let config = &loaded.config;
    // Held until the end: one daemon per CAN interface and per telemetry service.
    let _guards = guards_of(config).map_err(DaemonError::AlreadyRunning)?;
    let (telemetry, publisher) = start_telemetry(config)?;
    let prepared = match prepare(loaded, options) {
        Ok(prepared) => prepared,
        Err(e) => {
            let _ = stop_telemetry(publisher);
            return Err(e);
        }
    };
    let Prepared {
        hal,
        controller,
        supervisor,
        period_ns,
    } = prepared;
    let backend = hal.name();
    let shared = Arc::new(LoopShared::default());
    install_signals(&shared)?;
    let log_stop = Arc::new(AtomicBool::new(false));
    let (log, log_thread) = spawn_logger(1024, Arc::clone(&log_stop))
        .map_err(|e| DaemonError::Thread(format!("starting the logger thread: {e}")))?;
    let mut control_loop = ControlLoop::new(
        hal,
        controller,
        supervisor,
        telemetry,
        log,
        Arc::clone(&shared),
        period_ns,
        64,
    );
    if options.passive {
        tracing::info!("passive: the loop observes, the command stays zero");
        control_loop.set_output_enabled(false);
    }

    let rt = config.realtime.clone();
    let (status_tx, status_rx) = std::sync::mpsc::sync_channel::<RealtimeStatus>(1);
    let (go_tx, go_rx) = std::sync::mpsc::sync_channel::<bool>(1);
    let thread = std::thread::Builder::new()
        .name("lathe-avc-rt".into())
        .stack_size(8 << 20)
        .spawn(move || -> Option<(Box<dyn Hal + Send>, LoopStats)> {
            let status = setup_current_thread(rt.priority, rt.cpu, rt.lock_memory);
            let _ = status_tx.send(status);
            if !go_rx.recv().unwrap_or(false) {
                let mut hal = control_loop.into_hal();
                let _ = hal.safe_stop();
                let _ = hal.deactivate();
                return None;
            }
            let (hal, stats) = control_loop.run(None);
            Some((hal, stats))
        })
        .map_err(|e| DaemonError::Thread(format!("starting the control thread: {e}")))?;
    let status = status_rx.recv().map_err(|_| {
        DaemonError::Thread("the control thread died during real-time setup".into())
    })?;
    report_realtime(&status, config.controller.loop_rate_hz);
    let refuse = rt.require_realtime && !status.is_realtime();
    let _ = go_tx.send(!refuse);
    if refuse {
        let _ = thread.join();
        stop_logger(&log_stop, log_thread);
        let _ = stop_telemetry(publisher);
        return Err(DaemonError::RealtimeRefused(status.missing().join("; ")));
    }
    let started = Instant::now();
    supervise(&shared, options.duration_s, started);
    let joined = thread.join();
    let wall_s = started.elapsed().as_secs_f64();
    stop_logger(&log_stop, log_thread);
    let telemetry_stats = stop_telemetry(publisher);
    let (mut hal, stats) = joined
        .ok()
        .flatten()
        .ok_or_else(|| DaemonError::Thread("the control thread panicked".into()))?;
    let _ = hal.deactivate();
    let mut summary = summarize(loaded, backend, wall_s, &stats, status);
    summary.telemetry = telemetry_stats;
    if let Some(path) = &options.summary {
        write_summary(path, &summary)?;
    }
    Ok(summary)
}

/// The telemetry thread, when it runs: its handle and its stop flag.
type Publisher = Option<(
    std::thread::JoinHandle<
        Result<lathe_telemetry::PublisherStats, lathe_telemetry::TelemetryError>,
    >,
    Arc<AtomicBool>,
)>;

/// The control thread's telemetry sink and the publisher thread behind it.
type TelemetryStart = (Box<dyn TelemetrySink + Send>, Publisher);

/// Starts the iceoryx2 publisher thread when `telemetry.enabled`, and returns the control
/// thread's sink. Telemetry is for watching: when it cannot start the daemon says so and runs
/// without it, except when another daemon already publishes on the service (refused).
fn start_telemetry(config: &crate::config::Config) -> Result<TelemetryStart, DaemonError> {
    use crate::telemetry::{publisher_config, ring_config};
    use lathe_telemetry::{LoopTelemetry, TelemetryError, spawn_publisher, telemetry_channel};
    if !config.telemetry.enabled {
        return Ok((Box::new(NoTelemetry), None));
    }
    let started =
        telemetry_channel(&ring_config(&config.telemetry)).and_then(|(producer, consumer)| {
            let stop = Arc::new(AtomicBool::new(false));
            let handle = spawn_publisher(
                publisher_config(&config.telemetry),
                consumer,
                Arc::clone(&stop),
            )?;
            Ok((producer, handle, stop))
        });
    match started {
        Ok((producer, handle, stop)) => {
            let limits = [
                config.axes.radial.actuator.force_limit_n,
                config.axes.tangential.actuator.force_limit_n,
            ];
            let sink = LoopTelemetry::new(producer, limits, config.controller.loop_rate_hz);
            Ok((Box::new(sink), Some((handle, stop))))
        }
        Err(e @ TelemetryError::ServiceTaken { .. }) => {
            Err(DaemonError::AlreadyRunning(e.to_string()))
        }
        Err(e) => {
            tracing::error!(
                "telemetry not started, running without it: {}",
                crate::report::error_chain(&e)
            );
            Ok((Box::new(NoTelemetry), None))
        }
    }
}

/// Stops the publisher after it has sent what the loop left in the ring; its figures.
fn stop_telemetry(publisher: Publisher) -> Option<TelemetrySummary> {
    let (handle, stop) = publisher?;
    stop.store(true, Ordering::Release);
    match handle.join() {
        Ok(Ok(s)) => {
            tracing::info!(
                "telemetry: {} samples published, {} dropped (ring full), {} send failures",
                s.published,
                s.ring_dropped,
                s.send_failures
            );
            Some(TelemetrySummary {
                published: s.published,
                ring_dropped: s.ring_dropped,
                send_failures: s.send_failures,
            })
        }
        Ok(Err(e)) => {
            tracing::error!(
                "telemetry stopped with an error: {}",
                crate::report::error_chain(&e)
            );
            None
        }
        Err(_) => {
            tracing::error!("the telemetry thread panicked");
            None
        }
    }
}

/// Everything the control loop needs, built and activated.
pub struct Prepared {
    /// The activated backend.
    pub hal: Box<dyn Hal + Send>,
    /// Both axes' laws.
    pub controller: Controller,
    /// The safety supervisor.
    pub supervisor: Supervisor,
    /// The loop period, ns.
    pub period_ns: u64,
}

/// Designs the controller, builds the backend and takes it through configure and activate.
pub fn prepare(loaded: &LoadedConfig, options: &RunOptions) -> Result<Prepared, DaemonError> {
    prepare_with(loaded, build_hal(loaded, options)?)
}

/// [`prepare`] with a backend built elsewhere (tests: the SocketCAN backend over an in-memory
/// bus); it is taken through configure and activate here.
pub fn prepare_with(
    loaded: &LoadedConfig,
    mut hal: Box<dyn Hal + Send>,
) -> Result<Prepared, DaemonError> {
    let config = &loaded.config;
    let controller = robust_controller(config)?;
    let backend = hal.name();
    hal.configure().map_err(|source| DaemonError::Hal {
        backend,
        stage: "configure",
        source,
    })?;
    hal.activate().map_err(|source| DaemonError::Hal {
        backend,
        stage: "activate",
        source,
    })?;
    Ok(Prepared {
        hal,
        controller,
        supervisor: supervisor_for(config),
        period_ns: period_ns(config),
    })
}

/// The controller the daemon runs: the design of `config`, refused when some point of its
/// mismatch screen is unstable ([`crate::design::Robustness`]).
pub fn robust_controller(config: &crate::config::Config) -> Result<Controller, DaemonError> {
    let d = design(config)?;
    crate::design::Robustness::assess(&d, config)?.require_stable()?;
    Ok(d.controller()?)
}

/// The safety supervisor of `config`.
pub fn supervisor_for(config: &crate::config::Config) -> Supervisor {
    let limits = |a: &crate::config::AxisConfig| AxisLimits {
        probe_range_m: a.probe.range_m,
    };
    let limits = [limits(&config.axes.radial), limits(&config.axes.tangential)];
    Supervisor::new(supervisor_settings(&config.supervisor), limits)
}

/// The supervisor's thresholds from `[supervisor]`.
fn supervisor_settings(c: &crate::config::SupervisorConfig) -> SupervisorSettings {
    SupervisorSettings {
        probe_stale_cycles: c.probe_stale_cycles,
        probe_stuck_cycles: c.probe_stuck_cycles,
        limit_exceeded_cycles: c.limit_exceeded_cycles,
        missed_deadline_streak: c.missed_deadline_streak,
        vibration_limit_m: c.vibration_limit_m,
        vibration_window_cycles: c.vibration_window_cycles,
    }
}

/// The loop period of `config`, ns.
pub fn period_ns(config: &crate::config::Config) -> u64 {
    (1e9 / config.controller.loop_rate_hz).round() as u64
}

/// The single-instance guards of `config`: its CAN interface (SocketCAN backend) and its
/// telemetry service (when enabled); the error names the other instance.
fn guards_of(config: &crate::config::Config) -> Result<Vec<super::instance::InstanceLock>, String> {
    let mut guards = Vec::new();
    if config.hal.backend == HalBackend::Socketcan {
        let iface = config.can_config().interface;
        let what =
            format!("CAN interface {iface:?} (two masters on one bus both drive the amplifier)");
        guards.push(super::instance::acquire("can", &iface, &what)?);
    }
    if config.telemetry.enabled {
        let service = &config.telemetry.service_name;
        let what = format!("telemetry service {service:?}");
        guards.push(super::instance::acquire("telemetry", service, &what)?);
    }
    Ok(guards)
}

/// The backend `loaded` names (the simulated lathe with `options.sim_faults`, or SocketCAN),
/// built but not configured.
pub fn build_hal(
    loaded: &LoadedConfig,
    options: &RunOptions,
) -> Result<Box<dyn Hal + Send>, DaemonError> {
    let config = &loaded.config;
    match config.hal.backend {
        HalBackend::Sim => {
            let spec = sim_plant_spec(config, config.sim.seed)?;
            Ok(Box::new(SimHal::new(spec, options.sim_faults.clone())))
        }
        HalBackend::Socketcan => {
            if !options.sim_faults.is_empty() {
                return Err(DaemonError::Backend(
                    HalBackend::Socketcan,
                    "--sim-fault applies to the simulated backend only (CAN faults: `lathe-avc can-device --silent-after N` and its other fault options)",
                ));
            }
            let can = config.can_config();
            tracing::info!(
                "SocketCAN backend on {} ({}), probe node {:#04x}, amplifier node {:#04x}",
                can.interface,
                if can.fd { "CAN FD" } else { "classic CAN" },
                can.probe_node_id,
                can.amplifier_node_id
            );
            let mut hal = SocketCanHal::new(&can).map_err(|source| DaemonError::Hal {
                backend: "socketcan",
                stage: "construct",
                source,
            })?;
            hal.set_loop_rate_hz(config.controller.loop_rate_hz);
            Ok(Box::new(hal))
        }
    }
}

fn install_signals(shared: &Arc<LoopShared>) -> Result<(), DaemonError> {
    let s = Arc::clone(shared);
    ctrlc::set_handler(move || s.stop.store(true, Ordering::Release))
        .map_err(|e| DaemonError::Signals(e.to_string()))?;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    let rc = unsafe { libc::signal(libc::SIGUSR1, on_sigusr1 as *const () as libc::sighandler_t) };
    if rc == libc::SIG_ERR {
        return Err(DaemonError::Signals("SIGUSR1 handler".into()));
    }
    Ok(())
}

fn report_realtime(status: &RealtimeStatus, rate_hz: f64) {
    if status.is_realtime() {
        tracing::info!(
            "real time granted: SCHED_FIFO priority {}, memory locked, cpu {:?}",
            status.priority,
            status.cpu
        );
    } else {
        tracing::warn!(
            "NOT REAL TIME: the control loop at {rate_hz} Hz will run, but its deadlines are not protected"
        );
    }
    for p in &status.problems {
        tracing::warn!("real-time setup: {p}");
    }
}

/// The non-real-time supervisor: systemd READY / WATCHDOG / STOPPING, the duration, SIGUSR1
/// resets. Returns when the loop has been told to stop.
fn supervise(shared: &LoopShared, duration_s: Option<f64>, started: Instant) {
    let watchdog = sd_notify::watchdog_enabled();
    let tick = watchdog.map_or(Duration::from_millis(100), |w| {
        (w / 4).clamp(Duration::from_millis(10), Duration::from_millis(100))
    });
    let mut ready_sent = false;
    let mut last_cycles = 0;
    let mut last_state = u32::MAX;
    loop {
        std::thread::sleep(tick);
        let cycles = shared.cycles.load(Ordering::Acquire);
        if !ready_sent && cycles > 0 {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
            ready_sent = true;
        }
        // The watchdog is fed only while the control thread makes progress.
        if watchdog.is_some() && cycles > last_cycles {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
        }
        last_cycles = cycles;
        let state = shared.state.load(Ordering::Acquire);
        if state != last_state {
            let text = format!(
                "state {:?}, fault code {}",
                ControllerState::from_u32(state),
                shared.fault_code.load(Ordering::Acquire)
            );
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(&text)]);
            last_state = state;
        }
        if RESET_SIGNAL.swap(false, Ordering::AcqRel) {
            shared.reset_request.store(true, Ordering::Release);
        }
        if duration_s.is_some_and(|d| started.elapsed().as_secs_f64() >= d) {
            shared.stop.store(true, Ordering::Release);
        }
        if shared.stop.load(Ordering::Acquire) {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
            return;
        }
    }
}

fn stop_logger(stop: &AtomicBool, handle: std::thread::JoinHandle<()>) {
    stop.store(true, Ordering::Release);
    let _ = handle.join();
}

fn summarize(
    loaded: &LoadedConfig,
    backend: &'static str,
    wall_s: f64,
    stats: &LoopStats,
    realtime: RealtimeStatus,
) -> RunSummary {
    RunSummary {
        config: loaded.source_name.clone(),
        backend,
        loop_rate_hz: loaded.config.controller.loop_rate_hz,
        duration_s: wall_s,
        cycles: stats.cycles,
        missed_deadlines: stats.missed_deadlines,
        wake_latency_us: stats.wake_latency.percentiles_us(),
        compute_time_us: stats.compute_time.percentiles_us(),
        sample_to_command_us: (stats.sample_to_command.count() > 0)
            .then(|| stats.sample_to_command.percentiles_us()),
        realtime_granted: realtime.is_realtime(),
        realtime,
        faults: stats
            .faults
            .iter()
            .map(|(cycle, f)| FaultRecord {
                cycle: *cycle,
                code: f.code(),
                reason: f.to_string(),
            })
            .collect(),
        state_at_stop: stats.state_at_stop.unwrap_or(ControllerState::Stopped),
        final_command_N: stats.last_command.force_n,
        final_command_enabled: stats.last_command.enable,
        telemetry: None,
        axes: lathe_hal::Axis::ALL
            .iter()
            .zip(&stats.axes)
            .map(|(axis, a)| AxisRunSummary {
                name: axis.name(),
                readings: a.readings,
                displacement_mean_m: a.mean_m,
                displacement_rms_m: a.displacement_rms_m(),
                force_rms_N: a.force_rms_n(),
                force_peak_N: a.force_peak_n,
                saturated_fraction: a.saturated_fraction(),
            })
            .collect(),
    }
}

fn write_summary(path: &std::path::Path, summary: &RunSummary) -> Result<(), DaemonError> {
    let err = |source| DaemonError::Summary {
        path: path.display().to_string(),
        source,
    };
    let json = serde_json::to_string_pretty(summary).map_err(|e| err(e.into()))?;
    std::fs::write(path, json + "\n").map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn supervisor_defaults_agree_with_the_configuration_defaults() {
        assert_eq!(
            supervisor_settings(&crate::config::SupervisorConfig::default()),
            SupervisorSettings::default()
        );
    }
}
