//! The control law of figure 7, once, for the simulator and the daemon alike.
//!
//! Per axis and per tick (current-estimator form of the Kalman filter):
//! 1. measurement update: x_f = x_pred + M (y - C x_pred), skipped when no fresh finite reading;
//! 2. LQG force u_lqg = -K_R x_f; proportional loop u_p = -P y on the position error (setpoint:
//!    the nominal position, 0);
//! 3. saturation at the actuator's force limit, and a stroke guard that will not push the tool
//!    further into an end stop; anti-windup by construction: the estimator is fed the force
//!    actually applied, and the law has no integrator of its own;
//! 4. prediction x_pred = A x_f + B u_applied.
//!
//! Fixed-size nalgebra matrices; a tick never allocates and never panics.

mod axis_law;
mod controller;

pub use axis_law::{AxisGains, AxisLaw, AxisOutput, Demand, MAX_STATES};
pub use controller::{AxisController, AxisLawMatrices, ControlError, Controller};
