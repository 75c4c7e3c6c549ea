//! The CLI subcommands, one module each: each takes its one clap-derived argument struct
//! (dispatched by [`crate::cli`]) and calls the library; the longer jobs live there
//! ([`crate::pipelines`], [`crate::monitor`], [`lathe_hal::can::conformance`], [`crate::commission`]).
//! Where a command's output is text, its `run` returns it, so the commands are testable without
//! a terminal. The commands never import [`crate::cli`] (shared arguments are in
//! [`crate::cli_args`]), so that the top-level modules have no cycle.

pub mod can_conformance;
pub mod can_device;
pub mod check;
pub mod commission;
pub mod dare;
pub mod design;
pub mod disturbance_fit;
pub mod experiment;
pub mod gateway;
pub mod generate_docs;
pub mod identify;
pub mod lobes;
pub mod microhardness;
pub mod monitor;
pub mod plan;
pub mod run;
pub mod simulate;
