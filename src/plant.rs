//! Builds the simulated lathe (the truth plant of `lathe_hal::sim`) from a configuration:
//! exact discretizations at the truth step, the force model at the loop rate, the base-force
//! resonators scaled to their RMS, and the microhardness process of section 2.

use crate::config::{AxisConfig, Config, MachineModeConfig};
use crate::microhardness::{self, Correlation, SampleGeometry};
use lathe_design::linalg::{self, LinalgError};
use lathe_design::model::{ForceModel, ModelError, ToolActuator};
use lathe_hal::sim::{
    AxisPlantSpec, ForceModelSpec, MicrohardnessSpec, ModeSpec, ProbeSpec, SimPlantSpec,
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

/// The truth plant of `config`, cutting, seeded with `seed`.
pub fn sim_plant_spec(config: &Config, seed: u64) -> Result<SimPlantSpec, PlantError> {
    sim_plant_spec_for(config, seed, Spindle::Cutting)
}

/// The truth plant of `config` with the spindle `spindle`, seeded with `seed`.
pub fn sim_plant_spec_for(
    config: &Config,
    seed: u64,
    spindle: Spindle,
) -> Result<SimPlantSpec, PlantError> {
    let mut spec = cutting_spec(config, seed)?;
    if spindle == Spindle::Stopped {
        for axis in &mut spec.axes {
            axis.static_force_n = 0.0;
            axis.operating_point_m = 0.0;
            axis.cutting_force_feedback = false;
            axis.stiffness_in_tool_n_per_m = 0.0;
            axis.force_model = lathe_hal::sim::ForceModelSpec {
                a: vec![vec![0.0]],
                b: vec![0.0],
                c: vec![0.0],
                d: 0.0,
            };
            for m in &mut axis.modes {
                m.gain *= config.sim.idle_vibration_factor;
            }
        }
        // Without the cut the tool has only the actuator's stiffness.
        rebuild_tool_without_cut(config, &mut spec)?;
    }
    Ok(spec)
}

/// The tool matrices of every axis, for the actuator's stiffness alone.
fn rebuild_tool_without_cut(config: &Config, spec: &mut SimPlantSpec) -> Result<(), PlantError> {
    let substep_s = spec.tick_s / f64::from(spec.oversample.max(1));
    for ((name, axis), a) in config.axes.iter().into_iter().zip(spec.axes.iter_mut()) {
        let truth = truth_tool(config, axis);
        let (a_c, b_c) = truth.continuous();
        let (ad, bd) =
            linalg::zoh(&a_c, &b_c, substep_s).map_err(|source| PlantError::Numerics {
                axis: name,
                what: "discretizing the truth tool model".into(),
                source,
            })?;
        a.tool_a_c = [[a_c[(0, 0)], a_c[(0, 1)]], [a_c[(1, 0)], a_c[(1, 1)]]];
        a.tool_b_c = [b_c[(0, 0)], b_c[(1, 0)]];
        a.tool_a = [[ad[(0, 0)], ad[(0, 1)]], [ad[(1, 0)], ad[(1, 1)]]];
        a.tool_b = [bd[(0, 0)], bd[(1, 0)]];
    }
    Ok(())
}

/// The truth's tool-actuator: the model's with the mismatch factors of `[sim]`.
fn truth_tool(config: &Config, axis: &AxisConfig) -> ToolActuator {
    let model = crate::model_config::tool_actuator(&axis.tool);
    ToolActuator {
        mass_kg: model.mass_kg * config.sim.mass_factor,
        stiffness_n_per_m: model.stiffness_n_per_m * config.sim.stiffness_factor,
        damping_n_s_per_m: model.damping_n_s_per_m,
    }
}

fn cutting_spec(config: &Config, seed: u64) -> Result<SimPlantSpec, PlantError> {
    let tick_s = 1.0 / config.controller.loop_rate_hz;
    let oversample = config.sim.oversample.max(1);
    let substep_s = tick_s / f64::from(oversample);
    let actuation_delay_s = crate::timing::truth_delay(config).delay_s;
    let [(rn, r), (tn, t)] = config.axes.iter();
    let axes = [
        axis_spec(config, rn, r, substep_s)?,
        axis_spec(config, tn, t, substep_s)?,
    ];
    Ok(SimPlantSpec {
        tick_s,
        oversample,
        seed,
        actuation_delay_s,
        axes,
        microhardness: microhardness_spec(config)?,
    })
}

/// Section 2: sigma_s from eq. 17 for the sample box of the cutting conditions, and the time
/// one sample takes to pass under the tool.
pub fn microhardness_spec(config: &Config) -> Result<MicrohardnessSpec, PlantError> {
    let m = &config.microhardness;
    let c = &config.cutting;
    let geom = SampleGeometry::from_cutting(
        c.workpiece_diameter_mm * 1e-3,
        c.feed_mm_per_rev * 1e-3,
        c.depth_of_cut_mm * 1e-3,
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
        hold_s: microhardness::sample_hold_time_s(c.spindle_speed_rpm, m.samples_per_rev)?,
    })
}

fn axis_spec(
    config: &Config,
    name: &'static str,
    axis: &AxisConfig,
    substep_s: f64,
) -> Result<AxisPlantSpec, PlantError> {
    let numerics = |what: &str| {
        let what = what.to_string();
        move |source| PlantError::Numerics {
            axis: name,
            what,
            source,
        }
    };
    // Model mismatch: the truth may differ from the design model.
    let truth = truth_tool(config, axis);
    let force = crate::model_config::force_model_of_axis(axis, config.controller.loop_rate_hz)
        .map_err(|source| PlantError::Model { axis: name, source })?;
    // The cutting force's feed-through is a stiffness: when the force acts on the tool, it is
    // integrated with the tool's own, continuously.
    let stiffness_in_tool_n_per_m = if config.sim.cutting_force_feedback {
        force.ss.d[(0, 0)]
    } else {
        0.0
    };
    let with_cut = ToolActuator {
        stiffness_n_per_m: truth.stiffness_n_per_m + stiffness_in_tool_n_per_m,
        ..truth
    };
    let (a_c, b_c) = with_cut.continuous();
    let (a, b) = linalg::zoh(&a_c, &b_c, substep_s)
        .map_err(numerics("discretizing the truth tool model"))?;
    let modes = axis
        .machine_modes
        .iter()
        .map(|m| mode_spec(m, substep_s).map_err(numerics("discretizing a machine mode")))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(AxisPlantSpec {
        tool_a_c: [[a_c[(0, 0)], a_c[(0, 1)]], [a_c[(1, 0)], a_c[(1, 1)]]],
        tool_b_c: [b_c[(0, 0)], b_c[(1, 0)]],
        tool_a: [[a[(0, 0)], a[(0, 1)]], [a[(1, 0)], a[(1, 1)]]],
        tool_b: [b[(0, 0)], b[(1, 0)]],
        stiffness_in_tool_n_per_m,
        stroke_limit_m: axis.actuator.stroke_limit_m(),
        force_limit_n: axis.actuator.force_limit_n,
        force_model: force_spec(&force),
        static_force_n: force.static_force_n,
        // At rest under the static force the dynamic force is zero: x_op = -F0 / k.
        operating_point_m: -force.static_force_n / truth.stiffness_n_per_m,
        cutting_force_feedback: config.sim.cutting_force_feedback,
        modes,
        probe: ProbeSpec {
            relative_noise: axis.probe.relative_noise,
            noise_floor_m: axis.probe.noise_floor_m * config.sim.probe_noise_factor,
            resolution_m: axis.probe.resolution_m,
            range_m: axis.probe.range_m,
        },
    })
}

fn force_spec(force: &ForceModel) -> ForceModelSpec {
    let ss = &force.ss;
    let n = ss.states();
    ForceModelSpec {
        a: (0..n)
            .map(|i| (0..n).map(|j| ss.a[(i, j)]).collect())
            .collect(),
        b: (0..n).map(|i| ss.b[(i, 0)]).collect(),
        c: (0..n).map(|j| ss.c[(0, j)]).collect(),
        d: ss.d[(0, 0)],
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
