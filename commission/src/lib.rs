//! The numerics of commissioning (`lathe-avc commission`): [`excitation`] designs the periodic
//! multisine per axis within the force and stroke limits, [`frf`] estimates the frequency
//! response from the record, [`fit`] fits the tool holder's parameters to it, [`compliance`]
//! turns the measured responses into the holder's compliances (passive and with the loop
//! closed) and [`noise`] measures the probe's noise floor. Numerics only: the HAL run, the
//! configuration, the report and the figures are the app's (`lathe-avc`).
#![warn(missing_docs)]

pub mod compliance;
pub mod excitation;
pub mod fit;
pub mod frf;
pub mod noise;
