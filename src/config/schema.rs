//! The configuration's data types, one struct per TOML table.
//!
//! Field names follow Rust style; the TOML key (with its unit) is given by `rename` where the
//! unit has capitals (`_N`). The reference of every key, with units and ranges, is in the README.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The whole configuration file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `include`: files whose values replace this file's (e.g. the `plant.toml` that
    /// `lathe-avc commission` writes), relative to this file; merged before anything is read.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub include: Vec<PathBuf>,
    /// Loop rate, augmentation and disturbance model shared by both axes.
    pub controller: ControllerConfig,
    /// Cutting conditions (paper sections 3 and 5).
    pub cutting: CuttingConfig,
    /// Microhardness statistics of the workpiece material (paper section 2).
    pub microhardness: MicrohardnessConfig,
    /// The two orthogonal axes of the tool holder.
    pub axes: AxesConfig,
    /// Which hardware backend the daemon drives.
    #[serde(default)]
    pub hal: HalConfig,
    /// The simulated lathe plant (truth model) used by `simulate` and by the `sim` backend.
    #[serde(default)]
    pub sim: SimConfig,
    /// Real-time scheduling of the control thread.
    #[serde(default)]
    pub realtime: RealtimeConfig,
    /// Safety supervisor thresholds.
    #[serde(default)]
    pub supervisor: SupervisorConfig,
    /// Live telemetry over iceoryx2 shared memory.
    #[serde(default)]
    pub telemetry: TelemetryConfig,
    /// The CAN bus of the `socketcan` backend (node ids, COB-IDs, scaling, bit rates); see the
    /// README's protocol section. Defaults apply when the table is absent.
    #[serde(default)]
    pub can: Option<lathe_hal::can::CanConfig>,
}

impl Config {
    /// The CAN configuration in force (the table, or the defaults).
    pub fn can_config(&self) -> lathe_hal::can::CanConfig {
        self.can.clone().unwrap_or_default()
    }
}

/// `[controller]`
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// `loop_rate_hz`: rate of the control loop and of the discrete design, Hz.
    pub loop_rate_hz: f64,
    /// `augmentation`: how the cutting-force model joins the tool-actuator model (eq. 26).
    #[serde(default)]
    pub augmentation: Augmentation,
    /// `actuation_delay_s`: time from the probe's sampling instant to the force taking effect,
    /// s, or `"measured"`: the p99 of `sample_to_command_us` in `calibration_summary_file` plus
    /// the RPDO's wire time and the amplifier's processing time. Absent: derived from the
    /// backend (see [`crate::timing`]).
    #[serde(default)]
    pub actuation_delay_s: Option<DelaySetting>,
    /// `calibration_summary_file`: the `run --summary` JSON of a calibration run on this bus
    /// (for `actuation_delay_s = "measured"`), relative to this configuration file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_summary_file: Option<PathBuf>,
    /// Resolved at load from `calibration_summary_file`: the p99 of its `sample_to_command_us`,
    /// s, and where it came from.
    #[serde(skip)]
    pub measured_sample_to_command: Option<(f64, String)>,
    /// Removed key (the disturbance model is now `[axes.<axis>.disturbance_model]`); kept
    /// only to refuse it with a message that says so.
    #[serde(default, skip_serializing)]
    pub disturbance_state: Option<toml::Value>,
}

/// `controller.actuation_delay_s`: a delay in seconds, or `"measured"`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum DelaySetting {
    /// The delay, s.
    Seconds(f64),
    /// From a calibration run's summary (`calibration_summary_file`).
    Keyword(DelayKeyword),
}

/// The keyword of [`DelaySetting`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DelayKeyword {
    /// `"measured"`.
    Measured,
}

impl DelaySetting {
    /// The delay in seconds, when given as one.
    pub fn seconds(&self) -> Option<f64> {
        match self {
            DelaySetting::Seconds(s) => Some(*s),
            DelaySetting::Keyword(_) => None,
        }
    }
}

/// How the force model is augmented to the tool-actuator model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Augmentation {
    /// The cutting force acts back on the tool: m x'' + b x' + k x = F_a - f_c (physical).
    #[default]
    Coupled,
    /// Eq. 26 as printed: the force model is driven by the tool displacement but does not act
    /// on the tool, so the regulator cannot see the force it should cancel.
    Literal,
}

/// `[cutting]`: the operation being run (the paper's numerical example).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CuttingConfig {
    /// `material`: free text, for reports.
    pub material: String,
    /// `tool`: free text, for reports.
    #[serde(default)]
    pub tool: String,
    /// `workpiece_diameter_mm`, mm.
    pub workpiece_diameter_mm: f64,
    /// `feed_mm_per_rev`, mm per revolution.
    pub feed_mm_per_rev: f64,
    /// `depth_of_cut_mm`, mm.
    pub depth_of_cut_mm: f64,
    /// `spindle_speed_rpm`, revolutions per minute.
    pub spindle_speed_rpm: f64,
}

/// `[microhardness]`: the population statistics of section 2.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MicrohardnessConfig {
    /// `mean_hv`: population mean microhardness mu_a, HV.
    pub mean_hv: f64,
    /// `sigma_hv`: population standard deviation sigma_a, HV.
    pub sigma_hv: f64,
    /// `correlation`: the correlation coefficient function rho(r).
    pub correlation: CorrelationKind,
    /// `correlation_length_um`: its length scale, micrometres.
    pub correlation_length_um: f64,
    /// `samples_per_rev`: n_s, the number of samples around the circumference.
    pub samples_per_rev: u32,
}

/// rho(r) of section 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CorrelationKind {
    /// rho(r) = exp(-r / L)
    Exponential,
    /// rho(r) = exp(-(r / L)^2)
    Gaussian,
}

/// `[axes]`: radial (depth of cut, x) and tangential (y).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AxesConfig {
    /// `[axes.radial]`
    pub radial: AxisConfig,
    /// `[axes.tangential]`
    pub tangential: AxisConfig,
}

impl AxesConfig {
    /// Both axes with their TOML names, in the order the daemon uses (radial = 0).
    pub fn iter(&self) -> [(&'static str, &AxisConfig); 2] {
        [("radial", &self.radial), ("tangential", &self.tangential)]
    }
}

/// `[axes.<name>]`: one axis of the active tool holder.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AxisConfig {
    /// `proportional_gain_N_per_m`: P of figure 7, N/m.
    #[serde(rename = "proportional_gain_N_per_m")]
    pub proportional_gain_n_per_m: f64,
    /// `[axes.<name>.tool]`: eq. 25.
    pub tool: ToolConfig,
    /// `[axes.<name>.actuator]`
    pub actuator: ActuatorConfig,
    /// `[axes.<name>.force_model]`: eq. 23/28, inline ...
    #[serde(default)]
    pub force_model: Option<ForceModelConfig>,
    /// ... or `force_model_file`: a TOML file holding the same keys (what `identify --out`
    /// writes), relative to this configuration file.
    #[serde(default)]
    pub force_model_file: Option<PathBuf>,
    /// `[axes.<name>.probe]`
    pub probe: ProbeConfig,
    /// `[axes.<name>.lqg]`
    pub lqg: LqgConfig,
    /// `[axes.<name>.disturbance_model]`: the controller's model of the forces it cannot
    /// measure (absent: none, the estimator sees only its white process noise).
    #[serde(default)]
    pub disturbance_model: Option<DisturbanceModelConfig>,
    /// `[[axes.<name>.machine_mode]]`: the truth plant's machine-structure modes (figure 8).
    /// The controller never reads them.
    #[serde(default, rename = "machine_mode")]
    pub machine_modes: Vec<MachineModeConfig>,
}

/// `[axes.<name>.disturbance_model]`: what the Kalman filter assumes about the forces on the
/// tool that it cannot measure, as shaping filters whose states it estimates and the regulator
/// cancels (the internal-model principle). Separate from the truth plant's `machine_mode`
/// tables: `lathe-avc disturbance-fit` fills it from a recorded passive probe signal.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceModelConfig {
    /// `source`: where the values came from (free text, for reports).
    #[serde(default)]
    pub source: String,
    /// `[[...resonator]]`: narrow-band forces (machine-structure modes, figure 8).
    #[serde(default, rename = "resonator")]
    pub resonators: Vec<ResonatorConfig>,
    /// `hardness_time_constant_s`: correlation time of the random hardness force (section 2),
    /// s; with `hardness_force_rms_N`, adds a first-order Gauss-Markov force state.
    #[serde(default)]
    pub hardness_time_constant_s: Option<f64>,
    /// `hardness_force_rms_N`: its stationary RMS, N.
    #[serde(rename = "hardness_force_rms_N", default)]
    pub hardness_force_rms_n: Option<f64>,
    /// `bias_drift_N_per_sqrt_s`: adds an integrating (random-walk) force state that takes up
    /// the mean force, so the mean deflection goes to zero; its drift intensity, N/sqrt(s).
    #[serde(rename = "bias_drift_N_per_sqrt_s", default)]
    pub bias_drift_n_per_sqrt_s: Option<f64>,
}

/// `[[axes.<name>.disturbance_model.resonator]]`: a force with a narrow-band spectrum, white
/// noise through s'' + 2 zeta w s' + w^2 s = w^2 e.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ResonatorConfig {
    /// `frequency_hz`: natural frequency, Hz.
    pub frequency_hz: f64,
    /// `damping_ratio`: dimensionless (wider than the true mode's keeps the filter robust to a
    /// frequency error).
    pub damping_ratio: f64,
    /// `force_rms_N`: stationary RMS of the force, N.
    #[serde(rename = "force_rms_N")]
    pub force_rms_n: f64,
}

impl AxisConfig {
    /// The force model after loading (`force_model_file` is resolved by the loader, so this is
    /// always present in a [`super::LoadedConfig`]).
    pub fn force_model(&self) -> Option<&ForceModelConfig> {
        self.force_model.as_ref()
    }
}

/// `[axes.<name>.tool]`: the tool-actuator assembly, eq. 25.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ToolConfig {
    /// `mass_kg`: moving mass of tool and mount, kg.
    pub mass_kg: f64,
    /// `stiffness_N_per_m`: actuator elastic stiffness k_ac, N/m.
    #[serde(rename = "stiffness_N_per_m")]
    pub stiffness_n_per_m: f64,
    /// `damping_N_s_per_m`: actuator damping b_ac, N s/m (= kg/s).
    #[serde(rename = "damping_N_s_per_m")]
    pub damping_n_s_per_m: f64,
}

/// `[axes.<name>.actuator]`: the ETREMA magnetostrictive actuator's limits.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorConfig {
    /// `stroke_peak_to_peak_m`: total excursion, m (symmetric about the nominal position).
    pub stroke_peak_to_peak_m: f64,
    /// `force_limit_N`: largest force magnitude the amplifier may command, N.
    #[serde(rename = "force_limit_N")]
    pub force_limit_n: f64,
}

impl ActuatorConfig {
    /// Half the stroke: the largest displacement from nominal, m.
    pub fn stroke_limit_m(&self) -> f64 {
        0.5 * self.stroke_peak_to_peak_m
    }
}

/// `[axes.<name>.force_model]`: the linearized dynamic cutting-force model (eq. 23, 28), a
/// discrete state-space model driven by the tool displacement (m) giving the dynamic cutting
/// force (N): X[k+1] = A X[k] + B x[k], f[k] = output_scale (C X[k] + D x[k]).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ForceModelConfig {
    /// `sample_rate_hz`: the rate the model was identified at, Hz.
    pub sample_rate_hz: f64,
    /// `a`: n x n state matrix (per sample).
    pub a: Vec<Vec<f64>>,
    /// `b`: n x 1 input matrix (input: tool displacement, m).
    pub b: Vec<Vec<f64>>,
    /// `c`: 1 x n output matrix (output: dynamic cutting force, N, before `output_scale`).
    pub c: Vec<Vec<f64>>,
    /// `d`: 1 x 1 feed-through, N/m (before `output_scale`).
    pub d: Vec<Vec<f64>>,
    /// `output_scale`: factor on the output row (the paper prints `1500 x [...]`).
    #[serde(default = "default_one")]
    pub output_scale: f64,
    /// `static_force_N`: the mean cutting force at the operating point, N (pushes the tool out
    /// of the cut; the truth plant applies it, the controller must hold against it).
    #[serde(rename = "static_force_N", default)]
    pub static_force_n: f64,
    /// `mean_displacement_m`: tool displacement at the operating point the model was identified
    /// about, m (informational; written by `identify`).
    #[serde(default)]
    pub mean_displacement_m: f64,
}

/// `[axes.<name>.probe]`: the displacement probe on the tool.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeConfig {
    /// `range_m`: measuring range, +/- m about the nominal position; readings beyond it are
    /// a fault.
    pub range_m: f64,
    /// `relative_noise`: measurement noise as a fraction of the measured value (uniform in
    /// +/- this fraction; the paper's section 5 uses 0.10).
    pub relative_noise: f64,
    /// `noise_floor_m`: standard deviation of the additive (white, Gaussian) noise, m.
    pub noise_floor_m: f64,
    /// `resolution_m`: quantization step of the reading, m (0 = none).
    #[serde(default)]
    pub resolution_m: f64,
}

/// `[axes.<name>.lqg]`: LQG weights and noise models.
///
/// Cost J = sum( q_x x^2 + q_v v^2 + q_f f_c^2 + r u^2 ); the Kalman filter assumes a white force
/// noise entering with the control force, the disturbance state's driving noise and a white
/// measurement noise.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LqgConfig {
    /// `displacement_weight_per_m2`: q_x, 1/m^2.
    pub displacement_weight_per_m2: f64,
    /// `velocity_weight_s2_per_m2`: q_v, s^2/m^2.
    #[serde(default)]
    pub velocity_weight_s2_per_m2: f64,
    /// `cutting_force_weight_per_N2`: q_f on the modelled dynamic cutting force (eq. 26's output
    /// C_a), 1/N^2.
    #[serde(rename = "cutting_force_weight_per_N2", default)]
    pub cutting_force_weight_per_n2: f64,
    /// `intersample_cost`: weight the displacement over the whole tick (q_x / T int x^2 dt,
    /// with the actuation delay's pieces) instead of at the samples only; for low loop rates,
    /// where the tool moves a lot between samples.
    #[serde(default)]
    pub intersample_cost: bool,
    /// `control_force_weight_per_N2`: r, 1/N^2.
    #[serde(rename = "control_force_weight_per_N2")]
    pub control_force_weight_per_n2: f64,
    /// `process_noise_force_N`: standard deviation of the white force noise per tick, N.
    #[serde(rename = "process_noise_force_N")]
    pub process_noise_force_n: f64,
    /// Removed key (now `[axes.<axis>.disturbance_model]`); refused with a message.
    #[serde(default, skip_serializing)]
    pub disturbance_time_constant_s: Option<toml::Value>,
    /// Removed key (now `[axes.<axis>.disturbance_model]`); refused with a message.
    #[serde(rename = "disturbance_sigma_N", default, skip_serializing)]
    pub disturbance_sigma_n: Option<toml::Value>,
    /// `measurement_noise_m`: standard deviation of the probe noise the filter assumes, m.
    pub measurement_noise_m: f64,
}

/// `[[axes.<name>.machine_mode]]`: one low-frequency mode of the machine-tool structure whose
/// vibration reaches the tool as a force through the actuator (figure 8). The truth plant
/// makes it a narrow-band random force: white noise through a resonator.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MachineModeConfig {
    /// `frequency_hz`: natural frequency, Hz.
    pub frequency_hz: f64,
    /// `damping_ratio`: dimensionless.
    pub damping_ratio: f64,
    /// `force_rms_N`: RMS of the force it transmits, N.
    #[serde(rename = "force_rms_N")]
    pub force_rms_n: f64,
}

/// `[hal]`
#[derive(Debug, Clone, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct HalConfig {
    /// `backend`: "sim" (the simulated lathe, in lockstep with the loop) or "socketcan".
    #[serde(default)]
    pub backend: HalBackend,
}

/// Which hardware the daemon drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum HalBackend {
    /// The simulated lathe plant.
    #[default]
    Sim,
    /// Actuator amplifiers and probes on a CAN bus.
    Socketcan,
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
        }
    }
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

fn default_true() -> bool {
    true
}
fn default_one() -> f64 {
    1.0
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
