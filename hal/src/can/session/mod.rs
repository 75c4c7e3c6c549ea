//! [`CanSession`]: the daemon's side of the protocol as a state machine, without sockets and
//! without a clock (time comes in as an argument), so every rule below is unit-tested on
//! any machine.
//!
//! What it decides, frame by frame:
//! - **TPDO**: accepted only while a SYNC is outstanding (one sample per SYNC); its 4-bit
//!   counter must follow the previous one ([`RtError::Counter`] for a stale or skipped
//!   counter). A TPDO that comes when none is awaited is [`CanFault::TpdoOutsideWindow`]: a
//!   second producer (a spoofed sample that came first would otherwise make the real one look
//!   late, and dropping it would let the spoof through with the counter check disarmed), or
//!   the probe answering a SYNC this daemon did not send. Before the running phase (no SYNC
//!   of this daemon yet) a TPDO is another master's ([`CanFault::ForeignMaster`]). After a TPDO timeout (itself a
//!   fault) the next awaited TPDO's counter is taken as is.
//! - **SYNC, RPDO, NMT**: only the master sends these, and the socket does not receive its
//!   own frames, so one that arrives is another master's ([`CanFault::ForeignMaster`]): a
//!   second daemon, or a tool commanding the nodes.
//! - **Heartbeat**: records when each node was last heard and its NMT state; once running,
//!   a node that reports anything but operational is a fault ([`CanFault::NodeState`]),
//!   and one silent longer than `heartbeat_timeout_ms` is lost
//!   ([`CanFault::HeartbeatLost`], from [`CanSession::check_heartbeats`]).
//! - **EMCY**: an error (code not 0x00xx) is [`CanFault::Emergency`]; an "error reset"
//!   EMCY only says the node's errors cleared.
//! - **Error frames**: bus off and error passive are [`CanFault::Bus`], as are controller
//!   buffer overflows (frames lost) and transmit timeouts; warnings ("error counter above
//!   96") and "back to error active" are counted, not faults.
//! - Anything on a subscribed id that does not decode is [`CanFault::Decode`] with its id.
//!
//! Nothing here allocates; every error is `Copy` data.
//!
//! [`CanFault::Bus`]: crate::can::CanFault::Bus
//! [`RtError::Counter`]: crate::RtError::Counter
//! [`CanFault::Decode`]: crate::can::CanFault::Decode
//! [`CanFault::Emergency`]: crate::can::CanFault::Emergency
//! [`CanFault::ForeignMaster`]: crate::can::CanFault::ForeignMaster
//! [`CanFault::HeartbeatLost`]: crate::can::CanFault::HeartbeatLost
//! [`CanFault::NodeState`]: crate::can::CanFault::NodeState
//! [`CanFault::TpdoOutsideWindow`]: crate::can::CanFault::TpdoOutsideWindow

mod error_frames;
mod heartbeat;
mod probe_clock;
mod receive;
mod transmit;

pub use error_frames::{ERROR_MASK, bus_fault};
pub use receive::reading_from;

use heartbeat::NodeWatch;
use probe_clock::ProbeClock;

use super::codec::{Codec, CounterCheck, CounterProducer, CounterSequence, MessageKind, Node};
use super::config::{CanConfig, ConfigErrors};
use super::wire::CycleMode;

/// What the session has seen (for the end-of-run report; never read by the loop).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SessionStats {
    /// SYNC frames sent.
    pub syncs_sent: u64,
    /// TPDOs accepted as the answer to a SYNC.
    pub tpdos_accepted: u64,
    /// TPDOs that came when none was awaited (each one a fault).
    pub tpdos_outside_window: u64,
    /// SYNC, RPDO and NMT frames this daemon did not send (each one a fault).
    pub foreign_master_frames: u64,
    /// RPDOs sent.
    pub rpdos_sent: u64,
    /// NMT commands sent.
    pub nmt_sent: u64,
    /// Heartbeats received.
    pub heartbeats: u64,
    /// EMCY "error reset" messages received (not faults).
    pub emcy_resets: u64,
    /// Error frames that were no fault (warnings, back to error active).
    pub error_frames_ignored: u64,
    /// Probe-timed cycle: TPDOs received before the loop's first read (the probe samples on
    /// its own clock from NMT start; a start-up backlog, dropped).
    pub tpdos_before_start: u64,
    /// Probe-timed cycle: cycles whose TPDO did not come within its window.
    pub probe_missed_cycles: u64,
    /// Probe-timed cycle: TPDOs of a missed cycle that came after its window (dropped).
    pub tpdos_late_dropped: u64,
    /// Probe-timed cycle: the probe's period as last measured, ppm off the loop period.
    pub probe_drift_ppm: f64,
    /// Probe-timed cycle: samples taken but superseded by a newer one already queued behind
    /// them (the daemon was late to read; the law answered the newest).
    pub samples_superseded: u64,
    /// Frames lost at the socket's full receive queue (the kernel's `SO_RXQ_OVFL` count): the
    /// reader fell that far behind, e.g. while the probe's start-up backlog piled up.
    pub receive_queue_drops: u64,
}

impl SessionStats {
    /// The counters as the backend-neutral [`BackendStats`](crate::BackendStats) of the run
    /// summary (`can_session`), in this struct's order.
    pub fn figures(&self) -> crate::BackendStats {
        use crate::StatValue::{Count, Real};
        crate::BackendStats {
            section: "can_session",
            figures: vec![
                ("syncs_sent", Count(self.syncs_sent)),
                ("tpdos_accepted", Count(self.tpdos_accepted)),
                ("tpdos_outside_window", Count(self.tpdos_outside_window)),
                ("foreign_master_frames", Count(self.foreign_master_frames)),
                ("rpdos_sent", Count(self.rpdos_sent)),
                ("nmt_sent", Count(self.nmt_sent)),
                ("heartbeats", Count(self.heartbeats)),
                ("emcy_resets", Count(self.emcy_resets)),
                ("error_frames_ignored", Count(self.error_frames_ignored)),
                ("tpdos_before_start", Count(self.tpdos_before_start)),
                ("probe_missed_cycles", Count(self.probe_missed_cycles)),
                ("tpdos_late_dropped", Count(self.tpdos_late_dropped)),
                ("probe_drift_ppm", Real(self.probe_drift_ppm)),
                ("samples_superseded", Count(self.samples_superseded)),
                ("receive_queue_drops", Count(self.receive_queue_drops)),
            ],
        }
    }
}

/// The daemon's protocol state. See the module documentation for the rules.
#[derive(Debug, Clone)]
pub struct CanSession {
    codec: Codec,
    tpdo_check: CounterCheck,
    resync: bool,
    awaiting_tpdo: bool,
    rpdo_counter: CounterProducer,
    sync_counter: Option<CounterProducer>,
    nodes: [NodeWatch; 2],
    heartbeat_timeout_ns: u64,
    running: bool,
    probe_timed: bool,
    probe: ProbeClock,
    stats: SessionStats,
}

impl CanSession {
    /// A session for a validated `config` (validation errors name their keys).
    pub fn new(config: &CanConfig) -> Result<Self, ConfigErrors> {
        let codec = Codec::new(config)?;
        let watch = |node| NodeWatch {
            node,
            node_id: codec.node_id(node),
            last_seen_ns: None,
            state: None,
        };
        Ok(CanSession {
            codec,
            tpdo_check: CounterCheck::new(CounterSequence::PDO),
            resync: true,
            awaiting_tpdo: false,
            rpdo_counter: CounterProducer::new(CounterSequence::PDO),
            sync_counter: codec.sync_counter().map(CounterProducer::new),
            nodes: [watch(Node::Probe), watch(Node::Amplifier)],
            heartbeat_timeout_ns: u64::from(config.heartbeat_timeout_ms) * 1_000_000,
            running: false,
            probe_timed: config.cycle == CycleMode::Probe,
            probe: ProbeClock::new(config),
            stats: SessionStats::default(),
        })
    }

    /// Whether the cycle is probe-timed (`can.cycle = "probe"`).
    pub fn probe_timed(&self) -> bool {
        self.probe_timed
    }

    /// The codec in use.
    pub fn codec(&self) -> &Codec {
        &self.codec
    }

    /// The identifiers the daemon receives (for the socket's receive filters): the TPDO, both
    /// heartbeats, both EMCYs, and the master's own frames (SYNC, RPDO, NMT), which only
    /// another master can have sent (the socket does not receive its own).
    pub fn receive_ids(&self) -> [u32; 8] {
        let id = |kind| self.codec.cob_id(kind);
        [
            id(MessageKind::Tpdo),
            id(MessageKind::Sync),
            id(MessageKind::Rpdo),
            id(MessageKind::Nmt),
            id(MessageKind::Heartbeat(Node::Probe)),
            id(MessageKind::Heartbeat(Node::Amplifier)),
            id(MessageKind::Emcy(Node::Probe)),
            id(MessageKind::Emcy(Node::Amplifier)),
        ]
    }

    /// What the session has seen.
    pub fn stats(&self) -> SessionStats {
        self.stats
    }

    /// Starts the running phase at `now_ns`: from here on a node must stay operational and
    /// keep its heartbeat, and the first TPDO's counter is taken as is.
    pub fn start(&mut self, now_ns: u64) {
        self.running = true;
        self.resync = true;
        self.awaiting_tpdo = false;
        self.probe
            .restart(now_ns.saturating_add(self.heartbeat_timeout_ns));
        for watch in &mut self.nodes {
            watch.last_seen_ns.get_or_insert(now_ns);
        }
    }

    /// Leaves the running phase (deactivation).
    pub fn stop(&mut self) {
        self.running = false;
        self.awaiting_tpdo = false;
    }
}

#[cfg(test)]
mod tests;
