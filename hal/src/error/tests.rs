use super::*;
use crate::can::{BusFault, CanFault, MasterFrame};
use std::error::Error as _;

// Compile-time: the real-time error is plain data.
const _: () = {
    const fn copy<T: Copy>() {}
    copy::<RtError>();
    copy::<CanFault>();
    copy::<ErrorKind>();
};

#[test]
fn the_realtime_error_is_small() {
    // 24 today: a backend's fault is a reference to its class and two 32-bit figures (16
    // bytes with no spare values for RtError's five other variants, so the tag takes a word
    // of its own). Still plain data: returning one on the control thread copies three words.
    assert!(
        std::mem::size_of::<RtError>() <= 24,
        "RtError is {} bytes",
        std::mem::size_of::<RtError>()
    );
}

/// Every variant of the real-time error (every CAN fault and bus fault too) with its kind.
fn every_variant() -> Vec<(RtError, ErrorKind)> {
    let can = RtError::from;
    vec![
        (
            RtError::Lifecycle {
                call: HalCall::Read,
                state: Lifecycle::Inactive,
            },
            ErrorKind::Lifecycle,
        ),
        (RtError::ProbeTimeout { waited_us: 400 }, ErrorKind::Timeout),
        (
            RtError::Counter {
                expected: 3,
                got: 5,
            },
            ErrorKind::StaleData,
        ),
        (
            RtError::InvalidCommand { axis: 1 },
            ErrorKind::InvalidCommand,
        ),
        (RtError::Io { errno: 5 }, ErrorKind::Io),
        (
            can(CanFault::HeartbeatLost {
                node_id: 0x20,
                silent_ms: 120,
            }),
            ErrorKind::LinkLost,
        ),
        (
            can(CanFault::NodeState {
                node_id: 0x10,
                state: 0x7f,
            }),
            ErrorKind::LinkLost,
        ),
        (
            can(CanFault::Emergency {
                node_id: 0x20,
                code: 0x2310,
                register: 3,
                manufacturer: [0x01, 0x2a, 0x2c, 0xff],
            }),
            ErrorKind::DeviceFault,
        ),
        (can(CanFault::Bus(BusFault::ErrorPassive)), ErrorKind::Bus),
        (can(CanFault::Bus(BusFault::BusOff)), ErrorKind::Bus),
        (can(CanFault::Bus(BusFault::TxTimeout)), ErrorKind::Bus),
        (can(CanFault::Bus(BusFault::Other(0x40))), ErrorKind::Bus),
        (can(CanFault::Bus(BusFault::Overflow)), ErrorKind::Overrun),
        (can(CanFault::TxQueueFull), ErrorKind::Overrun),
        (can(CanFault::Decode { id: 0x190 }), ErrorKind::Protocol),
        (
            can(CanFault::TpdoOutsideWindow { counter: 14 }),
            ErrorKind::BusIntruder,
        ),
        (
            can(CanFault::ForeignMaster {
                frame: MasterFrame::Sync,
                id: 0x80,
            }),
            ErrorKind::BusIntruder,
        ),
        (
            can(CanFault::TpdoEarly {
                counter: 9,
                early_us: 178,
            }),
            ErrorKind::BusIntruder,
        ),
        (
            can(CanFault::TpdoDuplicate { counter: 4 }),
            ErrorKind::BusIntruder,
        ),
        (
            can(CanFault::ProbeClockLost { missed: 3 }),
            ErrorKind::Clock,
        ),
        (
            can(CanFault::ProbeClockDrift {
                drift_ppm: 5000,
                tolerance_ppm: 1000,
            }),
            ErrorKind::Clock,
        ),
    ]
}

#[test]
fn every_variant_has_its_kind() {
    for (e, kind) in every_variant() {
        assert_eq!(e.kind(), kind, "{e:?}");
        assert_eq!(
            SetupError::from(e).kind(),
            kind,
            "through SetupError: {e:?}"
        );
    }
}

#[test]
fn every_can_fault_comes_back_from_the_neutral_error_with_its_text() {
    for (e, _) in every_variant() {
        let RtError::Backend(neutral) = e else {
            continue;
        };
        let fault = CanFault::of(&e).unwrap_or_else(|| panic!("not a CAN fault: {e:?}"));
        assert_eq!(RtError::from(fault), e);
        assert_eq!(e.to_string(), fault.to_string());
        assert_eq!(neutral.kind(), fault.kind());
        assert_eq!(neutral.class().backend, "can");
    }
    assert_eq!(CanFault::of(&RtError::Io { errno: 5 }), None);
}

#[test]
fn the_kinds_have_stable_small_unique_indices_and_descriptions() {
    for (i, kind) in ErrorKind::ALL.into_iter().enumerate() {
        assert_eq!(usize::from(kind.index()), i, "ALL is in index order");
        assert!(
            kind.index() < 50,
            "400 + index must stay below the write codes"
        );
        assert_eq!(ErrorKind::from_index(kind.index()), Some(kind));
        assert!(!kind.description().is_empty());
    }
    assert_eq!(ErrorKind::from_index(ErrorKind::ALL.len() as u8), None);
    // Part of the telemetry format: these must not move.
    assert_eq!(ErrorKind::Other.index(), 0);
    assert_eq!(ErrorKind::Timeout.index(), 2);
    assert_eq!(ErrorKind::BusIntruder.index(), 10);
    assert_eq!(ErrorKind::Config.index(), 13);
}

#[test]
fn the_texts_keep_every_figure() {
    let texts: Vec<String> = every_variant().iter().map(|(e, _)| e.to_string()).collect();
    for (text, figure) in [
        (0, "read is not allowed in the Inactive state"),
        (1, "400 us"),
        (2, "probe counter 5 where 3 was expected"),
        (5, "node 0x20 lost (120 ms silent)"),
        (
            7,
            "error code 0x2310, register 0x03, manufacturer data 01 2a 2c ff",
        ),
        (9, "CAN bus error: bus off"),
        (16, "a SYNC (COB-ID 0x080)"),
        (17, "(counter 9) 178 us before"),
        (20, "drift 5000 ppm beyond the tolerance of 1000 ppm"),
    ] {
        assert!(texts[text].contains(figure), "{}", texts[text]);
    }
}

#[test]
fn a_setup_error_keeps_its_context_through_from_rt_error() {
    let rt = RtError::ProbeTimeout { waited_us: 500 };
    let e: SetupError = SetupError::from(rt).context("CAN interface \"can0\": activating");
    assert_eq!(
        e.to_string(),
        "CAN interface \"can0\": activating: no probe reading within 500 us"
    );
    assert_eq!(e.context_text(), "CAN interface \"can0\": activating");
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert_eq!(e.rt_error(), Some(rt));
    assert_eq!(
        e.source().map(|s| s.to_string()),
        Some(rt.to_string()),
        "the real-time error is the source"
    );
    let outer = e.context("HAL socketcan");
    assert_eq!(
        outer.to_string(),
        "HAL socketcan: CAN interface \"can0\": activating: no probe reading within 500 us"
    );
    assert_eq!(outer.kind(), ErrorKind::Timeout, "context keeps the kind");
}

#[test]
fn a_setup_error_without_a_realtime_one_is_its_text() {
    let e = SetupError::config("can.bitrate = 0: not a bit rate");
    assert_eq!(e.to_string(), "can.bitrate = 0: not a bit rate");
    assert_eq!(e.kind(), ErrorKind::Config);
    assert!(e.source().is_none());
    assert_eq!(
        SetupError::from(RtError::Io { errno: 5 }).to_string(),
        "device I/O error: errno 5"
    );
}
