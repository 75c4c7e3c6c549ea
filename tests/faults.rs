//! Fault injection through the simulated backend: each fault latches and the actuator command is
//! zero within the stated number of cycles; the fault stays latched until a reset.

mod common;

use lathe_control::ControllerState;
use lathe_hal::Axis;
use lathe_hal::sim::{ScheduledFault, SimFault};

const FAULT_AT: u64 = 2_000;

/// Runs the loop until the fault latches; returns the cycle it latched in and the fault code.
fn latch_cycle(fault: SimFault) -> (u64, u32) {
    let config = common::default_config();
    let mut control = common::sim_loop(&config, vec![ScheduledFault::from(FAULT_AT, fault)]);
    for k in 0..FAULT_AT + 1_000 {
        control.cycle(k, 0);
        if control.state() == ControllerState::Faulted {
            let cmd = control.stats().last_command;
            assert_eq!(
                cmd.force_n,
                [0.0, 0.0],
                "{fault:?}: the command in the faulting cycle must be zero"
            );
            assert!(!cmd.enable);
            let (cycle, f) = control.stats().faults[0].clone();
            // Latched: later cycles keep writing zero.
            for j in 0..100 {
                control.cycle(k + 1 + j, 0);
                assert_eq!(control.state(), ControllerState::Faulted);
                assert_eq!(control.stats().last_command.force_n, [0.0, 0.0]);
            }
            return (cycle, f.code());
        }
        assert!(
            k < FAULT_AT || control.stats().last_command.enable || k == FAULT_AT,
            "driving before the fault"
        );
    }
    panic!("{fault:?} never latched");
}

#[test]
fn before_any_fault_the_law_drives_the_actuators() {
    let config = common::default_config();
    let mut control = common::sim_loop(&config, Vec::new());
    for k in 0..5_000 {
        control.cycle(k, 0);
    }
    assert_eq!(control.state(), ControllerState::Running);
    assert!(control.stats().last_command.enable);
    assert!(control.stats().faults.is_empty());
    assert!(
        control
            .stats()
            .last_command
            .force_n
            .iter()
            .any(|f| f.abs() > 0.0)
    );
}

#[test]
fn nan_latches_in_the_same_cycle() {
    assert_eq!(
        latch_cycle(SimFault::NotANumber(Axis::Radial)),
        (FAULT_AT, 100)
    );
}

#[test]
fn over_range_latches_in_the_same_cycle() {
    assert_eq!(
        latch_cycle(SimFault::OverRange(Axis::Tangential)),
        (FAULT_AT, 111)
    );
}

#[test]
fn dropout_latches_after_the_stale_limit() {
    // probe_stale_cycles = 5 in sim.toml: the 5th cycle without a fresh reading latches.
    assert_eq!(
        latch_cycle(SimFault::Dropout(Axis::Radial)),
        (FAULT_AT + 4, 120)
    );
}

#[test]
fn stuck_probe_latches_after_the_stuck_limit() {
    // probe_stuck_cycles = 200: identical values in 200 consecutive comparisons.
    assert_eq!(
        latch_cycle(SimFault::Stuck(Axis::Tangential)),
        (FAULT_AT + 199, 131)
    );
}

#[test]
fn hal_read_error_latches() {
    assert_eq!(latch_cycle(SimFault::ReadError), (FAULT_AT, 400));
}

#[test]
fn the_fault_stays_latched_until_a_reset_rearms() {
    let config = common::default_config();
    let fault = ScheduledFault {
        from_cycle: 100,
        until_cycle: Some(110),
        fault: SimFault::OverRange(Axis::Radial),
    };
    let (mut control, shared) = common::sim_loop_shared(&config, vec![fault]);
    for k in 0..1_000 {
        control.cycle(k, 0);
    }
    // The probe is back to normal since cycle 110, but the fault is latched.
    assert_eq!(control.state(), ControllerState::Faulted);
    assert!(!control.stats().last_command.enable);
    shared
        .reset_request
        .store(true, std::sync::atomic::Ordering::Release);
    control.cycle(1_000, 0); // the reset: Faulted -> Armed
    control.cycle(1_001, 0); // Armed -> Running, driving again
    assert_eq!(control.state(), ControllerState::Running);
    assert!(control.stats().last_command.enable);
    for k in 1_002..3_000 {
        control.cycle(k, 0);
    }
    assert_eq!(control.state(), ControllerState::Running);
    assert_eq!(control.stats().faults.len(), 1);
}
