use super::*;
use crate::can::codec::MessageKind;
use crate::can::codec::NmtState;
use crate::can::device::{DeviceEmulator, DeviceFaults, still_plant_spec};
use crate::can::emulated_bus::{BusTiming, EmulatedBus};
use crate::can::{BusFault, CanFault, MasterFrame};
use crate::{ErrorKind, HalCall, RtError};

/// 2800 Hz in ns.
const TICK_NS: u64 = 357_143;

fn hal_over_bus(faults: DeviceFaults) -> SocketCanHal<EmulatedBus> {
    hal_with(faults, |_| {})
}

fn hal_with(
    faults: DeviceFaults,
    tweak: impl FnOnce(&mut EmulatedBus),
) -> SocketCanHal<EmulatedBus> {
    let config = CanConfig::default();
    let device =
        DeviceEmulator::new(&config, still_plant_spec(), faults, false).expect("valid config");
    let session = CanSession::new(&config).expect("valid config");
    let mut bus = EmulatedBus::new(
        device,
        &config,
        Some(&session.receive_ids()),
        BusTiming::of(&config, TICK_NS),
    );
    tweak(&mut bus);
    let mut hal = SocketCanHal::with_io(&config, bus).expect("valid config");
    hal.configure().expect("configure");
    hal.activate().expect("activate");
    hal
}

/// Runs read + write cycles until one fails; the error and in which call.
fn run_until_error(
    hal: &mut SocketCanHal<EmulatedBus>,
    max_cycles: u32,
) -> Option<(u32, &'static str, RtError)> {
    let mut reading = Reading::default();
    let command = Command {
        force_n: [1.0, -1.0],
        enable: true,
    };
    for cycle in 0..max_cycles {
        if let Err(e) = hal.read(&mut reading) {
            return Some((cycle, "read", e));
        }
        if let Err(e) = hal.write(&command) {
            return Some((cycle, "write", e));
        }
    }
    None
}

/// A probe-timed backend (FD, arrival) over the in-memory bus, the probe's clock
/// `drift_ppm` off 2800 Hz.
fn probe_hal(faults: DeviceFaults, drift_ppm: f64) -> SocketCanHal<EmulatedBus> {
    let config = CanConfig {
        fd: true,
        cycle: crate::can::CycleMode::Probe,
        amplifier_apply: crate::can::AmplifierApply::Arrival,
        ..CanConfig::default()
    };
    config.validate().expect("a valid probe-timed config");
    let mut device =
        DeviceEmulator::new(&config, still_plant_spec(), faults, false).expect("valid config");
    device.set_probe_clock(TICK_NS, drift_ppm);
    let session = CanSession::new(&config).expect("valid config");
    let bus = EmulatedBus::new(
        device,
        &config,
        Some(&session.receive_ids()),
        BusTiming::of(&config, TICK_NS),
    );
    let mut hal = SocketCanHal::with_io(&config, bus).expect("valid config");
    hal.configure().expect("configure");
    assert!(hal.activate().is_err(), "no loop rate set");
    let mut hal = {
        let bus = hal.io.take().expect("still open");
        let mut fresh = SocketCanHal::with_io(&config, bus).expect("valid config");
        fresh.configure().expect("configure");
        fresh
    };
    hal.set_loop_rate_hz(1e9 / TICK_NS as f64);
    hal.activate().expect("activate");
    hal
}

/// Read + write cycles until one fails, counting the readings that were not fresh.
fn run_probe_timed(
    hal: &mut SocketCanHal<EmulatedBus>,
    max_cycles: u32,
) -> (u32, Option<(u32, RtError)>) {
    let mut reading = Reading::default();
    let mut stale = 0;
    let command = Command {
        force_n: [1.0, -1.0],
        enable: true,
    };
    for cycle in 0..max_cycles {
        if let Err(e) = hal.read(&mut reading) {
            return (stale, Some((cycle, e)));
        }
        stale += u32::from(!reading.axes[0].fresh);
        if let Err(e) = hal.write(&command) {
            return (stale, Some((cycle, e)));
        }
    }
    (stale, None)
}

#[test]
fn a_probe_timed_cycle_follows_the_probes_clock_without_sync() {
    // 300 ppm slow, within the 1000 ppm tolerance.
    let mut hal = probe_hal(DeviceFaults::default(), 300.0);
    assert!(hal.device_paced());
    assert_eq!(run_probe_timed(&mut hal, 1_000), (0, None));
    let started = hal.io().expect("open").now_ns();
    assert_eq!(run_probe_timed(&mut hal, 2_000), (0, None));
    let elapsed = hal.io().expect("open").now_ns() - started;
    let stats = hal.stats();
    assert_eq!(stats.syncs_sent, 0, "no SYNC in a probe-timed cycle");
    assert_eq!(stats.tpdos_accepted, 3_000);
    assert_eq!(stats.probe_missed_cycles, 0);
    assert!(
        (stats.probe_drift_ppm - 300.0).abs() < 5.0,
        "measured {} ppm",
        stats.probe_drift_ppm
    );
    // The loop ran at the probe's period, not its own.
    let period = elapsed as f64 / 2_000.0;
    assert!(
        (period / TICK_NS as f64 - 1.0 - 300e-6).abs() < 5e-6,
        "{period} ns per cycle"
    );
    let device = hal.io().expect("open").device();
    let report = device.lock().expect("not poisoned").report();
    assert_eq!(report.syncs, 0);
    assert_eq!(report.rpdo_counter_errors, 0);
    assert_eq!(report.ticks_without_new_rpdo, 0, "an RPDO every period");
}

#[test]
fn a_start_up_backlog_beyond_the_receive_queue_is_no_missed_cycle() {
    let mut hal = probe_hal(DeviceFaults::default(), 0.0);
    // The loop's first read comes late after activate (a loaded machine holds the control
    // thread off the CPU), by twice the queue's worth of samples: the kernel drops the
    // newest, and the oldest queued ones have a gap to the next fresh one.
    let bus = hal.io_mut().expect("open");
    let until = bus.now_ns() + 600 * TICK_NS;
    bus.stall_reader_until(until);
    assert_eq!(run_probe_timed(&mut hal, 1_000), (0, None));
    let stats = hal.stats();
    assert!(stats.receive_queue_drops > 0, "{stats:?}");
    assert!(stats.tpdos_before_start > 200, "{stats:?}");
    assert_eq!(stats.probe_missed_cycles, 0, "{stats:?}");
    assert_eq!(stats.samples_superseded, 0, "{stats:?}");
    assert_eq!(stats.tpdos_accepted, 1_000);
}

#[test]
fn a_start_up_longer_than_the_heartbeat_timeout_keeps_the_nodes() {
    let mut hal = probe_hal(DeviceFaults::default(), 0.0);
    // Two seconds: the queue overflowed after 91 ms, and the newest heartbeats it dropped.
    let bus = hal.io_mut().expect("open");
    let until = bus.now_ns() + 2_000_000_000;
    bus.stall_reader_until(until);
    assert_eq!(run_probe_timed(&mut hal, 1_000), (0, None));
    assert!(hal.stats().receive_queue_drops > 5_000, "{:?}", hal.stats());
}

#[test]
fn the_first_tpdo_is_awaited_a_heartbeat_timeout_from_the_loops_first_read() {
    let mut hal = probe_hal(
        DeviceFaults {
            probe_clock_stop_after: Some(0),
            ..DeviceFaults::default()
        },
        0.0,
    );
    let bus = hal.io_mut().expect("open");
    let first_read = bus.now_ns() + 100_000_000;
    bus.stall_reader_until(first_read);
    let (_, fault) = run_probe_timed(&mut hal, 10);
    assert!(
        matches!(fault, Some((0, RtError::ProbeTimeout { .. }))),
        "{fault:?}"
    );
    let waited_ns = hal.io().expect("open").now_ns() - first_read;
    let timeout_ns = u64::from(CanConfig::default().heartbeat_timeout_ms) * 1_000_000;
    assert!(
        (timeout_ns..timeout_ns + TICK_NS).contains(&waited_ns),
        "waited {waited_ns} ns from the first read"
    );
}

#[test]
fn a_probe_clock_beyond_the_drift_tolerance_is_a_fault() {
    let mut hal = probe_hal(DeviceFaults::default(), 3_000.0);
    let (_, fault) = run_probe_timed(&mut hal, 3_000);
    let (cycle, e) = fault.expect("a drift fault");
    let Some(CanFault::ProbeClockDrift {
        drift_ppm,
        tolerance_ppm,
    }) = CanFault::of(&e)
    else {
        panic!("drift, got {e:?}")
    };
    assert_eq!(tolerance_ppm, 1000);
    // Measured between the lock's times, which lag a steady drift d per period by d / 0.1
    // (LATE_PHASE_GAIN): over the 512-period window that reads about 2 % low.
    assert!((2_900..=3_050).contains(&drift_ppm), "{drift_ppm} ppm");
    // Measured over the first full window.
    assert_eq!(
        u64::from(cycle),
        super::super::config::PROBE_DRIFT_WINDOW_CYCLES
    );
    // Fast as well as slow.
    let mut hal = probe_hal(DeviceFaults::default(), -3_000.0);
    let (_, fault) = run_probe_timed(&mut hal, 3_000);
    assert!(
        matches!(fault.map(|(_, e)| CanFault::of(&e)), Some(Some(CanFault::ProbeClockDrift { drift_ppm, .. })) if drift_ppm < -2_900),
        "{fault:?}"
    );
}

#[test]
fn a_stopped_probe_clock_is_missed_cycles_then_lost() {
    let mut hal = probe_hal(
        DeviceFaults {
            probe_clock_stop_after: Some(100),
            ..DeviceFaults::default()
        },
        0.0,
    );
    let (stale, fault) = run_probe_timed(&mut hal, 1_000);
    let lost = CanConfig::default().probe_lost_cycles;
    assert_eq!(
        fault,
        Some((
            100 + lost - 1,
            RtError::from(CanFault::ProbeClockLost { missed: lost })
        ))
    );
    assert_eq!(
        stale,
        lost - 1,
        "the missed cycles before the loss are stale"
    );
    assert_eq!(hal.stats().probe_missed_cycles, u64::from(lost));
}

#[test]
fn a_duplicated_tpdo_is_a_fault() {
    let mut hal = probe_hal(
        DeviceFaults {
            duplicate_tpdo_after: Some(40),
            ..DeviceFaults::default()
        },
        0.0,
    );
    let (_, fault) = run_probe_timed(&mut hal, 1_000);
    // The copy is queued right behind the original: the read that takes sample 40 also
    // handles what is queued behind it (`take_newest_queued`), so cycle 40 latches.
    assert_eq!(
        fault,
        Some((
            40,
            RtError::from(CanFault::TpdoDuplicate { counter: 40 % 16 })
        ))
    );
}

#[test]
fn an_early_tpdo_is_a_fault() {
    let mut hal = probe_hal(
        DeviceFaults {
            early_tpdo_after: Some(40),
            ..DeviceFaults::default()
        },
        0.0,
    );
    let (_, fault) = run_probe_timed(&mut hal, 1_000);
    let Some((cycle, Some(CanFault::TpdoEarly { counter, early_us }))) =
        fault.map(|(cycle, e)| (cycle, CanFault::of(&e)))
    else {
        panic!("an early TPDO, got {fault:?}")
    };
    assert_eq!((cycle, counter), (41, 41 % 16));
    // Half a period early: 178.6 us.
    assert!((170..=180).contains(&early_us), "{early_us} us");
}

#[test]
fn a_clean_bus_runs_in_lockstep() {
    let mut hal = hal_over_bus(DeviceFaults::default());
    assert_eq!(
        run_until_error(&mut hal, 3_000),
        None,
        "no fault on a clean bus"
    );
    let device = hal.io().expect("open").device();
    let report = device.lock().expect("not poisoned").report();
    assert_eq!(report.syncs, 3_000);
    assert_eq!(
        report.plant_steps, 2_999,
        "one tick per SYNC after the first"
    );
    assert_eq!(
        report.ticks_without_new_rpdo, 0,
        "an RPDO before every SYNC"
    );
    assert_eq!(report.rpdo_counter_errors, 0);
    assert_eq!(report.rpdos_enabled, 3_000);
    let stats = hal.stats();
    assert_eq!(stats.tpdos_accepted, 3_000);
    assert!(
        stats.heartbeats >= 2 * 10,
        "heartbeats every 100 ms of 1.07 s: {}",
        stats.heartbeats
    );
}

#[test]
fn a_silent_node_is_a_probe_timeout_after_exactly_the_timeout() {
    let mut hal = hal_over_bus(DeviceFaults {
        silent_after: Some(50),
        ..DeviceFaults::default()
    });
    let (cycle, call, e) = run_until_error(&mut hal, 1_000).expect("a fault");
    assert_eq!((cycle, call), (50, "read"));
    assert_eq!(
        e,
        RtError::ProbeTimeout {
            waited_us: CanConfig::default().tpdo_timeout_us
        }
    );
}

#[test]
fn a_lost_heartbeat_is_heartbeat_lost_for_that_node() {
    let mut hal = hal_over_bus(DeviceFaults {
        heartbeat_loss_after: Some(10),
        ..DeviceFaults::default()
    });
    let (_, call, e) = run_until_error(&mut hal, 10_000).expect("a fault");
    assert_eq!(call, "read");
    let Some(CanFault::HeartbeatLost { node_id, silent_ms }) = CanFault::of(&e) else {
        panic!("heartbeat loss, got {e:?}")
    };
    assert_eq!(node_id, 0x20);
    // Lost once silent longer than the timeout (300 ms + part of a tick, printed in whole ms).
    assert!(
        silent_ms >= CanConfig::default().heartbeat_timeout_ms,
        "{silent_ms} ms"
    );
}

#[test]
fn a_stale_counter_is_a_counter_fault() {
    let mut hal = hal_over_bus(DeviceFaults {
        stale_counter_after: Some(20),
        ..DeviceFaults::default()
    });
    let (cycle, _, e) = run_until_error(&mut hal, 100).expect("a fault");
    assert_eq!(cycle, 20);
    assert_eq!(
        e,
        RtError::Counter {
            expected: 4,
            got: 3
        },
        "TPDO 19 had counter 3"
    );
}

#[test]
fn bus_off_is_a_bus_fault_and_an_emcy_when_error_frames_are_refused() {
    let faults = DeviceFaults {
        bus_off_after: Some(5),
        ..DeviceFaults::default()
    };
    let mut hal = hal_over_bus(faults);
    let (_, _, e) = run_until_error(&mut hal, 100).expect("a fault");
    assert_eq!(e, RtError::from(CanFault::Bus(BusFault::BusOff)));
    let mut hal = hal_with(faults, EmulatedBus::refuse_error_frames);
    let (_, _, e) = run_until_error(&mut hal, 100).expect("a fault");
    assert_eq!(
        e,
        RtError::from(CanFault::Emergency {
            node_id: 0x20,
            code: 0x8100,
            register: 0x11,
            manufacturer: [0; 4],
        })
    );
}

#[test]
fn an_emcy_is_an_emergency() {
    let mut hal = hal_over_bus(DeviceFaults {
        emcy_after: Some(7),
        ..DeviceFaults::default()
    });
    let (_, _, e) = run_until_error(&mut hal, 100).expect("a fault");
    assert_eq!(
        e,
        RtError::from(CanFault::Emergency {
            node_id: 0x20,
            code: 0x2310,
            register: 0x03,
            manufacturer: [0; 4],
        })
    );
}

#[test]
fn a_full_transmit_queue_is_tx_queue_full_and_never_blocks() {
    let mut hal = hal_over_bus(DeviceFaults {
        block_transmit_after: Some(9),
        ..DeviceFaults::default()
    });
    let (cycle, call, e) = run_until_error(&mut hal, 100).expect("a fault");
    assert_eq!(
        (cycle, call, e),
        (9, "write", RtError::from(CanFault::TxQueueFull))
    );
    assert_eq!(
        hal.safe_stop(),
        Err(RtError::from(CanFault::TxQueueFull)),
        "safe_stop reports it too, without waiting"
    );
}

#[test]
fn a_spoofed_tpdo_before_the_real_one_is_caught_at_the_next_cycle() {
    let mut hal = hal_over_bus(DeviceFaults {
        spoof_tpdo_after: Some(30),
        ..DeviceFaults::default()
    });
    let (cycle, call, e) = run_until_error(&mut hal, 100).expect("a fault");
    // The spoof (counter 30 mod 16) was taken at cycle 30; the real answer, which came
    // after it, is outside any window.
    assert_eq!((cycle, call), (31, "read"));
    assert_eq!(
        e,
        RtError::from(CanFault::TpdoOutsideWindow { counter: 14 })
    );
    assert_eq!(hal.stats().tpdos_outside_window, 1);
}

#[test]
fn a_second_sync_source_is_another_master() {
    let mut hal = hal_over_bus(DeviceFaults {
        foreign_sync_after: Some(30),
        ..DeviceFaults::default()
    });
    let (cycle, call, e) = run_until_error(&mut hal, 100).expect("a fault");
    assert_eq!((cycle, call), (31, "read"));
    assert_eq!(
        e,
        RtError::from(CanFault::ForeignMaster {
            frame: MasterFrame::Sync,
            id: 0x080
        })
    );
}

#[test]
fn another_masters_rpdo_is_a_fault_and_the_amplifier_drops_it() {
    let config = CanConfig::default();
    let mut hal = hal_over_bus(DeviceFaults::default());
    assert_eq!(run_until_error(&mut hal, 40), None);
    // A second daemon's first command: its own counter (0), enabled.
    let other = CanSession::new(&config).expect("valid");
    let frame = other
        .rpdo_frame(&Command {
            force_n: [5.24, 10.0],
            enable: true,
        })
        .expect("valid");
    let bus = hal.io_mut().expect("open");
    bus.inject(frame);
    let device = bus.device();
    let (cycle, call, e) = run_until_error(&mut hal, 10).expect("a fault");
    assert_eq!((cycle, call), (0, "read"));
    assert_eq!(
        e,
        RtError::from(CanFault::ForeignMaster {
            frame: MasterFrame::Rpdo,
            id: 0x220
        })
    );
    let report = device.lock().expect("not poisoned").report();
    assert_eq!(report.rpdo_counter_errors, 1, "counter 0 after 40");
    assert!(!report.last_command_enabled, "not applied");
    assert_eq!(report.last_command_force_N, [0.0, 0.0]);
}

#[test]
fn a_third_party_nmt_reset_of_the_amplifier_is_a_fault_and_zero_force() {
    let mut hal = hal_over_bus(DeviceFaults {
        nmt_reset_amplifier_after: Some(30),
        ..DeviceFaults::default()
    });
    let (cycle, call, e) = run_until_error(&mut hal, 100).expect("a fault");
    assert_eq!((cycle, call), (31, "read"));
    assert_eq!(
        e,
        RtError::from(CanFault::ForeignMaster {
            frame: MasterFrame::Nmt,
            id: 0x000
        })
    );
    let _ = hal.safe_stop();
    let device = hal.io().expect("open").device();
    let device = device.lock().expect("not poisoned");
    assert_eq!(device.state(Node::Amplifier), NmtState::PreOperational);
    let report = device.report();
    assert!(!report.last_command_enabled, "the held command is gone");
    assert_eq!(report.last_command_force_N, [0.0, 0.0]);
}

#[test]
fn activation_beside_another_master_is_refused() {
    let config = CanConfig::default();
    let device = DeviceEmulator::new(&config, still_plant_spec(), DeviceFaults::default(), false)
        .expect("valid");
    let session = CanSession::new(&config).expect("valid");
    let mut bus = EmulatedBus::new(
        device,
        &config,
        Some(&session.receive_ids()),
        BusTiming::of(&config, TICK_NS),
    );
    // The running master's SYNC, already on the bus when this one starts.
    bus.inject(session.sync_frame());
    let mut hal = SocketCanHal::with_io(&config, bus).expect("valid");
    hal.configure().expect("configure");
    assert_eq!(
        hal.activate().map_err(|e| e.rt_error()),
        Err(Some(RtError::from(CanFault::ForeignMaster {
            frame: MasterFrame::Sync,
            id: 0x080
        })))
    );
    let device = hal.io().expect("open").device();
    let device = device.lock().expect("not poisoned");
    assert_eq!(
        device.state(Node::Amplifier),
        NmtState::PreOperational,
        "no NMT start was sent"
    );
}

#[test]
fn a_blocked_daemon_leaves_the_amplifier_at_zero_after_its_rpdo_timeout() {
    let mut hal = hal_over_bus(DeviceFaults {
        block_transmit_after: Some(9),
        ..DeviceFaults::default()
    });
    assert!(run_until_error(&mut hal, 100).is_some());
    let bus = hal.io_mut().expect("open");
    let device = bus.device();
    // Nothing of the daemon's gets out; let 3 ms pass on the bus.
    let until = bus.now_ns() + 3_000_000;
    while bus.now_ns() < until {
        while bus.try_recv().expect("in memory").is_some() {}
        bus.wait_until(until).expect("in memory");
    }
    let report = device.lock().expect("not poisoned").report();
    assert_eq!(report.rpdo_timeouts, 1);
    assert!(!report.last_command_enabled);
    assert_eq!(report.last_command_force_N, [0.0, 0.0]);
}

#[test]
fn a_pause_between_activation_and_the_loop_is_no_rpdo_timeout() {
    let mut hal = hal_over_bus(DeviceFaults::default());
    // The real-time set-up (thread, mlockall, prefaulting) after activate's disabled RPDO:
    // longer than the amplifier's RPDO timeout.
    let bus = hal.io_mut().expect("open");
    let until = bus.now_ns() + 5_000_000;
    while bus.now_ns() < until {
        while bus.try_recv().expect("in memory").is_some() {}
        bus.wait_until(until).expect("in memory");
    }
    assert_eq!(run_until_error(&mut hal, 100), None);
    let device = hal.io().expect("open").device();
    assert_eq!(
        device.lock().expect("not poisoned").report().rpdo_timeouts,
        0
    );
}

#[test]
fn activation_needs_both_heartbeats() {
    let config = CanConfig::default();
    let device = DeviceEmulator::new(&config, still_plant_spec(), DeviceFaults::default(), false)
        .expect("valid");
    // Filters that pass only the TPDO: the heartbeats never reach the backend.
    let session = CanSession::new(&config).expect("valid");
    let ids = [session.codec().cob_id(MessageKind::Tpdo)];
    let bus = EmulatedBus::new(device, &config, Some(&ids), BusTiming::of(&config, TICK_NS));
    let mut hal = SocketCanHal::with_io(&config, bus).expect("valid");
    hal.configure().expect("configure");
    let Err(e) = hal.activate() else {
        panic!("activation must fail")
    };
    assert_eq!(e.kind(), ErrorKind::LinkLost);
    let text = e.to_string();
    assert!(
        text.contains("no heartbeat from the probe node 0x10"),
        "{text}"
    );
    assert!(text.contains("\"can0\""), "names the interface: {text}");
}

#[test]
fn lifecycle_is_enforced_and_safe_stop_is_idempotent() {
    let config = CanConfig::default();
    let mut hal = SocketCanHal::new(&config).expect("valid");
    let mut reading = Reading::default();
    assert!(matches!(
        hal.read(&mut reading),
        Err(RtError::Lifecycle {
            call: HalCall::Read,
            ..
        })
    ));
    assert_eq!(hal.safe_stop(), Ok(()), "nothing open, nothing to stop");
    let mut hal = hal_over_bus(DeviceFaults::default());
    assert_eq!(hal.safe_stop(), Ok(()));
    assert_eq!(hal.safe_stop(), Ok(()));
    hal.deactivate().expect("deactivate");
    assert!(
        matches!(hal.configure(), Err(e) if e.kind() == ErrorKind::Io && e.rt_error().is_none()),
        "a given I/O cannot be reopened"
    );
}

#[test]
fn deactivation_stops_the_nodes_with_a_safe_command_first() {
    let mut hal = hal_over_bus(DeviceFaults::default());
    run_until_error(&mut hal, 10);
    let device = hal.io().expect("open").device();
    hal.deactivate().expect("deactivate");
    let device = device.lock().expect("not poisoned");
    assert_eq!(device.state(Node::Probe), NmtState::Stopped);
    assert_eq!(device.state(Node::Amplifier), NmtState::Stopped);
    let report = device.report();
    assert!(!report.last_command_enabled);
    assert_eq!(report.last_command_force_N, [0.0, 0.0]);
}
