//! The logic of the CLI subcommands, one module each (argument parsing is in [`crate::cli`]).
//! Where a command's output is text, its `run` returns it, so the commands are testable without
//! a terminal.

pub mod can_conformance;
pub mod can_device;
pub mod check;
pub mod commission;
pub mod dare;
pub mod design;
pub mod disturbance_fit;
pub mod experiment;
pub mod identify;
pub mod microhardness;
pub mod monitor;
pub mod plan;
pub mod run;
pub mod simulate;
