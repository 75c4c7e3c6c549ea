//! The plant the protocol tests run over.

use crate::sim::SimPlantSpec;

/// A plant that holds still (identity dynamics, no noise, no disturbance): the tests
/// here are about the protocol, and the truth records the force applied.
#[cfg(test)]
pub(crate) fn still_plant_spec() -> SimPlantSpec {
    use crate::sim::{
        AxisPlantSpec, ForceModelSpec, MAX_STRUCTURE_STATES, MicrohardnessSpec, ProbeSpec,
        RegenerationSpec, StructureSpec,
    };
    let mut identity = [[0.0; MAX_STRUCTURE_STATES]; MAX_STRUCTURE_STATES];
    for (i, row) in identity.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let mut c_probe = [0.0; MAX_STRUCTURE_STATES];
    c_probe[0] = 1.0;
    let axis = AxisPlantSpec {
        structure: StructureSpec {
            states: 2,
            a_c: [[0.0; MAX_STRUCTURE_STATES]; MAX_STRUCTURE_STATES],
            b_c: [[0.0; MAX_STRUCTURE_STATES]; 3],
            a: identity,
            b: [[0.0; MAX_STRUCTURE_STATES]; 3],
            c_probe,
            c_probe_velocity: [0.0; MAX_STRUCTURE_STATES],
            c_edge: c_probe,
            c_edge_velocity: [0.0; MAX_STRUCTURE_STATES],
            actuator_state: None,
            natural_frequency_rad_s: 1.0,
        },
        edge_stiffness_n_per_m: 0.0,
        stroke_limit_m: 25e-6,
        force_limit_n: 365.0,
        hysteresis_fraction: 0.0,
        force_model: ForceModelSpec {
            a: vec![vec![0.0]],
            b: vec![0.0],
            c: vec![0.0],
            d: 0.0,
        },
        static_force_n: 0.0,
        operating_state: [0.0; MAX_STRUCTURE_STATES],
        cutting_force_feedback: false,
        regeneration: RegenerationSpec {
            overlap: 0.0,
            chip_reserve_m: f64::INFINITY,
        },
        modes: Vec::new(),
        spindle_orders: Vec::new(),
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
        spindle_period_s: 0.0,
        spindle_wander: Default::default(),
        axes: [axis.clone(), axis],
        microhardness: MicrohardnessSpec {
            mean_hv: 100.0,
            sigma_s_hv: 0.0,
            hold_s: 1.0,
        },
        depth_ramp: None,
    }
}
