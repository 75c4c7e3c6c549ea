//! Frame handling: what each received frame means for the session.

use super::CanSession;
use crate::can::codec::{CounterError, CounterSequence, Message, MessageKind, ProbeSample};
use crate::can::io::Received;
use crate::can::{CanFault, MasterFrame};
use crate::{AxisReading, Reading, RtError};

impl CanSession {
    /// Handles one received frame at `now_ns`; returns the probe sample when it is the TPDO
    /// awaited.
    pub fn handle(
        &mut self,
        received: &Received,
        now_ns: u64,
    ) -> Result<Option<ProbeSample>, RtError> {
        match received {
            Received::Error(frame) => self.handle_error_frame(frame).map(|()| None),
            Received::Frame(frame) => {
                let message = self
                    .codec
                    .decode(frame)
                    .map_err(|e| RtError::from(CanFault::Decode { id: e.id }))?;
                self.handle_message(&message, now_ns)
            }
        }
    }

    pub(super) fn handle_message(
        &mut self,
        message: &Message,
        now_ns: u64,
    ) -> Result<Option<ProbeSample>, RtError> {
        match *message {
            Message::Tpdo(sample) if self.probe_timed => self.handle_probe_tpdo(sample, now_ns),
            Message::Tpdo(sample) => self.handle_tpdo(sample),
            Message::Heartbeat { node, state } => {
                self.handle_heartbeat(node, state, now_ns).map(|()| None)
            }
            Message::Emcy { node, emcy } => {
                if emcy.is_error_reset() {
                    self.stats.emcy_resets += 1;
                    return Ok(None);
                }
                // The fault's figures hold four of the five vendor bytes.
                let [m0, m1, m2, m3, _] = emcy.manufacturer;
                Err(RtError::from(CanFault::Emergency {
                    node_id: self.codec.node_id(node),
                    code: emcy.error_code,
                    register: emcy.error_register,
                    manufacturer: [m0, m1, m2, m3],
                }))
            }
            // The master's frames: the socket does not receive its own, so another master
            // sent this one.
            Message::Sync { .. } => self.foreign(MasterFrame::Sync, MessageKind::Sync),
            Message::Rpdo(_) => self.foreign(MasterFrame::Rpdo, MessageKind::Rpdo),
            Message::Nmt { .. } => self.foreign(MasterFrame::Nmt, MessageKind::Nmt),
        }
    }

    pub(super) fn foreign(
        &mut self,
        frame: MasterFrame,
        kind: MessageKind,
    ) -> Result<Option<ProbeSample>, RtError> {
        self.stats.foreign_master_frames += 1;
        Err(RtError::from(CanFault::ForeignMaster {
            frame,
            id: u16::try_from(self.codec.cob_id(kind)).unwrap_or(u16::MAX),
        }))
    }

    pub(super) fn handle_tpdo(
        &mut self,
        sample: ProbeSample,
    ) -> Result<Option<ProbeSample>, RtError> {
        if !self.running {
            // Activation sends no SYNC, so the probe is answering another master's.
            return self.foreign(MasterFrame::SyncAnswer, MessageKind::Tpdo);
        }
        if !self.awaiting_tpdo {
            self.stats.tpdos_outside_window += 1;
            return Err(RtError::from(CanFault::TpdoOutsideWindow {
                counter: sample.counter,
            }));
        }
        self.awaiting_tpdo = false;
        self.check_tpdo_counter(sample.counter)?;
        self.stats.tpdos_accepted += 1;
        Ok(Some(sample))
    }

    /// The TPDO's counter must follow the previous one, unless the session lost track (a
    /// timeout, a missed cycle, a start), when it is taken as is.
    pub(super) fn check_tpdo_counter(&mut self, counter: u8) -> Result<(), RtError> {
        if self.resync {
            self.tpdo_check.reset();
            self.resync = false;
        }
        self.tpdo_check.check(counter).map_err(counter_error)
    }
}

fn counter_error(e: CounterError) -> RtError {
    match e {
        CounterError::Stale { counter } => RtError::Counter {
            expected: u32::from(CounterSequence::PDO.successor(counter)),
            got: u32::from(counter),
        },
        CounterError::Skipped { expected, got, .. } => RtError::Counter {
            expected: u32::from(expected),
            got: u32::from(got),
        },
        CounterError::OutOfRange { counter, first, .. } => RtError::Counter {
            expected: u32::from(first),
            got: u32::from(counter),
        },
    }
}

/// The HAL reading a probe sample stands for: both values fresh, each flagged as a device
/// fault when the probe says it is out of range or has a sensor fault.
pub fn reading_from(sample: &ProbeSample) -> Reading {
    let axis = |i: usize| AxisReading {
        displacement_m: sample.displacement_m[i],
        fresh: true,
        device_fault: sample.status.range_error[i] || sample.status.sensor_fault,
    };
    Reading {
        axes: [axis(0), axis(1)],
        counter: u32::from(sample.counter),
        sensor_fault: sample.status.sensor_fault,
    }
}
