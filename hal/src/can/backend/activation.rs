//! Activation and the safe command: the nodes' heartbeats awaited, NMT start, the disabled
//! zero-force RPDO (the listen before them is in `listen.rs`).

use super::SocketCanHal;
use crate::can::codec::{NmtCommand, NmtState, Node, ProbeSample};
use crate::can::io::CanIo;
use crate::can::session::CanSession;
use crate::{Command, ErrorKind, RtError, SetupError};

impl<I: CanIo> SocketCanHal<I> {
    /// Non-real-time: handles frames until `done` holds or `timeout_ns` has passed; whether
    /// `done` came. The first fault a frame shows ends it.
    fn wait_for(
        &mut self,
        timeout_ns: u64,
        done: impl Fn(&CanSession) -> bool,
    ) -> Result<bool, RtError> {
        self.handle_frames_for(timeout_ns, done, |outcome, _| outcome.map(|_| ()))
    }

    /// Non-real-time: handles frames until `done` holds or `timeout_ns` has passed, each
    /// frame's outcome (and its time) through `outcome`, whose error ends it; whether `done`
    /// came.
    pub(super) fn handle_frames_for(
        &mut self,
        timeout_ns: u64,
        done: impl Fn(&CanSession) -> bool,
        mut outcome: impl FnMut(Result<Option<ProbeSample>, RtError>, u64) -> Result<(), RtError>,
    ) -> Result<bool, RtError> {
        let Some(io) = self.io.as_mut() else {
            return Ok(false);
        };
        let deadline = io.now_ns().saturating_add(timeout_ns);
        loop {
            while let Some(received) = io.try_recv().map_err(|errno| RtError::Io { errno })? {
                let now = io.now_ns();
                outcome(self.session.handle(&received, now), now)?;
            }
            if done(&self.session) {
                return Ok(true);
            }
            if io.now_ns() >= deadline {
                return Ok(false);
            }
            io.wait_until(deadline)
                .map_err(|errno| RtError::Io { errno })?;
        }
    }

    fn describe_node(&self, node: Node) -> String {
        let (node, id) = self.session.describe(node);
        format!("{node} node {id:#04x}")
    }

    /// Activation step 1: every node must be heard (any state) within the heartbeat timeout.
    pub(super) fn await_heartbeats(&mut self) -> Result<(), SetupError> {
        let nodes = [Node::Probe, Node::Amplifier];
        let heard = self.wait_for(self.heartbeat_timeout_ns, |s| {
            nodes.iter().all(|&n| s.heard_from(n))
        })?;
        if heard {
            return Ok(());
        }
        let silent = nodes
            .into_iter()
            .find(|&n| !self.session.heard_from(n))
            .unwrap_or(Node::Probe);
        let what = format!(
            "no heartbeat from the {} within heartbeat_timeout_ms = {} ms: is it powered, on this bus, and its heartbeat producer time set?",
            self.describe_node(silent),
            self.config.heartbeat_timeout_ms
        );
        Err(self.setup_error(ErrorKind::LinkLost, &what))
    }

    /// Activation step 2: NMT start to each node, then both must report operational.
    pub(super) fn start_nodes(&mut self) -> Result<(), SetupError> {
        for node in [Node::Probe, Node::Amplifier] {
            let frame = self.session.nmt_frame(NmtCommand::Start, node);
            let sent = match self.io.as_mut() {
                Some(io) => Self::send(io, &frame),
                None => Err(RtError::Io { errno: libc::EBADF }),
            };
            sent.map_err(|e| {
                let what = format!("sending NMT start to the {}", self.describe_node(node));
                self.setup_error_from(e, &what)
            })?;
            self.session.nmt_sent();
        }
        let operational = |s: &CanSession, n| s.node_state(n) == Some(NmtState::Operational);
        let started = self.wait_for(self.heartbeat_timeout_ns, |s| {
            operational(s, Node::Probe) && operational(s, Node::Amplifier)
        })?;
        if started {
            return Ok(());
        }
        let node = [Node::Probe, Node::Amplifier]
            .into_iter()
            .find(|&n| !operational(&self.session, n))
            .unwrap_or(Node::Probe);
        let what = format!(
            "the {} did not report operational within {} ms of NMT start (its last heartbeat said {:?})",
            self.describe_node(node),
            self.config.heartbeat_timeout_ms,
            self.session.node_state(node)
        );
        Err(self.setup_error(ErrorKind::LinkLost, &what))
    }

    /// Sends the disabled zero-force RPDO; nothing before a quiet listen (see
    /// [`Self::listen_before_talk`]): another master's nodes are not this daemon's to stop.
    pub(super) fn send_safe_command(&mut self) -> Result<(), RtError> {
        if !self.listened {
            return Ok(());
        }
        let frame = self.session.rpdo_frame(&Command::ZERO)?;
        let Some(io) = self.io.as_mut() else {
            return Ok(());
        };
        Self::send(io, &frame)?;
        self.session.rpdo_sent();
        Ok(())
    }
}
