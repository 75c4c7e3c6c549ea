//! The CAN protocol layer, and the SocketCAN backend on top of it.
//!
//! Everything but [`io::SocketIo`] works on plain [`RawFrame`]s (id, flags, up to 64 data
//! bytes), so it is testable and fuzzable on a machine without a CAN stack. The SocketCAN
//! backend and the device emulator convert between their socket frames and [`RawFrame`]
//! and call the same [`Codec`], so both ends of the bus share one definition of the wire
//! format.
//!
//! | module | what it is |
//! | --- | --- |
//! | [`config`] | [`CanConfig`]: ids, node ids, bit rates, scaling, byte layout, timeouts; validation |
//! | [`codec`] | [`Codec`]: encode/decode of SYNC, PDOs, heartbeat, NMT, EMCY; [`CounterCheck`] |
//! | [`wire`] | worst-case frame lengths with bit stuffing, the bus time of one control cycle |
//! | [`bus_load`] | a config's cycle on the bus: its load at a loop rate, the timeouts that rate allows |
//! | [`session`] | [`CanSession`]: the daemon's protocol state machine (counters, heartbeats, EMCY, error frames), no sockets |
//! | [`io`] | [`CanIo`]: non-blocking frame I/O with a bounded wait; [`SocketIo`] on a SocketCAN raw socket |
//! | [`backend`] | [`SocketCanHal`]: the [`crate::Hal`] backend on top of the two |
//! | [`conformance`] | the conformance kit for a CAN device: the master's side, one check per phase, the report (the `can-conformance` command) |
//! | [`device`] | [`DeviceEmulator`]: the probe and amplifier nodes over the simulated plant (the `can-device` command) |
//! | [`emulated_bus`] | [`EmulatedBus`]: an in-memory bus to a [`DeviceEmulator`] with a simulated clock, for tests |
//!
//! The protocol itself (frame layouts byte by byte, scaling, ranges, bus-load figures)
//! is documented in `hal/src/can/PROTOCOL.md`, included below.
//!
#![doc = include_str!("PROTOCOL.md")]

pub mod backend;
pub mod bus_load;
pub mod codec;
pub mod config;
pub mod conformance;
pub mod device;
pub mod emulated_bus;
mod fault;
pub mod io;
pub mod session;
pub mod wire;

pub use backend::SocketCanHal;
pub use bus_load::{BusLoadError, CycleBudget, CycleMode, FrameBits};
pub use codec::{
    Codec, CounterCheck, CounterError, CounterProducer, CounterSequence, DecodeError,
    DecodeProblem, Emcy, EncodeError, Encoded, ForceCommand, Message, MessageKind, NmtCommand,
    NmtState, Node, ProbeSample, ProbeStatus,
};
pub use config::{AmplifierApply, CanConfig, ConfigError, ConfigErrors, RpdoLayout, TpdoLayout};
pub use device::{DelayStats, DeviceAction, DeviceEmulator, DeviceFaults, DeviceReport};
pub use emulated_bus::{BusTiming, EmulatedBus};
pub use fault::{BusFault, CanFault, MasterFrame};
pub use io::{CanIo, ErrorFrame, Received, SendError, SocketIo, SocketSetup};
pub use session::{CanSession, SessionStats};

/// Largest standard (11-bit) identifier.
pub const MAX_STANDARD_ID: u32 = 0x7FF;
/// Largest extended (29-bit) identifier.
pub const MAX_EXTENDED_ID: u32 = 0x1FFF_FFFF;
/// Largest data field of a classic CAN frame, in bytes.
pub const CLASSIC_MAX_LEN_BYTE: u8 = 8;
/// Largest data field of a CAN FD frame, in bytes.
pub const FD_MAX_LEN_BYTE: u8 = 64;

/// The data lengths a CAN FD frame can have (ISO 11898-1:2015, DLC 0..=15).
pub const FD_VALID_LEN_BYTE: [u8; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// Whether `len_byte` is a data length that a CAN FD frame can carry.
pub fn is_valid_fd_len(len_byte: u8) -> bool {
    FD_VALID_LEN_BYTE.contains(&len_byte)
}

/// The shortest CAN FD data length that holds `len_byte` bytes (64 for anything above).
///
/// A controller pads an FD payload up to the next DLC step, so this is what goes on the
/// wire and what the bus budget must count.
pub fn fd_padded_len(len_byte: u8) -> u8 {
    FD_VALID_LEN_BYTE
        .iter()
        .copied()
        .find(|&valid| valid >= len_byte)
        .unwrap_or(FD_MAX_LEN_BYTE)
}

/// One CAN frame as the codec sees it: no heap, no socket types.
///
/// `id` is the bare identifier (no EFF/RTR/ERR flag bits: the backend strips those),
/// `extended` tells a 29-bit from an 11-bit identifier, `fd` a CAN FD frame from a classic
/// one, and `len` how many bytes of `data` are valid. Any combination of values can be
/// handed to [`Codec::decode`]: it checks them all and never panics.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct RawFrame {
    /// Identifier, 11 bits (`extended == false`) or 29 bits.
    pub id: u32,
    /// A 29-bit identifier (CAN 2.0B / FD extended format).
    pub extended: bool,
    /// A CAN FD frame (FDF set); the codec always assumes bit-rate switching in the budget.
    pub fd: bool,
    /// Number of valid bytes in `data`.
    pub len: u8,
    /// Payload; bytes at `len..` are zero in frames the codec builds.
    pub data: [u8; 64],
}

impl RawFrame {
    /// A frame with identifier `id`, standard format, `len` zero bytes.
    pub const fn zeroed(id: u32, fd: bool, len: u8) -> Self {
        RawFrame {
            id,
            extended: false,
            fd,
            len,
            data: [0; 64],
        }
    }

    /// A standard-format frame carrying `payload`, or `None` when it exceeds 64 bytes.
    ///
    /// No length check against the frame format is made here (that is the decoder's
    /// job), so tests can build malformed frames.
    pub fn from_payload(id: u32, fd: bool, payload: &[u8]) -> Option<Self> {
        let len = u8::try_from(payload.len())
            .ok()
            .filter(|&l| l <= FD_MAX_LEN_BYTE)?;
        let mut frame = RawFrame::zeroed(id, fd, len);
        frame.data[..payload.len()].copy_from_slice(payload);
        Some(frame)
    }

    /// The valid bytes of the payload (at most 64, even when `len` claims more).
    pub fn payload(&self) -> &[u8] {
        let len = usize::from(self.len).min(self.data.len());
        &self.data[..len]
    }
}

impl Default for RawFrame {
    fn default() -> Self {
        RawFrame::zeroed(0, false, 0)
    }
}

impl core::fmt::Debug for RawFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("RawFrame")
            .field("id", &format_args!("{:#05x}", self.id))
            .field("extended", &self.extended)
            .field("fd", &self.fd)
            .field("len", &self.len)
            .field("payload", &format_args!("{:02x?}", self.payload()))
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fd_padding_rounds_up_to_the_next_dlc_step() {
        assert_eq!(fd_padded_len(0), 0);
        assert_eq!(fd_padded_len(8), 8);
        assert_eq!(fd_padded_len(9), 12);
        assert_eq!(fd_padded_len(13), 16);
        assert_eq!(fd_padded_len(33), 48);
        assert_eq!(fd_padded_len(64), 64);
        assert_eq!(fd_padded_len(200), 64);
    }

    #[test]
    fn payload_is_clamped_to_the_buffer() {
        let mut frame = RawFrame::zeroed(0x123, true, 64);
        assert_eq!(frame.payload().len(), 64);
        frame.len = 255;
        assert_eq!(frame.payload().len(), 64);
    }

    #[test]
    fn from_payload_refuses_more_than_64_bytes() {
        assert!(RawFrame::from_payload(1, true, &[0; 65]).is_none());
        let frame = RawFrame::from_payload(1, false, &[1, 2, 3]).expect("3 bytes fit");
        assert_eq!(frame.payload(), &[1, 2, 3]);
    }
}
