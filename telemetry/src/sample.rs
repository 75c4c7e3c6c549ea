//! The telemetry sample: one per published control cycle, sent as-is through shared memory.
//!
//! The layout is `#[repr(C)]`, self-contained (fixed arrays, no pointers) and has no implicit
//! padding, so any process that maps the iceoryx2 service sees the same bytes. The iceoryx2
//! type name carries the layout version ([`TELEMETRY_TYPE_NAME`]); a subscriber built against
//! another layout is refused by iceoryx2 when it opens the service instead of misreading bytes.
//! Every sample also carries [`TelemetrySample::version`] so that CSV and JSON records say which
//! layout produced them.
//!
//! Field order differs slightly from a "natural" order (`flags` sits beside `n_states`) so that
//! no padding bytes exist: every byte of a sample in shared memory is a defined field.

use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;

/// Number of axes in a sample: radial = 0, tangential = 1.
pub const TELEMETRY_AXES: usize = 2;
/// Largest Kalman state vector carried per axis; `n_states` says how many entries are used.
pub const TELEMETRY_MAX_STATES: usize = 12;
/// Version of the sample layout. Bump it, and [`TELEMETRY_TYPE_NAME`], on any layout change.
pub const TELEMETRY_SAMPLE_VERSION: u32 = 2;
/// The iceoryx2 type name of [`TelemetrySample`] (must match the `type_name` attribute).
pub const TELEMETRY_TYPE_NAME: &str = "lathe_avc_TelemetrySample_v2";
/// Axis names, indexed like [`TelemetrySample::axes`].
pub const AXIS_NAMES: [&str; TELEMETRY_AXES] = [
    lathe_hal::Axis::Radial.name(),
    lathe_hal::Axis::Tangential.name(),
];

/// [`AxisTelemetry::flags`] bit 0: the probe measurement was used by the estimator this cycle.
pub const FLAG_MEASUREMENT_USED: u32 = 1 << 0;
/// [`AxisTelemetry::flags`] bit 1: the commanded force was clipped to the force limit.
pub const FLAG_FORCE_SATURATED: u32 = 1 << 1;
/// [`AxisTelemetry::flags`] bit 2: the stroke guard limited the command.
pub const FLAG_STROKE_LIMITED: u32 = 1 << 2;
/// [`AxisTelemetry::flags`] bit 3: the probe reported a fault (missing, stale, out of range).
pub const FLAG_PROBE_FAULT: u32 = 1 << 3;
/// [`AxisTelemetry::flags`] bit 4: the daemon runs passive (`run --passive`: the loop observes,
/// the command stays zero), so this sample belongs to a passive baseline.
pub const FLAG_PASSIVE: u32 = 1 << 4;
/// [`AxisTelemetry::flags`] bit 5: the daemon's online detector declares chatter on this axis
/// (`chatter_frequency_hz`, `chatter_severity` and `chatter_since_ns` describe the episode).
pub const FLAG_CHATTER: u32 = 1 << 5;

/// Controller state as carried in [`TelemetrySample::state`] (the supervisor's numbering).
pub use lathe_control::ControllerState;

/// Display name of a wire state value (`"unknown(7)"` style for values this build does not know).
pub fn state_name(value: u32) -> String {
    ControllerState::from_u32(value)
        .map(|s| s.name().to_string())
        .unwrap_or_else(|| format!("unknown({value})"))
}

/// One axis of a [`TelemetrySample`]. In JSON the fields carry their unit as the configuration
/// keys and the CSV columns do (`force_lqg_N`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, ZeroCopySend)]
#[repr(C)]
pub struct AxisTelemetry {
    /// Probe reading, m (NaN when there was none this cycle).
    pub measured_m: f64,
    /// Kalman-filtered state: `[x m, v m/s, force-model states..., disturbance N]`; entries at
    /// and after `n_states` are zero.
    pub states: [f64; TELEMETRY_MAX_STATES],
    /// Number of used entries in `states`.
    pub n_states: u32,
    /// Status bits: [`FLAG_MEASUREMENT_USED`], [`FLAG_FORCE_SATURATED`], [`FLAG_STROKE_LIMITED`],
    /// [`FLAG_PROBE_FAULT`], [`FLAG_PASSIVE`], [`FLAG_CHATTER`].
    pub flags: u32,
    /// LQG part of the control force, N.
    #[serde(rename = "force_lqg_N")]
    pub force_lqg_n: f64,
    /// Proportional part of the control force, N.
    #[serde(rename = "force_p_N")]
    pub force_p_n: f64,
    /// Force commanded to the actuator after saturation and the stroke guard, N.
    #[serde(rename = "force_applied_N")]
    pub force_applied_n: f64,
    /// Force limit of the actuator (saturation level), N.
    #[serde(rename = "force_limit_N")]
    pub force_limit_n: f64,
    /// Estimated cutting force, N.
    #[serde(rename = "estimated_cutting_force_N")]
    pub estimated_cutting_force_n: f64,
    /// Estimated disturbance force, N.
    #[serde(rename = "estimated_disturbance_N")]
    pub estimated_disturbance_n: f64,
    /// The chatter detector's frequency: the dominant one of the probe's non-periodic part near
    /// the tool's modes (the chatter frequency while [`FLAG_CHATTER`] is set), Hz; 0 before the
    /// detector is armed or with it off.
    pub chatter_frequency_hz: f64,
    /// The chatter detector's severity: the RMS of the probe's non-periodic part near the tool's
    /// modes over that of the quiet cut (chatter is declared at `chatter.enter_ratio`); 0
    /// before the detector is armed or with it off.
    pub chatter_severity: f64,
    /// CLOCK_MONOTONIC time of the probe reading at which the current chatter episode began,
    /// ns; 0 while the axis does not chatter.
    pub chatter_since_ns: u64,
}

/// One control cycle's telemetry, as published over iceoryx2.
///
/// Counters: `sequence` counts the samples the producer offered to the telemetry ring after
/// decimation (+1 each, whether or not the ring had room), so a subscriber that sees a jump in
/// `sequence` lost samples (in the ring, see `dropped_samples`, or in its own iceoryx2 buffer).
/// `cycle` counts control cycles, so with decimation `n` it advances by `n` between samples, and
/// it jumps when the control loop skipped cycles after a missed deadline. `run_id` changes when
/// the publisher restarts, and `sequence` starts again at 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, ZeroCopySend)]
#[type_name("lathe_avc_TelemetrySample_v2")]
#[repr(C)]
pub struct TelemetrySample {
    /// Samples offered to the ring before this one in this run (set by the producer).
    pub sequence: u64,
    /// Control cycle counter (set by the control loop).
    pub cycle: u64,
    /// CLOCK_MONOTONIC time of the control cycle, ns (set by the control loop).
    pub timestamp_ns: u64,
    /// CLOCK_MONOTONIC time at which the telemetry thread handed the sample to iceoryx2, ns (set
    /// by the publisher; `publish_timestamp_ns - timestamp_ns` is the telemetry lag).
    pub publish_timestamp_ns: u64,
    /// Identifies one run of the producer (CLOCK_REALTIME at its creation, ns); a new value means
    /// the daemon restarted.
    pub run_id: u64,
    /// Controller state: 0 idle, 1 armed, 2 running, 3 faulted, 4 stopped ([`ControllerState`]).
    pub state: u32,
    /// 0 none, else a fault code defined by the daemon (carried opaque).
    pub fault_code: u32,
    /// Samples the ring has dropped so far in this run because it was full (set by the producer).
    pub dropped_samples: u64,
    /// Missed control deadlines so far (set by the control loop).
    pub missed_deadlines: u64,
    /// Wake latency of this cycle (wake time minus deadline), ns.
    pub wake_latency_ns: u32,
    /// Compute time of this cycle (read, control law, write), ns.
    pub compute_ns: u32,
    /// Control loop rate, Hz.
    pub loop_rate_hz: f64,
    /// Layout version, [`TELEMETRY_SAMPLE_VERSION`] (set by the producer).
    pub version: u32,
    /// Decimation factor in force: one sample per `decimation` control cycles (set by the producer).
    pub decimation: u32,
    /// The spindle speed the daemon was told last (`cutting.spindle_speed_rpm`, or a
    /// SetSpindleSpeed request: the CNC's or the gateway's word), rev/min; the chatter
    /// detector takes out the spindle's harmonics at it.
    pub spindle_speed_rpm: f64,
    /// Per axis: radial = 0, tangential = 1.
    pub axes: [AxisTelemetry; TELEMETRY_AXES],
}

impl TelemetrySample {
    /// The used part of an axis' state vector.
    pub fn axis_states(&self, axis: usize) -> &[f64] {
        let a = &self.axes[axis];
        let n = (a.n_states as usize).min(TELEMETRY_MAX_STATES);
        &a.states[..n]
    }
}
