//! The CAN backend's own real-time faults: its nodes, its bus, its protocol. They reach the
//! [`Hal`](crate::Hal) caller as a backend-neutral [`RtError::Backend`] (a [`BackendFault`] of
//! one of this module's fault classes); [`CanFault::of`] gives the CAN fault back. `Copy` data
//! like every real-time error.

use crate::{BackendFault, ErrorKind, FaultClass, RtError};
use std::fmt;

/// A fault of the CAN bus, its nodes or the protocol on it.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CanFault {
    /// A node stopped sending heartbeats.
    #[error("heartbeat of node {node_id:#04x} lost ({silent_ms} ms silent)")]
    HeartbeatLost {
        /// The node.
        node_id: u8,
        /// How long it has been silent, ms.
        silent_ms: u32,
    },
    /// The node reported an emergency.
    #[error(
        "EMCY from node {node_id:#04x}: error code {code:#06x}, register {register:#04x}, manufacturer data {:02x} {:02x} {:02x} {:02x}",
        .manufacturer[0], .manufacturer[1], .manufacturer[2], .manufacturer[3]
    )]
    Emergency {
        /// The node.
        node_id: u8,
        /// CiA 301 error code.
        code: u16,
        /// Error register.
        register: u8,
        /// The first four of its five manufacturer-specific bytes: the vendor's own diagnosis
        /// (the emulated amplifier's counter error: 0x01, the counter expected, the one received).
        manufacturer: [u8; 4],
    },
    /// The bus reported an error (error passive, bus off, ...).
    #[error("CAN bus error: {0}")]
    Bus(BusFault),
    /// The write queue is full (ENOBUFS): the frame (SYNC in `read`, the command in `write`)
    /// was not sent.
    #[error("CAN transmit queue full (ENOBUFS): this cycle's frame was not sent")]
    TxQueueFull,
    /// A node's heartbeat reports it left the operational state (it rebooted, or something
    /// stopped it): its process data are no longer to be trusted.
    #[error(
        "node {node_id:#04x} is no longer operational: its heartbeat reports NMT state {state:#04x}"
    )]
    NodeState {
        /// The node.
        node_id: u8,
        /// The NMT state byte of its heartbeat (0x00 boot-up, 0x04 stopped, 0x7f pre-operational).
        state: u8,
    },
    /// A frame arrived that cannot be decoded.
    #[error("undecodable frame id {id:#05x}")]
    Decode {
        /// The CAN identifier.
        id: u32,
    },
    /// A probe sample arrived that no SYNC of this daemon awaited: a second producer of the
    /// probe's TPDO on the bus (a spoofing node, or the probe answering someone else's SYNC).
    #[error(
        "probe TPDO (counter {counter}) outside its window: no SYNC of this daemon awaited it (a second TPDO producer, or another SYNC source, on the bus)"
    )]
    TpdoOutsideWindow {
        /// The counter the unexpected TPDO carried.
        counter: u8,
    },
    /// A frame only the master sends (SYNC, RPDO, NMT) arrived that this daemon did not send:
    /// another master (a second daemon, a tool) is on the bus and drives the nodes too.
    #[error(
        "{frame} (COB-ID {id:#05x}) on the bus that this daemon did not send: another master is driving the nodes"
    )]
    ForeignMaster {
        /// What kind of frame it was.
        frame: MasterFrame,
        /// Its identifier.
        id: u16,
    },
    /// Probe-timed cycle: a TPDO came earlier than `can.probe_early_fraction` of the period
    /// before it was due (a second producer, or the probe's clock jumped).
    #[error(
        "probe TPDO (counter {counter}) {early_us} us before it was due: early beyond can.probe_early_fraction (a second TPDO producer, or the probe's clock jumped)"
    )]
    TpdoEarly {
        /// The counter the early TPDO carried.
        counter: u8,
        /// How early, us.
        early_us: u32,
    },
    /// Probe-timed cycle: a second TPDO with the counter of the sample already taken.
    #[error("probe TPDO counter {counter} came twice: a duplicated sample")]
    TpdoDuplicate {
        /// The repeated counter.
        counter: u8,
    },
    /// Probe-timed cycle: `can.probe_lost_cycles` cycles in a row without a TPDO in its window.
    #[error(
        "probe clock lost: no TPDO within its window for {missed} cycles in a row (can.probe_lost_cycles)"
    )]
    ProbeClockLost {
        /// Missed cycles in a row.
        missed: u32,
    },
    /// Probe-timed cycle: the probe's period differs from the loop period by more than
    /// `can.probe_drift_tolerance_ppm`.
    #[error(
        "probe clock drift {drift_ppm} ppm beyond the tolerance of {tolerance_ppm} ppm (can.probe_drift_tolerance_ppm): the probe's period is not the loop's"
    )]
    ProbeClockDrift {
        /// Measured (probe period / loop period - 1), ppm.
        drift_ppm: i32,
        /// The configured tolerance, ppm.
        tolerance_ppm: u32,
    },
}

impl CanFault {
    /// What kind of problem this is. A TPDO too early is counted as an intruder (a second
    /// producer) rather than a clock fault: the clock checks have their own variants.
    pub fn kind(&self) -> ErrorKind {
        match self {
            CanFault::HeartbeatLost { .. } | CanFault::NodeState { .. } => ErrorKind::LinkLost,
            CanFault::Emergency { .. } => ErrorKind::DeviceFault,
            CanFault::Bus(fault) => fault.kind(),
            CanFault::TxQueueFull => ErrorKind::Overrun,
            CanFault::Decode { .. } => ErrorKind::Protocol,
            CanFault::TpdoOutsideWindow { .. }
            | CanFault::ForeignMaster { .. }
            | CanFault::TpdoEarly { .. }
            | CanFault::TpdoDuplicate { .. } => ErrorKind::BusIntruder,
            CanFault::ProbeClockLost { .. } | CanFault::ProbeClockDrift { .. } => ErrorKind::Clock,
        }
    }
}

/// The frames only a bus master sends (what [`CanFault::ForeignMaster`] saw).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MasterFrame {
    /// SYNC.
    Sync,
    /// The amplifier's RPDO (force command).
    Rpdo,
    /// An NMT command.
    Nmt,
    /// A probe TPDO before this daemon sent any SYNC: the probe answers another master's.
    SyncAnswer,
}

impl fmt::Display for MasterFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MasterFrame::Sync => "a SYNC",
            MasterFrame::Rpdo => "an RPDO (force command)",
            MasterFrame::Nmt => "an NMT command",
            MasterFrame::SyncAnswer => "a probe TPDO answering a SYNC",
        })
    }
}

/// Bus-level faults a CAN controller reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusFault {
    /// The controller went error passive.
    ErrorPassive,
    /// The controller went bus off.
    BusOff,
    /// The controller's receive or transmit buffer overflowed: frames were lost.
    Overflow,
    /// A frame could not be transmitted in time (the driver's TX timeout).
    TxTimeout,
    /// Another controller error (the raw error class bits).
    Other(u32),
}

impl fmt::Display for BusFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BusFault::ErrorPassive => f.write_str("error passive"),
            BusFault::BusOff => f.write_str("bus off"),
            BusFault::Overflow => f.write_str("controller buffer overflow (frames lost)"),
            BusFault::TxTimeout => f.write_str("transmit timeout"),
            BusFault::Other(bits) => write!(f, "controller error class {bits:#x}"),
        }
    }
}

impl BusFault {
    /// What kind of problem this is: lost frames are an overrun, the rest a bus error.
    pub fn kind(&self) -> ErrorKind {
        match self {
            BusFault::Overflow => ErrorKind::Overrun,
            BusFault::ErrorPassive
            | BusFault::BusOff
            | BusFault::TxTimeout
            | BusFault::Other(_) => ErrorKind::Bus,
        }
    }
}

/// The CAN backend's fault classes, by [`CanFault::encode`]'s code.
static CLASSES: [FaultClass; 16] = [
    class(0, ErrorKind::LinkLost),     // HeartbeatLost
    class(1, ErrorKind::DeviceFault),  // Emergency
    class(2, ErrorKind::Bus),          // Bus(ErrorPassive)
    class(3, ErrorKind::Bus),          // Bus(BusOff)
    class(4, ErrorKind::Overrun),      // Bus(Overflow)
    class(5, ErrorKind::Bus),          // Bus(TxTimeout)
    class(6, ErrorKind::Bus),          // Bus(Other)
    class(7, ErrorKind::Overrun),      // TxQueueFull
    class(8, ErrorKind::LinkLost),     // NodeState
    class(9, ErrorKind::Protocol),     // Decode
    class(10, ErrorKind::BusIntruder), // TpdoOutsideWindow
    class(11, ErrorKind::BusIntruder), // ForeignMaster
    class(12, ErrorKind::BusIntruder), // TpdoEarly
    class(13, ErrorKind::BusIntruder), // TpdoDuplicate
    class(14, ErrorKind::Clock),       // ProbeClockLost
    class(15, ErrorKind::Clock),       // ProbeClockDrift
];

/// The backend name of the CAN fault classes.
const BACKEND: &str = "can";

const fn class(code: u8, kind: ErrorKind) -> FaultClass {
    FaultClass {
        backend: BACKEND,
        code,
        kind,
        describe,
    }
}

/// A CAN fault's text, from its class and figures.
fn describe(class: &FaultClass, detail: [u32; 2], f: &mut fmt::Formatter<'_>) -> fmt::Result {
    match CanFault::decode(class.code, detail) {
        Some(fault) => fmt::Display::fmt(&fault, f),
        None => write!(f, "CAN fault class {} {detail:?}", class.code),
    }
}

impl MasterFrame {
    const ALL: [MasterFrame; 4] = [
        MasterFrame::Sync,
        MasterFrame::Rpdo,
        MasterFrame::Nmt,
        MasterFrame::SyncAnswer,
    ];
}

impl CanFault {
    /// The CAN fault in `error`, if it is one.
    pub fn of(error: &RtError) -> Option<CanFault> {
        match error {
            RtError::Backend(fault) if fault.class().backend == BACKEND => {
                Self::decode(fault.class().code, fault.detail())
            }
            _ => None,
        }
    }

    /// Its class code and figures (the inverse of [`CanFault::decode`]).
    fn encode(self) -> (u8, [u32; 2]) {
        match self {
            CanFault::HeartbeatLost { node_id, silent_ms } => (0, [node_id.into(), silent_ms]),
            CanFault::Emergency {
                node_id,
                code,
                register,
                manufacturer: [m0, m1, m2, m3],
            } => (
                1,
                [
                    u32::from_le_bytes([node_id, register, m0, m1]),
                    u32::from(code) | u32::from(m2) << 16 | u32::from(m3) << 24,
                ],
            ),
            CanFault::Bus(BusFault::ErrorPassive) => (2, [0, 0]),
            CanFault::Bus(BusFault::BusOff) => (3, [0, 0]),
            CanFault::Bus(BusFault::Overflow) => (4, [0, 0]),
            CanFault::Bus(BusFault::TxTimeout) => (5, [0, 0]),
            CanFault::Bus(BusFault::Other(bits)) => (6, [bits, 0]),
            CanFault::TxQueueFull => (7, [0, 0]),
            CanFault::NodeState { node_id, state } => (8, [node_id.into(), state.into()]),
            CanFault::Decode { id } => (9, [id, 0]),
            CanFault::TpdoOutsideWindow { counter } => (10, [counter.into(), 0]),
            CanFault::ForeignMaster { frame, id } => (11, [frame as u32, id.into()]),
            CanFault::TpdoEarly { counter, early_us } => (12, [counter.into(), early_us]),
            CanFault::TpdoDuplicate { counter } => (13, [counter.into(), 0]),
            CanFault::ProbeClockLost { missed } => (14, [missed, 0]),
            CanFault::ProbeClockDrift {
                drift_ppm,
                tolerance_ppm,
            } => (15, [drift_ppm as u32, tolerance_ppm]),
        }
    }

    /// The fault of class `code` with figures `d`; `None` for a code this build does not have.
    /// The narrowing casts undo [`CanFault::encode`]'s widening.
    fn decode(code: u8, d: [u32; 2]) -> Option<CanFault> {
        let [a, b] = d;
        Some(match code {
            0 => CanFault::HeartbeatLost {
                node_id: a as u8,
                silent_ms: b,
            },
            1 => {
                let [node_id, register, m0, m1] = a.to_le_bytes();
                let [_, _, m2, m3] = b.to_le_bytes();
                CanFault::Emergency {
                    node_id,
                    code: b as u16,
                    register,
                    manufacturer: [m0, m1, m2, m3],
                }
            }
            2 => CanFault::Bus(BusFault::ErrorPassive),
            3 => CanFault::Bus(BusFault::BusOff),
            4 => CanFault::Bus(BusFault::Overflow),
            5 => CanFault::Bus(BusFault::TxTimeout),
            6 => CanFault::Bus(BusFault::Other(a)),
            7 => CanFault::TxQueueFull,
            8 => CanFault::NodeState {
                node_id: a as u8,
                state: b as u8,
            },
            9 => CanFault::Decode { id: a },
            10 => CanFault::TpdoOutsideWindow { counter: a as u8 },
            11 => CanFault::ForeignMaster {
                frame: *MasterFrame::ALL.get(a as usize)?,
                id: b as u16,
            },
            12 => CanFault::TpdoEarly {
                counter: a as u8,
                early_us: b,
            },
            13 => CanFault::TpdoDuplicate { counter: a as u8 },
            14 => CanFault::ProbeClockLost { missed: a },
            15 => CanFault::ProbeClockDrift {
                drift_ppm: a as i32,
                tolerance_ppm: b,
            },
            _ => return None,
        })
    }
}

impl From<CanFault> for RtError {
    /// The backend-neutral error of `fault` (no heap: a class reference and two figures).
    fn from(fault: CanFault) -> Self {
        let (code, detail) = fault.encode();
        RtError::Backend(BackendFault::new(&CLASSES[usize::from(code)], detail))
    }
}
