//! The kit's end of the bus: it plays the master (NMT, SYNC, RPDO), takes the device's frames,
//! and remembers the heartbeats, EMCYs and stray frames it saw, for the checks to read.

use crate::AXES;
use crate::can::{
    CanConfig, CanIo, Codec, CounterProducer, ForceCommand, Message, NmtCommand, NmtState, Node,
    ProbeSample, RawFrame, Received,
};

/// One heartbeat or EMCY seen, with its arrival time.
#[derive(Debug, Clone, Copy)]
pub(super) struct Seen<T> {
    pub(super) at_ns: u64,
    pub(super) node: Node,
    pub(super) what: T,
}

/// The kit's bus end and what it has seen.
pub(super) struct Kit<I: CanIo> {
    pub(super) io: I,
    pub(super) codec: Codec,
    pub(super) can: CanConfig,
    pub(super) period_ns: u64,
    pub(super) tpdo_timeout_ns: u64,
    pub(super) next_sync_ns: u64,
    pub(super) rpdo_counter: CounterProducer,
    pub(super) heartbeats: Vec<Seen<NmtState>>,
    pub(super) emcys: Vec<Seen<u16>>,
    /// TPDOs that came outside a SYNC's window (before its SYNC or after its answer).
    pub(super) extra_tpdos: u64,
    /// Frames only a master sends that the kit did not send: another master.
    pub(super) foreign: u64,
    /// Frames on the subscribed ids that did not decode, with their id.
    pub(super) undecodable: Vec<u32>,
    pub(super) awaiting: bool,
}

/// A cycle's answer: the sample and its latency after the SYNC.
#[derive(Debug, Clone, Copy)]
pub(super) struct Answer {
    pub(super) sample: ProbeSample,
    pub(super) latency_ns: u64,
}

impl<I: CanIo> Kit<I> {
    pub(super) fn now(&self) -> u64 {
        self.io.now_ns()
    }

    /// Handles every frame queued; returns the TPDO when one was awaited.
    fn take_frames(&mut self) -> Result<Option<ProbeSample>, String> {
        let mut answer = None;
        loop {
            let received = self.io.try_recv().map_err(|errno| {
                format!(
                    "CAN interface {:?}: receive failed: {}",
                    self.can.interface,
                    std::io::Error::from_raw_os_error(errno)
                )
            })?;
            let Some(Received::Frame(frame)) = received else {
                if received.is_none() {
                    return Ok(answer);
                }
                continue;
            };
            let at_ns = self.now();
            match self.codec.decode(&frame) {
                Ok(Message::Tpdo(sample)) => {
                    if self.awaiting && answer.is_none() {
                        self.awaiting = false;
                        answer = Some(sample);
                    } else {
                        self.extra_tpdos += 1;
                    }
                }
                Ok(Message::Heartbeat { node, state }) => self.heartbeats.push(Seen {
                    at_ns,
                    node,
                    what: state,
                }),
                Ok(Message::Emcy { node, emcy }) => self.emcys.push(Seen {
                    at_ns,
                    node,
                    what: emcy.error_code,
                }),
                Ok(Message::Sync { .. } | Message::Rpdo(_) | Message::Nmt { .. }) => {
                    self.foreign += 1
                }
                Err(e) => self.undecodable.push(e.id),
            }
        }
    }

    fn send(&mut self, frame: &RawFrame) -> Result<(), String> {
        self.io
            .send(frame)
            .map_err(|e| format!("CAN interface {:?}: send failed: {e:?}", self.can.interface))
    }

    /// Handles frames until `until_ns`.
    pub(super) fn idle_until(&mut self, until_ns: u64) -> Result<(), String> {
        loop {
            self.take_frames()?;
            if self.now() >= until_ns {
                return Ok(());
            }
            self.io
                .wait_until(until_ns)
                .map_err(|errno| format!("waiting for frames: errno {errno}"))?;
        }
    }

    pub(super) fn idle_ms(&mut self, ms: u64) -> Result<(), String> {
        let until = self.now() + ms * 1_000_000;
        self.idle_until(until)
    }

    pub(super) fn nmt(&mut self, command: NmtCommand, node: Option<Node>) -> Result<(), String> {
        let id = node.map_or(0, |n| self.codec.node_id(n));
        let frame = self
            .codec
            .encode_nmt(command, id)
            .map_err(|e| format!("NMT: {e}"))?;
        self.send(&frame)
    }

    /// One control cycle: SYNC at the next period, the TPDO awaited up to `tpdo_timeout_us`,
    /// then `command` as RPDO (none: no RPDO this cycle).
    pub(super) fn cycle(
        &mut self,
        command: Option<([f64; AXES], bool)>,
    ) -> Result<Option<Answer>, String> {
        let start = self.next_sync_ns.max(self.now());
        self.idle_until(start)?;
        self.awaiting = false;
        self.take_frames()?;
        let sync = self
            .codec
            .encode_sync(None)
            .map_err(|e| format!("SYNC: {e}"))?;
        self.send(&sync)?;
        let sent = self.now();
        self.next_sync_ns = sent + self.period_ns;
        self.awaiting = true;
        let deadline = sent + self.tpdo_timeout_ns;
        let mut answer = None;
        loop {
            if let Some(sample) = self.take_frames()? {
                answer = Some(Answer {
                    sample,
                    latency_ns: self.now().saturating_sub(sent),
                });
                break;
            }
            if self.now() >= deadline {
                break;
            }
            self.io
                .wait_until(deadline)
                .map_err(|errno| format!("waiting for the TPDO: errno {errno}"))?;
        }
        self.awaiting = false;
        if let Some((force_n, enable)) = command {
            self.rpdo(force_n, enable, None)?;
        }
        Ok(answer)
    }

    /// Sends an RPDO; `counter` overrides the sequence (a deliberate counter error).
    pub(super) fn rpdo(
        &mut self,
        force_n: [f64; AXES],
        enable: bool,
        counter: Option<u8>,
    ) -> Result<(), String> {
        let counter = counter.unwrap_or_else(|| self.rpdo_counter.next_value());
        let frame = self
            .codec
            .encode_rpdo(&ForceCommand {
                force_n,
                enable,
                counter,
            })
            .map_err(|e| format!("RPDO: {e}"))?
            .frame;
        self.send(&frame)
    }

    /// `n` SYNCs, `gap_ns` apart, to a node that must not answer; how many TPDOs came (late
    /// ones included: they are counted until 200 ms after the last SYNC).
    pub(super) fn silent_syncs(&mut self, n: usize, gap_ns: u64) -> Result<u64, String> {
        let before = self.extra_tpdos;
        self.awaiting = false;
        for _ in 0..n {
            let sync = self
                .codec
                .encode_sync(None)
                .map_err(|e| format!("SYNC: {e}"))?;
            self.send(&sync)?;
            let until = self.now() + gap_ns;
            self.idle_until(until)?;
        }
        self.idle_ms(200)?;
        self.next_sync_ns = self.now();
        Ok(self.extra_tpdos - before)
    }

    /// `n` cycles with `command`; the answers (None for a cycle without one).
    pub(super) fn run(
        &mut self,
        n: usize,
        command: Option<([f64; AXES], bool)>,
    ) -> Result<Vec<Option<Answer>>, String> {
        (0..n).map(|_| self.cycle(command)).collect()
    }

    /// The last state `node` reported since `from_ns`, if any.
    pub(super) fn state_since(&self, node: Node, from_ns: u64) -> Vec<NmtState> {
        self.heartbeats
            .iter()
            .filter(|h| h.node == node && h.at_ns >= from_ns)
            .map(|h| h.what)
            .collect()
    }

    /// Waits up to `timeout_ns` for `node` to report `state` after `from_ns`.
    pub(super) fn await_state(
        &mut self,
        node: Node,
        state: NmtState,
        from_ns: u64,
        timeout_ns: u64,
    ) -> Result<Option<u64>, String> {
        let deadline = from_ns + timeout_ns;
        loop {
            if let Some(h) = self
                .heartbeats
                .iter()
                .find(|h| h.node == node && h.at_ns >= from_ns && h.what == state)
            {
                return Ok(Some(h.at_ns - from_ns));
            }
            if self.now() >= deadline {
                return Ok(None);
            }
            self.idle_until(deadline.min(self.now() + 10_000_000))?;
        }
    }

    pub(super) fn emcy_since(&self, code: u16, node: Node, from_ns: u64) -> Option<u64> {
        self.emcys
            .iter()
            .find(|e| e.node == node && e.what == code && e.at_ns >= from_ns)
            .map(|e| e.at_ns)
    }
}
