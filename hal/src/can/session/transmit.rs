//! The master's frames: SYNC, RPDO and NMT, each with its counter stepped once it is sent.

use super::CanSession;
use crate::can::RawFrame;
use crate::can::codec::{ForceCommand, MessageKind, NmtCommand, Node};
use crate::{AXES, Command, RtError};

impl CanSession {
    /// The NMT command frame `command` for `node`.
    pub fn nmt_frame(&self, command: NmtCommand, node: Node) -> RawFrame {
        // Node ids come from a validated config (1..=127), which the encoder accepts.
        self.codec
            .encode_nmt(command, self.codec.node_id(node))
            .unwrap_or_else(|_| RawFrame::zeroed(self.codec.cob_id(MessageKind::Nmt), false, 0))
    }

    /// An NMT command went out (counted).
    pub fn nmt_sent(&mut self) {
        self.stats.nmt_sent += 1;
    }

    /// The next SYNC frame; call [`CanSession::sync_sent`] once it is on the bus.
    pub fn sync_frame(&self) -> RawFrame {
        let counter = self.sync_counter.map(|mut producer| producer.next_value());
        // The counter comes from the codec's own sequence, so encoding cannot fail.
        self.codec
            .encode_sync(counter)
            .unwrap_or_else(|_| RawFrame::zeroed(self.codec.cob_id(MessageKind::Sync), false, 0))
    }

    /// The SYNC went out: step its counter, await the TPDO.
    pub fn sync_sent(&mut self) {
        if let Some(producer) = self.sync_counter.as_mut() {
            producer.next_value();
        }
        self.awaiting_tpdo = true;
        self.stats.syncs_sent += 1;
    }

    /// The awaited TPDO did not come: stop awaiting it, and take the next one's counter as
    /// is (the one of the missing sample is unknown).
    pub fn tpdo_timed_out(&mut self) {
        self.awaiting_tpdo = false;
        self.resync = true;
    }

    /// The RPDO for `command` (zero force when the command is disabled); call
    /// [`CanSession::rpdo_sent`] once it is on the bus. A NaN force is
    /// [`RtError::InvalidCommand`].
    pub fn rpdo_frame(&self, command: &Command) -> Result<RawFrame, RtError> {
        let force_n = if command.enable {
            command.force_n
        } else {
            [0.0; AXES]
        };
        if let Some(axis) = force_n.iter().position(|f| f.is_nan()) {
            return Err(RtError::InvalidCommand { axis: axis as u8 });
        }
        let mut producer = self.rpdo_counter;
        let counter = producer.next_value();
        let command = ForceCommand {
            force_n,
            enable: command.enable,
            counter,
        };
        // NaN is excluded above and the counter is in its sequence: encoding cannot fail.
        self.codec
            .encode_rpdo(&command)
            .map(|encoded| encoded.frame)
            .map_err(|_| RtError::InvalidCommand { axis: 0 })
    }

    /// The RPDO went out: step its counter.
    pub fn rpdo_sent(&mut self) {
        self.rpdo_counter.next_value();
        self.stats.rpdos_sent += 1;
    }
}
