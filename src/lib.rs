//! lathe-avc: active vibration control of a lathe's cutting tool.
//!
//! The library follows the paper's structure (El-Sinawi, "Modeling and Control of
//! Cutter Vibration ..."), one module per concern:
//!
//! | module | what it is | paper |
//! | --- | --- | --- |
//! | [`config`] | the TOML configuration, parsed and validated | all parameters |
//! | [`model_config`] | the configuration's tables as the models of `lathe-design` (linear algebra and models live there) | eqs. 23-28 |
//! | [`chatter`] | the stability lobes of a configuration, passive and controlled, and the configured cut against them | beyond the paper |
//! | [`identify`] | force-model identification: ARX, NARX, Hammerstein-Wiener, subspace; linearization; virtual experiment; the disturbance fit (the `lathe-identify` crate, with [`spectrum`] and [`record_csv`]) | section 3, eqs. 19-24, 28, A.1-A.5 |
//! | [`pipelines`] | what a command runs, from its arguments to its outputs (identification, disturbance fit) | section 3 |
//! | [`commands`] | the CLI subcommands: thin adapters returning their output text | |
//! | [`monitor`] | the `monitor` session: live telemetry as a scope, JSON, status or CSV | |
//! | [`telemetry`] | the `monitor` scope, and `[telemetry]` as `lathe-telemetry` settings (the transport is that crate) | |
//!
//! The real-time path is the `lathe-control` crate (the law, the loop, the supervisor) over a
//! `lathe-hal` backend; everything here runs before the loop starts or in non-real-time threads.
#![warn(missing_docs)]

pub mod chatter;
pub mod cli;
pub mod cli_args;
pub mod commands;
pub mod commission;
pub mod config;
pub mod design;
pub mod logging;
pub mod model_config;
pub mod monitor;
pub mod pipelines;
pub mod plan;
pub mod plant;
pub mod realtime;
pub mod report;
pub mod study;
pub mod telemetry;
pub mod timing;

// Identification, spectra and the DAQ CSV reader are the lathe-identify crate; the app and its
// tests keep their paths (`crate::identify`, `crate::spectrum`, `crate::record_csv`).
pub use lathe_identify as identify;
pub use lathe_identify::{record_csv, spectrum};
