//! The protocol's messages as values: what a frame carries, without its bytes.

use core::fmt;

use super::Emcy;
use super::layout::{STATUS_RANGE_ERROR_X, STATUS_RANGE_ERROR_Y, STATUS_SENSOR_FAULT};

/// One of the two nodes the daemon talks to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Node {
    /// The displacement probe (sends TPDO, heartbeat, EMCY).
    Probe,
    /// The actuator amplifier (receives RPDO; sends heartbeat, EMCY).
    Amplifier,
}

impl fmt::Display for Node {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Node::Probe => "probe",
            Node::Amplifier => "amplifier",
        })
    }
}

/// NMT state of a node as its heartbeat reports it (CiA 301, 7.2.8.3.2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtState {
    /// 0x00: the node has just booted (sent once, then pre-operational).
    BootUp,
    /// 0x04: stopped: only NMT and heartbeat.
    Stopped,
    /// 0x05: operational: PDOs flow.
    Operational,
    /// 0x7F: pre-operational: no PDOs.
    PreOperational,
}

impl NmtState {
    /// The state byte on the wire.
    pub const fn code(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
        }
    }

    /// The state a heartbeat byte stands for, if any.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0x00 => Some(NmtState::BootUp),
            0x04 => Some(NmtState::Stopped),
            0x05 => Some(NmtState::Operational),
            0x7F => Some(NmtState::PreOperational),
            _ => None,
        }
    }
}

/// NMT command specifier (CiA 301, 7.2.8.3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtCommand {
    /// 0x01: enter operational.
    Start,
    /// 0x02: enter stopped.
    Stop,
    /// 0x80: enter pre-operational.
    EnterPreOperational,
    /// 0x81: reset the application (and communication).
    ResetNode,
    /// 0x82: reset communication parameters.
    ResetCommunication,
}

impl NmtCommand {
    /// The command specifier byte on the wire.
    pub const fn code(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
        }
    }

    /// The command a specifier byte stands for, if any.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0x01 => Some(NmtCommand::Start),
            0x02 => Some(NmtCommand::Stop),
            0x80 => Some(NmtCommand::EnterPreOperational),
            0x81 => Some(NmtCommand::ResetNode),
            0x82 => Some(NmtCommand::ResetCommunication),
            _ => None,
        }
    }
}

/// Status flags of a probe sample (TPDO status byte, bits 4..=6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ProbeStatus {
    /// Per axis (x, y): the displacement is outside the probe's range, or was clipped
    /// to the TPDO's full scale when encoded. The value is then not a measurement.
    pub range_error: [bool; 2],
    /// The probe reports a sensor fault; neither value is a measurement.
    pub sensor_fault: bool,
}

impl ProbeStatus {
    /// No flag set.
    pub const OK: ProbeStatus = ProbeStatus {
        range_error: [false, false],
        sensor_fault: false,
    };

    /// Whether no flag is set, i.e. both values are measurements.
    pub fn is_ok(&self) -> bool {
        *self == ProbeStatus::OK
    }

    pub(super) fn to_bits(self) -> u8 {
        let mut bits = 0;
        if self.range_error[0] {
            bits |= STATUS_RANGE_ERROR_X;
        }
        if self.range_error[1] {
            bits |= STATUS_RANGE_ERROR_Y;
        }
        if self.sensor_fault {
            bits |= STATUS_SENSOR_FAULT;
        }
        bits
    }

    pub(super) fn from_bits(bits: u8) -> Self {
        ProbeStatus {
            range_error: [
                bits & STATUS_RANGE_ERROR_X != 0,
                bits & STATUS_RANGE_ERROR_Y != 0,
            ],
            sensor_fault: bits & STATUS_SENSOR_FAULT != 0,
        }
    }
}

/// One probe reading: the TPDO's content.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeSample {
    /// Tool displacement per axis (x radial, y tangential), metres.
    pub displacement_m: [f64; 2],
    /// Status flags.
    pub status: ProbeStatus,
    /// Rolling counter, 0..=15, one step per TPDO.
    pub counter: u8,
}

/// One actuator command: the RPDO's content.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceCommand {
    /// Actuator force per axis (x radial, y tangential), newtons.
    pub force_n: [f64; 2],
    /// The amplifier may drive the actuator; when false it outputs zero force.
    pub enable: bool,
    /// Rolling counter, 0..=15, one step per RPDO.
    pub counter: u8,
}

/// A decoded frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message {
    /// NMT command to `target_node_id` (0 = all nodes).
    Nmt {
        /// What the node is told to do.
        command: NmtCommand,
        /// Addressed node, 0 for all.
        target_node_id: u8,
    },
    /// SYNC, with its counter when the config has one (1..=overflow).
    Sync {
        /// SYNC counter, `None` when `sync_counter_overflow` is 0.
        counter: Option<u8>,
    },
    /// The probe's sample.
    Tpdo(ProbeSample),
    /// The amplifier's command.
    Rpdo(ForceCommand),
    /// A node's heartbeat.
    Heartbeat {
        /// Sender.
        node: Node,
        /// Its NMT state.
        state: NmtState,
    },
    /// A node's emergency message.
    Emcy {
        /// Sender.
        node: Node,
        /// The emergency.
        emcy: Emcy,
    },
}

impl Message {
    /// Which kind of frame this message travels in.
    pub fn kind(&self) -> MessageKind {
        match self {
            Message::Nmt { .. } => MessageKind::Nmt,
            Message::Sync { .. } => MessageKind::Sync,
            Message::Tpdo(_) => MessageKind::Tpdo,
            Message::Rpdo(_) => MessageKind::Rpdo,
            Message::Heartbeat { node, .. } => MessageKind::Heartbeat(*node),
            Message::Emcy { node, .. } => MessageKind::Emcy(*node),
        }
    }
}

/// The kinds of frame the protocol has; each has its own COB-ID ([`Codec::cob_id`](super::Codec::cob_id)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    /// NMT command (daemon to nodes).
    Nmt,
    /// SYNC (daemon to nodes).
    Sync,
    /// Probe sample (probe to daemon).
    Tpdo,
    /// Force command (daemon to amplifier).
    Rpdo,
    /// Heartbeat of a node.
    Heartbeat(Node),
    /// Emergency of a node.
    Emcy(Node),
}

impl fmt::Display for MessageKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MessageKind::Nmt => f.write_str("NMT"),
            MessageKind::Sync => f.write_str("SYNC"),
            MessageKind::Tpdo => f.write_str("TPDO"),
            MessageKind::Rpdo => f.write_str("RPDO"),
            MessageKind::Heartbeat(node) => write!(f, "{node} heartbeat"),
            MessageKind::Emcy(node) => write!(f, "{node} EMCY"),
        }
    }
}
