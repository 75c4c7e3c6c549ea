//! The numbers that define a simulated lathe plant. They are plain data: the `lathe-avc`
//! crate computes them from the configuration (exact discretizations, resampled force models,
//! microhardness statistics), so this crate needs no numerics beyond stepping.

/// A simulated plant: both axes and the shared workpiece material.
#[derive(Debug, Clone, PartialEq)]
pub struct SimPlantSpec {
    /// Control tick, s (one `write` advances the plant by this).
    pub tick_s: f64,
    /// Truth integration steps per tick.
    pub oversample: u32,
    /// Seed of every random source.
    pub seed: u64,
    /// Time from a command's sampling instant to the force acting, s (the truth's
    /// sample-to-actuation delay; the simulated backend schedules each command that late).
    pub actuation_delay_s: f64,
    /// Per axis, indexed by [`crate::Axis::index`].
    pub axes: [AxisPlantSpec; crate::AXES],
    /// The random microhardness under the tool, shared by both axes' cutting forces.
    pub microhardness: MicrohardnessSpec,
}

/// One axis of the truth plant.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisPlantSpec {
    /// Tool-actuator dynamics (eq. 25) in continuous time, x' = A x + B F, state [x m, v m/s],
    /// force N, with the cutting force's feed-through stiffness in A when it acts on the tool.
    pub tool_a_c: [[f64; 2]; 2],
    /// Input vector of the continuous model, 1/kg.
    pub tool_b_c: [f64; 2],
    /// The continuous model over one truth step (exact zero-order hold).
    pub tool_a: [[f64; 2]; 2],
    /// Input vector of the same discretization.
    pub tool_b: [f64; 2],
    /// The part of the force model's feed-through D that `tool_a_c` carries as a stiffness,
    /// N/m (D when the cutting force acts on the tool, else 0): the truth steps subtract it
    /// from the force they hold over a step, so that it acts continuously, not once per step.
    pub stiffness_in_tool_n_per_m: f64,
    /// Half stroke, m: the actuator's end stops.
    pub stroke_limit_m: f64,
    /// The amplifier's force limit, N.
    pub force_limit_n: f64,
    /// The dynamic cutting-force model at the tick rate.
    pub force_model: ForceModelSpec,
    /// Static cutting force at the operating point, N.
    pub static_force_n: f64,
    /// Tool displacement at the operating point (the static deflection under the static force),
    /// m. The force model works in deviation variables about it, as it was identified.
    pub operating_point_m: f64,
    /// Whether the dynamic cutting force acts back on the tool.
    pub cutting_force_feedback: bool,
    /// Machine-structure modes transmitting a base force (figure 8).
    pub modes: Vec<ModeSpec>,
    /// The displacement probe.
    pub probe: ProbeSpec,
}

/// A discrete state-space cutting-force model at the tick rate: X[k+1] = A X[k] + B x[k],
/// f[k] = C X[k] + D x[k] (the output scale already folded into C and D), f in N, x in m.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceModelSpec {
    /// n x n, row major.
    pub a: Vec<Vec<f64>>,
    /// n.
    pub b: Vec<f64>,
    /// n.
    pub c: Vec<f64>,
    /// Feed-through, N/m.
    pub d: f64,
}

/// A narrow-band base force: white unit noise through a resonator discretized over one truth
/// step, scaled to the configured RMS.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeSpec {
    /// Resonator state matrix over one truth step.
    pub a: [[f64; 2]; 2],
    /// Noise input vector (per unit-variance sample).
    pub b: [f64; 2],
    /// Output gain on the first state giving the configured RMS force, N.
    pub gain: f64,
}

/// The probe's error model (paper section 5 plus a floor and a resolution).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeSpec {
    /// Uniform noise in +/- this fraction of the measured value.
    pub relative_noise: f64,
    /// Standard deviation of additive Gaussian noise, m.
    pub noise_floor_m: f64,
    /// Quantization step, m (0 = none).
    pub resolution_m: f64,
    /// Measuring range, +/- m; beyond it the probe flags a device fault.
    pub range_m: f64,
}

/// The random hardness process of section 2: each sample's mean hardness is drawn from
/// N(mean, sigma_s^2) and held while the tool crosses that sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MicrohardnessSpec {
    /// Population mean mu_a, HV.
    pub mean_hv: f64,
    /// Standard deviation of the sample means sigma_s (eq. 17), HV.
    pub sigma_s_hv: f64,
    /// Time the tool takes to cross one sample, 60 / (rpm n_s), s.
    pub hold_s: f64,
}
