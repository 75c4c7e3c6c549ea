use super::*;
use crate::can::RawFrame;
use crate::can::codec::{Emcy, ProbeStatus};
use crate::can::codec::{NmtCommand, NmtState, ProbeSample};
use crate::can::io::{ErrorFrame, Received};
use crate::can::{BusFault, CanFault, MasterFrame};
use crate::{Command, RtError};

const MS: u64 = 1_000_000;

fn session() -> CanSession {
    CanSession::new(&CanConfig::default()).expect("the default config is valid")
}

fn tpdo(s: &CanSession, counter: u8) -> Received {
    let sample = ProbeSample {
        displacement_m: [1e-6, -2e-6],
        status: ProbeStatus::OK,
        counter,
    };
    Received::Frame(s.codec().encode_tpdo(&sample).expect("valid sample").frame)
}

fn heartbeat(s: &CanSession, node: Node, state: NmtState) -> Received {
    Received::Frame(s.codec().encode_heartbeat(node, state))
}

fn running() -> CanSession {
    let mut s = session();
    for node in [Node::Probe, Node::Amplifier] {
        let hb = heartbeat(&s, node, NmtState::Operational);
        s.handle(&hb, 0).expect("heartbeat");
    }
    s.start(0);
    s
}

/// Sends SYNC and hands the session a TPDO with `counter`.
fn cycle(s: &mut CanSession, counter: u8) -> Result<Option<ProbeSample>, RtError> {
    s.sync_sent();
    let frame = tpdo(s, counter);
    s.handle(&frame, 0)
}

/// A probe-timed session with a 100 us loop period, both nodes operational, running from 0,
/// the loop's first read begun at 0.
fn probe_timed_session() -> CanSession {
    let mut s = activated_probe_timed_session();
    s.probe_read_begins(0);
    s
}

/// [`probe_timed_session`] before the loop's first read.
fn activated_probe_timed_session() -> CanSession {
    let config = CanConfig {
        cycle: crate::can::CycleMode::Probe,
        amplifier_apply: crate::can::AmplifierApply::Arrival,
        ..CanConfig::default()
    };
    let mut s = CanSession::new(&config).expect("valid");
    s.set_loop_period_ns(100_000);
    for node in [Node::Probe, Node::Amplifier] {
        let hb = heartbeat(&s, node, NmtState::Operational);
        s.handle(&hb, 0).expect("heartbeat");
    }
    s.start(0);
    s
}

#[test]
fn a_tpdo_received_before_the_loops_first_read_is_start_up_backlog() {
    let mut s = activated_probe_timed_session();
    let early = tpdo(&s, 0);
    assert_eq!(s.handle(&early, 500_000).expect("backlog"), None);
    s.probe_read_begins(1_000_000);
    let stale = tpdo(&s, 1);
    assert_eq!(s.handle(&stale, 900_000).expect("backlog"), None);
    let fresh = tpdo(&s, 9);
    assert!(s.handle(&fresh, 1_050_000).expect("fresh").is_some());
    assert_eq!(s.stats().tpdos_before_start, 2);
    assert_eq!(s.stats().tpdos_accepted, 1);
}

#[test]
fn a_late_first_tpdo_does_not_make_the_punctual_ones_early() {
    let mut s = probe_timed_session();
    // The first frame waited 40 % of a period for the bus; the probe's schedule is
    // 1_000_000 + k x 100_000.
    let first = tpdo(&s, 0);
    assert!(s.handle(&first, 1_040_000).expect("first").is_some());
    for k in 1..40u64 {
        let frame = tpdo(&s, (k % 16) as u8);
        let at = 1_000_000 + k * 100_000;
        assert!(
            s.handle(&frame, at)
                .expect("punctual frames are no fault")
                .is_some(),
            "cycle {k}"
        );
    }
    assert_eq!(s.stats().probe_missed_cycles, 0);
    // Locked on: a frame 30 % early is a fault again.
    let early = tpdo(&s, 8);
    assert!(matches!(
        s.handle(&early, 1_000_000 + 40 * 100_000 - 30_000)
            .err()
            .and_then(|e| CanFault::of(&e)),
        Some(CanFault::TpdoEarly { .. })
    ));
}

#[test]
fn a_missed_cycles_sample_that_comes_late_is_not_taken_for_the_current_one() {
    let mut s = probe_timed_session();
    for (counter, at) in [(0u8, 1_000_000u64), (1, 1_100_000)] {
        let frame = tpdo(&s, counter);
        assert!(s.handle(&frame, at).expect("on time").is_some());
    }
    // Sample 2 (due at 1_200_000) is held up on the bus past its window: the cycle is
    // given up; then it comes, with sample 3 right behind it (a burst after the blockage).
    assert_eq!(s.probe_deadline_ns(), 1_225_000);
    s.probe_missed(1_225_000, 0)
        .expect("one missed cycle is no fault");
    let late = tpdo(&s, 2);
    assert_eq!(
        s.handle(&late, 1_305_000),
        Ok(None),
        "sample 2 is not cycle 3's"
    );
    assert_eq!(s.stats().tpdos_late_dropped, 1);
    let current = tpdo(&s, 3);
    assert!(s.handle(&current, 1_305_100).expect("cycle 3").is_some());
    let next = tpdo(&s, 4);
    assert!(
        s.handle(&next, 1_400_000)
            .expect("punctual, not early")
            .is_some()
    );
}

#[test]
fn a_probe_timed_tpdo_stamped_after_its_window_is_a_missed_cycle() {
    let mut s = probe_timed_session();
    let first = tpdo(&s, 0);
    assert!(s.handle(&first, 1_000_000).expect("first").is_some());
    let on_time = tpdo(&s, 1);
    assert!(s.handle(&on_time, 1_100_000).expect("on time").is_some());
    // 30 % of a period late (the window is 25 %): its cycle was missed, and the sample,
    // too late for it and too early for the next, is dropped.
    let late = tpdo(&s, 2);
    assert_eq!(s.handle(&late, 1_230_000), Ok(None));
    assert_eq!(s.stats().probe_missed_cycles, 1);
    assert_eq!(s.stats().tpdos_late_dropped, 1);
    // The next one on time is taken (its counter as is after the miss).
    let next = tpdo(&s, 3);
    assert!(s.handle(&next, 1_300_000).expect("on time").is_some());
    // Three periods without a TPDO, then one: the clock was lost meanwhile.
    let after_gap = tpdo(&s, 7);
    assert_eq!(
        s.handle(&after_gap, 1_700_000),
        Err(RtError::from(CanFault::ProbeClockLost { missed: 3 }))
    );
}

#[test]
fn tpdos_with_consecutive_counters_are_samples() {
    let mut s = running();
    for counter in [7, 8, 9, 10, 11, 12, 13, 14, 15, 0, 1] {
        let sample = cycle(&mut s, counter)
            .expect("in sequence")
            .expect("a sample");
        assert_eq!(sample.counter, counter);
    }
    assert_eq!(s.stats().tpdos_accepted, 11);
}

#[test]
fn a_repeated_counter_is_stale() {
    let mut s = running();
    cycle(&mut s, 3).expect("first is taken as is");
    assert_eq!(
        cycle(&mut s, 3),
        Err(RtError::Counter {
            expected: 4,
            got: 3
        })
    );
    // The sequence goes on from the last good value.
    assert!(cycle(&mut s, 4).expect("in sequence").is_some());
}

#[test]
fn a_skipped_counter_is_a_fault_then_followed() {
    let mut s = running();
    cycle(&mut s, 3).expect("first");
    assert_eq!(
        cycle(&mut s, 6),
        Err(RtError::Counter {
            expected: 4,
            got: 6
        })
    );
    assert!(cycle(&mut s, 7).expect("follows the new value").is_some());
}

#[test]
fn a_tpdo_nobody_awaits_is_a_fault() {
    let mut s = running();
    cycle(&mut s, 3).expect("first");
    // A second producer's TPDO right after the real one (or the real one after a spoof
    // that came first): outside the window.
    let second = tpdo(&s, 4);
    assert_eq!(
        s.handle(&second, 0),
        Err(RtError::from(CanFault::TpdoOutsideWindow { counter: 4 }))
    );
    assert_eq!(s.stats().tpdos_outside_window, 1);
    // After a timeout (a fault of its own) the late answer is outside the window too, and
    // the next awaited counter is taken as is.
    s.sync_sent();
    s.tpdo_timed_out();
    let late = tpdo(&s, 5);
    assert_eq!(
        s.handle(&late, 0),
        Err(RtError::from(CanFault::TpdoOutsideWindow { counter: 5 }))
    );
    assert!(cycle(&mut s, 9).expect("resynchronised").is_some());
}

#[test]
fn a_tpdo_during_activation_answers_another_masters_sync() {
    let mut s = session();
    let answer = tpdo(&s, 3);
    assert_eq!(
        s.handle(&answer, 0),
        Err(RtError::from(CanFault::ForeignMaster {
            frame: MasterFrame::SyncAnswer,
            id: 0x190
        }))
    );
    assert_eq!(s.stats().foreign_master_frames, 1);
    assert_eq!(s.stats().tpdos_outside_window, 0);
}

#[test]
fn a_master_frame_is_another_masters() {
    let mut s = running();
    let codec = *s.codec();
    let sync = Received::Frame(codec.encode_sync(None).expect("valid"));
    assert_eq!(
        s.handle(&sync, 0),
        Err(RtError::from(CanFault::ForeignMaster {
            frame: MasterFrame::Sync,
            id: 0x080
        }))
    );
    let rpdo = s.rpdo_frame(&Command::ZERO).expect("valid");
    assert_eq!(
        s.handle(&Received::Frame(rpdo), 0),
        Err(RtError::from(CanFault::ForeignMaster {
            frame: MasterFrame::Rpdo,
            id: 0x220
        }))
    );
    let nmt = codec
        .encode_nmt(NmtCommand::ResetNode, 0x20)
        .expect("valid");
    assert_eq!(
        s.handle(&Received::Frame(nmt), 0),
        Err(RtError::from(CanFault::ForeignMaster {
            frame: MasterFrame::Nmt,
            id: 0x000
        }))
    );
    assert_eq!(s.stats().foreign_master_frames, 3);
    let ids = s.receive_ids();
    for id in [0x080, 0x220, 0x000, 0x190] {
        assert!(ids.contains(&id), "{id:#x} passes the receive filter");
    }
}

#[test]
fn heartbeat_silence_beyond_the_timeout_is_lost() {
    let mut s = running();
    let timeout_ms = u64::from(CanConfig::default().heartbeat_timeout_ms);
    assert_eq!(s.check_heartbeats(timeout_ms * MS), Ok(()));
    let hb = heartbeat(&s, Node::Probe, NmtState::Operational);
    s.handle(&hb, 200 * MS).expect("heartbeat");
    assert_eq!(
        s.check_heartbeats(timeout_ms * MS + 1),
        Err(RtError::from(CanFault::HeartbeatLost {
            node_id: 0x20,
            silent_ms: timeout_ms as u32
        }))
    );
}

#[test]
fn a_node_leaving_operational_is_a_fault_only_when_running() {
    let mut s = session();
    let preop = heartbeat(&s, Node::Amplifier, NmtState::PreOperational);
    assert_eq!(
        s.handle(&preop, 0),
        Ok(None),
        "before start, any state is news"
    );
    assert_eq!(
        s.node_state(Node::Amplifier),
        Some(NmtState::PreOperational)
    );
    let mut s = running();
    let boot = heartbeat(&s, Node::Probe, NmtState::BootUp);
    assert_eq!(
        s.handle(&boot, 0),
        Err(RtError::from(CanFault::NodeState {
            node_id: 0x10,
            state: 0x00
        }))
    );
}

#[test]
fn emcy_errors_are_faults_and_resets_are_not() {
    let mut s = running();
    let emcy = |code| Emcy {
        error_code: code,
        error_register: 0x03,
        manufacturer: [0x01, 0x2a, 0x2c, 0x04, 0x05],
    };
    let frame = Received::Frame(s.codec().encode_emcy(Node::Amplifier, &emcy(0x2310)));
    let fault = RtError::from(CanFault::Emergency {
        node_id: 0x20,
        code: 0x2310,
        register: 0x03,
        manufacturer: [0x01, 0x2a, 0x2c, 0x04],
    });
    assert_eq!(s.handle(&frame, 0), Err(fault));
    assert!(
        fault.to_string().ends_with("manufacturer data 01 2a 2c 04"),
        "{fault}"
    );
    let reset = Received::Frame(s.codec().encode_emcy(Node::Amplifier, &emcy(0x0000)));
    assert_eq!(s.handle(&reset, 0), Ok(None));
    assert_eq!(s.stats().emcy_resets, 1);
}

#[test]
fn error_frames_map_to_bus_faults() {
    let frame = |class, ctrl| ErrorFrame {
        class,
        data: [0, ctrl, 0, 0, 0, 0, 0, 0],
    };
    let crtl = libc::CAN_ERR_CRTL;
    assert_eq!(
        bus_fault(&frame(libc::CAN_ERR_BUSOFF, 0)),
        Some(BusFault::BusOff)
    );
    assert_eq!(
        bus_fault(&frame(crtl, libc::CAN_ERR_CRTL_TX_PASSIVE as u8)),
        Some(BusFault::ErrorPassive)
    );
    assert_eq!(
        bus_fault(&frame(crtl, libc::CAN_ERR_CRTL_RX_OVERFLOW as u8)),
        Some(BusFault::Overflow)
    );
    assert_eq!(
        bus_fault(&frame(libc::CAN_ERR_TX_TIMEOUT, 0)),
        Some(BusFault::TxTimeout)
    );
    assert_eq!(
        bus_fault(&frame(crtl, libc::CAN_ERR_CRTL_RX_WARNING as u8)),
        None
    );
    assert_eq!(
        bus_fault(&frame(crtl, libc::CAN_ERR_CRTL_ACTIVE as u8)),
        None
    );
    let mut s = running();
    let warning = Received::Error(frame(crtl, libc::CAN_ERR_CRTL_TX_WARNING as u8));
    assert_eq!(s.handle(&warning, 0), Ok(None));
    let off = Received::Error(frame(libc::CAN_ERR_BUSOFF, 0));
    assert_eq!(
        s.handle(&off, 0),
        Err(RtError::from(CanFault::Bus(BusFault::BusOff)))
    );
}

#[test]
fn undecodable_frames_name_their_id() {
    let mut s = running();
    let short = RawFrame::from_payload(0x190, false, &[1, 2, 3]).expect("3 bytes");
    assert_eq!(
        s.handle(&Received::Frame(short), 0),
        Err(RtError::from(CanFault::Decode { id: 0x190 }))
    );
}

#[test]
fn rpdo_counters_step_only_when_sent() {
    let mut s = running();
    let command = Command {
        force_n: [10.0, -5.0],
        enable: true,
    };
    let counter = |f: RawFrame| f.data[4] & 0x0F;
    let first = s.rpdo_frame(&command).expect("valid");
    assert_eq!(
        counter(s.rpdo_frame(&command).expect("valid")),
        counter(first),
        "not sent: same counter"
    );
    s.rpdo_sent();
    assert_eq!(
        counter(s.rpdo_frame(&command).expect("valid")),
        counter(first) + 1
    );
}

#[test]
fn disabled_commands_go_out_as_zero_force_and_nan_is_refused() {
    let s = running();
    let disabled = s
        .rpdo_frame(&Command {
            force_n: [100.0, 100.0],
            enable: false,
        })
        .expect("valid");
    assert_eq!(&disabled.data[..4], &[0, 0, 0, 0]);
    assert_eq!(disabled.data[4] & 0x10, 0, "enable bit clear");
    let nan = Command {
        force_n: [0.0, f64::NAN],
        enable: true,
    };
    assert_eq!(s.rpdo_frame(&nan), Err(RtError::InvalidCommand { axis: 1 }));
}

#[test]
fn readings_carry_the_probe_flags() {
    let sample = ProbeSample {
        displacement_m: [1e-6, 2e-6],
        status: ProbeStatus {
            range_error: [false, true],
            sensor_fault: false,
        },
        counter: 5,
    };
    let r = reading_from(&sample);
    assert!(r.axes[0].fresh && !r.axes[0].device_fault);
    assert!(r.axes[1].device_fault);
    assert_eq!(r.counter, 5);
}
