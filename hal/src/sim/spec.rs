//! The numbers that define a simulated lathe plant. They are plain data: the `lathe-avc`
//! crate computes them from the configuration (exact discretizations, resampled force models,
//! microhardness statistics), so this crate needs no numerics beyond stepping.

/// The most states of a tool holder's structure: eq. 25's mass, two tool modes and the
/// amplifier's lag (the app refuses more).
pub const MAX_STRUCTURE_STATES: usize = 7;

/// The structure's inputs, in the order of [`StructureSpec::b`]: the actuator command (into
/// the amplifier's lag, or straight onto the holder), a force on the cutting edge, a force on
/// the holder.
pub const STRUCTURE_INPUTS: usize = 3;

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
    /// One spindle revolution at the set speed, s (the regenerative delay; 0 with the spindle
    /// stopped).
    pub spindle_period_s: f64,
    /// How the spindle's speed wanders about the set one.
    pub spindle_wander: SpindleWander,
    /// Per axis, indexed by [`crate::Axis::index`].
    pub axes: [AxisPlantSpec; crate::AXES],
    /// The random microhardness under the tool, shared by both axes' cutting forces.
    pub microhardness: MicrohardnessSpec,
    /// The depth of cut growing through the run (`None`: the depth the axes' forces are at).
    pub depth_ramp: Option<DepthRamp>,
}

/// The spindle's speed about the set one: a first-order Gauss-Markov deviation (a drive's
/// speed loop against load steps and ripple), bounded to 4 times its RMS.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpindleWander {
    /// RMS of the relative speed deviation (0: the set speed held exactly).
    pub rms_fraction: f64,
    /// Its correlation time, s.
    pub correlation_s: f64,
}

/// A depth-ramp experiment: the depth of cut is held at `start_ratio` of the depth the axes'
/// force models are scaled to for `hold_s` (a steady lead-in, over which a chatter detector
/// learns the stable cut), then grows linearly to `end_ratio` at `duration_s` from the start,
/// and stays at the end one after. The whole cutting force (static and dynamic: it grows with
/// the width of the chip) scales with it; the cut's feed-through stiffness in the structure's A
/// stays at the spec's depth within a truth step (the step's held force carries the rest), so
/// the spec is best built at the ramp's middle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthRamp {
    /// The depth at the start over the spec's.
    pub start_ratio: f64,
    /// The depth at `duration_s` over the spec's.
    pub end_ratio: f64,
    /// How long the start depth is held before it grows, s (0: it grows from the start).
    pub hold_s: f64,
    /// When the depth reaches `end_ratio`, s from the start.
    pub duration_s: f64,
}

impl DepthRamp {
    /// The depth at `t_s` over the spec's.
    pub fn ratio_at(&self, t_s: f64) -> f64 {
        let growth_s = self.duration_s - self.hold_s;
        let u = if growth_s > 0.0 {
            ((t_s - self.hold_s) / growth_s).clamp(0.0, 1.0)
        } else if t_s < self.hold_s {
            0.0
        } else {
            1.0
        };
        self.start_ratio + (self.end_ratio - self.start_ratio) * u
    }
}

/// The tool holder's linear dynamics: x' = A x + B [u, F_edge, F_holder], in fixed-size arrays
/// of which the first `states` rows and columns are used (the app builds it from
/// `lathe_design::model::Structure`; states x_0, v_0, then each tool mode's x, v, then the
/// amplifier's force).
#[derive(Debug, Clone, PartialEq)]
pub struct StructureSpec {
    /// Number of states used.
    pub states: usize,
    /// Continuous A (with the cut's feed-through stiffness at the edge when it acts on the
    /// tool).
    pub a_c: [[f64; MAX_STRUCTURE_STATES]; MAX_STRUCTURE_STATES],
    /// Continuous B, one column per input ([`STRUCTURE_INPUTS`]), stored by input.
    pub b_c: [[f64; MAX_STRUCTURE_STATES]; STRUCTURE_INPUTS],
    /// e^(A h) over one truth step h.
    pub a: [[f64; MAX_STRUCTURE_STATES]; MAX_STRUCTURE_STATES],
    /// int_0^h e^(A s) ds B, by input.
    pub b: [[f64; MAX_STRUCTURE_STATES]; STRUCTURE_INPUTS],
    /// The probe's reading, m.
    pub c_probe: [f64; MAX_STRUCTURE_STATES],
    /// The probe point's velocity, m/s.
    pub c_probe_velocity: [f64; MAX_STRUCTURE_STATES],
    /// The cutting edge's displacement, m.
    pub c_edge: [f64; MAX_STRUCTURE_STATES],
    /// The cutting edge's velocity, m/s.
    pub c_edge_velocity: [f64; MAX_STRUCTURE_STATES],
    /// The amplifier's force state (with a bandwidth), or `None`: the force is the command.
    pub actuator_state: Option<usize>,
    /// The holder's natural frequency, rad/s (the scale that balances the step exponentials).
    pub natural_frequency_rad_s: f64,
}

/// The regenerative cut of one axis: the chip thickness h0 + x(t) - mu x(t - T).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegenerationSpec {
    /// mu: the overlap factor times the axis's regeneration factor (0: no regeneration).
    pub overlap: f64,
    /// h0: the chip-thickness reserve in the force model's units, the edge displacement out of
    /// the cut that unloads the static force (static force / static cutting stiffness), m;
    /// infinite when the cut has no static stiffness.
    pub chip_reserve_m: f64,
}

/// One axis of the truth plant.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisPlantSpec {
    /// The tool holder: eq. 25, the tool's own modes, the amplifier's lag.
    pub structure: StructureSpec,
    /// The force model's feed-through D that the structure's A carries as a stiffness at the
    /// edge, N/m (D when the cutting force acts on the tool, else 0): the truth steps hold
    /// +D x_edge with the force, so that it acts continuously, not once per step.
    pub edge_stiffness_n_per_m: f64,
    /// Half stroke, m: the actuator's end stops (on the holder).
    pub stroke_limit_m: f64,
    /// The amplifier's force limit, N.
    pub force_limit_n: f64,
    /// The part of the force through the actuator's rate-independent play (Prandtl-Ishlinskii;
    /// 0: none).
    pub hysteresis_fraction: f64,
    /// The dynamic cutting-force model at the tick rate, at the depth of cut run.
    pub force_model: ForceModelSpec,
    /// Static cutting force at the operating point, at the depth of cut run, N.
    pub static_force_n: f64,
    /// The structure's state at the operating point (at rest under the static force). The force
    /// model works in deviation variables about the edge's displacement there, as identified.
    pub operating_state: [f64; MAX_STRUCTURE_STATES],
    /// Whether the dynamic cutting force acts back on the tool.
    pub cutting_force_feedback: bool,
    /// The regenerative chip thickness.
    pub regeneration: RegenerationSpec,
    /// Machine-structure modes transmitting a base force (figure 8).
    pub modes: Vec<ModeSpec>,
    /// The spindle's own orders: base forces periodic with its revolution (imbalance, drive).
    pub spindle_orders: Vec<SpindleOrderSpec>,
    /// The displacement probe.
    pub probe: ProbeSpec,
}

impl StructureSpec {
    /// `row` . `x` over the used states.
    pub fn dot(&self, row: &[f64; MAX_STRUCTURE_STATES], x: &[f64; MAX_STRUCTURE_STATES]) -> f64 {
        row[..self.states]
            .iter()
            .zip(&x[..self.states])
            .map(|(r, v)| r * v)
            .sum()
    }
}

impl AxisPlantSpec {
    /// The edge's displacement at the operating point, m.
    pub fn operating_edge_m(&self) -> f64 {
        self.structure
            .dot(&self.structure.c_edge, &self.operating_state)
    }

    /// The probe's true reading at the operating point, m.
    pub fn operating_probe_m(&self) -> f64 {
        self.structure
            .dot(&self.structure.c_probe, &self.operating_state)
    }
}

/// A discrete state-space cutting-force model at the tick rate: X[k+1] = A X\[k\] + B x\[k\],
/// f\[k\] = C X\[k\] + D x\[k\] (the output scale already folded into C and D), f in N, x in m.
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

/// A base force periodic with the spindle: F sin(2 pi order t / T + phase), T the spindle
/// period ([`SimPlantSpec::spindle_period_s`]; none with the spindle stopped), the phase drawn
/// from the seed. An integer order is a harmonic (imbalance at 1, a gear mesh at its teeth); a
/// fractional one is not (a bearing's ball pass).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpindleOrderSpec {
    /// Cycles per revolution.
    pub order: f64,
    /// Amplitude at the speed run, N.
    pub force_n: f64,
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

#[cfg(test)]
mod tests {
    use super::DepthRamp;

    #[test]
    fn a_ramp_holds_its_start_depth_through_the_lead_in_then_grows_to_its_end() {
        let r = DepthRamp {
            start_ratio: 0.5,
            end_ratio: 1.5,
            hold_s: 6.0,
            duration_s: 8.0,
        };
        assert_eq!(r.ratio_at(0.0), 0.5);
        assert_eq!(r.ratio_at(5.999), 0.5);
        assert!((r.ratio_at(7.0) - 1.0).abs() < 1e-12);
        assert_eq!(r.ratio_at(8.0), 1.5);
        assert_eq!(r.ratio_at(100.0), 1.5);
        let no_growth = DepthRamp {
            duration_s: 6.0,
            ..r
        };
        assert_eq!(no_growth.ratio_at(5.0), 0.5);
        assert_eq!(no_growth.ratio_at(6.0), 1.5);
    }
}
