//! The frame codec: [`Codec`] turns protocol messages into [`RawFrame`]s and back.
//!
//! Both ends of the bus use it: the daemon encodes SYNC, RPDO and NMT and decodes TPDO,
//! heartbeat and EMCY; the device emulator does the opposite. Encoding and decoding run
//! in the real-time loop, so they never allocate (no `Vec`, `String` or `format!`) and
//! never panic: every problem is a value ([`EncodeError`], [`DecodeError`]) that names
//! the frame and what is wrong, and formatting that value happens later, off the loop.

mod counters;
mod emcy;
mod errors;
mod layout;
mod messages;

pub use counters::{CounterCheck, CounterError, CounterProducer, CounterSequence};
pub use emcy::{Emcy, emcy_code_meaning};
pub use errors::{DecodeError, DecodeProblem, EncodeError};
pub use messages::{
    ForceCommand, Message, MessageKind, NmtCommand, NmtState, Node, ProbeSample, ProbeStatus,
};

use layout::{
    CONTROL_ENABLE, CONTROL_RESERVED, COUNTER_MASK, EMCY_LEN_BYTE, HEARTBEAT_LEN_BYTE,
    NMT_LEN_BYTE, PdoGeometry, STATUS_RESERVED, max_count,
};

use super::config::{CanConfig, ConfigErrors};
use super::{CLASSIC_MAX_LEN_BYTE, MAX_EXTENDED_ID, MAX_STANDARD_ID, RawFrame, is_valid_fd_len};

/// An encoded PDO and whether an axis value was clipped to the layout's full scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Encoded {
    /// The frame to send.
    pub frame: RawFrame,
    /// Per axis: the value exceeded the full scale and was sent as the nearest extreme.
    pub saturated: [bool; 2],
}

impl Encoded {
    /// Whether some axis was clipped.
    pub fn is_saturated(&self) -> bool {
        self.saturated[0] || self.saturated[1]
    }
}

/// The encoder and decoder of one validated [`CanConfig`].
///
/// Built once before the loop ([`Codec::new`] validates and resolves the config); then
/// every call is allocation-free and cheap to copy into the real-time thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Codec {
    fd: bool,
    nmt_id: u32,
    sync_id: u32,
    sync_counter: Option<CounterSequence>,
    tpdo_id: u32,
    rpdo_id: u32,
    emcy_base: u32,
    heartbeat_base: u32,
    probe_node_id: u8,
    amplifier_node_id: u8,
    tpdo: PdoGeometry,
    rpdo: PdoGeometry,
}

impl Codec {
    /// Validates `config` and resolves ids and layouts for the frame format it selects.
    pub fn new(config: &CanConfig) -> Result<Self, ConfigErrors> {
        config.validate()?;
        Ok(Codec {
            fd: config.fd,
            nmt_id: u32::from(config.nmt_cob_id),
            sync_id: u32::from(config.sync_cob_id),
            sync_counter: CounterSequence::sync(config.sync_counter_overflow),
            tpdo_id: config.effective_tpdo_cob_id(),
            rpdo_id: config.effective_rpdo_cob_id(),
            emcy_base: u32::from(config.emcy_cob_id_base),
            heartbeat_base: u32::from(config.heartbeat_cob_id_base),
            probe_node_id: config.probe_node_id,
            amplifier_node_id: config.amplifier_node_id,
            tpdo: PdoGeometry::tpdo(config.tpdo_layout()),
            rpdo: PdoGeometry::rpdo(config.rpdo_layout()),
        })
    }

    /// Whether the codec builds CAN FD frames.
    pub fn is_fd(&self) -> bool {
        self.fd
    }

    /// The SYNC counter sequence, if SYNC carries one.
    pub fn sync_counter(&self) -> Option<CounterSequence> {
        self.sync_counter
    }

    /// Node id of a node.
    pub fn node_id(&self, node: Node) -> u8 {
        match node {
            Node::Probe => self.probe_node_id,
            Node::Amplifier => self.amplifier_node_id,
        }
    }

    /// COB-ID of a kind of frame (e.g. for the socket's receive filters).
    pub fn cob_id(&self, kind: MessageKind) -> u32 {
        match kind {
            MessageKind::Nmt => self.nmt_id,
            MessageKind::Sync => self.sync_id,
            MessageKind::Tpdo => self.tpdo_id,
            MessageKind::Rpdo => self.rpdo_id,
            MessageKind::Heartbeat(node) => self.heartbeat_base + u32::from(self.node_id(node)),
            MessageKind::Emcy(node) => self.emcy_base + u32::from(self.node_id(node)),
        }
    }

    /// Data length of the TPDO in bytes.
    pub fn tpdo_len_byte(&self) -> u8 {
        self.tpdo.len
    }

    /// Data length of the RPDO in bytes.
    pub fn rpdo_len_byte(&self) -> u8 {
        self.rpdo.len
    }

    /// Largest displacement magnitude the TPDO carries unclipped, metres.
    pub fn tpdo_full_scale_m(&self) -> f64 {
        max_count(self.tpdo.value_width) as f64 * self.tpdo.lsb
    }

    /// Largest force magnitude the RPDO carries unclipped, newtons.
    pub fn rpdo_full_scale_n(&self) -> f64 {
        max_count(self.rpdo.value_width) as f64 * self.rpdo.lsb
    }

    fn frame(&self, kind: MessageKind, len: u8) -> RawFrame {
        RawFrame::zeroed(self.cob_id(kind), self.fd, len)
    }

    /// SYNC; `counter` must be `Some(1..=overflow)` exactly when the config has a
    /// SYNC counter (use a [`CounterProducer`] on [`Codec::sync_counter`]).
    pub fn encode_sync(&self, counter: Option<u8>) -> Result<RawFrame, EncodeError> {
        match (self.sync_counter, counter) {
            (None, None) => Ok(self.frame(MessageKind::Sync, 0)),
            (None, Some(_)) => Err(EncodeError::UnexpectedSyncCounter),
            (Some(_), None) => Err(EncodeError::MissingSyncCounter),
            (Some(sequence), Some(value)) => {
                check_counter(MessageKind::Sync, sequence, value)?;
                let mut frame = self.frame(MessageKind::Sync, 1);
                frame.data[0] = value;
                Ok(frame)
            }
        }
    }

    /// NMT command to `target_node_id` (0 = all nodes, else 1..=127).
    pub fn encode_nmt(
        &self,
        command: NmtCommand,
        target_node_id: u8,
    ) -> Result<RawFrame, EncodeError> {
        if target_node_id > 127 {
            return Err(EncodeError::InvalidNodeId {
                node_id: target_node_id,
            });
        }
        let mut frame = self.frame(MessageKind::Nmt, NMT_LEN_BYTE);
        frame.data[0] = command.code();
        frame.data[1] = target_node_id;
        Ok(frame)
    }

    /// A node's heartbeat (the emulator's side).
    pub fn encode_heartbeat(&self, node: Node, state: NmtState) -> RawFrame {
        let mut frame = self.frame(MessageKind::Heartbeat(node), HEARTBEAT_LEN_BYTE);
        frame.data[0] = state.code();
        frame
    }

    /// A node's EMCY (the emulator's side).
    pub fn encode_emcy(&self, node: Node, emcy: &Emcy) -> RawFrame {
        let mut frame = self.frame(MessageKind::Emcy(node), EMCY_LEN_BYTE);
        frame.data[..2].copy_from_slice(&emcy.error_code.to_le_bytes());
        frame.data[2] = emcy.error_register;
        frame.data[3..8].copy_from_slice(&emcy.manufacturer);
        frame
    }

    /// The probe's TPDO (the emulator's side). A displacement beyond full scale is sent
    /// as the nearest extreme with its range-error bit set, so the receiver never takes
    /// a clipped value for a measurement; NaN is refused.
    pub fn encode_tpdo(&self, sample: &ProbeSample) -> Result<Encoded, EncodeError> {
        let kind = MessageKind::Tpdo;
        check_counter(kind, CounterSequence::PDO, sample.counter)?;
        check_not_nan(kind, "displacement", sample.displacement_m)?;
        let mut frame = self.frame(kind, self.tpdo.len);
        let saturated = self
            .tpdo
            .write_values(&mut frame.data, sample.displacement_m);
        let mut status = sample.status;
        status.range_error[0] |= saturated[0];
        status.range_error[1] |= saturated[1];
        set_byte(
            &mut frame,
            self.tpdo.flags_offset,
            sample.counter | status.to_bits(),
        );
        Ok(Encoded { frame, saturated })
    }

    /// The amplifier's RPDO (the daemon's side). A force beyond full scale is sent as the
    /// nearest extreme and reported in [`Encoded::saturated`]; NaN is refused.
    pub fn encode_rpdo(&self, command: &ForceCommand) -> Result<Encoded, EncodeError> {
        let kind = MessageKind::Rpdo;
        check_counter(kind, CounterSequence::PDO, command.counter)?;
        check_not_nan(kind, "force", command.force_n)?;
        let mut frame = self.frame(kind, self.rpdo.len);
        let saturated = self.rpdo.write_values(&mut frame.data, command.force_n);
        let enable = if command.enable { CONTROL_ENABLE } else { 0 };
        set_byte(&mut frame, self.rpdo.flags_offset, command.counter | enable);
        Ok(Encoded { frame, saturated })
    }

    /// Decodes any frame; a frame that is not a valid message of this config gives a
    /// [`DecodeError`] with its id and the problem. Never panics, never allocates.
    pub fn decode(&self, frame: &RawFrame) -> Result<Message, DecodeError> {
        let error = |problem| DecodeError {
            id: frame.id,
            problem,
        };
        check_frame(frame).map_err(error)?;
        let kind = self
            .classify(frame.id)
            .ok_or(error(DecodeProblem::UnknownId))?;
        self.decode_kind(kind, frame).map_err(error)
    }

    /// Which message an identifier belongs to.
    fn classify(&self, id: u32) -> Option<MessageKind> {
        [
            MessageKind::Nmt,
            MessageKind::Sync,
            MessageKind::Tpdo,
            MessageKind::Rpdo,
            MessageKind::Heartbeat(Node::Probe),
            MessageKind::Heartbeat(Node::Amplifier),
            MessageKind::Emcy(Node::Probe),
            MessageKind::Emcy(Node::Amplifier),
        ]
        .into_iter()
        .find(|&kind| self.cob_id(kind) == id)
    }

    fn decode_kind(&self, kind: MessageKind, frame: &RawFrame) -> Result<Message, DecodeProblem> {
        let payload = frame.payload();
        match kind {
            MessageKind::Nmt => decode_nmt(payload),
            MessageKind::Sync => self.decode_sync(payload),
            MessageKind::Tpdo => self.decode_tpdo(frame),
            MessageKind::Rpdo => self.decode_rpdo(frame),
            MessageKind::Heartbeat(node) => decode_heartbeat(node, payload),
            MessageKind::Emcy(node) => decode_emcy(node, payload),
        }
    }

    fn decode_sync(&self, payload: &[u8]) -> Result<Message, DecodeProblem> {
        let expected = u8::from(self.sync_counter.is_some());
        check_len(MessageKind::Sync, payload, expected)?;
        let Some(sequence) = self.sync_counter else {
            return Ok(Message::Sync { counter: None });
        };
        let value = payload[0];
        if !sequence.contains(value) {
            return Err(DecodeProblem::SyncCounterOutOfRange {
                value,
                max: sequence.last(),
            });
        }
        Ok(Message::Sync {
            counter: Some(value),
        })
    }

    /// Checks format and length of a PDO and returns its payload and flags byte.
    fn pdo_payload<'f>(
        &self,
        kind: MessageKind,
        geometry: &PdoGeometry,
        frame: &'f RawFrame,
        reserved: u8,
    ) -> Result<(&'f [u8], u8), DecodeProblem> {
        if frame.fd != self.fd {
            return Err(DecodeProblem::WrongFormat { kind, fd: frame.fd });
        }
        let payload = frame.payload();
        check_len(kind, payload, geometry.len)?;
        let flags = geometry.flags(payload);
        if flags & reserved != 0 {
            return Err(DecodeProblem::ReservedBits {
                kind,
                byte_offset: geometry.flags_offset as u8,
                value: flags,
            });
        }
        Ok((payload, flags))
    }

    fn decode_tpdo(&self, frame: &RawFrame) -> Result<Message, DecodeProblem> {
        let (payload, flags) =
            self.pdo_payload(MessageKind::Tpdo, &self.tpdo, frame, STATUS_RESERVED)?;
        Ok(Message::Tpdo(ProbeSample {
            displacement_m: self.tpdo.read_values(payload),
            status: ProbeStatus::from_bits(flags),
            counter: flags & COUNTER_MASK,
        }))
    }

    fn decode_rpdo(&self, frame: &RawFrame) -> Result<Message, DecodeProblem> {
        let (payload, flags) =
            self.pdo_payload(MessageKind::Rpdo, &self.rpdo, frame, CONTROL_RESERVED)?;
        Ok(Message::Rpdo(ForceCommand {
            force_n: self.rpdo.read_values(payload),
            enable: flags & CONTROL_ENABLE != 0,
            counter: flags & COUNTER_MASK,
        }))
    }
}

/// Sets one payload byte; offsets come from a validated layout, so it is always there.
fn set_byte(frame: &mut RawFrame, offset: usize, value: u8) {
    if let Some(byte) = frame.data.get_mut(offset) {
        *byte = value;
    }
}

fn check_counter(
    kind: MessageKind,
    sequence: CounterSequence,
    counter: u8,
) -> Result<(), EncodeError> {
    if sequence.contains(counter) {
        Ok(())
    } else {
        Err(EncodeError::CounterOutOfRange {
            kind,
            counter,
            first: sequence.first(),
            last: sequence.last(),
        })
    }
}

fn check_not_nan(
    kind: MessageKind,
    quantity: &'static str,
    values: [f64; 2],
) -> Result<(), EncodeError> {
    match values.iter().position(|v| v.is_nan()) {
        Some(axis) => Err(EncodeError::NotANumber {
            kind,
            quantity,
            axis,
        }),
        None => Ok(()),
    }
}

/// Checks what any frame must satisfy: id width, 11-bit format, length for the format.
fn check_frame(frame: &RawFrame) -> Result<(), DecodeProblem> {
    let max_id = if frame.extended {
        MAX_EXTENDED_ID
    } else {
        MAX_STANDARD_ID
    };
    if frame.id > max_id {
        return Err(DecodeProblem::IdOutOfRange {
            extended: frame.extended,
        });
    }
    if frame.extended {
        return Err(DecodeProblem::ExtendedId);
    }
    let possible = if frame.fd {
        is_valid_fd_len(frame.len)
    } else {
        frame.len <= CLASSIC_MAX_LEN_BYTE
    };
    if possible {
        Ok(())
    } else {
        Err(DecodeProblem::ImpossibleLength {
            len: frame.len,
            fd: frame.fd,
        })
    }
}

fn check_len(kind: MessageKind, payload: &[u8], expected: u8) -> Result<(), DecodeProblem> {
    if payload.len() == usize::from(expected) {
        Ok(())
    } else {
        Err(DecodeProblem::WrongLength {
            kind,
            len: payload.len() as u8,
            expected,
        })
    }
}

fn decode_nmt(payload: &[u8]) -> Result<Message, DecodeProblem> {
    check_len(MessageKind::Nmt, payload, NMT_LEN_BYTE)?;
    let command = NmtCommand::from_code(payload[0])
        .ok_or(DecodeProblem::UnknownNmtCommand { value: payload[0] })?;
    let target_node_id = payload[1];
    if target_node_id > 127 {
        return Err(DecodeProblem::InvalidNodeId {
            value: target_node_id,
        });
    }
    Ok(Message::Nmt {
        command,
        target_node_id,
    })
}

fn decode_heartbeat(node: Node, payload: &[u8]) -> Result<Message, DecodeProblem> {
    check_len(MessageKind::Heartbeat(node), payload, HEARTBEAT_LEN_BYTE)?;
    let state = NmtState::from_code(payload[0])
        .ok_or(DecodeProblem::UnknownNmtState { value: payload[0] })?;
    Ok(Message::Heartbeat { node, state })
}

fn decode_emcy(node: Node, payload: &[u8]) -> Result<Message, DecodeProblem> {
    check_len(MessageKind::Emcy(node), payload, EMCY_LEN_BYTE)?;
    let mut manufacturer = [0_u8; 5];
    manufacturer.copy_from_slice(&payload[3..8]);
    Ok(Message::Emcy {
        node,
        emcy: Emcy {
            error_code: u16::from_le_bytes([payload[0], payload[1]]),
            error_register: payload[2],
            manufacturer,
        },
    })
}
