//! The summary at the end of a run (`--summary FILE`): the loop's statistics per axis, the
//! faults, the real-time status, telemetry.

use super::DaemonError;
use crate::config::LoadedConfig;
use lathe_control::sched::RealtimeStatus;
use lathe_control::{ControllerState, LoopStats};
use lathe_hal::AXES;
use serde::Serialize;

/// The `--summary` document.
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct RunSummary {
    /// Configuration source.
    pub config: String,
    /// SHA-256 of the configuration as loaded, every file (what `check` prints and the
    /// gateway serves as `Configuration.Hash`).
    pub config_sha256: String,
    /// The files it covers, in order (`main: ...`, `include: ...`, ...).
    pub config_files: Vec<String>,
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
    /// designs with its p99 (docs/src/tuning.md, "Measured delay").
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
    /// The backend's own counters, under its key (SocketCAN: `can_session`, the frames sent
    /// and received, probe-timed cycle: TPDOs before the running phase, missed cycles,
    /// superseded samples, the last drift reading); absent on the simulated backend.
    #[serde(flatten)]
    pub backend_stats: Option<lathe_hal::BackendStats>,
    /// What the online chatter detector did: per axis its episodes (absent with
    /// `supervisor.chatter_action = "off"`).
    pub chatter: Option<super::ChatterSummary>,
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

pub(super) fn summarize(
    loaded: &LoadedConfig,
    backend: &'static str,
    wall_s: f64,
    stats: &LoopStats,
    realtime: RealtimeStatus,
) -> RunSummary {
    RunSummary {
        config: loaded.source_name.clone(),
        config_sha256: loaded.identity.sha256.clone(),
        config_files: loaded.identity.files.clone(),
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
        backend_stats: None,
        chatter: None,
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

pub(super) fn write_summary(
    path: &std::path::Path,
    summary: &RunSummary,
) -> Result<(), DaemonError> {
    let err = |source| DaemonError::Summary {
        path: path.display().to_string(),
        source,
    };
    let json = serde_json::to_string_pretty(summary).map_err(|e| err(e.into()))?;
    std::fs::write(path, json + "\n").map_err(err)
}
