//! The controller design (section 4): per axis, the augmented model (eq. 26) with the
//! disturbance model and the actuation delay, the LQR gain K_R and the steady-state Kalman
//! gains (eq. 27), and the checks that the whole P-LQG loop of figure 7 is stable. Then the
//! loop's robustness: margins, the mismatch screen, and the variance the loop should reach.
//! The law leaves as `lathe_control::AxisLawMatrices` ([`AxisDesign::law_matrices`]).

mod axis;
mod intersample;
mod law;
mod margins;
mod performance;
mod screen;

pub use axis::{AxisDesign, AxisSpec, DesignError, LqgWeights, design_axis};
pub use intersample::{IntersampleWeights, intersample_weights};
pub use law::{ControllerSystem, LawMatrices};
pub use margins::{LoopGain, LoopResponse, Margins, margins, margins_of};
pub use performance::{Prediction, ProbeNoise, predict};
pub use screen::{
    Screen, ScreenPoint, ScreenResult, ScreenTruth, TruthPerturbation, machine_points,
    perturbed_structure, perturbed_truth, screen, screen_points,
};
