//! The controller design (section 4): per axis, the augmented model (eq. 26) with the
//! disturbance model and the actuation delay, the LQR gain K_R and the steady-state Kalman
//! gains (eq. 27), and the checks that the whole P-LQG loop of figure 7 is stable. Then the
//! loop's robustness: margins, the mismatch screen, and the variance the loop should reach.
//! Runs before the loop; allocation is fine here.

mod axis;
mod intersample;
mod law;
mod margins;
mod performance;
mod robustness;
mod screen;

pub use axis::{AxisDesign, DesignError, design_axis};
pub use intersample::{IntersampleWeights, intersample_weights};
pub use law::{ControllerSystem, LawMatrices};
pub use margins::{LoopGain, LoopResponse, Margins, margins, margins_of};
pub use performance::{Prediction, ProbeNoise, predict};
pub use robustness::{AxisRobustness, Robustness};
pub use screen::{
    Screen, ScreenPoint, ScreenResult, TruthPerturbation, perturbed_truth, screen, screen_points,
};

use crate::config::Config;
use crate::timing::{ActuationDelay, controller_delay};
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
    let radial = design_axis(rn, radial, &config.controller, delay.delay_s)?;
    let tangential = design_axis(tn, tangential, &config.controller, delay.delay_s)?;
    Ok(Design {
        loop_rate_hz: config.controller.loop_rate_hz,
        delay,
        axes: [radial, tangential],
    })
}
