//! The plant the protocol tests run over.

use crate::sim::SimPlantSpec;

/// A plant that holds still (identity dynamics, no noise, no disturbance): the tests
/// here are about the protocol, and the truth records the force applied.
#[cfg(test)]
pub(crate) fn still_plant_spec() -> SimPlantSpec {
    use crate::sim::{AxisPlantSpec, ForceModelSpec, MicrohardnessSpec, ProbeSpec};
    let axis = AxisPlantSpec {
        tool_a_c: [[0.0, 0.0], [0.0, 0.0]],
        tool_b_c: [0.0, 0.0],
        tool_a: [[1.0, 0.0], [0.0, 1.0]],
        tool_b: [0.0, 0.0],
        stiffness_in_tool_n_per_m: 0.0,
        stroke_limit_m: 25e-6,
        force_limit_n: 365.0,
        force_model: ForceModelSpec {
            a: vec![vec![0.0]],
            b: vec![0.0],
            c: vec![0.0],
            d: 0.0,
        },
        static_force_n: 0.0,
        operating_point_m: 0.0,
        cutting_force_feedback: false,
        modes: Vec::new(),
        probe: ProbeSpec {
            relative_noise: 0.0,
            noise_floor_m: 0.0,
            resolution_m: 1e-9,
            range_m: 1e-4,
        },
    };
    SimPlantSpec {
        tick_s: 1.0 / 2800.0,
        oversample: 1,
        seed: 1,
        actuation_delay_s: 0.0,
        axes: [axis.clone(), axis],
        microhardness: MicrohardnessSpec {
            mean_hv: 100.0,
            sigma_s_hv: 0.0,
            hold_s: 1.0,
        },
    }
}
