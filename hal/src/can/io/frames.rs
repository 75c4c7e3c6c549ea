//! [`RawFrame`] to the kernel's `can_frame` / `canfd_frame` and back: identifier flags, data
//! lengths, error and remote frames.

use socketcan::frame::{can_frame_default, canfd_frame_default};
use socketcan::{CanFdFrame, CanFrame, CanRawFrame};

use super::{ErrorFrame, Received};
use crate::can::RawFrame;

/// Bit 31 of a SocketCAN id word: 29-bit identifier.
pub(super) const CAN_EFF_FLAG: u32 = libc::CAN_EFF_FLAG;

/// Bit 30: remote transmission request.
pub(super) const CAN_RTR_FLAG: u32 = libc::CAN_RTR_FLAG;

/// Bit 29: error frame (the rest of the id word is the error class).
pub(super) const CAN_ERR_FLAG: u32 = libc::CAN_ERR_FLAG;

/// The error class bits of an error frame's id word.
const CAN_ERR_MASK: u32 = libc::CAN_ERR_MASK;

/// canfd_frame.flags: bit-rate switch for the data phase.
const CANFD_BRS: u8 = libc::CANFD_BRS as u8;

/// canfd_frame.flags: this is an FD frame (set by the kernel on receive).
const CANFD_FDF: u8 = libc::CANFD_FDF as u8;

/// The error frame `frame` as a classic `can_frame` (the class in the id, the details in
/// the data), for a device that simulates a bus fault.
pub(super) fn error_frame(frame: &ErrorFrame) -> CanFrame {
    let mut raw = can_frame_default();
    raw.can_id = CAN_ERR_FLAG | (frame.class & CAN_ERR_MASK);
    raw.can_dlc = 8;
    raw.data = frame.data;
    CanFrame::from(raw)
}

/// A classic `can_frame` carrying `frame` (at most 8 bytes; the codec never builds more).
pub(super) fn classic_frame(frame: &RawFrame) -> CanFrame {
    let mut raw = can_frame_default();
    raw.can_id = id_word(frame);
    let len = usize::from(frame.len.min(8));
    raw.can_dlc = len as u8;
    raw.data[..len].copy_from_slice(&frame.data[..len]);
    CanFrame::from(raw)
}

/// A `canfd_frame` with bit-rate switch carrying `frame`.
pub(super) fn fd_frame(frame: &RawFrame) -> CanFdFrame {
    let mut raw = canfd_frame_default();
    raw.can_id = id_word(frame);
    let len = usize::from(frame.len.min(64));
    raw.len = len as u8;
    raw.flags = CANFD_BRS | CANFD_FDF;
    raw.data[..len].copy_from_slice(&frame.data[..len]);
    CanFdFrame::from(raw)
}

fn id_word(frame: &RawFrame) -> u32 {
    if frame.extended {
        (frame.id & libc::CAN_EFF_MASK) | CAN_EFF_FLAG
    } else {
        frame.id & libc::CAN_SFF_MASK
    }
}

/// What a raw socket frame is: data, error, or (None) a remote frame.
pub(super) fn from_raw(raw: &CanRawFrame) -> Option<Received> {
    let (id_word, fd, len, data): (u32, bool, u8, &[u8]) = match raw {
        CanRawFrame::Classic(f) => (f.can_id, false, f.can_dlc.min(8), &f.data[..]),
        CanRawFrame::Fd(f) => (f.can_id, true, f.len.min(64), &f.data[..]),
    };
    if id_word & CAN_ERR_FLAG != 0 {
        let mut details = [0_u8; 8];
        details.copy_from_slice(&data[..8]);
        return Some(Received::Error(ErrorFrame {
            class: id_word & CAN_ERR_MASK,
            data: details,
        }));
    }
    if id_word & CAN_RTR_FLAG != 0 {
        return None;
    }
    let extended = id_word & CAN_EFF_FLAG != 0;
    let mut frame = RawFrame::zeroed(
        if extended {
            id_word & libc::CAN_EFF_MASK
        } else {
            id_word & libc::CAN_SFF_MASK
        },
        fd,
        len,
    );
    frame.extended = extended;
    frame.data[..usize::from(len)].copy_from_slice(&data[..usize::from(len)]);
    Some(Received::Frame(frame))
}
