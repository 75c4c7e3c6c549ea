//! What the codec refuses: frames it cannot decode and messages it cannot encode, as values
//! that name the frame and the problem (formatted later, off the real-time loop).

use thiserror::Error;

use super::MessageKind;

/// A frame the decoder refused: its id and what is wrong with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("CAN frame {id:#05x}: {problem}")]
pub struct DecodeError {
    /// Identifier of the refused frame, as received.
    pub id: u32,
    /// What is wrong.
    pub problem: DecodeProblem,
}

/// What is wrong with a refused frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum DecodeProblem {
    /// The identifier does not fit its format (11 or 29 bits).
    #[error("identifier does not fit in {} bits", if *.extended { 29 } else { 11 })]
    IdOutOfRange {
        /// The frame claimed the extended format.
        extended: bool,
    },
    /// The protocol uses 11-bit identifiers only.
    #[error("extended (29-bit) identifier: this protocol uses 11-bit identifiers")]
    ExtendedId,
    /// The data length is impossible for the frame format.
    #[error("data length {len} is impossible for a {} frame", if *.fd { "CAN FD" } else { "classic CAN" })]
    ImpossibleLength {
        /// Claimed data length.
        len: u8,
        /// The frame claimed the FD format.
        fd: bool,
    },
    /// No message of the config uses this identifier.
    #[error("no message of the CAN config uses this identifier")]
    UnknownId,
    /// The message has a different data length in this config.
    #[error("{kind} with {len} data bytes, expected {expected}")]
    WrongLength {
        /// The message the id belongs to.
        kind: MessageKind,
        /// Received data length.
        len: u8,
        /// Data length of the configured layout.
        expected: u8,
    },
    /// A PDO arrived in the other frame format than the config's `fd`.
    #[error("{kind} as a {} frame, but the config says fd = {}", if *.fd { "CAN FD" } else { "classic" }, !*.fd)]
    WrongFormat {
        /// The message the id belongs to.
        kind: MessageKind,
        /// The frame was an FD frame.
        fd: bool,
    },
    /// Bits that must be zero are set.
    #[error("{kind} byte {byte_offset} has reserved bits set ({value:#04x})")]
    ReservedBits {
        /// The message the id belongs to.
        kind: MessageKind,
        /// Offset of the byte in the payload.
        byte_offset: u8,
        /// The byte's value.
        value: u8,
    },
    /// The heartbeat byte is no NMT state.
    #[error("heartbeat state {value:#04x} is not an NMT state (0x00, 0x04, 0x05, 0x7f)")]
    UnknownNmtState {
        /// The state byte.
        value: u8,
    },
    /// The NMT command specifier is unknown.
    #[error("NMT command specifier {value:#04x} is unknown (0x01, 0x02, 0x80, 0x81, 0x82)")]
    UnknownNmtCommand {
        /// The command byte.
        value: u8,
    },
    /// The NMT command addresses no valid node id.
    #[error("NMT command for node {value:#04x}, outside 0 (all) and 1..=127")]
    InvalidNodeId {
        /// The node id byte.
        value: u8,
    },
    /// The SYNC counter is outside 1..=overflow.
    #[error("SYNC counter {value} outside 1..={max}")]
    SyncCounterOutOfRange {
        /// The counter byte.
        value: u8,
        /// The configured overflow value.
        max: u8,
    },
}

/// A message the encoder refused to put on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum EncodeError {
    /// A value is NaN; there is no saturated value to send for it.
    #[error("{kind} {quantity} of axis {axis} is NaN")]
    NotANumber {
        /// Message being encoded.
        kind: MessageKind,
        /// "displacement" or "force".
        quantity: &'static str,
        /// Axis index (0 = x, 1 = y).
        axis: usize,
    },
    /// A counter is outside its sequence (the producer must wrap it, the codec won't).
    #[error("{kind} counter {counter} outside {first}..={last}")]
    CounterOutOfRange {
        /// Message being encoded.
        kind: MessageKind,
        /// The counter given.
        counter: u8,
        /// First value of the sequence.
        first: u8,
        /// Last value of the sequence.
        last: u8,
    },
    /// A SYNC counter was given, but the config has none (`sync_counter_overflow` = 0).
    #[error("SYNC counter given, but sync_counter_overflow = 0 configures SYNC without one")]
    UnexpectedSyncCounter,
    /// No SYNC counter was given, but the config has one.
    #[error("SYNC without a counter, but sync_counter_overflow configures one")]
    MissingSyncCounter,
    /// An NMT command addressed a node id above 127.
    #[error("NMT command for node {node_id:#04x}, outside 0 (all) and 1..=127")]
    InvalidNodeId {
        /// The node id given.
        node_id: u8,
    },
}
