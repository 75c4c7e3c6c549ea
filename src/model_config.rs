//! The configuration's tables turned into the models of `lathe-design` (which knows no
//! configuration): the tool-actuator and the structure around it, the force model at the loop
//! rate, the disturbance model and the augmentation.

use crate::config::{self, AxisConfig, DisturbanceModelConfig, ForceModelConfig, ToolConfig};
use lathe_design::model::{
    Augmentation, DisturbanceModel, ForceModel, ForceModelRows, GaussMarkov, ModelError,
    ProbeResonator, Resonator, Structure, ToolActuator, ToolMode,
};

/// From the `[axes.<name>.tool]` table.
pub fn tool_actuator(c: &ToolConfig) -> ToolActuator {
    ToolActuator {
        mass_kg: c.mass_kg,
        stiffness_n_per_m: c.stiffness_n_per_m,
        damping_n_s_per_m: c.damping_n_s_per_m,
    }
}

/// The structure the design models: eq. 25 and the amplifier's bandwidth (the tool's own modes
/// are the truth's, which the controller never reads).
pub fn design_structure(axis: &AxisConfig) -> Structure {
    Structure {
        actuator_bandwidth_hz: axis.actuator.bandwidth_hz,
        ..Structure::rigid(tool_actuator(&axis.tool))
    }
}

/// The configured `[[axes.<name>.tool_mode]]` tables.
pub fn tool_modes(axis: &AxisConfig) -> Vec<ToolMode> {
    axis.tool_modes
        .iter()
        .map(|m| ToolMode {
            frequency_hz: m.frequency_hz,
            damping_ratio: m.damping_ratio,
            mass_kg: m.mass_kg,
            probe_fraction: m.probe_fraction,
        })
        .collect()
}

/// The force model of a `[force_model]` table at `loop_rate_hz` (resampled when it was
/// identified at another rate).
pub fn force_model(c: &ForceModelConfig, loop_rate_hz: f64) -> Result<ForceModel, ModelError> {
    let rows = ForceModelRows {
        sample_rate_hz: c.sample_rate_hz,
        a: &c.a,
        b: &c.b,
        c: &c.c,
        d: &c.d,
        output_scale: c.output_scale,
        static_force_n: c.static_force_n,
    };
    ForceModel::from_rows(&rows, loop_rate_hz)
}

/// The force model of a configured axis at the loop rate, for a cut `depth_mm` deep: the
/// identified model's force (static and dynamic) times the depth over the depth it was
/// identified at (`force_model.identified_depth_of_cut_mm`, or `depth_mm` itself).
pub fn force_model_of_axis(
    axis: &AxisConfig,
    loop_rate_hz: f64,
    depth_mm: f64,
) -> Result<ForceModel, ModelError> {
    let config = axis.force_model().ok_or(ModelError::MissingForceModel)?;
    let model = force_model(config, loop_rate_hz)?;
    let ratio = depth_mm / config.identified_depth_of_cut_mm.unwrap_or(depth_mm);
    Ok(if ratio == 1.0 {
        model
    } else {
        model.scaled(ratio)
    })
}

/// From the `[axes.<name>.disturbance_model]` table.
pub fn disturbance_model(c: &DisturbanceModelConfig) -> DisturbanceModel {
    DisturbanceModel {
        resonators: c
            .resonators
            .iter()
            .map(|r| Resonator {
                frequency_hz: r.frequency_hz,
                damping_ratio: r.damping_ratio,
                force_rms_n: r.force_rms_n,
            })
            .collect(),
        probe_resonators: c
            .probe_resonators
            .iter()
            .map(|r| ProbeResonator {
                frequency_hz: r.frequency_hz,
                damping_ratio: r.damping_ratio,
                rms_m: r.rms_m,
            })
            .collect(),
        hardness: match (c.hardness_time_constant_s, c.hardness_force_rms_n) {
            (Some(time_constant_s), Some(force_rms_n)) => Some(GaussMarkov {
                time_constant_s,
                force_rms_n,
            }),
            _ => None,
        },
        bias_drift_n_per_sqrt_s: c.bias_drift_n_per_sqrt_s,
    }
}

/// `controller.augmentation`.
pub fn augmentation(a: config::Augmentation) -> Augmentation {
    match a {
        config::Augmentation::Coupled => Augmentation::Coupled,
        config::Augmentation::Literal => Augmentation::Literal,
    }
}
