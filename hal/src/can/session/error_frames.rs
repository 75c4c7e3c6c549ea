//! Error frames: which bus faults the daemon acts on, and which it only counts.

use super::CanSession;
use crate::RtError;
use crate::can::io::ErrorFrame;
use crate::can::{BusFault, CanFault};

/// The error classes the backend subscribes to: exactly the ones [`bus_fault`] acts on.
pub const ERROR_MASK: u32 = libc::CAN_ERR_TX_TIMEOUT | libc::CAN_ERR_CRTL | libc::CAN_ERR_BUSOFF;

/// Controller problems (error frame data\[1\]) that mean error passive.
const CTRL_PASSIVE: u8 = (libc::CAN_ERR_CRTL_RX_PASSIVE | libc::CAN_ERR_CRTL_TX_PASSIVE) as u8;

/// Controller problems that mean frames were lost.
const CTRL_OVERFLOW: u8 = (libc::CAN_ERR_CRTL_RX_OVERFLOW | libc::CAN_ERR_CRTL_TX_OVERFLOW) as u8;

/// Which bus fault an error frame reports, if any (warnings and recoveries are none).
pub fn bus_fault(frame: &ErrorFrame) -> Option<BusFault> {
    let class = frame.class;
    let ctrl = frame.data[1];
    if class & libc::CAN_ERR_BUSOFF != 0 {
        Some(BusFault::BusOff)
    } else if class & libc::CAN_ERR_CRTL != 0 && ctrl & CTRL_PASSIVE != 0 {
        Some(BusFault::ErrorPassive)
    } else if class & libc::CAN_ERR_CRTL != 0 && ctrl & CTRL_OVERFLOW != 0 {
        Some(BusFault::Overflow)
    } else if class & libc::CAN_ERR_TX_TIMEOUT != 0 {
        Some(BusFault::TxTimeout)
    } else {
        None
    }
}

impl CanSession {
    pub(super) fn handle_error_frame(&mut self, frame: &ErrorFrame) -> Result<(), RtError> {
        match bus_fault(frame) {
            Some(fault) => Err(RtError::from(CanFault::Bus(fault))),
            None => {
                self.stats.error_frames_ignored += 1;
                Ok(())
            }
        }
    }
}
