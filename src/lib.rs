//! lathe-avc: active vibration control of a lathe's cutting tool.
//!
//! The library follows the paper's structure (El-Sinawi, "Modeling and Control of
//! Cutter Vibration ..."), one module per concern:
//!
//! | module | what it is | paper |
//! | --- | --- | --- |
//! | [`config`] | the TOML configuration, parsed and validated; the backend room (`config::backend`) | all parameters |
//! | [`model_config`] | the configuration's tables as the models of `lathe-design` (linear algebra and models live there) | eqs. 23-28 |
//! | [`actuation_delay`] | the delay model: the sample-to-actuation delay the law is designed for and the one the simulated lathe applies, each with its source | |
//! | [`config_design`] | a configuration's controller design: the axes' inputs, the delay, the controller, robustness (the numerics are `lathe_design::plqg`) | section 4, eq. 27 |
//! | [`plant`] | the simulated lathe (the truth plant of `lathe_hal::sim`) built from a configuration | |
//! | [`chatter`] | the stability lobes of a configuration, passive and controlled, and the configured cut against them | beyond the paper |
//! | [`plan`] | the CAN rate planner: per cycle mode and rate, the bus load, the delay, the prediction, the screen | |
//! | [`study`] | the study of section 6: passive vs controlled runs on the simulated lathe, metrics, figures; the chatter and detection checks | section 6, figures 8-12 |
//! | [`commission`] | commissioning through the HAL: the recordings, the closed-loop run, the report and figures (the numerics are `lathe-commission`) | |
//! | [`identify`], [`spectrum`], [`record_csv`] | the `lathe-identify` crate: force-model identification, Welch spectra, the DAQ CSV reader | section 3, eqs. 19-24, 28, A.1-A.5 |
//! | [`pipelines`] | what a command runs, from its arguments to its outputs (identification, disturbance fit, lobes) | section 3 |
//! | [`realtime`] | the daemon: configuration -> design -> controller -> loop -> HAL; the instance lock | |
//! | [`monitor`] | the `monitor` session: live telemetry as a scope, JSON, status or CSV | |
//! | [`cli`] | the command line: parsing and dispatch | |
//! | [`cli_args`] | the arguments and value parsers shared by subcommands | |
//! | [`commands`] | the CLI subcommands: thin adapters returning their output text | |
//! | [`logging`] | the process's log output (stderr, or the scope's view) | |
//! | [`report`] | how the binary reports an error (each cause once) and whether log lines are coloured | |
//!
//! The figures are the `lathe-plot` crate, the CAN device conformance kit is
//! `lathe_hal::can::conformance`, the microhardness model (section 2) is
//! `lathe_design::microhardness`.
//!
//! The real-time path is the `lathe-control` crate (the law, the loop, the supervisor) over a
//! `lathe-hal` backend; everything here runs before the loop starts or in non-real-time threads.
#![warn(missing_docs)]

pub mod actuation_delay;
pub mod chatter;
pub mod cli;
pub mod cli_args;
pub mod commands;
pub mod commission;
pub mod config;
pub mod config_design;
pub mod logging;
pub mod model_config;
pub mod monitor;
pub mod pipelines;
pub mod plan;
pub mod plant;
pub mod realtime;
pub mod report;
pub mod study;

// Identification, spectra and the DAQ CSV reader are the lathe-identify crate, named here as the
// app's modules name them (`crate::identify`, `crate::spectrum`, `crate::record_csv`).
pub use lathe_identify as identify;
pub use lathe_identify::{record_csv, spectrum};
