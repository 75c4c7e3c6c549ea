//! Eq. 25: the tool and its mount on the actuator, a mass-spring-damper.

use super::{DiscreteStateSpace, ModelError};
use crate::linalg;
use nalgebra::DMatrix;

/// m x'' + b x' + k x = F: state [x (m), v (m/s)], input force F (N), output x (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolActuator {
    /// Moving mass, kg.
    pub mass_kg: f64,
    /// Actuator stiffness k_ac, N/m.
    pub stiffness_n_per_m: f64,
    /// Actuator damping b_ac, N s/m.
    pub damping_n_s_per_m: f64,
}

impl ToolActuator {
    /// Undamped natural frequency, Hz.
    pub fn natural_frequency_hz(&self) -> f64 {
        (self.stiffness_n_per_m / self.mass_kg).sqrt() / (2.0 * std::f64::consts::PI)
    }

    /// Damping ratio, dimensionless.
    pub fn damping_ratio(&self) -> f64 {
        self.damping_n_s_per_m / (2.0 * (self.stiffness_n_per_m * self.mass_kg).sqrt())
    }

    /// A_cr and B_cr of eq. 25.
    pub fn continuous(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let m = self.mass_kg;
        let a = DMatrix::from_row_slice(
            2,
            2,
            &[
                0.0,
                1.0,
                -self.stiffness_n_per_m / m,
                -self.damping_n_s_per_m / m,
            ],
        );
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / m]);
        (a, b)
    }

    /// Exact zero-order-hold discretization at period `ts_s`; output x.
    pub fn discretize(&self, ts_s: f64) -> Result<DiscreteStateSpace, ModelError> {
        let (a_c, b_c) = self.continuous();
        let (a, b) = linalg::zoh(&a_c, &b_c, ts_s).map_err(|source| ModelError::Numerics {
            what: "discretizing the tool-actuator model (eq. 25)".into(),
            source,
        })?;
        Ok(DiscreteStateSpace {
            a,
            b,
            c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            d: DMatrix::zeros(1, 1),
            ts_s,
        })
    }
}
