//! Fault injection through the simulated backend: each fault latches and the actuator command is
//! zero within the stated number of cycles; the fault stays latched until a reset.

use crate::common;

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
    // 400 + the kind: 12 an I/O error (EIO).
    assert_eq!(latch_cycle(SimFault::ReadError), (FAULT_AT, 412));
}

#[test]
fn the_fault_stays_latched_until_a_reset_rearms() {
    // The paper's lathe: in the default cut the tool chatters while the latched fault holds
    // the force at zero, and a reset 90 ms later meets a tool that the vibration check may
    // rightly stop again; the latch and the reset are what this test is about.
    let config = common::classic_sim();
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
    assert_eq!(
        control.state(),
        ControllerState::Running,
        "{:?}",
        control.stats().faults
    );
    assert_eq!(control.stats().faults.len(), 1);
}

/// A device-paced backend (as the probe-timed CAN cycle) over the simulated one, whose command
/// goes out `late_ns` after its sample on every cycle `k` with `late(k)`, half a period after
/// it otherwise.
struct LatePaced<F: Fn(u64) -> bool> {
    inner: Box<dyn lathe_hal::Hal + Send>,
    period_ns: u64,
    late: F,
    cycle: u64,
}

impl<F: Fn(u64) -> bool> lathe_hal::Hal for LatePaced<F> {
    fn name(&self) -> &'static str {
        "late-paced"
    }
    fn configure(&mut self) -> Result<(), lathe_hal::SetupError> {
        self.inner.configure()
    }
    fn activate(&mut self) -> Result<(), lathe_hal::SetupError> {
        self.inner.activate()
    }
    fn read(&mut self, out: &mut lathe_hal::Reading) -> Result<(), lathe_hal::RtError> {
        self.cycle += 1;
        self.inner.read(out)
    }
    fn write(&mut self, command: &lathe_hal::Command) -> Result<(), lathe_hal::RtError> {
        self.inner.write(command)
    }
    fn safe_stop(&mut self) -> Result<(), lathe_hal::RtError> {
        self.inner.safe_stop()
    }
    fn deactivate(&mut self) -> Result<(), lathe_hal::SetupError> {
        self.inner.deactivate()
    }
    fn device_paced(&self) -> bool {
        true
    }
    fn sample_to_command_ns(&self) -> Option<u64> {
        Some(if (self.late)(self.cycle) {
            2 * self.period_ns
        } else {
            self.period_ns / 2
        })
    }
}

/// The loop of `run` over [`LatePaced`]; returns its statistics after `cycles`.
fn run_late_paced(
    late: impl Fn(u64) -> bool + Send + 'static,
    streak: u32,
    cycles: u64,
) -> lathe_control::LoopStats {
    let mut config = common::default_config();
    config.config.supervisor.missed_deadline_streak = streak;
    let p = lathe_avc::realtime::daemon::prepare(&config, &Default::default())
        .unwrap_or_else(|e| panic!("prepare: {e}"));
    let period_ns = p.period_ns;
    let hal = LatePaced {
        inner: p.hal,
        period_ns,
        late,
        cycle: 0,
    };
    let p = lathe_avc::realtime::daemon::Prepared {
        hal: Box::new(hal),
        ..p
    };
    let (_, stats) = common::loop_of(p).run(Some(cycles));
    stats
}

#[test]
fn a_device_paced_command_later_than_a_period_is_a_missed_deadline() {
    // The probe-timed cycle has no schedule of its own: its deadline is the probe's next sample.
    let stats = run_late_paced(|k| k % 10 == 0, 1_000, 1_000);
    assert_eq!(stats.missed_deadlines, 100);
    assert!(stats.faults.is_empty(), "{:?}", stats.faults);
    // A streak of them is the missed-deadline fault, as in a timed loop.
    let stats = run_late_paced(|k| k > 300, 5, 1_000);
    let (cycle, fault) = stats.faults.first().cloned().expect("a deadline fault");
    assert!(
        matches!(fault, lathe_control::Fault::DeadlineStreak(5)),
        "{fault:?}"
    );
    assert!((300..=306).contains(&cycle), "latched at cycle {cycle}");
}
