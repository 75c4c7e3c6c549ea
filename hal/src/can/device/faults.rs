//! The faults the emulator shows on request ([`DeviceFaults`]), each from a given SYNC on.

use serde::Serialize;

use super::{DeviceAction, DeviceEmulator};
use crate::can::codec::{Emcy, NmtCommand, Node, ProbeSample};
use crate::can::io::ErrorFrame;

/// The EMCY the amplifier sends for [`DeviceFaults::emcy_after`]: 0x2310, continuous output
/// over-current (CiA 301 class "current, device output side"), error register: generic +
/// current.
pub const AMPLIFIER_EMCY: Emcy = Emcy {
    error_code: 0x2310,
    error_register: 0x03,
    manufacturer: [0; 5],
};

/// How far the spoofed TPDO of [`DeviceFaults::spoof_tpdo_after`] moves the radial reading, m.
pub const SPOOF_OFFSET_M: f64 = 20e-6;

/// The EMCY sent when an error frame cannot be sent for a simulated bus off: 0x8100,
/// communication error (generic).
pub const BUS_OFF_FALLBACK_EMCY: Emcy = Emcy {
    error_code: 0x8100,
    error_register: 0x11,
    manufacturer: [0; 5],
};

/// The error frame of a controller going bus off (`CAN_ERR_BUSOFF`, with the controller
/// problem "tx passive" and error counters at the bus-off threshold, as a driver reports it).
pub const BUS_OFF_ERROR_FRAME: ErrorFrame = ErrorFrame {
    class: libc::CAN_ERR_BUSOFF | libc::CAN_ERR_CRTL | libc::CAN_ERR_CNT,
    data: [0, libc::CAN_ERR_CRTL_TX_PASSIVE as u8, 0, 0, 0, 0, 255, 0],
};

/// Faults to show, each from the SYNC after the N-th one answered (`None`: never).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct DeviceFaults {
    /// Both nodes stop sending anything (TPDO, heartbeat) and stop answering.
    pub silent_after: Option<u64>,
    /// The probe repeats the counter of its last TPDO (fresh values, stale counter).
    pub stale_counter_after: Option<u64>,
    /// Bus off: an error frame with the bus-off class, then silent.
    pub bus_off_after: Option<u64>,
    /// The amplifier sends [`AMPLIFIER_EMCY`] once and carries on.
    pub emcy_after: Option<u64>,
    /// The amplifier's heartbeat stops; PDOs go on.
    pub heartbeat_loss_after: Option<u64>,
    /// The daemon's transmit queue is blocked ([`DeviceAction::BlockTransmitQueue`]) after
    /// this SYNC's TPDO went out; the nodes carry on.
    pub block_transmit_after: Option<u64>,
    /// The probe sets its sensor-fault bit (both values invalid) in every TPDO.
    pub sensor_fault_after: Option<u64>,
    /// A third node sends one spoofed TPDO (the next counter, the radial reading
    /// [`SPOOF_OFFSET_M`] off) just before the probe's real answer.
    pub spoof_tpdo_after: Option<u64>,
    /// A third node sends a SYNC of its own after every SYNC answered: a second SYNC source.
    pub foreign_sync_after: Option<u64>,
    /// A third node sends NMT reset node to the amplifier, once; the amplifier reboots.
    pub nmt_reset_amplifier_after: Option<u64>,
    /// Probe-timed cycle: after sample N the probe's clock stops (no more TPDOs; the
    /// heartbeats go on).
    pub probe_clock_stop_after: Option<u64>,
    /// Probe-timed cycle: sample N's TPDO goes out twice.
    pub duplicate_tpdo_after: Option<u64>,
    /// Probe-timed cycle: the sample after N comes half a period early.
    pub early_tpdo_after: Option<u64>,
}

impl DeviceEmulator {
    /// The error frame of [`DeviceAction::SendError`] could not be sent (the interface does
    /// not take error frames from user space): signal the bus off with an EMCY instead.
    pub fn error_frame_refused(&mut self, out: &mut Vec<DeviceAction>) {
        let frame = self
            .codec
            .encode_emcy(Node::Amplifier, &BUS_OFF_FALLBACK_EMCY);
        out.push(DeviceAction::Send(frame));
        self.report.bus_off_signalled_by = Some("EMCY (error frame refused)");
    }

    /// Starts the faults due at SYNC `k`; true when the nodes went silent.
    pub(super) fn inject_faults(&mut self, k: u64, out: &mut Vec<DeviceAction>) -> bool {
        let due = |after: Option<u64>| after == Some(k);
        let f = self.faults;
        if due(f.stale_counter_after) {
            self.stale_counter = self.last_tpdo_counter.or(Some(0));
            self.mark("stale TPDO counter", k);
        }
        if due(f.heartbeat_loss_after) {
            self.amplifier_heartbeat_stopped = true;
            self.mark("amplifier heartbeat stopped", k);
        }
        if due(f.emcy_after) {
            self.emcy(&AMPLIFIER_EMCY, out);
            self.mark("amplifier EMCY 0x2310", k);
        }
        if due(f.sensor_fault_after) {
            self.sensor_fault = true;
            self.mark("probe sensor fault", k);
        }
        if due(f.bus_off_after) {
            out.push(DeviceAction::SendError(BUS_OFF_ERROR_FRAME));
            self.report.bus_off_signalled_by = Some("error frame");
            self.mark("bus off", k);
            self.silent = true;
        }
        if due(f.silent_after) {
            self.mark("silent", k);
            self.silent = true;
        }
        if due(f.probe_clock_stop_after) {
            self.mark("probe clock stopped", k);
            self.probe_clock_stopped = true;
            self.next_sample_ns = None;
            return true;
        }
        self.silent
    }

    /// A third node's forgery of sample `k`, first on the wire: the right counter, a wrong
    /// value.
    pub(super) fn send_spoofed_tpdo(
        &mut self,
        sample: &ProbeSample,
        k: u64,
        out: &mut Vec<DeviceAction>,
    ) {
        if self.faults.spoof_tpdo_after != Some(k) {
            return;
        }
        let mut spoof = *sample;
        spoof.displacement_m[0] += SPOOF_OFFSET_M;
        if let Ok(encoded) = self.codec.encode_tpdo(&spoof) {
            out.push(DeviceAction::Send(encoded.frame));
        }
        self.mark("spoofed TPDO before the real one", k);
    }

    /// The faults that follow sample `k`'s TPDO: the daemon's transmit queue blocked, and the
    /// third nodes' SYNC and NMT reset.
    pub(super) fn faults_after_tpdo(&mut self, k: u64, out: &mut Vec<DeviceAction>) {
        if self.faults.block_transmit_after == Some(k) {
            out.push(DeviceAction::BlockTransmitQueue);
            self.mark("daemon's transmit queue blocked", k);
        }
        if self.faults.foreign_sync_after.is_some_and(|n| k >= n) {
            // A second SYNC producer (this node's own probe does not hear it).
            if let Ok(sync) = self.codec.encode_sync(None) {
                out.push(DeviceAction::Send(sync));
            }
            if self.faults.foreign_sync_after == Some(k) {
                self.mark("foreign SYNC source", k);
            }
        }
        if self.faults.nmt_reset_amplifier_after == Some(k) {
            // A third party resets the amplifier: the frame goes on the bus, and the
            // amplifier (on that bus) hears it.
            let amplifier = self.codec.node_id(Node::Amplifier);
            if let Ok(nmt) = self.codec.encode_nmt(NmtCommand::ResetNode, amplifier) {
                out.push(DeviceAction::Send(nmt));
            }
            self.on_nmt(NmtCommand::ResetNode, amplifier, out);
            self.mark("third-party NMT reset of the amplifier", k);
        }
    }

    pub(super) fn mark(&mut self, what: &'static str, k: u64) {
        self.report.fault = Some((what, k));
    }
}
