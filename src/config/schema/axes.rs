//! The tables of one axis: `[axes]`, `[axes.<axis>]` and the tool, actuator, force model,
//! probe, LQG, disturbance-model and machine-mode tables under it.

use super::*;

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
    /// `[[axes.<name>.spindle_order]]`: the truth plant's base forces periodic with the spindle
    /// (imbalance, drive orders). The controller never reads them; the chatter detector's comb
    /// and speed refinement meet them.
    #[serde(
        default,
        rename = "spindle_order",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub spindle_orders: Vec<SpindleOrderConfig>,
    /// `[[axes.<name>.tool_mode]]`: the truth plant's structural modes of the tool beyond the
    /// actuator (shank, insert holder). The controller never reads them; the design's screen and
    /// `lobes --truth` do.
    #[serde(default, rename = "tool_mode", skip_serializing_if = "Vec::is_empty")]
    pub tool_modes: Vec<ToolModeConfig>,
    /// `regeneration_factor`: the part of this axis's displacement that changes the chip
    /// thickness (the directional factor, 0..1; 1 when absent). The force model's input is
    /// x(t) - overlap_factor regeneration_factor x(t - T).
    #[serde(default = "default_one")]
    pub regeneration_factor: f64,
}

/// `[[axes.<name>.tool_mode]]`: a structural mode of the tool beyond the actuator's: the mass
/// beyond a spring of the tool (shank, insert holder), the last of them carrying the cutting
/// edge.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ToolModeConfig {
    /// `frequency_hz`: natural frequency with the body before it held still, Hz.
    pub frequency_hz: f64,
    /// `damping_ratio`: dimensionless.
    pub damping_ratio: f64,
    /// `mass_kg`: the mass beyond the mode's spring (part of eq. 25's moving mass), kg.
    pub mass_kg: f64,
    /// `probe_fraction`: how much of the mode's motion the probe reads (0: the probe on the
    /// holder side of the spring, 1: on the mode's mass; 0 when absent).
    #[serde(default)]
    pub probe_fraction: f64,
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
    /// `[[...probe_resonator]]`: bands of the probe signal the filter treats as noise, not as
    /// the tool's motion (the tool's own modes beyond the model: a roll-off against spillover).
    #[serde(
        default,
        rename = "probe_resonator",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub probe_resonators: Vec<ProbeResonatorConfig>,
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

/// `[[axes.<name>.disturbance_model.probe_resonator]]`: a band of the probe signal, white noise
/// through s'' + 2 zeta w s' + w^2 s = w^2 e added to the reading, that the filter explains as
/// noise.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeResonatorConfig {
    /// `frequency_hz`: centre frequency, Hz.
    pub frequency_hz: f64,
    /// `damping_ratio`: dimensionless (the band is about 2 zeta f wide).
    pub damping_ratio: f64,
    /// `rms_m`: stationary RMS of the modelled noise, m.
    pub rms_m: f64,
}

impl AxisConfig {
    /// The force model after loading (`force_model_file` is resolved by the loader, so this is
    /// always present in a [`LoadedConfig`](crate::config::LoadedConfig)).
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
    /// `bandwidth_hz`: the amplifier and coil's bandwidth, a first-order lag from the command to
    /// the force, Hz (absent: the force follows the command at once). The design models it.
    #[serde(default)]
    pub bandwidth_hz: Option<f64>,
    /// `hysteresis_fraction`: the part of the force that passes through a rate-independent
    /// play (Prandtl-Ishlinskii, play widths spread evenly up to the force limit), 0..1; the
    /// small-signal gain is 1 - this. Truth plant only (0 when absent).
    #[serde(default)]
    pub hysteresis_fraction: f64,
}

impl ActuatorConfig {
    /// Half the stroke: the largest displacement from nominal, m.
    pub fn stroke_limit_m(&self) -> f64 {
        0.5 * self.stroke_peak_to_peak_m
    }
}

/// `[axes.<name>.force_model]`: the linearized dynamic cutting-force model (eq. 23, 28), a
/// discrete state-space model driven by the tool displacement (m) giving the dynamic cutting
/// force (N): X[k+1] = A X\[k\] + B x\[k\], f\[k\] = output_scale (C X\[k\] + D x\[k\]).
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
    /// `identified_depth_of_cut_mm`: the depth of cut the model was identified at, mm (absent:
    /// `cutting.depth_of_cut_mm`); the force, static and dynamic, scales with the depth cut.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identified_depth_of_cut_mm: Option<f64>,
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
    /// A removed key, refused with a message that names `[axes.<axis>.disturbance_model]`.
    #[serde(default, skip_serializing)]
    pub disturbance_time_constant_s: Option<toml::Value>,
    /// A removed key, refused with a message that names `[axes.<axis>.disturbance_model]`.
    #[serde(rename = "disturbance_sigma_N", default, skip_serializing)]
    pub disturbance_sigma_n: Option<toml::Value>,
    /// `measurement_noise_m`: standard deviation of the probe noise the filter assumes, m.
    pub measurement_noise_m: f64,
    /// `control_rolloff_hz`: the corner of a second-order high-pass of the command whose output
    /// the regulator weights (absent: none), Hz: the law's gain rolls off above it, against
    /// spillover into the tool's own modes.
    #[serde(default)]
    pub control_rolloff_hz: Option<f64>,
    /// `control_rolloff_weight_per_N2`: that output's weight, 1/N^2 (0 when absent).
    #[serde(rename = "control_rolloff_weight_per_N2", default)]
    pub control_rolloff_weight_per_n2: f64,
}

/// `[[axes.<name>.spindle_order]]`: a force on the tool holder periodic with the spindle,
/// F (rpm / rpm_c)^e sin(2 pi order rpm / 60 t + phase), the phase random (from the seed),
/// rpm_c `cutting.spindle_speed_rpm`. An integer order is one of the spindle's harmonics
/// (imbalance at 1, a gear mesh at its tooth count); a fractional one is not (a bearing's ball
/// pass).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SpindleOrderConfig {
    /// `order`: cycles per revolution, > 0.
    pub order: f64,
    /// `force_N`: amplitude at `cutting.spindle_speed_rpm`, N.
    #[serde(rename = "force_N")]
    pub force_n: f64,
    /// `speed_exponent`: how the amplitude grows with the speed (2: an imbalance's centrifugal
    /// force; 0 when absent: a fixed amplitude).
    #[serde(default)]
    pub speed_exponent: f64,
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
