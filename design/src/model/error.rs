use crate::linalg::LinalgError;

/// Why a model could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A matrix given as rows has the wrong shape.
    #[error("{what}: expected a {rows} x {cols} matrix")]
    Shape {
        /// Which matrix.
        what: String,
        /// Expected rows.
        rows: usize,
        /// Expected columns.
        cols: usize,
    },
    /// The force model cannot be brought to the loop rate.
    #[error(
        "the force model was identified at {model_rate_hz} Hz and the loop runs at {loop_rate_hz} Hz; resampling it failed: {source}"
    )]
    Resample {
        /// The model's rate, Hz.
        model_rate_hz: f64,
        /// The loop's rate, Hz.
        loop_rate_hz: f64,
        /// What the numerics said.
        source: LinalgError,
    },
    /// A discretization or other numerical step failed.
    #[error("{what}: {source}")]
    Numerics {
        /// Which step.
        what: String,
        /// What the numerics said.
        source: LinalgError,
    },
    /// The axis has neither `[force_model]` nor `force_model_file` (the loader normally refuses
    /// that first).
    #[error("no force model: give a [force_model] table or force_model_file")]
    MissingForceModel,
    /// The sample-to-actuation delay cannot be modelled.
    #[error("actuation delay {delay_s} s at a tick of {tick_s} s: {reason}")]
    Delay {
        /// The delay, s.
        delay_s: f64,
        /// The tick, s.
        tick_s: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The tool holder's structure is not physical.
    #[error("the tool holder's structure: {reason}")]
    Structure {
        /// What is wrong with it.
        reason: String,
    },
    /// The augmented model has more states than the fixed-size controller supports.
    #[error("the augmented model has {states} states; the controller supports at most {max}")]
    TooManyStates {
        /// States needed.
        states: usize,
        /// The limit.
        max: usize,
    },
}
