//! The controller design of a configuration: the numerics are `lathe_design::plqg`
//! (re-exported here); this module turns `[axes.<name>]` and `[controller]` into its inputs,
//! designs both axes with the configured delay ([`crate::actuation_delay`]), builds the controller and
//! assesses the design's robustness against the configured probes. Runs before the loop.

mod robustness;

pub use lathe_design::plqg::*;
pub use robustness::{AxisRobustness, Robustness};

use crate::actuation_delay::{ActuationDelay, controller_delay};
use crate::config::{AxisConfig, Config, ControllerConfig, ProbeConfig};
use crate::model_config::{augmentation, design_structure, disturbance_model, force_model_of_axis};
use lathe_control::{ControlError, Controller};
use lathe_hal::AXES;

/// The design of both axes at the loop rate.
#[derive(Debug, Clone)]
pub struct Design {
    /// The loop rate the design is discrete at, Hz.
    pub loop_rate_hz: f64,
    /// The sample-to-actuation delay it is designed for.
    pub delay: ActuationDelay,
    /// Radial, tangential.
    pub axes: [AxisDesign; AXES],
}

impl Design {
    /// The controller that runs this design (both axes' laws, fixed-size).
    pub fn controller(&self) -> Result<Controller, ControlError> {
        let [r, t] = &self.axes;
        Controller::new(&[r.law_matrices(), t.law_matrices()])
    }
}

/// Designs both axes from a validated configuration.
pub fn design(config: &Config) -> Result<Design, DesignError> {
    let delay = controller_delay(config);
    let [(rn, radial), (tn, tangential)] = config.axes.iter();
    let depth = config.cutting.depth_of_cut_mm;
    let radial = design_configured_axis(rn, radial, &config.controller, depth, delay.delay_s)?;
    let tangential =
        design_configured_axis(tn, tangential, &config.controller, depth, delay.delay_s)?;
    Ok(Design {
        loop_rate_hz: config.controller.loop_rate_hz,
        delay,
        axes: [radial, tangential],
    })
}

/// Designs the configured axis `name` for a cut `depth_mm` deep with the sample-to-actuation
/// delay `delay_s`.
pub fn design_configured_axis(
    name: &'static str,
    axis: &AxisConfig,
    controller: &ControllerConfig,
    depth_mm: f64,
    delay_s: f64,
) -> Result<AxisDesign, DesignError> {
    let force = force_model_of_axis(axis, controller.loop_rate_hz, depth_mm)
        .map_err(|source| DesignError::Model { axis: name, source })?;
    let l = &axis.lqg;
    let spec = AxisSpec {
        structure: design_structure(axis),
        force,
        disturbance: axis
            .disturbance_model
            .as_ref()
            .map(disturbance_model)
            .unwrap_or_default(),
        augmentation: augmentation(controller.augmentation),
        lqg: LqgWeights {
            displacement_weight_per_m2: l.displacement_weight_per_m2,
            velocity_weight_s2_per_m2: l.velocity_weight_s2_per_m2,
            cutting_force_weight_per_n2: l.cutting_force_weight_per_n2,
            intersample_cost: l.intersample_cost,
            control_force_weight_per_n2: l.control_force_weight_per_n2,
            process_noise_force_n: l.process_noise_force_n,
            measurement_noise_m: l.measurement_noise_m,
            control_rolloff_hz: l.control_rolloff_hz,
            control_rolloff_weight_per_n2: l.control_rolloff_weight_per_n2,
        },
        proportional_gain_n_per_m: axis.proportional_gain_n_per_m,
        force_limit_n: axis.actuator.force_limit_n,
        stroke_limit_m: axis.actuator.stroke_limit_m(),
    };
    design_axis(name, spec, controller.loop_rate_hz, delay_s)
}

/// The probe error model of `[axes.<axis>.probe]`.
pub fn probe_noise(p: &ProbeConfig) -> ProbeNoise {
    ProbeNoise {
        floor_m: p.noise_floor_m,
        relative_noise: p.relative_noise,
        resolution_m: p.resolution_m,
    }
}

/// The force model's reduction in words, when the design removed states from it (`given`
/// states as configured, `used` after the reduction, `bound_n_per_m` the bound on the change
/// of its response): what `check`, `design` and `run` say.
pub fn reduction_text(given: usize, used: usize, bound_n_per_m: f64) -> Option<String> {
    (used < given).then(|| {
        format!(
            "{given} states as given, {used} used: {} removed as uncontrollable, unobservable or cancelled by a zero (Hankel singular value at most {:e} of the largest; the response changes by at most {bound_n_per_m:.3e} N/m)",
            given - used,
            lathe_design::model::MINIMAL_REALIZATION_RTOL,
        )
    })
}

/// [`reduction_text`] of a designed axis's force model.
pub fn force_reduction_text(axis: &AxisDesign) -> Option<String> {
    let r = axis.force.realization.as_ref()?;
    reduction_text(r.states_given, axis.force.states(), r.error_bound_n_per_m)
}
