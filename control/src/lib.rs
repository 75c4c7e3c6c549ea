//! lathe-control: what runs on the control thread, and nothing else.
//!
//! Like LinuxCNC's HAL, the real-time line is explicit: [`ControlLoop::cycle`] and what it calls
//! (the HAL read/write of a [`lathe_hal::Hal`] backend, the [`Supervisor`], [`Controller::tick_with`],
//! the [`histogram`]s, the [`log_ring`] and [`TelemetrySink`] pushes) never allocate, lock or
//! block. The law is built from plain matrices ([`AxisLawMatrices`]) that a design produces;
//! this crate knows nothing of configurations, designs, files or telemetry transports.
//!
//! | module | what it is |
//! | --- | --- |
//! | law ([`Controller`], [`AxisLaw`]) | the current-estimator P-LQG law, fixed-size |
//! | [`chatter_detector`] | online chatter detection from the probe (off the control thread: the supervisor's or the telemetry side) |
//! | [`control_loop`] | the fixed-rate loop: read, supervise, tick, write, time, record |
//! | [`supervisor`] | the controller's state machine and per-cycle fault checks |
//! | [`fault_code_reason`] | a short text for each fault code (4xx: the HAL error's kind) |
//! | [`histogram`] | latency histograms |
//! | [`log_ring`] | lock-free logging from the control thread, and its logger thread |
//! | [`clock`] | CLOCK_MONOTONIC/CLOCK_REALTIME, absolute sleeps, the cycle schedule |
//! | [`sched`] | mlockall, a prefaulted stack, SCHED_FIFO, CPU affinity |
#![warn(missing_docs)]

pub mod chatter_detector;
pub mod clock;
pub mod control_loop;
mod fault_code;
pub mod histogram;
mod law;
pub mod log_ring;
pub mod sched;
pub mod supervisor;

pub use chatter_detector::{ChatterDetector, ChatterSettings, ChatterStatus};
pub use control_loop::{
    AxisStats, ControlLoop, CycleRecord, Excitation, LoopShared, LoopStats, NoTelemetry,
    TelemetrySink,
};
pub use fault_code::fault_code_reason;
pub use law::{
    AxisController, AxisGains, AxisLaw, AxisLawMatrices, AxisOutput, ControlError, Controller,
    Demand, MAX_STATES,
};
pub use supervisor::{AxisLimits, ControllerState, Fault, Supervisor, SupervisorSettings};
