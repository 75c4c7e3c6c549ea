//! Short human reasons for the supervisor's fault codes ([`Fault::code`]), for displays that
//! only get the number (telemetry subscribers, the OPC UA gateway).
//!
//! [`Fault::code`]: crate::Fault::code

use crate::supervisor::{HAL_READ_CODE, HAL_WRITE_CODE};
use lathe_hal::ErrorKind;

/// Per kind index ([`ErrorKind::index`]), what a failed HAL read means (one per kind: a new
/// kind does not compile until it has its text).
const HAL_READ_REASONS: [&str; ErrorKind::ALL.len()] = [
    "HAL read failed: other error",
    "HAL read failed: call not allowed in the backend's lifecycle state",
    "HAL read failed: probe reading not in time",
    "HAL read failed: stale or out-of-sequence probe data",
    "HAL read failed: command not sendable",
    "HAL read failed: a device reported a fault",
    "HAL read failed: a device is silent or not operational",
    "HAL read failed: bus error",
    "HAL read failed: queue or buffer full, frames lost",
    "HAL read failed: undecodable frame",
    "HAL read failed: another sender on the bus",
    "HAL read failed: probe clock lost or off",
    "HAL read failed: operating-system I/O error",
    "HAL read failed: configuration or setup error",
];

/// Per kind index, what a failed HAL write means.
const HAL_WRITE_REASONS: [&str; ErrorKind::ALL.len()] = [
    "HAL write failed: other error",
    "HAL write failed: call not allowed in the backend's lifecycle state",
    "HAL write failed: device not in time",
    "HAL write failed: stale or out-of-sequence device data",
    "HAL write failed: force command not a number (zero force sent)",
    "HAL write failed: a device reported a fault",
    "HAL write failed: a device is silent or not operational",
    "HAL write failed: bus error",
    "HAL write failed: transmit queue or buffer full, command not sent",
    "HAL write failed: undecodable frame",
    "HAL write failed: another sender on the bus",
    "HAL write failed: device clock lost or off",
    "HAL write failed: operating-system I/O error",
    "HAL write failed: configuration or setup error",
];

/// A short human reason for a fault code of [`Fault::code`](crate::Fault::code); "no fault" for
/// 0 (telemetry's code while none is latched), "unknown fault code" for a number the supervisor
/// does not produce (a newer build's, or not a fault code).
pub fn fault_code_reason(code: u32) -> &'static str {
    match code {
        0 => "no fault",
        100 => "radial probe reading not finite",
        101 => "tangential probe reading not finite",
        110 => "radial probe reading out of range or flagged by the device",
        111 => "tangential probe reading out of range or flagged by the device",
        120 => "radial probe reading missing",
        121 => "tangential probe reading missing",
        130 => "radial probe reading stuck",
        131 => "tangential probe reading stuck",
        140 => "probe sensor fault (both axes)",
        200 => "radial actuator at its force or stroke limit too long",
        201 => "tangential actuator at its force or stroke limit too long",
        210 => "radial vibration above its limit",
        211 => "tangential vibration above its limit",
        220 => "radial chatter detected (supervisor.chatter_action = \"fault\")",
        221 => "tangential chatter detected (supervisor.chatter_action = \"fault\")",
        300 => "deadlines missed in a row",
        _ => hal_reason(code).unwrap_or("unknown fault code"),
    }
}

/// The reason of a 4xx code: read or write, and the kind index.
fn hal_reason(code: u32) -> Option<&'static str> {
    let (table, index) = if code >= HAL_WRITE_CODE {
        (&HAL_WRITE_REASONS, code - HAL_WRITE_CODE)
    } else {
        (&HAL_READ_REASONS, code.checked_sub(HAL_READ_CODE)?)
    };
    table.get(usize::try_from(index).ok()?).copied()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::Fault;
    use lathe_hal::{Axis, HalCall, Lifecycle, RtError, can::BusFault, can::CanFault};
    use std::collections::HashMap;

    /// An error of each kind (the kinds only real-time errors can have; `Config` and `Other`
    /// come only from setup, so the supervisor never sees them).
    fn error_of(kind: ErrorKind) -> Option<RtError> {
        let can = |f: CanFault| Some(RtError::from(f));
        match kind {
            ErrorKind::Lifecycle => Some(RtError::Lifecycle {
                call: HalCall::Read,
                state: Lifecycle::Inactive,
            }),
            ErrorKind::Timeout => Some(RtError::ProbeTimeout { waited_us: 1 }),
            ErrorKind::StaleData => Some(RtError::Counter {
                expected: 1,
                got: 1,
            }),
            ErrorKind::InvalidCommand => Some(RtError::InvalidCommand { axis: 0 }),
            ErrorKind::DeviceFault => can(CanFault::Emergency {
                node_id: 1,
                code: 0x2310,
                register: 1,
                manufacturer: [0; 4],
            }),
            ErrorKind::LinkLost => can(CanFault::HeartbeatLost {
                node_id: 1,
                silent_ms: 1,
            }),
            ErrorKind::Bus => can(CanFault::Bus(BusFault::BusOff)),
            ErrorKind::Overrun => can(CanFault::TxQueueFull),
            ErrorKind::Protocol => can(CanFault::Decode { id: 1 }),
            ErrorKind::BusIntruder => can(CanFault::TpdoDuplicate { counter: 1 }),
            ErrorKind::Clock => can(CanFault::ProbeClockLost { missed: 1 }),
            ErrorKind::Io => Some(RtError::Io { errno: 5 }),
            _ => None,
        }
    }

    /// Every fault the supervisor can latch, labelled by (variant, axis, kind).
    fn every_fault() -> Vec<(String, Fault)> {
        let mut faults = vec![
            ("sensor".to_owned(), Fault::ProbeSensorFault),
            ("deadline".to_owned(), Fault::DeadlineStreak(3)),
        ];
        for a in Axis::ALL {
            faults.extend([
                (format!("not-finite {a}"), Fault::ProbeNotFinite(a)),
                (format!("range {a}"), Fault::ProbeOutOfRange(a, 1.0)),
                (format!("missing {a}"), Fault::ProbeMissing(a, 5)),
                (format!("stuck {a}"), Fault::ProbeStuck(a, 5)),
                (format!("limit {a}"), Fault::LimitExceeded(a, 5)),
                (format!("vibration {a}"), Fault::Vibration(a, 2e-6, 1e-6)),
                (format!("chatter {a}"), Fault::Chatter(a)),
            ]);
        }
        for kind in ErrorKind::ALL {
            if let Some(e) = error_of(kind) {
                faults.push((format!("read {kind:?}"), Fault::HalRead(e)));
                faults.push((format!("write {kind:?}"), Fault::HalWrite(e)));
            }
        }
        faults
    }

    #[test]
    fn every_fault_code_has_a_reason_and_its_own_number() {
        let mut seen: HashMap<u32, String> = HashMap::new();
        for (label, fault) in every_fault() {
            let code = fault.code();
            assert_ne!(
                fault_code_reason(code),
                "unknown fault code",
                "{label}: {code}"
            );
            if let Some(other) = seen.insert(code, label.clone()) {
                panic!("{label} and {other} share code {code}");
            }
        }
    }

    #[test]
    fn every_kind_has_a_reason_on_read_and_on_write() {
        for kind in ErrorKind::ALL {
            let index = u32::from(kind.index());
            let read = fault_code_reason(HAL_READ_CODE + index);
            let write = fault_code_reason(HAL_WRITE_CODE + index);
            assert!(read.starts_with("HAL read failed"), "{kind:?}: {read}");
            assert!(write.starts_with("HAL write failed"), "{kind:?}: {write}");
        }
    }

    #[test]
    fn the_hal_codes_name_the_kind() {
        let timeout = Fault::HalRead(RtError::ProbeTimeout { waited_us: 400 });
        assert_eq!(timeout.code(), 402);
        assert_eq!(
            fault_code_reason(402),
            "HAL read failed: probe reading not in time"
        );
        let full = Fault::HalWrite(RtError::from(CanFault::TxQueueFull));
        assert_eq!(full.code(), 458);
    }

    #[test]
    fn other_numbers_are_unknown() {
        assert_eq!(fault_code_reason(0), "no fault");
        for code in [99, 102, 141, 212, 301, 399, 414, 449, 464, 500, u32::MAX] {
            assert_eq!(fault_code_reason(code), "unknown fault code", "{code}");
        }
    }
}
