//! Network management of both nodes: boot-up, the NMT commands, heartbeats.

use super::{DeviceAction, DeviceEmulator};
use crate::can::codec::{CounterProducer, CounterSequence, NmtCommand, NmtState, Node};

impl DeviceEmulator {
    /// Power on at `now_ns`: both nodes send their boot-up message and go pre-operational.
    pub fn boot(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        for node in [Node::Probe, Node::Amplifier] {
            self.set_state(node, NmtState::BootUp, out);
            self.states[node as usize] = NmtState::PreOperational;
        }
        self.next_heartbeat_ns = now_ns + self.heartbeat_period_ns;
    }

    pub(super) fn heartbeat(&mut self, node: Node, out: &mut Vec<DeviceAction>) {
        if self.silent || (node == Node::Amplifier && self.amplifier_heartbeat_stopped) {
            return;
        }
        let state = self.states[node as usize];
        out.push(DeviceAction::Send(self.codec.encode_heartbeat(node, state)));
    }

    /// Sets a node's state and announces it with a heartbeat at once. The amplifier drops its
    /// command whenever it leaves operational.
    pub(super) fn set_state(&mut self, node: Node, state: NmtState, out: &mut Vec<DeviceAction>) {
        let was = self.states[node as usize];
        self.states[node as usize] = state;
        if node == Node::Amplifier && was == NmtState::Operational && state != was {
            self.last_rpdo_ns = None;
            self.drop_command();
        }
        self.heartbeat(node, out);
    }

    pub(super) fn on_nmt(&mut self, command: NmtCommand, target: u8, out: &mut Vec<DeviceAction>) {
        self.report.nmt_commands += 1;
        for node in [Node::Probe, Node::Amplifier] {
            if target != 0 && target != self.codec.node_id(node) {
                continue;
            }
            match command {
                NmtCommand::Start => {
                    // A (new) master's session starts: counters from the start.
                    match node {
                        Node::Probe => {
                            self.tpdo_counter = CounterProducer::new(CounterSequence::PDO)
                        }
                        Node::Amplifier => {
                            self.rpdo_check.reset();
                        }
                    }
                    self.set_state(node, NmtState::Operational, out)
                }
                NmtCommand::Stop => self.set_state(node, NmtState::Stopped, out),
                NmtCommand::EnterPreOperational => {
                    self.set_state(node, NmtState::PreOperational, out)
                }
                NmtCommand::ResetNode | NmtCommand::ResetCommunication => {
                    self.set_state(node, NmtState::BootUp, out);
                    self.states[node as usize] = NmtState::PreOperational;
                }
            }
        }
    }
}
