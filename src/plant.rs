//! Builds the simulated lathe (the truth plant of `lathe_hal::sim`) from a configuration:
//! the tool holder's structure (eq. 25 with the `[sim]` mismatch factors, the tool's own modes,
//! the amplifier's lag) discretized exactly at the truth step, the force model at the loop
//! rate scaled to the depth of cut run, the regenerative cut, the base-force resonators scaled
//! to their RMS, and the microhardness process of section 2.

use crate::config::{AxisConfig, Config, MachineModeConfig};
use lathe_design::linalg::{self, LinalgError};
use lathe_design::microhardness::{self, Correlation, SampleGeometry};
use lathe_design::model::{ContinuousStructure, ForceModel, ModelError, Structure, ToolActuator};
use lathe_hal::sim::{
    AxisPlantSpec, ForceModelSpec, MAX_STRUCTURE_STATES, MicrohardnessSpec, ModeSpec, ProbeSpec,
    RegenerationSpec, SimPlantSpec, SpindleOrderSpec, StructureSpec,
};
use nalgebra::DMatrix;

/// Why the simulated plant could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// A model could not be built.
    #[error("axis {axis}: {source}")]
    Model {
        /// Axis name.
        axis: &'static str,
        /// The model error.
        source: ModelError,
    },
    /// A numerical step failed.
    #[error("axis {axis}: {what}: {source}")]
    Numerics {
        /// Axis name.
        axis: &'static str,
        /// Which step.
        what: String,
        /// What the numerics said.
        source: LinalgError,
    },
    /// The microhardness statistics could not be computed.
    #[error("microhardness: {0}")]
    Microhardness(#[from] microhardness::MicrohardnessError),
    /// The operation run is not one the lathe can cut.
    #[error("the cut: {0}")]
    Cut(String),
}

/// Whether the simulated lathe cuts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spindle {
    /// Cutting: the cutting force (static, dynamic, random hardness) acts and the machine
    /// structure vibrates fully.
    Cutting,
    /// Stopped, the tool out of the cut (commissioning): no cutting force, the machine modes at
    /// `sim.idle_vibration_factor` of their force.
    Stopped,
}

/// The operation the simulated lathe runs: `[cutting]`'s, or another depth, speed or overlap
/// (the force model stays the one identified at `cutting.depth_of_cut_mm`, scaled with the
/// depth).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Cut {
    /// Depth of cut, mm.
    pub depth_of_cut_mm: f64,
    /// Spindle speed, rev/min.
    pub spindle_speed_rpm: f64,
    /// Overlap factor mu, 0..1.
    pub overlap_factor: f64,
}

impl Cut {
    /// The configured operation.
    pub fn configured(config: &Config) -> Self {
        Self {
            depth_of_cut_mm: config.cutting.depth_of_cut_mm,
            spindle_speed_rpm: config.cutting.spindle_speed_rpm,
            overlap_factor: config.cutting.overlap_factor,
        }
    }

    /// Checks the values: a depth and a speed > 0, an overlap in [0, 1].
    pub fn check(&self) -> Result<(), PlantError> {
        let ok = self.depth_of_cut_mm.is_finite()
            && self.depth_of_cut_mm > 0.0
            && self.spindle_speed_rpm.is_finite()
            && self.spindle_speed_rpm > 0.0
            && (0.0..=1.0).contains(&self.overlap_factor);
        if ok {
            Ok(())
        } else {
            Err(PlantError::Cut(format!(
                "expected a depth of cut > 0 mm, a spindle speed > 0 rev/min and an overlap factor in [0, 1], got {} mm, {} rev/min, {}",
                self.depth_of_cut_mm, self.spindle_speed_rpm, self.overlap_factor
            )))
        }
    }

    /// The spindle period, s.
    pub fn spindle_period_s(&self) -> f64 {
        60.0 / self.spindle_speed_rpm
    }
}

/// The truth plant of `config`, cutting as configured, seeded with `seed`.
pub fn sim_plant_spec(config: &Config, seed: u64) -> Result<SimPlantSpec, PlantError> {
    cutting_spec(config, seed, &Cut::configured(config))
}

/// The truth plant of `config` cutting `cut`, seeded with `seed`.
pub fn sim_plant_spec_cutting(
    config: &Config,
    seed: u64,
    cut: &Cut,
) -> Result<SimPlantSpec, PlantError> {
    cutting_spec(config, seed, cut)
}

/// The truth plant of `config` cutting at the speed and overlap of `cut` along the depth
/// `ramp` over `duration_s`, seeded with `seed` (its force models built at the ramp's
/// reference depth, [`DepthRampMm::reference_mm`]).
pub fn sim_plant_spec_ramped(
    config: &Config,
    seed: u64,
    cut: &Cut,
    ramp: &DepthRampMm,
    duration_s: f64,
) -> Result<SimPlantSpec, PlantError> {
    let cut = Cut {
        depth_of_cut_mm: ramp.reference_mm(),
        ..*cut
    };
    let mut spec = cutting_spec(config, seed, &cut)?;
    spec.depth_ramp = Some(ramp.plant_ramp(duration_s));
    Ok(spec)
}

/// The truth plant of `config` with the spindle `spindle`, seeded with `seed`.
pub fn sim_plant_spec_for(
    config: &Config,
    seed: u64,
    spindle: Spindle,
) -> Result<SimPlantSpec, PlantError> {
    let cut = Cut::configured(config);
    if spindle == Spindle::Cutting {
        return cutting_spec(config, seed, &cut);
    }
    let idle = Cut {
        overlap_factor: 0.0,
        ..cut
    };
    let mut spec = cutting_spec(config, seed, &idle)?;
    spec.spindle_period_s = 0.0;
    let substep_s = spec.tick_s / f64::from(spec.oversample.max(1));
    for ((name, axis), a) in config.axes.iter().into_iter().zip(spec.axes.iter_mut()) {
        // Without the cut the tool has only the holder's own stiffness.
        let truth = Structure {
            actuator_gain: 1.0,
            ..truth_structure(config, axis)
        };
        a.structure = structure_spec(name, &truth, &truth.continuous(), substep_s)?;
        a.static_force_n = 0.0;
        a.operating_state = [0.0; MAX_STRUCTURE_STATES];
        a.cutting_force_feedback = false;
        a.edge_stiffness_n_per_m = 0.0;
        a.force_model = ForceModelSpec {
            a: vec![vec![0.0]],
            b: vec![0.0],
            c: vec![0.0],
            d: 0.0,
        };
        for m in &mut a.modes {
            m.gain *= config.sim.idle_vibration_factor;
        }
    }
    Ok(spec)
}

/// The truth's tool holder: the model's eq. 25 with the mismatch factors of `[sim]`, the
/// configured tool modes, the amplifier's bandwidth and, for linear analysis, the small-signal
/// gain of the actuator's hysteresis (the truth plant steps the hysteresis itself and takes
/// the structure at gain 1).
pub fn truth_structure(config: &Config, axis: &AxisConfig) -> Structure {
    let model = crate::model_config::tool_actuator(&axis.tool);
    Structure {
        tool: ToolActuator {
            mass_kg: model.mass_kg * config.sim.mass_factor,
            stiffness_n_per_m: model.stiffness_n_per_m * config.sim.stiffness_factor,
            damping_n_s_per_m: model.damping_n_s_per_m,
        },
        modes: crate::model_config::tool_modes(axis),
        actuator_bandwidth_hz: axis.actuator.bandwidth_hz,
        actuator_gain: 1.0 - axis.actuator.hysteresis_fraction,
    }
}

fn cutting_spec(config: &Config, seed: u64, cut: &Cut) -> Result<SimPlantSpec, PlantError> {
    cut.check()?;
    let tick_s = 1.0 / config.controller.loop_rate_hz;
    let oversample = config.sim.oversample.max(1);
    let substep_s = tick_s / f64::from(oversample);
    let actuation_delay_s = crate::actuation_delay::truth_delay(config).delay_s;
    let [(rn, r), (tn, t)] = config.axes.iter();
    let axes = [
        axis_spec(config, rn, r, substep_s, cut)?,
        axis_spec(config, tn, t, substep_s, cut)?,
    ];
    Ok(SimPlantSpec {
        tick_s,
        oversample,
        seed,
        actuation_delay_s,
        spindle_period_s: cut.spindle_period_s(),
        spindle_wander: lathe_hal::sim::SpindleWander {
            rms_fraction: config.sim.spindle_speed_wander,
            correlation_s: config.sim.spindle_speed_wander_s,
        },
        axes,
        microhardness: microhardness_spec(config, cut)?,
        depth_ramp: None,
    })
}

/// Section 2: sigma_s from eq. 17 for the sample box of the cutting conditions, and the time
/// one sample takes to pass under the tool.
pub fn microhardness_spec(config: &Config, cut: &Cut) -> Result<MicrohardnessSpec, PlantError> {
    let m = &config.microhardness;
    let c = &config.cutting;
    let geom = SampleGeometry::from_cutting(
        c.workpiece_diameter_mm * 1e-3,
        c.feed_mm_per_rev * 1e-3,
        cut.depth_of_cut_mm * 1e-3,
        m.samples_per_rev,
    )?;
    let correlation = match m.correlation {
        crate::config::CorrelationKind::Exponential => Correlation::Exponential,
        crate::config::CorrelationKind::Gaussian => Correlation::Gaussian,
    };
    let ratio = microhardness::variance_ratio(&geom, correlation, m.correlation_length_um * 1e-6)?;
    Ok(MicrohardnessSpec {
        mean_hv: m.mean_hv,
        sigma_s_hv: m.sigma_hv * ratio.sqrt(),
        hold_s: microhardness::sample_hold_time_s(cut.spindle_speed_rpm, m.samples_per_rev)?,
    })
}

fn axis_spec(
    config: &Config,
    name: &'static str,
    axis: &AxisConfig,
    substep_s: f64,
    cut: &Cut,
) -> Result<AxisPlantSpec, PlantError> {
    let numerics = |what: &str| {
        let what = what.to_string();
        move |source| PlantError::Numerics {
            axis: name,
            what,
            source,
        }
    };
    let model_err = |source| PlantError::Model { axis: name, source };
    // Model mismatch: the truth may differ from the design model. The hysteresis is stepped
    // by the plant, so its structure has the actuator's full gain.
    let truth = Structure {
        actuator_gain: 1.0,
        ..truth_structure(config, axis)
    };
    truth.check().map_err(model_err)?;
    // The force model at the configured depth (as the design has it); the force grows with
    // the depth cut.
    let force = crate::model_config::force_model_of_axis(
        axis,
        config.controller.loop_rate_hz,
        config.cutting.depth_of_cut_mm,
    )
    .map_err(model_err)?;
    let depth_ratio = cut.depth_of_cut_mm / config.cutting.depth_of_cut_mm;
    let static_force_n = force.static_force_n * depth_ratio;
    // The cutting force's feed-through is a stiffness: when the force acts on the tool, it is
    // integrated with the structure's own, continuously.
    let edge_stiffness_n_per_m = if config.sim.cutting_force_feedback {
        force.ss.d[(0, 0)] * depth_ratio
    } else {
        0.0
    };
    let continuous = truth
        .continuous()
        .with_edge_stiffness(edge_stiffness_n_per_m);
    let structure = structure_spec(name, &truth, &continuous, substep_s)?;
    let modes = axis
        .machine_modes
        .iter()
        .map(|m| mode_spec(m, substep_s).map_err(numerics("discretizing a machine mode")))
        .collect::<Result<Vec<_>, _>>()?;
    let operating_state = operating_state(&truth, static_force_n).map_err(model_err)?;
    let chip_reserve_m = match force.static_stiffness_n_per_m() {
        Some(k) if k > 0.0 && force.static_force_n > 0.0 => force.static_force_n / k,
        _ => f64::INFINITY,
    };
    Ok(AxisPlantSpec {
        structure,
        edge_stiffness_n_per_m,
        stroke_limit_m: axis.actuator.stroke_limit_m(),
        force_limit_n: axis.actuator.force_limit_n,
        hysteresis_fraction: axis.actuator.hysteresis_fraction,
        force_model: force_spec(&force, depth_ratio),
        static_force_n,
        operating_state,
        cutting_force_feedback: config.sim.cutting_force_feedback,
        regeneration: RegenerationSpec {
            overlap: cut.overlap_factor * axis.regeneration_factor,
            chip_reserve_m,
        },
        modes,
        spindle_orders: spindle_orders(config, axis, cut),
        probe: ProbeSpec {
            relative_noise: axis.probe.relative_noise,
            noise_floor_m: axis.probe.noise_floor_m * config.sim.probe_noise_factor,
            resolution_m: axis.probe.resolution_m,
            range_m: axis.probe.range_m,
        },
    })
}

/// The axis's spindle orders at the speed of `cut` (their amplitudes given at the configured
/// speed).
fn spindle_orders(config: &Config, axis: &AxisConfig, cut: &Cut) -> Vec<SpindleOrderSpec> {
    let speed_ratio = cut.spindle_speed_rpm / config.cutting.spindle_speed_rpm;
    axis.spindle_orders
        .iter()
        .map(|o| SpindleOrderSpec {
            order: o.order,
            force_n: o.force_n * speed_ratio.powf(o.speed_exponent),
        })
        .collect()
}

/// The structure's state at rest under the static force (where the dynamic force is zero),
/// in the plant's fixed-size state.
fn operating_state(
    truth: &Structure,
    static_force_n: f64,
) -> Result<[f64; MAX_STRUCTURE_STATES], ModelError> {
    let rest = truth.static_state(-static_force_n, 0.0)?;
    let mut state = [0.0; MAX_STRUCTURE_STATES];
    state[..rest.len()].copy_from_slice(&rest);
    Ok(state)
}

/// The truth's fixed-size structure: `continuous` (the structure `truth` with the cut's
/// stiffness, or without) and its exact step over `substep_s`.
fn structure_spec(
    name: &'static str,
    truth: &Structure,
    continuous: &ContinuousStructure,
    substep_s: f64,
) -> Result<StructureSpec, PlantError> {
    let n = continuous.states();
    if n > MAX_STRUCTURE_STATES {
        return Err(PlantError::Model {
            axis: name,
            source: ModelError::Structure {
                reason: format!(
                    "{n} states; the simulated lathe steps at most {MAX_STRUCTURE_STATES}"
                ),
            },
        });
    }
    let mut b_c = DMatrix::zeros(n, 3);
    b_c.set_column(0, &continuous.b_command.column(0));
    b_c.set_column(1, &continuous.b_edge.column(0));
    b_c.set_column(2, &continuous.b_holder.column(0));
    let (a, b) =
        linalg::zoh(&continuous.a, &b_c, substep_s).map_err(|source| PlantError::Numerics {
            axis: name,
            what: "discretizing the truth's tool holder".into(),
            source,
        })?;
    let square = |m: &DMatrix<f64>| {
        std::array::from_fn(|i| {
            std::array::from_fn(|j| if i < n && j < n { m[(i, j)] } else { 0.0 })
        })
    };
    let by_input = |m: &DMatrix<f64>| {
        std::array::from_fn(|k| std::array::from_fn(|i| if i < n { m[(i, k)] } else { 0.0 }))
    };
    let row = |m: &DMatrix<f64>| std::array::from_fn(|j| if j < n { m[(0, j)] } else { 0.0 });
    // The velocity rows: each body's velocity sits right after its displacement.
    let velocity = |m: &DMatrix<f64>| {
        std::array::from_fn(|j| {
            if j < n && j % 2 == 1 && Some(j) != actuator_state(truth) {
                m[(0, j - 1)]
            } else {
                0.0
            }
        })
    };
    Ok(StructureSpec {
        states: n,
        a_c: square(&continuous.a),
        b_c: by_input(&b_c),
        a: square(&a),
        b: by_input(&b),
        c_probe: row(&continuous.c_probe),
        c_probe_velocity: velocity(&continuous.c_probe),
        c_edge: row(&continuous.c_edge),
        c_edge_velocity: velocity(&continuous.c_edge),
        actuator_state: actuator_state(truth),
        natural_frequency_rad_s: 2.0 * std::f64::consts::PI * truth.tool.natural_frequency_hz(),
    })
}

/// The amplifier's force state of `s`, if it has a lag (the last state).
fn actuator_state(s: &Structure) -> Option<usize> {
    s.actuator_bandwidth_hz.map(|_| s.states() - 1)
}

/// The force model for the truth, its output scaled by `depth_ratio` (the force grows with the
/// width of the chip).
fn force_spec(force: &ForceModel, depth_ratio: f64) -> ForceModelSpec {
    let ss = &force.ss;
    let n = ss.states();
    ForceModelSpec {
        a: (0..n)
            .map(|i| (0..n).map(|j| ss.a[(i, j)]).collect())
            .collect(),
        b: (0..n).map(|i| ss.b[(i, 0)]).collect(),
        c: (0..n).map(|j| ss.c[(0, j)] * depth_ratio).collect(),
        d: ss.d[(0, 0)] * depth_ratio,
    }
}

/// A resonator s'' + 2 zeta w s' + w^2 s = w^2 e driven by unit white noise, discretized over one
/// truth step, with the output gain that makes its stationary RMS the configured force.
fn mode_spec(mode: &MachineModeConfig, substep_s: f64) -> Result<ModeSpec, LinalgError> {
    let w = 2.0 * std::f64::consts::PI * mode.frequency_hz;
    let a_c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w * w, -2.0 * mode.damping_ratio * w]);
    let b_c = DMatrix::from_row_slice(2, 1, &[0.0, w * w]);
    let (a, b) = linalg::zoh(&a_c, &b_c, substep_s)?;
    // Stationary covariance of s[k+1] = A s + b e, e ~ N(0, 1): P = A P A' + b b'.
    let p = linalg::solve_stein(&a.transpose(), &(&b * b.transpose()))?;
    let rms = p[(0, 0)].sqrt();
    let gain = if rms > 0.0 {
        mode.force_rms_n / rms
    } else {
        0.0
    };
    Ok(ModeSpec {
        a: [[a[(0, 0)], a[(0, 1)]], [a[(1, 0)], a[(1, 1)]]],
        b: [b[(0, 0)], b[(1, 0)]],
        gain,
    })
}

/// The truth plants the backends of the room build their `Hal` on
/// ([`Truth`](crate::config::backend::Truth)): [`sim_plant_spec_for`].
pub struct TruthPlants;

impl crate::config::backend::Truth for TruthPlants {
    fn plant(
        &self,
        config: &Config,
        seed: u64,
        cutting: bool,
    ) -> Result<SimPlantSpec, Box<dyn std::error::Error + Send + Sync>> {
        let spindle = if cutting {
            Spindle::Cutting
        } else {
            Spindle::Stopped
        };
        Ok(sim_plant_spec_for(config, seed, spindle)?)
    }
}

/// A depth of cut growing linearly over the run, after a steady lead-in at its start depth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DepthRampMm {
    /// The depth at the start, mm.
    pub start_mm: f64,
    /// The depth at the end of the run, mm.
    pub end_mm: f64,
    /// How long the start depth is cut before the depth grows, s (0: it grows from the
    /// start): a shallow lead-in over which the chatter detector learns the stable cut, so
    /// that a short ramp can be cut (how late chatter is seen depends on how fast it grows).
    pub lead_in_s: f64,
}

impl DepthRampMm {
    /// The depth the truth's force models are built at: the middle, where the cut's stiffness
    /// in the structure is exact (`lathe_hal::sim::DepthRamp`).
    pub fn reference_mm(&self) -> f64 {
        0.5 * (self.start_mm + self.end_mm)
    }

    /// The plant's ramp, reaching its end depth at `duration_s`.
    pub fn plant_ramp(&self, duration_s: f64) -> lathe_hal::sim::DepthRamp {
        let r = self.reference_mm();
        lathe_hal::sim::DepthRamp {
            start_ratio: self.start_mm / r,
            end_ratio: self.end_mm / r,
            hold_s: self.lead_in_s,
            duration_s,
        }
    }

    /// The depth at `t_s` of a run of `duration_s`, mm.
    pub fn depth_at_mm(&self, t_s: f64, duration_s: f64) -> f64 {
        self.plant_ramp(duration_s).ratio_at(t_s) * self.reference_mm()
    }

    /// The ramp after a lead-in of `lead_in_s` in a run of `duration_s`: the lead-in must leave
    /// the depth time to grow.
    pub fn with_lead_in(self, lead_in_s: f64, duration_s: f64) -> Result<Self, String> {
        if lead_in_s.is_finite() && (0.0..duration_s).contains(&lead_in_s) {
            Ok(Self { lead_in_s, ..self })
        } else {
            Err(format!(
                "--lead-in-s {lead_in_s}: expected 0 <= lead-in < the run's {duration_s} s, so that the depth grows"
            ))
        }
    }

    /// `A:B` with 0 < A, B finite.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (a, b) = s
            .split_once(':')
            .ok_or_else(|| format!("{s:?}: expected START:END in mm, e.g. 0.02:0.1"))?;
        let num = |v: &str| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| format!("{v:?} in {s:?}: expected a depth in mm, finite and > 0"))
        };
        Ok(Self {
            start_mm: num(a)?,
            end_mm: num(b)?,
            lead_in_s: 0.0,
        })
    }
}
