//! The truth plant's and the daemon's tables: `[hal]`, `[sim]`, `[realtime]`, `[supervisor]`,
//! `[telemetry]`, with their defaults.

use super::*;

/// `[hal]`
#[derive(Debug, Clone, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct HalConfig {
    /// `backend`: "sim" (the simulated lathe, in lockstep with the loop), "socketcan", or a
    /// registered backend's name.
    #[serde(default)]
    pub backend: HalBackend,
}

/// Which hardware the daemon drives: the name of a backend of the room
/// ([`backend`](crate::config::backend)), "sim" by default. Any name parses; validation checks
/// that a backend has it.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Serialize)]
#[serde(transparent)]
pub struct HalBackend(String);

impl HalBackend {
    /// The backend named `name`.
    pub fn named(name: impl Into<String>) -> Self {
        HalBackend(name.into())
    }

    /// The name, as written in `hal.backend`.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl Default for HalBackend {
    fn default() -> Self {
        HalBackend("sim".into())
    }
}

/// `[sim]`: the truth plant of the simulated lathe.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// `oversample`: truth-plant integration steps per control tick.
    #[serde(default = "default_oversample")]
    pub oversample: u32,
    /// `seed`: seed of every random source (same seed, same bits).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// `cutting_force_feedback`: whether the dynamic cutting force acts back on the tool.
    #[serde(default = "default_true")]
    pub cutting_force_feedback: bool,
    /// `stiffness_factor`: truth stiffness / model stiffness (model mismatch), dimensionless.
    #[serde(default = "default_one")]
    pub stiffness_factor: f64,
    /// `mass_factor`: truth mass / model mass, dimensionless.
    #[serde(default = "default_one")]
    pub mass_factor: f64,
    /// `actuation_delay_s`: the truth's sample-to-actuation delay, s (absent: the
    /// controller's, so that a mismatch is a deliberate choice).
    #[serde(default)]
    pub actuation_delay_s: Option<f64>,
    /// `probe_noise_factor`: truth / configured probe noise floor (mismatch studies).
    #[serde(default = "default_one")]
    pub probe_noise_factor: f64,
    /// `idle_vibration_factor`: the machine modes' force with the spindle stopped, as a
    /// fraction of the cut's (commissioning runs with the spindle stopped).
    #[serde(default = "default_idle_vibration")]
    pub idle_vibration_factor: f64,
    /// `spindle_speed_wander`: RMS of the spindle's speed about the set one, a fraction (0:
    /// held exactly).
    #[serde(default)]
    pub spindle_speed_wander: f64,
    /// `spindle_speed_wander_s`: the correlation time of that wander, s.
    #[serde(default = "default_wander_s")]
    pub spindle_speed_wander_s: f64,
}

fn default_wander_s() -> f64 {
    0.5
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            oversample: default_oversample(),
            seed: default_seed(),
            cutting_force_feedback: true,
            stiffness_factor: 1.0,
            mass_factor: 1.0,
            actuation_delay_s: None,
            probe_noise_factor: 1.0,
            idle_vibration_factor: default_idle_vibration(),
            spindle_speed_wander: 0.0,
            spindle_speed_wander_s: default_wander_s(),
        }
    }
}

/// `[realtime]`
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    /// `priority`: SCHED_FIFO priority of the control thread, 1..=99.
    #[serde(default = "default_priority")]
    pub priority: i32,
    /// `cpu`: CPU the control thread is pinned to (none: not pinned).
    #[serde(default)]
    pub cpu: Option<usize>,
    /// `lock_memory`: mlockall(MCL_CURRENT | MCL_FUTURE) before the loop.
    #[serde(default = "default_true")]
    pub lock_memory: bool,
    /// `require_realtime`: refuse to run when SCHED_FIFO or mlockall is not granted.
    #[serde(default)]
    pub require_realtime: bool,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            priority: default_priority(),
            cpu: None,
            lock_memory: true,
            require_realtime: false,
        }
    }
}

/// `[supervisor]`
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisorConfig {
    /// `probe_stale_cycles`: cycles in a row without a fresh probe reading that count as a fault.
    #[serde(default = "default_stale")]
    pub probe_stale_cycles: u32,
    /// `probe_stuck_cycles`: cycles in a row with an identical probe value that count as a fault
    /// (a live probe's noise changes the value; keep this well above the chance of equal
    /// quantized readings in a row).
    #[serde(default = "default_stuck")]
    pub probe_stuck_cycles: u32,
    /// `limit_exceeded_cycles`: cycles in a row at the force or stroke limit that count as a fault.
    #[serde(default = "default_limit_cycles")]
    pub limit_exceeded_cycles: u32,
    /// `missed_deadline_streak`: missed deadlines in a row that count as a fault.
    #[serde(default = "default_missed_streak")]
    pub missed_deadline_streak: u32,
    /// `vibration_limit_m`: m RMS; while the law drives, the probe's dynamic displacement RMS
    /// over `vibration_window_cycles` above this is a fault (an unstable or badly mismatched
    /// loop oscillating within the force and stroke limits). 0 turns the check off.
    #[serde(default = "default_vibration_limit")]
    pub vibration_limit_m: f64,
    /// `vibration_window_cycles`: cycles, the time constant of the running mean and RMS the
    /// vibration check uses.
    #[serde(default = "default_vibration_window")]
    pub vibration_window_cycles: u32,
    /// `chatter_action`: what the daemon does when its online detector (`[chatter]`) declares
    /// chatter: "alarm" (an event, the telemetry flag and the run summary's episode; control
    /// goes on), "fault" (a latched fault 220 + axis, zero command) or "off" (no detector).
    #[serde(default)]
    pub chatter_action: ChatterAction,
}

/// `supervisor.chatter_action`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ChatterAction {
    /// An event and the telemetry flag; control goes on.
    #[default]
    Alarm,
    /// A latched fault, zero command.
    Fault,
    /// The detector does not run.
    Off,
}

impl ChatterAction {
    /// The configuration's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Alarm => "alarm",
            Self::Fault => "fault",
            Self::Off => "off",
        }
    }
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            probe_stale_cycles: default_stale(),
            probe_stuck_cycles: default_stuck(),
            limit_exceeded_cycles: default_limit_cycles(),
            missed_deadline_streak: default_missed_streak(),
            vibration_limit_m: default_vibration_limit(),
            vibration_window_cycles: default_vibration_window(),
            chatter_action: ChatterAction::default(),
        }
    }
}

/// `[chatter]`: the online chatter detector's thresholds (`lathe_control::chatter_detector`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ChatterConfig {
    /// `band_low_hz`: the chatter band's lower edge, Hz (above the machine's structural modes).
    #[serde(default = "default_chatter_band_low")]
    pub band_low_hz: f64,
    /// `band_high_hz`: the chatter band's upper edge, Hz (< 0.45 x the loop rate; absent: 0.4
    /// x the loop rate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band_high_hz: Option<f64>,
    /// `window_s`: time constant of the chatter energy, s.
    #[serde(default = "default_chatter_window")]
    pub window_s: f64,
    /// `baseline_s`: time constant of the quiet cut's baseline, s.
    #[serde(default = "default_chatter_baseline")]
    pub baseline_s: f64,
    /// `long_baseline_s`: time constant of the quiet cut's long baseline, s (>= `baseline_s`);
    /// the severity is taken over the larger of the two.
    #[serde(default = "default_chatter_long_baseline")]
    pub long_baseline_s: f64,
    /// `enter_ratio`: the severity (RMS over the baseline's) that declares chatter.
    #[serde(default = "default_chatter_enter")]
    pub enter_ratio: f64,
    /// `exit_ratio`: the severity below which an episode ends.
    #[serde(default = "default_chatter_exit")]
    pub exit_ratio: f64,
    /// `floor_rms_m`: the least baseline, m RMS.
    #[serde(default = "default_chatter_floor")]
    pub floor_rms_m: f64,
    /// `ceiling_rms_m`: the largest baseline, m RMS.
    #[serde(default = "default_chatter_ceiling")]
    pub ceiling_rms_m: f64,
    /// `speed_tolerance`: how far (a fraction) the speed refined from the harmonics may lie
    /// from `cutting.spindle_speed_rpm` (or the speed set at run time); 0 turns the refinement
    /// off.
    #[serde(default = "default_chatter_speed_tolerance")]
    pub speed_tolerance: f64,
    /// `harmonic_min_correlation`: the low band's correlation one revolution back at which the
    /// harmonics set the speed.
    #[serde(default = "default_chatter_harmonic_correlation")]
    pub harmonic_min_correlation: f64,
}

impl Default for ChatterConfig {
    fn default() -> Self {
        Self {
            band_low_hz: default_chatter_band_low(),
            band_high_hz: None,
            window_s: default_chatter_window(),
            baseline_s: default_chatter_baseline(),
            long_baseline_s: default_chatter_long_baseline(),
            enter_ratio: default_chatter_enter(),
            exit_ratio: default_chatter_exit(),
            floor_rms_m: default_chatter_floor(),
            ceiling_rms_m: default_chatter_ceiling(),
            speed_tolerance: default_chatter_speed_tolerance(),
            harmonic_min_correlation: default_chatter_harmonic_correlation(),
        }
    }
}

impl ChatterConfig {
    /// The detector's settings at the probe's sample rate `sample_rate_hz`.
    pub fn settings(&self, sample_rate_hz: f64) -> lathe_control::ChatterSettings {
        lathe_control::ChatterSettings {
            sample_rate_hz,
            band_low_hz: self.band_low_hz,
            band_high_hz: self.band_high_hz.unwrap_or(0.4 * sample_rate_hz),
            window_s: self.window_s,
            baseline_s: self.baseline_s,
            long_baseline_s: self.long_baseline_s,
            enter_ratio: self.enter_ratio,
            exit_ratio: self.exit_ratio,
            floor_rms_m: self.floor_rms_m,
            ceiling_rms_m: self.ceiling_rms_m,
            speed_tolerance: self.speed_tolerance,
            harmonic_min_correlation: self.harmonic_min_correlation,
        }
    }
}

fn default_chatter_band_low() -> f64 {
    500.0
}
fn default_chatter_window() -> f64 {
    0.01
}
fn default_chatter_baseline() -> f64 {
    5.0
}
fn default_chatter_long_baseline() -> f64 {
    30.0
}
fn default_chatter_enter() -> f64 {
    4.5
}
fn default_chatter_exit() -> f64 {
    2.0
}
fn default_chatter_floor() -> f64 {
    5e-9
}
fn default_chatter_ceiling() -> f64 {
    1e-6
}
fn default_chatter_speed_tolerance() -> f64 {
    0.06
}
fn default_chatter_harmonic_correlation() -> f64 {
    0.8
}

/// `[telemetry]`
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TelemetryConfig {
    /// `enabled`: publish telemetry over iceoryx2.
    #[serde(default = "default_true")]
    pub enabled: bool,
    /// `service_name`: the iceoryx2 service name.
    #[serde(default = "default_service")]
    pub service_name: String,
    /// `decimation`: publish every n-th cycle (1 = every cycle).
    #[serde(default = "default_one_u32")]
    pub decimation: u32,
    /// `ring_capacity`: samples buffered between the control thread and the publisher.
    #[serde(default = "default_ring")]
    pub ring_capacity: u32,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            service_name: default_service(),
            decimation: 1,
            ring_capacity: default_ring(),
        }
    }
}

impl TelemetryConfig {
    /// The ring settings of `[telemetry]` (the transport is lathe-telemetry's).
    pub fn ring_config(&self) -> lathe_telemetry::RingConfig {
        lathe_telemetry::RingConfig {
            decimation: self.decimation,
            ring_capacity: self.ring_capacity,
        }
    }

    /// The publisher settings of `[telemetry]` (the default drain period).
    pub fn publisher_config(&self) -> lathe_telemetry::PublisherConfig {
        lathe_telemetry::PublisherConfig::new(&self.service_name)
    }
}

/// `[gateway]`: the OPC UA gateway, a separate process (`lathe-avc gateway`).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GatewayConfig {
    /// `endpoint`: where the OPC UA server listens, `opc.tcp://HOST:PORT`.
    #[serde(default = "default_gateway_endpoint")]
    pub endpoint: String,
    /// `pki_dir`: the OPC UA PKI directory (own certificate generated on first start, trusted
    /// and rejected client certificates).
    #[serde(default = "default_gateway_pki")]
    pub pki_dir: PathBuf,
    /// `state_dir`: where the passive baseline is kept across restarts.
    #[serde(default = "default_gateway_state")]
    pub state_dir: PathBuf,
    /// `users_file`: the operators' file (salted PBKDF2 hashes, mode 0600); absent: nobody may
    /// call the methods.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub users_file: Option<PathBuf>,
    /// `allow_insecure_none`: also offer the None security policy (anonymous reads only).
    #[serde(default)]
    pub allow_insecure_none: bool,
    /// `trust_all_client_certificates`: trust every client certificate (commissioning only).
    #[serde(default)]
    pub trust_all_client_certificates: bool,
    /// `offline_timeout_s`: no telemetry sample for this long: the machine is offline, s.
    #[serde(default = "default_gateway_offline")]
    pub offline_timeout_s: f64,
    /// `lobes_report`: a commissioned machine's `commission` report.json, whose measured
    /// compliances give the lobes of the recommended spindle speed; absent: the design model's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lobes_report: Option<PathBuf>,
}

impl Default for GatewayConfig {
    fn default() -> Self {
        Self {
            endpoint: default_gateway_endpoint(),
            pki_dir: default_gateway_pki(),
            state_dir: default_gateway_state(),
            users_file: None,
            allow_insecure_none: false,
            trust_all_client_certificates: false,
            offline_timeout_s: default_gateway_offline(),
            lobes_report: None,
        }
    }
}

fn default_gateway_endpoint() -> String {
    "opc.tcp://0.0.0.0:4840".to_string()
}
fn default_gateway_pki() -> PathBuf {
    PathBuf::from("/var/lib/lathe-avc/gateway/pki")
}
fn default_gateway_state() -> PathBuf {
    PathBuf::from("/var/lib/lathe-avc/gateway")
}
fn default_gateway_offline() -> f64 {
    1.0
}

fn default_true() -> bool {
    true
}
fn default_one_u32() -> u32 {
    1
}
fn default_idle_vibration() -> f64 {
    0.1
}
fn default_oversample() -> u32 {
    4
}
fn default_seed() -> u64 {
    1
}
fn default_priority() -> i32 {
    80
}
fn default_stale() -> u32 {
    5
}
fn default_stuck() -> u32 {
    200
}
fn default_limit_cycles() -> u32 {
    1000
}
fn default_missed_streak() -> u32 {
    50
}
fn default_vibration_limit() -> f64 {
    1e-6
}
fn default_vibration_window() -> u32 {
    1000
}
fn default_service() -> String {
    "lathe-avc/telemetry".to_string()
}
fn default_ring() -> u32 {
    16384
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_defaults_agree_with_the_configuration_defaults() {
        assert_eq!(
            TelemetryConfig::default().ring_config(),
            lathe_telemetry::RingConfig::default()
        );
    }
}
