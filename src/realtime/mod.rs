//! The daemon: configuration -> design -> controller -> control loop -> HAL, and the instance
//! lock. The real-time side itself (the loop, the law, the supervisor, clock, histograms, log
//! ring) is the `lathe-control` crate; everything here runs before the loop or off the control
//! thread.

pub mod daemon;
pub mod instance;

pub use daemon::{DaemonError, EXIT_FAULTED, RunOptions, RunSummary};
