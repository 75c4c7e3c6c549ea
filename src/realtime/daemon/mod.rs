//! The daemon (`lathe-avc run`): design, HAL lifecycle, the real-time control thread, the
//! non-real-time supervisor thread (systemd notification, watchdog, duration, fault reset),
//! signals, and the summary at the end.

mod chatter;
mod control_thread;
mod prepare;
mod summary;
mod telemetry;

pub use chatter::{ChatterEpisode, ChatterSummary};
pub use prepare::{
    Prepared, build_hal, period_ns, prepare, prepare_with, robust_controller, supervisor_for,
};
pub use summary::{AxisRunSummary, FaultRecord, RunSummary, TelemetrySummary};

use chatter::{start_chatter, stop_chatter};
use control_thread::{
    daemon_loop, install_signals, report_realtime, spawn_control_thread, stop_logger, supervise,
};
use lathe_control::chatter_detector::ChatterShared;
use prepare::guards_of;
use summary::{summarize, write_summary};
use telemetry::{open_requests, start_telemetry, stop_telemetry};

use crate::config::LoadedConfig;
use lathe_control::LoopShared;
use lathe_control::log_ring::spawn_logger;
use lathe_hal::SetupError;
use lathe_hal::sim::ScheduledFault;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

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
    /// Simulated backend only: the depth grows linearly over `duration_s` (the depth-ramp
    /// experiment: where the cut starts to chatter, and when the detector says so).
    pub depth_ramp: Option<crate::plant::DepthRampMm>,
}

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The design failed.
    #[error(transparent)]
    Design(#[from] crate::config_design::DesignError),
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
        source: SetupError,
    },
    /// The backend could not be built.
    #[error(transparent)]
    Backend(#[from] crate::config::backend::BackendError),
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
    let shared = Arc::new(LoopShared::default());
    let chatter_shared = Arc::new(ChatterShared::new(config.cutting.spindle_speed_rpm));
    let (telemetry, publisher) = start_telemetry(config, options.passive, &chatter_shared)?;
    let started = start_chatter(config, options, telemetry, &shared, &chatter_shared)
        .and_then(|tapped| prepare(loaded, options).map(|prepared| (tapped, prepared)));
    let ((telemetry, detector), prepared) = match started {
        Ok(started) => started,
        Err(e) => {
            let _ = stop_telemetry(publisher);
            return Err(e);
        }
    };
    let backend = prepared.hal.name();
    install_signals()?;
    let log_stop = Arc::new(AtomicBool::new(false));
    let (log, log_thread) = spawn_logger(1024, Arc::clone(&log_stop))
        .map_err(|e| DaemonError::Thread(format!("starting the logger thread: {e}")))?;
    let control_loop = daemon_loop(prepared, telemetry, log, &shared, options.passive);

    let rt = spawn_control_thread(control_loop, config.realtime.clone())?;
    report_realtime(&rt.status, config.controller.loop_rate_hz);
    let activated = rt.start(config.realtime.require_realtime, backend);
    if let Err(e) = activated {
        let _ = rt.handle.join();
        stop_logger(&log_stop, log_thread);
        let _ = stop_chatter(detector);
        let _ = stop_telemetry(publisher);
        return Err(e);
    }
    let requests = open_requests(config);
    let started = Instant::now();
    supervise(
        &shared,
        options.duration_s,
        started,
        requests.as_ref(),
        &chatter_shared,
    );
    let joined = rt.handle.join();
    let wall_s = started.elapsed().as_secs_f64();
    stop_logger(&log_stop, log_thread);
    let chatter_summary = stop_chatter(detector);
    let telemetry_stats = stop_telemetry(publisher);
    let (mut hal, stats) = joined
        .ok()
        .flatten()
        .ok_or_else(|| DaemonError::Thread("the control thread panicked".into()))?;
    let _ = hal.deactivate();
    let mut summary = summarize(loaded, backend, wall_s, &stats, rt.status);
    summary.telemetry = telemetry_stats;
    summary.chatter = chatter_summary;
    summary.backend_stats = hal.backend_stats();
    if let Some(path) = &options.summary {
        write_summary(path, &summary)?;
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::prepare::supervisor_settings;
    use lathe_control::SupervisorSettings;

    #[test]
    fn supervisor_defaults_agree_with_the_configuration_defaults() {
        assert_eq!(
            supervisor_settings(&crate::config::SupervisorConfig::default()),
            SupervisorSettings::default()
        );
    }
}
