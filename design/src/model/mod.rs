//! The plant models of the paper: the tool-actuator assembly (eq. 25) and the tool holder's
//! structure around it (the amplifier's bandwidth, the tool's own modes), the linearized
//! cutting-force model (eqs. 23, 28), the controller's disturbance model, the actuation delay
//! and their augmentation (eq. 26), all discrete at the loop rate.

mod augmented;
mod delay;
mod disturbance;
mod error;
mod force_model;
mod state_space;
mod structure;
mod tool_actuator;

pub use augmented::{
    Augmentation, AugmentedModel, AugmentedParts, RolloffOutput, StateLayout, coupled_structure,
};
pub use delay::{DelayedZoh, InputDelay, MAX_DELAY_TICKS, discretize_delayed};
pub use disturbance::{
    DiscreteDisturbance, DisturbanceModel, GaussMarkov, ProbeResonator, Resonator,
};
pub use error::ModelError;
pub use force_model::{ForceModel, ForceModelRows, MINIMAL_REALIZATION_RTOL, Realization};
pub use state_space::DiscreteStateSpace;
pub use structure::{
    ContinuousStructure, MAX_STRUCTURE_STATES, MAX_TOOL_MODES, Structure, ToolMode,
};
pub use tool_actuator::ToolActuator;

#[cfg(test)]
pub(crate) use structure::shank_mode;
