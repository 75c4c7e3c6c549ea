//! The configuration's data types, one struct per TOML table.
//!
//! Field names follow Rust style; the TOML key (with its unit) is given by `rename` where the
//! unit has capitals (`_N`). The reference of every key, with units and ranges, is in the guide (docs/src/configuration.md).

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

mod axes;
mod daemon;

pub use axes::*;
pub use daemon::*;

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
    /// The online chatter detector's thresholds.
    #[serde(default)]
    pub chatter: ChatterConfig,
    /// Live telemetry over iceoryx2 shared memory.
    #[serde(default)]
    pub telemetry: TelemetryConfig,
    /// The OPC UA gateway (`lathe-avc gateway`): endpoint, PKI, users, state.
    #[serde(default)]
    pub gateway: GatewayConfig,
    /// The CAN bus of the `socketcan` backend (node ids, COB-IDs, scaling, bit rates); see the
    /// guide's CAN chapter (docs/src/can.md). Defaults apply when the table is absent.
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
    /// backend (see [`crate::actuation_delay`]).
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
    /// A removed key, kept only to refuse it with a message that names its successor (the
    /// disturbance model is `[axes.<axis>.disturbance_model]`).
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
    /// `overlap_factor`: mu of the regenerative chip thickness h0 + x(t) - mu x(t - T), the part
    /// of the surface left one revolution ago that the tool cuts again (0: none, 1: all of it,
    /// plunge and face turning; 1 when absent, the worst case).
    #[serde(default = "default_one")]
    pub overlap_factor: f64,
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

fn default_one() -> f64 {
    1.0
}
