//! The real-time side: the fixed-rate control thread and what it needs (clock, histograms,
//! scheduling, the safety supervisor, lock-free logging), and the daemon that runs it.
//!
//! Like LinuxCNC's HAL, the line is explicit: [`control_loop::ControlLoop::cycle`] and what it
//! calls are the real-time functions (no allocation, locks or blocking); everything in
//! [`daemon`] outside the control thread is ordinary code.

pub mod clock;
pub mod control_loop;
pub mod daemon;
pub mod histogram;
pub mod instance;
pub mod log_ring;
pub mod sched;
pub mod supervisor;

pub use control_loop::{
    AxisStats, ControlLoop, CycleRecord, Excitation, LoopShared, LoopStats, NoTelemetry,
    TelemetrySink,
};
pub use daemon::{DaemonError, EXIT_FAULTED, RunOptions, RunSummary};
pub use supervisor::{ControllerState, Fault, Supervisor};
