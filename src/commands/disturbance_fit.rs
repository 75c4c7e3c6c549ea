//! `lathe-avc disturbance-fit`: runs the fit ([`crate::pipelines::disturbance_fit`]) and
//! returns what to print.

use crate::pipelines::disturbance_fit::{self as pipeline, DisturbanceFitError};

pub use crate::pipelines::disturbance_fit::DisturbanceFitArgs;

/// Runs `lathe-avc disturbance-fit`; returns what to print.
pub fn run(args: &DisturbanceFitArgs) -> Result<String, DisturbanceFitError> {
    pipeline::run(args)
}
