//! The heartbeat watch: when each node was last heard, and the NMT state it reported.

use super::CanSession;
use crate::RtError;
use crate::can::CanFault;
use crate::can::codec::{NmtState, Node};

/// One node's heartbeat as the consumer sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct NodeWatch {
    pub(super) node: Node,
    pub(super) node_id: u8,
    pub(super) last_seen_ns: Option<u64>,
    pub(super) state: Option<NmtState>,
}

impl NodeWatch {
    /// The node counts as heard at `at_ns`, unless it was heard later: a heartbeat that
    /// waited through the start-up must not take back the watch's restart at the loop's first
    /// read (see `CanSession::probe_read_begins`).
    pub(super) fn heard_at(&mut self, at_ns: u64) {
        self.last_seen_ns = Some(self.last_seen_ns.map_or(at_ns, |seen| seen.max(at_ns)));
    }
}

impl CanSession {
    /// The NMT state a node last reported, if it was heard at all.
    pub fn node_state(&self, node: Node) -> Option<NmtState> {
        self.watch(node).state
    }

    /// Whether a heartbeat of `node` arrived since the session was made.
    pub fn heard_from(&self, node: Node) -> bool {
        self.watch(node).last_seen_ns.is_some()
    }

    pub(super) fn watch(&self, node: Node) -> &NodeWatch {
        &self.nodes[node as usize]
    }

    pub(super) fn handle_heartbeat(
        &mut self,
        node: Node,
        state: NmtState,
        now_ns: u64,
    ) -> Result<(), RtError> {
        self.stats.heartbeats += 1;
        let running = self.running;
        let watch = &mut self.nodes[node as usize];
        watch.heard_at(now_ns);
        watch.state = Some(state);
        if running && state != NmtState::Operational {
            return Err(RtError::from(CanFault::NodeState {
                node_id: watch.node_id,
                state: state.code(),
            }));
        }
        Ok(())
    }

    /// Whether every node's last heartbeat is younger than `heartbeat_timeout_ms` at
    /// `now_ns`; the first one silent too long is [`CanFault::HeartbeatLost`]. A node never
    /// heard counts as silent since the session started (see [`CanSession::start`]).
    pub fn check_heartbeats(&self, now_ns: u64) -> Result<(), RtError> {
        for watch in &self.nodes {
            let Some(seen) = watch.last_seen_ns else {
                continue;
            };
            let silent_ns = now_ns.saturating_sub(seen);
            if silent_ns > self.heartbeat_timeout_ns {
                return Err(RtError::from(CanFault::HeartbeatLost {
                    node_id: watch.node_id,
                    silent_ms: u32::try_from(silent_ns / 1_000_000).unwrap_or(u32::MAX),
                }));
            }
        }
        Ok(())
    }

    /// The node's name and id, for setup messages.
    pub fn describe(&self, node: Node) -> (Node, u8) {
        let watch = self.watch(node);
        (watch.node, watch.node_id)
    }
}
