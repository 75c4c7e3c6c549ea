//! [`CanSession`]: the daemon's side of the protocol as a state machine, without sockets and
//! without a clock (time comes in as an argument), so every rule below is unit-tested on
//! any machine.
//!
//! What it decides, frame by frame:
//! - **TPDO**: accepted only while a SYNC is outstanding (one sample per SYNC); its 4-bit
//!   counter must follow the previous one ([`HalError::Counter`] for a stale or skipped
//!   counter). A TPDO that comes when none is awaited is [`HalError::TpdoOutsideWindow`]: a
//!   second producer (a spoofed sample that came first would otherwise make the real one look
//!   late, and dropping it would let the spoof through with the counter check disarmed), or
//!   the probe answering a SYNC this daemon did not send. Before the running phase (no SYNC
//!   of this daemon yet) a TPDO is another master's ([`HalError::ForeignMaster`]). After a TPDO timeout (itself a
//!   fault) the next awaited TPDO's counter is taken as is.
//! - **SYNC, RPDO, NMT**: only the master sends these, and the socket does not receive its
//!   own frames, so one that arrives is another master's ([`HalError::ForeignMaster`]): a
//!   second daemon, or a tool commanding the nodes.
//! - **Heartbeat**: records when each node was last heard and its NMT state; once running,
//!   a node that reports anything but operational is a fault ([`HalError::NodeState`]),
//!   and one silent longer than `heartbeat_timeout_ms` is lost
//!   ([`HalError::HeartbeatLost`], from [`CanSession::check_heartbeats`]).
//! - **EMCY**: an error (code not 0x00xx) is [`HalError::Emergency`]; an "error reset"
//!   EMCY only says the node's errors cleared.
//! - **Error frames**: bus off and error passive are [`HalError::Bus`], as are controller
//!   buffer overflows (frames lost) and transmit timeouts; warnings ("error counter above
//!   96") and "back to error active" are counted, not faults.
//! - Anything on a subscribed id that does not decode is [`HalError::Decode`] with its id.
//!
//! Nothing here allocates; every error is `Copy` data.

use super::RawFrame;
use super::codec::{
    Codec, CounterCheck, CounterError, CounterProducer, CounterSequence, ForceCommand, Message,
    MessageKind, NmtCommand, NmtState, Node, ProbeSample,
};
use super::config::{CanConfig, ConfigErrors};
use super::io::{ErrorFrame, Received};
use crate::{AXES, AxisReading, BusFault, Command, HalError, MasterFrame, Reading};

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

/// What the session has seen (for the end-of-run report; never read by the loop).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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
    /// Heartbeats received.
    pub heartbeats: u64,
    /// EMCY "error reset" messages received (not faults).
    pub emcy_resets: u64,
    /// Error frames that were no fault (warnings, back to error active).
    pub error_frames_ignored: u64,
    /// Probe-timed cycle: TPDOs before the running phase (the probe samples on its own clock
    /// from NMT start; dropped).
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
}

/// The probe's clock as the daemon follows it in a probe-timed cycle: when the next TPDO is
/// due, the period, and the window a TPDO must fall in. Plain numbers, no allocation.
#[derive(Debug, Clone, Copy)]
struct ProbeClock {
    /// The loop period, ns.
    nominal_ns: f64,
    /// The probe's period as measured, ns (the nominal one until the first window is full).
    period_ns: f64,
    /// When the next TPDO is due; `None` before the first.
    expected_ns: Option<f64>,
    /// Before the first TPDO: wait for it until then.
    first_deadline_ns: u64,
    late_fraction: f64,
    early_fraction: f64,
    tolerance_ppm: f64,
    lost_cycles: u32,
    missed_streak: u32,
    last_counter: Option<u8>,
    /// Cycles since the first TPDO (taken or missed).
    slot: u64,
    /// The start of the current drift window: the locked arrival time of a TPDO taken, and
    /// its slot.
    window: Option<(f64, u64)>,
    /// TPDOs taken since the first (the lock's acquisition, see [`ACQUIRE_CYCLES`]).
    taken: u32,
}

/// How much of a late TPDO's phase error the expected arrival follows (a first-order phase
/// lock: with a period error of d the arrivals settle d / LATE_PHASE_GAIN off the expected
/// time).
const LATE_PHASE_GAIN: f64 = 0.1;
/// How much of an early TPDO's phase error it follows. A frame's delay is one-sided (it waits
/// for the bus, the kernel, the reader; nothing makes it early), so an early arrival is nearer
/// the probe's own schedule than a late one: the lock follows it faster.
const EARLY_PHASE_GAIN: f64 = 0.5;
/// The first TPDOs only acquire the probe's phase: an early one is no fault, and the lock
/// follows it fully. Otherwise one late first frame (an arbitration loss, a slow wake) would set
/// a phase against which the next, punctual frames look early.
const ACQUIRE_CYCLES: u32 = 16;

impl ProbeClock {
    fn new(config: &CanConfig) -> Self {
        ProbeClock {
            nominal_ns: 0.0,
            period_ns: 0.0,
            expected_ns: None,
            first_deadline_ns: 0,
            late_fraction: config.probe_late_fraction,
            early_fraction: config.probe_early_fraction,
            tolerance_ppm: config.probe_drift_tolerance_ppm,
            lost_cycles: config.probe_lost_cycles.max(1),
            missed_streak: 0,
            last_counter: None,
            slot: 0,
            window: None,
            taken: 0,
        }
    }

    fn restart(&mut self, first_deadline_ns: u64) {
        self.period_ns = self.nominal_ns;
        self.expected_ns = None;
        self.first_deadline_ns = first_deadline_ns;
        self.missed_streak = 0;
        self.last_counter = None;
        self.slot = 0;
        self.window = None;
        self.taken = 0;
    }

    /// Whether `counter` is that of a cycle given up as missed since the last TPDO taken: the
    /// probe's counter steps once per sample, so the current cycle's is `missed_streak + 1`
    /// steps after the last one taken, and 1..=`missed_streak` steps are the missed ones.
    fn is_from_a_missed_cycle(&self, counter: u8) -> bool {
        let Some(last) = self.last_counter else {
            return false;
        };
        let pdo = CounterSequence::PDO;
        let mut c = last;
        (0..self.missed_streak.min(u32::from(pdo.last()))).any(|_| {
            c = pdo.successor(c);
            c == counter
        })
    }

    fn deadline_ns(&self) -> u64 {
        match self.expected_ns {
            Some(t) => (t + self.late_fraction * self.period_ns) as u64,
            None => self.first_deadline_ns,
        }
    }
}

/// One node's heartbeat as the consumer sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct NodeWatch {
    node: Node,
    node_id: u8,
    last_seen_ns: Option<u64>,
    state: Option<NmtState>,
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
            probe_timed: config.cycle == super::bus_load::CycleMode::Probe,
            probe: ProbeClock::new(config),
            stats: SessionStats::default(),
        })
    }

    /// Whether the cycle is probe-timed (`can.cycle = "probe"`).
    pub fn probe_timed(&self) -> bool {
        self.probe_timed
    }

    /// Sets the loop period the probe's clock must keep, ns (probe-timed cycle).
    pub fn set_loop_period_ns(&mut self, period_ns: u64) {
        self.probe.nominal_ns = period_ns as f64;
        self.probe.period_ns = period_ns as f64;
    }

    /// The loop period set, ns (0: none).
    pub fn loop_period_ns(&self) -> u64 {
        self.probe.nominal_ns as u64
    }

    /// Probe-timed cycle: a sample taken was superseded by a newer one (see
    /// [`SessionStats::samples_superseded`]).
    pub fn note_superseded_sample(&mut self) {
        self.stats.samples_superseded += 1;
    }

    /// Probe-timed cycle: until when `read` waits for this cycle's TPDO.
    pub fn probe_deadline_ns(&self) -> u64 {
        self.probe.deadline_ns()
    }

    /// Probe-timed cycle: the TPDO did not come by [`CanSession::probe_deadline_ns`] (at
    /// `now_ns`): a missed cycle, the next one due a period later, its counter taken as is.
    /// `can.probe_lost_cycles` in a row is [`HalError::ProbeClockLost`]; no first TPDO at all
    /// is [`HalError::ProbeTimeout`].
    pub fn probe_missed(&mut self, now_ns: u64, started_ns: u64) -> Result<(), HalError> {
        self.stats.probe_missed_cycles += 1;
        let clock = &mut self.probe;
        let Some(expected) = clock.expected_ns else {
            return Err(HalError::ProbeTimeout {
                waited_us: u32::try_from(now_ns.saturating_sub(started_ns) / 1_000)
                    .unwrap_or(u32::MAX),
            });
        };
        clock.expected_ns = Some(expected + clock.period_ns);
        clock.slot += 1;
        clock.missed_streak += 1;
        self.resync = true;
        if clock.missed_streak >= clock.lost_cycles {
            return Err(HalError::ProbeClockLost {
                missed: clock.missed_streak,
            });
        }
        Ok(())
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

    /// The NMT state a node last reported, if it was heard at all.
    pub fn node_state(&self, node: Node) -> Option<NmtState> {
        self.watch(node).state
    }

    /// Whether a heartbeat of `node` arrived since the session was made.
    pub fn heard_from(&self, node: Node) -> bool {
        self.watch(node).last_seen_ns.is_some()
    }

    fn watch(&self, node: Node) -> &NodeWatch {
        &self.nodes[node as usize]
    }

    /// The NMT command frame `command` for `node`.
    pub fn nmt_frame(&self, command: NmtCommand, node: Node) -> RawFrame {
        // Node ids come from a validated config (1..=127), which the encoder accepts.
        self.codec
            .encode_nmt(command, self.codec.node_id(node))
            .unwrap_or_else(|_| RawFrame::zeroed(self.codec.cob_id(MessageKind::Nmt), false, 0))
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
    /// [`HalError::InvalidCommand`].
    pub fn rpdo_frame(&self, command: &Command) -> Result<RawFrame, HalError> {
        let force_n = if command.enable {
            command.force_n
        } else {
            [0.0; AXES]
        };
        if let Some(axis) = force_n.iter().position(|f| f.is_nan()) {
            return Err(HalError::InvalidCommand { axis: axis as u8 });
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
            .map_err(|_| HalError::InvalidCommand { axis: 0 })
    }

    /// The RPDO went out: step its counter.
    pub fn rpdo_sent(&mut self) {
        self.rpdo_counter.next_value();
        self.stats.rpdos_sent += 1;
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

    /// Handles one received frame at `now_ns`; returns the probe sample when it is the TPDO
    /// awaited.
    pub fn handle(
        &mut self,
        received: &Received,
        now_ns: u64,
    ) -> Result<Option<ProbeSample>, HalError> {
        match received {
            Received::Error(frame) => self.handle_error_frame(frame).map(|()| None),
            Received::Frame(frame) => {
                let message = self
                    .codec
                    .decode(frame)
                    .map_err(|e| HalError::Decode { id: e.id })?;
                self.handle_message(&message, now_ns)
            }
        }
    }

    fn handle_error_frame(&mut self, frame: &ErrorFrame) -> Result<(), HalError> {
        match bus_fault(frame) {
            Some(fault) => Err(HalError::Bus(fault)),
            None => {
                self.stats.error_frames_ignored += 1;
                Ok(())
            }
        }
    }

    fn handle_message(
        &mut self,
        message: &Message,
        now_ns: u64,
    ) -> Result<Option<ProbeSample>, HalError> {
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
                Err(HalError::Emergency {
                    node_id: self.codec.node_id(node),
                    code: emcy.error_code,
                    register: emcy.error_register,
                })
            }
            // The master's frames: the socket does not receive its own, so another master
            // sent this one.
            Message::Sync { .. } => self.foreign(MasterFrame::Sync, MessageKind::Sync),
            Message::Rpdo(_) => self.foreign(MasterFrame::Rpdo, MessageKind::Rpdo),
            Message::Nmt { .. } => self.foreign(MasterFrame::Nmt, MessageKind::Nmt),
        }
    }

    fn foreign(
        &mut self,
        frame: MasterFrame,
        kind: MessageKind,
    ) -> Result<Option<ProbeSample>, HalError> {
        self.stats.foreign_master_frames += 1;
        Err(HalError::ForeignMaster {
            frame,
            id: u16::try_from(self.codec.cob_id(kind)).unwrap_or(u16::MAX),
        })
    }

    fn handle_tpdo(&mut self, sample: ProbeSample) -> Result<Option<ProbeSample>, HalError> {
        if !self.running {
            // Activation sends no SYNC, so the probe is answering another master's.
            return self.foreign(MasterFrame::SyncAnswer, MessageKind::Tpdo);
        }
        if !self.awaiting_tpdo {
            self.stats.tpdos_outside_window += 1;
            return Err(HalError::TpdoOutsideWindow {
                counter: sample.counter,
            });
        }
        self.awaiting_tpdo = false;
        if self.resync {
            self.tpdo_check.reset();
            self.resync = false;
        }
        self.tpdo_check
            .check(sample.counter)
            .map_err(counter_error)?;
        self.stats.tpdos_accepted += 1;
        Ok(Some(sample))
    }

    /// Probe-timed cycle: a TPDO is this cycle's sample when it falls in the window around its
    /// expected arrival (see `PROTOCOL.md`, "Probe-timed cycle").
    fn handle_probe_tpdo(
        &mut self,
        sample: ProbeSample,
        now_ns: u64,
    ) -> Result<Option<ProbeSample>, HalError> {
        if !self.running {
            // The probe samples on its own clock from NMT start on.
            self.stats.tpdos_before_start += 1;
            return Ok(None);
        }
        let now = now_ns as f64;
        // Stamped after its window closed (the kernel's receive time, while this thread was
        // late to read it): the cycles it passed were missed, as if their wait had ended.
        while let Some(expected) = self.probe.expected_ns {
            if now <= expected + self.probe.late_fraction * self.probe.period_ns {
                break;
            }
            self.probe.expected_ns = Some(expected + self.probe.period_ns);
            self.probe.slot += 1;
            self.probe.missed_streak += 1;
            self.stats.probe_missed_cycles += 1;
            self.resync = true;
            if self.probe.missed_streak >= self.probe.lost_cycles {
                return Err(HalError::ProbeClockLost {
                    missed: self.probe.missed_streak,
                });
            }
        }
        let clock = &mut self.probe;
        if let Some(expected) = clock.expected_ns {
            if clock.last_counter == Some(sample.counter) {
                return Err(HalError::TpdoDuplicate {
                    counter: sample.counter,
                });
            }
            if clock.is_from_a_missed_cycle(sample.counter) {
                // The probe counts every sample it takes: this counter is one of the cycles
                // given up as missed, come late (after a blocked bus, a stalled reader), not
                // this cycle's sample.
                self.stats.tpdos_late_dropped += 1;
                return Ok(None);
            }
            let early_ns = expected - now;
            let acquiring = clock.taken < ACQUIRE_CYCLES;
            if early_ns > clock.early_fraction * clock.period_ns {
                // The missed cycle's window opened here: a TPDO stamped since then is that
                // cycle's, stamped late or read after the cycle was given up (this thread was
                // late itself); too late to use, and no sign of a second producer.
                let previous_window_opened =
                    expected - clock.period_ns * (1.0 + clock.early_fraction);
                if clock.missed_streak > 0 && now >= previous_window_opened {
                    self.stats.tpdos_late_dropped += 1;
                    return Ok(None);
                }
                if !acquiring {
                    return Err(HalError::TpdoEarly {
                        counter: sample.counter,
                        early_us: (early_ns / 1e3) as u32,
                    });
                }
            }
        }
        if self.resync {
            self.tpdo_check.reset();
            self.resync = false;
        }
        self.tpdo_check
            .check(sample.counter)
            .map_err(counter_error)?;
        let clock = &mut self.probe;
        clock.last_counter = Some(sample.counter);
        clock.missed_streak = 0;
        // The locked arrival time of this TPDO.
        let locked = match clock.expected_ns {
            Some(expected) => {
                clock.slot += 1;
                let error = now - expected;
                let gain = if clock.taken < ACQUIRE_CYCLES && error < 0.0 {
                    1.0
                } else if error < 0.0 {
                    EARLY_PHASE_GAIN
                } else {
                    LATE_PHASE_GAIN
                };
                expected + gain * error
            }
            None => now,
        };
        clock.expected_ns = Some(locked + clock.period_ns);
        clock.taken = clock.taken.saturating_add(1);
        self.stats.tpdos_accepted += 1;
        // The drift is measured between locked times, not raw arrivals: one late frame at
        // either end of the window would otherwise read as drift.
        match clock.window {
            None => clock.window = Some((locked, clock.slot)),
            Some((t0, slot0)) if clock.slot - slot0 >= super::config::PROBE_DRIFT_WINDOW_CYCLES => {
                let measured_ns = (locked - t0) / (clock.slot - slot0) as f64;
                let ppm = (measured_ns / clock.nominal_ns - 1.0) * 1e6;
                self.stats.probe_drift_ppm = ppm;
                clock.window = Some((locked, clock.slot));
                if ppm.abs() > clock.tolerance_ppm {
                    return Err(HalError::ProbeClockDrift {
                        drift_ppm: ppm.round() as i32,
                        tolerance_ppm: clock.tolerance_ppm.round() as u32,
                    });
                }
                clock.period_ns = measured_ns;
            }
            Some(_) => {}
        }
        Ok(Some(sample))
    }

    fn handle_heartbeat(
        &mut self,
        node: Node,
        state: NmtState,
        now_ns: u64,
    ) -> Result<(), HalError> {
        self.stats.heartbeats += 1;
        let running = self.running;
        let watch = &mut self.nodes[node as usize];
        watch.last_seen_ns = Some(now_ns);
        watch.state = Some(state);
        if running && state != NmtState::Operational {
            return Err(HalError::NodeState {
                node_id: watch.node_id,
                state: state.code(),
            });
        }
        Ok(())
    }

    /// Whether every node's last heartbeat is younger than `heartbeat_timeout_ms` at
    /// `now_ns`; the first one silent too long is [`HalError::HeartbeatLost`]. A node never
    /// heard counts as silent since the session started (see [`CanSession::start`]).
    pub fn check_heartbeats(&self, now_ns: u64) -> Result<(), HalError> {
        for watch in &self.nodes {
            let Some(seen) = watch.last_seen_ns else {
                continue;
            };
            let silent_ns = now_ns.saturating_sub(seen);
            if silent_ns > self.heartbeat_timeout_ns {
                return Err(HalError::HeartbeatLost {
                    node_id: watch.node_id,
                    silent_ms: u32::try_from(silent_ns / 1_000_000).unwrap_or(u32::MAX),
                });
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

fn counter_error(e: CounterError) -> HalError {
    match e {
        CounterError::Stale { counter } => HalError::Counter {
            expected: u32::from(CounterSequence::PDO.successor(counter)),
            got: u32::from(counter),
        },
        CounterError::Skipped { expected, got, .. } => HalError::Counter {
            expected: u32::from(expected),
            got: u32::from(got),
        },
        CounterError::OutOfRange { counter, first, .. } => HalError::Counter {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::codec::{Emcy, ProbeStatus};

    const MS: u64 = 1_000_000;

    fn session() -> CanSession {
        CanSession::new(&CanConfig::default()).expect("the default config is valid")
    }

    fn tpdo(s: &CanSession, counter: u8) -> Received {
        let sample = ProbeSample {
            displacement_m: [1e-6, -2e-6],
            status: ProbeStatus::OK,
            counter,
        };
        Received::Frame(s.codec().encode_tpdo(&sample).expect("valid sample").frame)
    }

    fn heartbeat(s: &CanSession, node: Node, state: NmtState) -> Received {
        Received::Frame(s.codec().encode_heartbeat(node, state))
    }

    fn running() -> CanSession {
        let mut s = session();
        for node in [Node::Probe, Node::Amplifier] {
            let hb = heartbeat(&s, node, NmtState::Operational);
            s.handle(&hb, 0).expect("heartbeat");
        }
        s.start(0);
        s
    }

    /// Sends SYNC and hands the session a TPDO with `counter`.
    fn cycle(s: &mut CanSession, counter: u8) -> Result<Option<ProbeSample>, HalError> {
        s.sync_sent();
        let frame = tpdo(s, counter);
        s.handle(&frame, 0)
    }

    #[test]
    fn a_late_first_tpdo_does_not_make_the_punctual_ones_early() {
        let config = CanConfig {
            cycle: crate::can::CycleMode::Probe,
            amplifier_apply: crate::can::AmplifierApply::Arrival,
            ..CanConfig::default()
        };
        let mut s = CanSession::new(&config).expect("valid");
        s.set_loop_period_ns(100_000);
        for node in [Node::Probe, Node::Amplifier] {
            let hb = heartbeat(&s, node, NmtState::Operational);
            s.handle(&hb, 0).expect("heartbeat");
        }
        s.start(0);
        // The first frame waited 40 % of a period for the bus; the probe's schedule is
        // 1_000_000 + k x 100_000.
        let first = tpdo(&s, 0);
        assert!(s.handle(&first, 1_040_000).expect("first").is_some());
        for k in 1..40u64 {
            let frame = tpdo(&s, (k % 16) as u8);
            let at = 1_000_000 + k * 100_000;
            assert!(
                s.handle(&frame, at)
                    .expect("punctual frames are no fault")
                    .is_some(),
                "cycle {k}"
            );
        }
        assert_eq!(s.stats().probe_missed_cycles, 0);
        // Locked on: a frame 30 % early is a fault again.
        let early = tpdo(&s, 8);
        assert!(matches!(
            s.handle(&early, 1_000_000 + 40 * 100_000 - 30_000),
            Err(HalError::TpdoEarly { .. })
        ));
    }

    #[test]
    fn a_missed_cycles_sample_that_comes_late_is_not_taken_for_the_current_one() {
        let config = CanConfig {
            cycle: crate::can::CycleMode::Probe,
            amplifier_apply: crate::can::AmplifierApply::Arrival,
            ..CanConfig::default()
        };
        let mut s = CanSession::new(&config).expect("valid");
        s.set_loop_period_ns(100_000);
        for node in [Node::Probe, Node::Amplifier] {
            let hb = heartbeat(&s, node, NmtState::Operational);
            s.handle(&hb, 0).expect("heartbeat");
        }
        s.start(0);
        for (counter, at) in [(0u8, 1_000_000u64), (1, 1_100_000)] {
            let frame = tpdo(&s, counter);
            assert!(s.handle(&frame, at).expect("on time").is_some());
        }
        // Sample 2 (due at 1_200_000) is held up on the bus past its window: the cycle is
        // given up; then it comes, with sample 3 right behind it (a burst after the blockage).
        assert_eq!(s.probe_deadline_ns(), 1_225_000);
        s.probe_missed(1_225_000, 0)
            .expect("one missed cycle is no fault");
        let late = tpdo(&s, 2);
        assert_eq!(
            s.handle(&late, 1_305_000),
            Ok(None),
            "sample 2 is not cycle 3's"
        );
        assert_eq!(s.stats().tpdos_late_dropped, 1);
        let current = tpdo(&s, 3);
        assert!(s.handle(&current, 1_305_100).expect("cycle 3").is_some());
        let next = tpdo(&s, 4);
        assert!(
            s.handle(&next, 1_400_000)
                .expect("punctual, not early")
                .is_some()
        );
    }

    #[test]
    fn a_probe_timed_tpdo_stamped_after_its_window_is_a_missed_cycle() {
        let config = CanConfig {
            cycle: crate::can::CycleMode::Probe,
            amplifier_apply: crate::can::AmplifierApply::Arrival,
            ..CanConfig::default()
        };
        let mut s = CanSession::new(&config).expect("valid");
        s.set_loop_period_ns(100_000);
        for node in [Node::Probe, Node::Amplifier] {
            let hb = heartbeat(&s, node, NmtState::Operational);
            s.handle(&hb, 0).expect("heartbeat");
        }
        s.start(0);
        let first = tpdo(&s, 0);
        assert!(s.handle(&first, 1_000_000).expect("first").is_some());
        let on_time = tpdo(&s, 1);
        assert!(s.handle(&on_time, 1_100_000).expect("on time").is_some());
        // 30 % of a period late (the window is 25 %): its cycle was missed, and the sample,
        // too late for it and too early for the next, is dropped.
        let late = tpdo(&s, 2);
        assert_eq!(s.handle(&late, 1_230_000), Ok(None));
        assert_eq!(s.stats().probe_missed_cycles, 1);
        assert_eq!(s.stats().tpdos_late_dropped, 1);
        // The next one on time is taken (its counter as is after the miss).
        let next = tpdo(&s, 3);
        assert!(s.handle(&next, 1_300_000).expect("on time").is_some());
        // Three periods without a TPDO, then one: the clock was lost meanwhile.
        let after_gap = tpdo(&s, 7);
        assert_eq!(
            s.handle(&after_gap, 1_700_000),
            Err(HalError::ProbeClockLost { missed: 3 })
        );
    }

    #[test]
    fn tpdos_with_consecutive_counters_are_samples() {
        let mut s = running();
        for counter in [7, 8, 9, 10, 11, 12, 13, 14, 15, 0, 1] {
            let sample = cycle(&mut s, counter)
                .expect("in sequence")
                .expect("a sample");
            assert_eq!(sample.counter, counter);
        }
        assert_eq!(s.stats().tpdos_accepted, 11);
    }

    #[test]
    fn a_repeated_counter_is_stale() {
        let mut s = running();
        cycle(&mut s, 3).expect("first is taken as is");
        assert_eq!(
            cycle(&mut s, 3),
            Err(HalError::Counter {
                expected: 4,
                got: 3
            })
        );
        // The sequence goes on from the last good value.
        assert!(cycle(&mut s, 4).expect("in sequence").is_some());
    }

    #[test]
    fn a_skipped_counter_is_a_fault_then_followed() {
        let mut s = running();
        cycle(&mut s, 3).expect("first");
        assert_eq!(
            cycle(&mut s, 6),
            Err(HalError::Counter {
                expected: 4,
                got: 6
            })
        );
        assert!(cycle(&mut s, 7).expect("follows the new value").is_some());
    }

    #[test]
    fn a_tpdo_nobody_awaits_is_a_fault() {
        let mut s = running();
        cycle(&mut s, 3).expect("first");
        // A second producer's TPDO right after the real one (or the real one after a spoof
        // that came first): outside the window.
        let second = tpdo(&s, 4);
        assert_eq!(
            s.handle(&second, 0),
            Err(HalError::TpdoOutsideWindow { counter: 4 })
        );
        assert_eq!(s.stats().tpdos_outside_window, 1);
        // After a timeout (a fault of its own) the late answer is outside the window too, and
        // the next awaited counter is taken as is.
        s.sync_sent();
        s.tpdo_timed_out();
        let late = tpdo(&s, 5);
        assert_eq!(
            s.handle(&late, 0),
            Err(HalError::TpdoOutsideWindow { counter: 5 })
        );
        assert!(cycle(&mut s, 9).expect("resynchronised").is_some());
    }

    #[test]
    fn a_tpdo_during_activation_answers_another_masters_sync() {
        let mut s = session();
        let answer = tpdo(&s, 3);
        assert_eq!(
            s.handle(&answer, 0),
            Err(HalError::ForeignMaster {
                frame: MasterFrame::SyncAnswer,
                id: 0x190
            })
        );
        assert_eq!(s.stats().foreign_master_frames, 1);
        assert_eq!(s.stats().tpdos_outside_window, 0);
    }

    #[test]
    fn a_master_frame_is_another_masters() {
        let mut s = running();
        let codec = *s.codec();
        let sync = Received::Frame(codec.encode_sync(None).expect("valid"));
        assert_eq!(
            s.handle(&sync, 0),
            Err(HalError::ForeignMaster {
                frame: MasterFrame::Sync,
                id: 0x080
            })
        );
        let rpdo = s.rpdo_frame(&Command::ZERO).expect("valid");
        assert_eq!(
            s.handle(&Received::Frame(rpdo), 0),
            Err(HalError::ForeignMaster {
                frame: MasterFrame::Rpdo,
                id: 0x220
            })
        );
        let nmt = codec
            .encode_nmt(NmtCommand::ResetNode, 0x20)
            .expect("valid");
        assert_eq!(
            s.handle(&Received::Frame(nmt), 0),
            Err(HalError::ForeignMaster {
                frame: MasterFrame::Nmt,
                id: 0x000
            })
        );
        assert_eq!(s.stats().foreign_master_frames, 3);
        let ids = s.receive_ids();
        for id in [0x080, 0x220, 0x000, 0x190] {
            assert!(ids.contains(&id), "{id:#x} passes the receive filter");
        }
    }

    #[test]
    fn heartbeat_silence_beyond_the_timeout_is_lost() {
        let mut s = running();
        let timeout_ms = u64::from(CanConfig::default().heartbeat_timeout_ms);
        assert_eq!(s.check_heartbeats(timeout_ms * MS), Ok(()));
        let hb = heartbeat(&s, Node::Probe, NmtState::Operational);
        s.handle(&hb, 200 * MS).expect("heartbeat");
        assert_eq!(
            s.check_heartbeats(timeout_ms * MS + 1),
            Err(HalError::HeartbeatLost {
                node_id: 0x20,
                silent_ms: timeout_ms as u32
            })
        );
    }

    #[test]
    fn a_node_leaving_operational_is_a_fault_only_when_running() {
        let mut s = session();
        let preop = heartbeat(&s, Node::Amplifier, NmtState::PreOperational);
        assert_eq!(
            s.handle(&preop, 0),
            Ok(None),
            "before start, any state is news"
        );
        assert_eq!(
            s.node_state(Node::Amplifier),
            Some(NmtState::PreOperational)
        );
        let mut s = running();
        let boot = heartbeat(&s, Node::Probe, NmtState::BootUp);
        assert_eq!(
            s.handle(&boot, 0),
            Err(HalError::NodeState {
                node_id: 0x10,
                state: 0x00
            })
        );
    }

    #[test]
    fn emcy_errors_are_faults_and_resets_are_not() {
        let mut s = running();
        let emcy = |code| Emcy {
            error_code: code,
            error_register: 0x03,
            manufacturer: [0; 5],
        };
        let frame = Received::Frame(s.codec().encode_emcy(Node::Amplifier, &emcy(0x2310)));
        assert_eq!(
            s.handle(&frame, 0),
            Err(HalError::Emergency {
                node_id: 0x20,
                code: 0x2310,
                register: 0x03
            })
        );
        let reset = Received::Frame(s.codec().encode_emcy(Node::Amplifier, &emcy(0x0000)));
        assert_eq!(s.handle(&reset, 0), Ok(None));
        assert_eq!(s.stats().emcy_resets, 1);
    }

    #[test]
    fn error_frames_map_to_bus_faults() {
        let frame = |class, ctrl| ErrorFrame {
            class,
            data: [0, ctrl, 0, 0, 0, 0, 0, 0],
        };
        let crtl = libc::CAN_ERR_CRTL;
        assert_eq!(
            bus_fault(&frame(libc::CAN_ERR_BUSOFF, 0)),
            Some(BusFault::BusOff)
        );
        assert_eq!(
            bus_fault(&frame(crtl, libc::CAN_ERR_CRTL_TX_PASSIVE as u8)),
            Some(BusFault::ErrorPassive)
        );
        assert_eq!(
            bus_fault(&frame(crtl, libc::CAN_ERR_CRTL_RX_OVERFLOW as u8)),
            Some(BusFault::Overflow)
        );
        assert_eq!(
            bus_fault(&frame(libc::CAN_ERR_TX_TIMEOUT, 0)),
            Some(BusFault::TxTimeout)
        );
        assert_eq!(
            bus_fault(&frame(crtl, libc::CAN_ERR_CRTL_RX_WARNING as u8)),
            None
        );
        assert_eq!(
            bus_fault(&frame(crtl, libc::CAN_ERR_CRTL_ACTIVE as u8)),
            None
        );
        let mut s = running();
        let warning = Received::Error(frame(crtl, libc::CAN_ERR_CRTL_TX_WARNING as u8));
        assert_eq!(s.handle(&warning, 0), Ok(None));
        let off = Received::Error(frame(libc::CAN_ERR_BUSOFF, 0));
        assert_eq!(s.handle(&off, 0), Err(HalError::Bus(BusFault::BusOff)));
    }

    #[test]
    fn undecodable_frames_name_their_id() {
        let mut s = running();
        let short = RawFrame::from_payload(0x190, false, &[1, 2, 3]).expect("3 bytes");
        assert_eq!(
            s.handle(&Received::Frame(short), 0),
            Err(HalError::Decode { id: 0x190 })
        );
    }

    #[test]
    fn rpdo_counters_step_only_when_sent() {
        let mut s = running();
        let command = Command {
            force_n: [10.0, -5.0],
            enable: true,
        };
        let counter = |f: RawFrame| f.data[4] & 0x0F;
        let first = s.rpdo_frame(&command).expect("valid");
        assert_eq!(
            counter(s.rpdo_frame(&command).expect("valid")),
            counter(first),
            "not sent: same counter"
        );
        s.rpdo_sent();
        assert_eq!(
            counter(s.rpdo_frame(&command).expect("valid")),
            counter(first) + 1
        );
    }

    #[test]
    fn disabled_commands_go_out_as_zero_force_and_nan_is_refused() {
        let s = running();
        let disabled = s
            .rpdo_frame(&Command {
                force_n: [100.0, 100.0],
                enable: false,
            })
            .expect("valid");
        assert_eq!(&disabled.data[..4], &[0, 0, 0, 0]);
        assert_eq!(disabled.data[4] & 0x10, 0, "enable bit clear");
        let nan = Command {
            force_n: [0.0, f64::NAN],
            enable: true,
        };
        assert_eq!(
            s.rpdo_frame(&nan),
            Err(HalError::InvalidCommand { axis: 1 })
        );
    }

    #[test]
    fn readings_carry_the_probe_flags() {
        let sample = ProbeSample {
            displacement_m: [1e-6, 2e-6],
            status: ProbeStatus {
                range_error: [false, true],
                sensor_fault: false,
            },
            counter: 5,
        };
        let r = reading_from(&sample);
        assert!(r.axes[0].fresh && !r.axes[0].device_fault);
        assert!(r.axes[1].device_fault);
        assert_eq!(r.counter, 5);
    }
}
