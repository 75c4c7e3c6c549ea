//! The integration tests, one module per subject, in one test binary: each binary links the
//! whole app, so one binary instead of one per file is most of the tests' build time. The tests
//! run as threads of one process: each module's temporary paths and telemetry service names
//! carry its own prefix and the process id (plus the test's name where a module runs several at
//! once), never a name two modules share. Kept apart: `tests/can_vm.rs` (the slow VM test) and
//! the binaries that install a counting `#[global_allocator]` (`tests/realtime_alloc.rs`,
//! `tests/telemetry_alloc.rs`), which must not count the allocations of unrelated tests.

#[path = "../common/mod.rs"]
mod common;
#[path = "../common/pty.rs"]
mod pty;

mod actuation_delay;
mod architecture;
mod backend;
mod can_loop;
mod chatter;
mod cli;
mod commission;
mod commission_closed_loop;
mod config;
mod daemon;
mod daemon_chatter;
mod dare_reference;
mod design;
mod disturbance;
mod docs;
mod faults;
mod guide;
mod identify;
mod identity;
mod linalg_props;
mod microhardness;
mod minimal;
mod monitor;
mod plan;
mod plot;
mod roundtrip;
mod sim_plant;
mod study;
mod systemd;
mod telemetry_ipc;
mod telemetry_unit;
mod warnings;
