//! `lathe-avc can-conformance`: the conformance kit for a CAN device. It plays the daemon's side
//! (NMT master, SYNC producer, RPDO sender) against a probe node and an amplifier node on a
//! SocketCAN interface, checks them against "What a device must do" in the README's CAN
//! protocol section (hal/src/can/PROTOCOL.md), and prints a pass/fail table; the exit code is 1
//! when any MUST fails.
//!
//! The amplifier's output is not on the bus, so the kit watches it through the probe: the
//! actuator moves the tool the probe measures. A force step of a quarter of the force limit
//! moves a tool of the config's stiffness by several um, well above the probe's noise and the
//! machine's vibration, which gives the sign convention, the axis mapping, when a command is
//! applied (the first sample that shows the step), and zero output after an RPDO timeout and
//! after an NMT reset. Time limits come from the config (`tpdo_timeout_us`,
//! `heartbeat_period_ms`, `heartbeat_timeout_ms`, `amplifier_rpdo_timeout_us`); with
//! `emulated_bus` (a bus inside a software-emulated machine) only sequence checks are tight.

use crate::cli_args::ConfigArg;
use lathe_hal::AXES;
use lathe_hal::can::{
    AmplifierApply, CanConfig, CanIo, Codec, CounterProducer, CounterSequence, ForceCommand,
    Message, MessageKind, NmtCommand, NmtState, Node, ProbeSample, RawFrame, Received, SocketIo,
    SocketSetup,
};
use serde::Serialize;

/// Arguments of `can-conformance`.
#[derive(Debug, Clone, clap::Args)]
pub struct CanConformanceArgs {
    /// SocketCAN interface the device is on (replaces the config's can.interface).
    #[arg(long, value_name = "IFACE")]
    pub iface: String,
    #[command(flatten)]
    pub config: ConfigArg,
    /// Print the results as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// How binding a requirement is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Level {
    /// The daemon relies on it: a failure fails the kit.
    #[serde(rename = "MUST")]
    Must,
    /// Recommended: a failure is reported, the kit still passes.
    #[serde(rename = "SHOULD")]
    Should,
}

/// One check's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct CheckResult {
    /// Short identifier, e.g. `tpdo.counter`.
    pub id: &'static str,
    /// MUST or SHOULD.
    pub level: Level,
    /// The requirement, in words.
    pub requirement: &'static str,
    /// Whether the device met it.
    pub pass: bool,
    /// What was measured.
    pub detail: String,
}

/// The kit's report.
#[derive(Debug, Clone, Serialize)]
pub struct ConformanceReport {
    /// Interface tested on.
    pub interface: String,
    /// Configuration source.
    pub config: String,
    /// Every check, in the order run.
    pub checks: Vec<CheckResult>,
    /// No MUST failed.
    pub pass: bool,
}

/// One heartbeat or EMCY seen, with its arrival time.
#[derive(Debug, Clone, Copy)]
struct Seen<T> {
    at_ns: u64,
    node: Node,
    what: T,
}

/// The kit's bus end and what it has seen.
struct Kit<I: CanIo> {
    io: I,
    codec: Codec,
    can: CanConfig,
    period_ns: u64,
    tpdo_timeout_ns: u64,
    next_sync_ns: u64,
    rpdo_counter: CounterProducer,
    heartbeats: Vec<Seen<NmtState>>,
    emcys: Vec<Seen<u16>>,
    /// TPDOs that came outside a SYNC's window (before its SYNC or after its answer).
    extra_tpdos: u64,
    /// Frames only a master sends that the kit did not send: another master.
    foreign: u64,
    /// Frames on the subscribed ids that did not decode, with their id.
    undecodable: Vec<u32>,
    awaiting: bool,
}

/// A cycle's answer: the sample and its latency after the SYNC.
#[derive(Debug, Clone, Copy)]
struct Answer {
    sample: ProbeSample,
    latency_ns: u64,
}

impl<I: CanIo> Kit<I> {
    fn now(&self) -> u64 {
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
    fn idle_until(&mut self, until_ns: u64) -> Result<(), String> {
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

    fn idle_ms(&mut self, ms: u64) -> Result<(), String> {
        let until = self.now() + ms * 1_000_000;
        self.idle_until(until)
    }

    fn nmt(&mut self, command: NmtCommand, node: Option<Node>) -> Result<(), String> {
        let id = node.map_or(0, |n| self.codec.node_id(n));
        let frame = self
            .codec
            .encode_nmt(command, id)
            .map_err(|e| format!("NMT: {e}"))?;
        self.send(&frame)
    }

    /// One control cycle: SYNC at the next period, the TPDO awaited up to `tpdo_timeout_us`,
    /// then `command` as RPDO (none: no RPDO this cycle).
    fn cycle(&mut self, command: Option<([f64; AXES], bool)>) -> Result<Option<Answer>, String> {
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
    fn rpdo(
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
    fn silent_syncs(&mut self, n: usize, gap_ns: u64) -> Result<u64, String> {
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
    fn run(
        &mut self,
        n: usize,
        command: Option<([f64; AXES], bool)>,
    ) -> Result<Vec<Option<Answer>>, String> {
        (0..n).map(|_| self.cycle(command)).collect()
    }

    /// The last state `node` reported since `from_ns`, if any.
    fn state_since(&self, node: Node, from_ns: u64) -> Vec<NmtState> {
        self.heartbeats
            .iter()
            .filter(|h| h.node == node && h.at_ns >= from_ns)
            .map(|h| h.what)
            .collect()
    }

    /// Waits up to `timeout_ns` for `node` to report `state` after `from_ns`.
    fn await_state(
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

    fn emcy_since(&self, code: u16, node: Node, from_ns: u64) -> Option<u64> {
        self.emcys
            .iter()
            .find(|e| e.node == node && e.what == code && e.at_ns >= from_ns)
            .map(|e| e.at_ns)
    }
}

/// Mean and standard deviation of one axis over the answers.
fn stats(answers: &[Option<Answer>], axis: usize) -> (f64, f64, usize) {
    let xs: Vec<f64> = answers
        .iter()
        .flatten()
        .map(|a| a.sample.displacement_m[axis])
        .collect();
    let n = xs.len().max(1) as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt(), xs.len())
}

fn um(m: f64) -> String {
    format!("{:.2} um", m * 1e6)
}

/// Collects the checks.
struct Checks(Vec<CheckResult>);

impl Checks {
    fn add(
        &mut self,
        id: &'static str,
        level: Level,
        requirement: &'static str,
        pass: bool,
        detail: String,
    ) {
        self.0.push(CheckResult {
            id,
            level,
            requirement,
            pass,
            detail,
        });
    }
}

/// Cycles of each settled phase, and the part of it averaged.
const HOLD_CYCLES: usize = 400;
const AVERAGED: usize = 200;

/// Runs the kit; returns the exit code (0 all MUST pass, 1 a MUST failed).
pub fn run(args: &CanConformanceArgs) -> Result<u8, Box<dyn std::error::Error>> {
    let loaded = args.config.load()?;
    let config = &loaded.config;
    let mut can = config.can_config();
    can.interface = args.iface.clone();
    let codec = Codec::new(&can).map_err(|e| format!("CAN config: {e}"))?;
    let receive = receive_ids(&codec);
    let io = SocketIo::open(&SocketSetup {
        interface: &can.interface,
        fd: can.fd,
        receive_ids: Some(&receive),
        error_mask: 0,
    })?;
    let checks = check_device(io, config, &can)?;
    let pass = passes(&checks);
    let report = ConformanceReport {
        interface: can.interface.clone(),
        config: loaded.source_name.clone(),
        checks,
        pass,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", table(&report));
    }
    Ok(if pass { 0 } else { 1 })
}

/// The identifiers the kit receives: the device's frames, and the master's (another master's).
pub fn receive_ids(codec: &Codec) -> [u32; 8] {
    [
        codec.cob_id(MessageKind::Tpdo),
        codec.cob_id(MessageKind::Heartbeat(Node::Probe)),
        codec.cob_id(MessageKind::Heartbeat(Node::Amplifier)),
        codec.cob_id(MessageKind::Emcy(Node::Probe)),
        codec.cob_id(MessageKind::Emcy(Node::Amplifier)),
        codec.cob_id(MessageKind::Sync),
        codec.cob_id(MessageKind::Rpdo),
        codec.cob_id(MessageKind::Nmt),
    ]
}

/// Whether no MUST failed.
pub fn passes(checks: &[CheckResult]) -> bool {
    checks.iter().all(|c| c.pass || c.level == Level::Should)
}

/// Runs every check against the device behind `io` (the bus of `can`, the tool of `config`).
pub fn check_device<I: CanIo>(
    io: I,
    config: &crate::config::Config,
    can: &CanConfig,
) -> Result<Vec<CheckResult>, String> {
    let codec = Codec::new(can).map_err(|e| format!("CAN config: {e}"))?;
    let period_ns = (1e9 / config.controller.loop_rate_hz).round() as u64;
    let mut kit = Kit {
        io,
        codec,
        tpdo_timeout_ns: u64::from(can.tpdo_timeout_us) * 1_000,
        can: can.clone(),
        period_ns,
        next_sync_ns: 0,
        rpdo_counter: CounterProducer::new(CounterSequence::PDO),
        heartbeats: Vec::new(),
        emcys: Vec::new(),
        extra_tpdos: 0,
        foreign: 0,
        undecodable: Vec::new(),
        awaiting: false,
    };
    let axes = [&config.axes.radial, &config.axes.tangential];
    // A quarter of the force limit (within the RPDO's full scale): a static deflection of
    // several um on the tool of the config.
    let full_scale = can.rpdo_layout().full_scale_n();
    let force: [f64; AXES] =
        std::array::from_fn(|i| (0.25 * axes[i].actuator.force_limit_n).min(0.9 * full_scale));
    let deflection: [f64; AXES] =
        std::array::from_fn(|i| force[i] / axes[i].tool.stiffness_n_per_m);
    conformance(&mut kit, force, deflection)
}

/// The report as a text table.
pub fn table(report: &ConformanceReport) -> String {
    use std::fmt::Write as _;
    let mut out = format!(
        "CAN device conformance on {} ({})\n\n| result | level | check | requirement | measured |\n| --- | --- | --- | --- | --- |\n",
        report.interface, report.config
    );
    for c in &report.checks {
        let result = match (c.pass, c.level) {
            (true, _) => "pass",
            (false, Level::Must) => "FAIL",
            (false, Level::Should) => "warn",
        };
        let level = match c.level {
            Level::Must => "MUST",
            Level::Should => "SHOULD",
        };
        let _ = writeln!(
            out,
            "| {result} | {level} | {} | {} | {} |",
            c.id, c.requirement, c.detail
        );
    }
    let failed = report
        .checks
        .iter()
        .filter(|c| !c.pass && c.level == Level::Must)
        .count();
    let _ = writeln!(
        out,
        "\n{} checks, {} MUST failed: {}",
        report.checks.len(),
        failed,
        if report.pass {
            "CONFORMS"
        } else {
            "DOES NOT CONFORM"
        }
    );
    out
}

/// The sequence of checks (see the module documentation).
fn conformance<I: CanIo>(
    kit: &mut Kit<I>,
    force: [f64; AXES],
    deflection: [f64; AXES],
) -> Result<Vec<CheckResult>, String> {
    use Level::{Must, Should};
    let can = kit.can.clone();
    let hb_period_ns = u64::from(can.heartbeat_period_ms) * 1_000_000;
    let hb_timeout_ns = u64::from(can.heartbeat_timeout_ms) * 1_000_000;
    let nodes = [Node::Probe, Node::Amplifier];
    let mut c = Checks(Vec::new());

    // Presence: a heartbeat from each node, in whatever state it is.
    let t0 = kit.now();
    while nodes.iter().any(|&n| kit.state_since(n, t0).is_empty()) && kit.now() < t0 + hb_timeout_ns
    {
        let until = (kit.now() + 10_000_000).min(t0 + hb_timeout_ns);
        kit.idle_until(until)?;
    }
    let heard: Vec<bool> = nodes
        .iter()
        .map(|&n| !kit.state_since(n, t0).is_empty())
        .collect();
    c.add(
        "heartbeat.present",
        Must,
        "each node sends its heartbeat (any state)",
        heard.iter().all(|&h| h),
        format!("probe {}, amplifier {}", heard[0], heard[1]),
    );
    if !heard.iter().all(|&h| h) {
        return Ok(c.0);
    }

    // NMT reset: boot-up, then pre-operational, with its heartbeat.
    let t_reset = kit.now();
    kit.nmt(NmtCommand::ResetNode, None)?;
    let mut boot = Vec::new();
    for n in nodes {
        boot.push(kit.await_state(n, NmtState::BootUp, t_reset, hb_timeout_ns)?);
    }
    c.add(
        "nmt.reset.bootup",
        Must,
        "after NMT reset node: a boot-up message (0x00)",
        boot.iter().all(Option::is_some),
        format!(
            "after {:?} / {:?} us",
            boot[0].map(|t| t / 1000),
            boot[1].map(|t| t / 1000)
        ),
    );

    // Heartbeat period, in pre-operational.
    let t_hb = kit.now();
    let window_ns = (12 * hb_period_ns).max(1_000_000_000);
    kit.idle_until(t_hb + window_ns)?;
    for (n, id) in [
        (Node::Probe, "heartbeat.period.probe"),
        (Node::Amplifier, "heartbeat.period.amplifier"),
    ] {
        let times: Vec<u64> = kit
            .heartbeats
            .iter()
            .filter(|h| h.node == n && h.at_ns >= t_hb)
            .map(|h| h.at_ns)
            .collect();
        let mut gaps: Vec<u64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        gaps.sort_unstable();
        let median = gaps.get(gaps.len() / 2).copied().unwrap_or(0);
        let largest = gaps.last().copied().unwrap_or(u64::MAX);
        let states = kit.state_since(n, t_hb);
        let preop = !states.is_empty() && states.iter().all(|&s| s == NmtState::PreOperational);
        let within = median.abs_diff(hb_period_ns) * 10 <= hb_period_ns;
        c.add(
            id,
            Must,
            "heartbeat every heartbeat_period_ms (median within 10 %, no gap beyond heartbeat_timeout_ms), state pre-operational (0x7F) after a reset",
            gaps.len() >= 3 && within && largest < hb_timeout_ns && preop,
            format!(
                "{} beats, median {:.1} ms, largest gap {:.1} ms, states {:?}",
                times.len(),
                median as f64 / 1e6,
                largest as f64 / 1e6,
                dedup(&states)
            ),
        );
    }

    // SYNC while pre-operational: no answer.
    let gap_ns = kit.period_ns.max(5_000_000);
    let answered = kit.silent_syncs(20, gap_ns)?;
    c.add(
        "probe.silent_when_not_operational",
        Must,
        "the probe sends no TPDO while pre-operational (20 SYNCs)",
        answered == 0,
        format!("{answered} TPDOs"),
    );

    // NMT start: both operational.
    let t_start = kit.now();
    kit.nmt(NmtCommand::Start, None)?;
    let mut started = Vec::new();
    for n in nodes {
        started.push(kit.await_state(n, NmtState::Operational, t_start, hb_timeout_ns)?);
    }
    c.add(
        "nmt.start",
        Must,
        "after NMT start: heartbeat operational (0x05) within heartbeat_timeout_ms",
        started.iter().all(Option::is_some),
        format!(
            "after {:?} / {:?} us",
            started[0].map(|t| t / 1000),
            started[1].map(|t| t / 1000)
        ),
    );
    let prompt = started
        .iter()
        .all(|t| t.is_some_and(|t| t * 2 < hb_period_ns));
    c.add(
        "nmt.start.heartbeat_at_once",
        Should,
        "a heartbeat at once after a state change (within half a heartbeat period)",
        prompt,
        format!(
            "after {:?} / {:?} us",
            started[0].map(|t| t / 1000),
            started[1].map(|t| t / 1000)
        ),
    );

    // At rest: the SYNC/TPDO cycle, counters, latency, the baseline.
    let before_extra = kit.extra_tpdos;
    let rest = kit.run(HOLD_CYCLES, Some(([0.0; AXES], false)))?;
    let missing = rest.iter().filter(|a| a.is_none()).count();
    let extra = kit.extra_tpdos - before_extra;
    let mut latencies: Vec<u64> = rest.iter().flatten().map(|a| a.latency_ns).collect();
    latencies.sort_unstable();
    let p50 = latencies.get(latencies.len() / 2).copied().unwrap_or(0);
    let max = latencies.last().copied().unwrap_or(0);
    c.add(
        "tpdo.answer",
        Must,
        "exactly one TPDO per SYNC while operational, within tpdo_timeout_us",
        missing == 0 && extra == 0,
        format!(
            "{} SYNCs: {missing} unanswered, {extra} extra; latency p50 {} us, max {} us (limit {} us)",
            rest.len(),
            p50 / 1000,
            max / 1000,
            can.tpdo_timeout_us
        ),
    );
    let counters: Vec<u8> = rest.iter().flatten().map(|a| a.sample.counter).collect();
    c.add(
        "tpdo.first_counter",
        Must,
        "the first TPDO after NMT start carries counter 0",
        counters.first() == Some(&0),
        format!("first counter {:?}", counters.first()),
    );
    let breaks = counters
        .windows(2)
        .filter(|w| CounterSequence::PDO.successor(w[0]) != w[1])
        .count();
    c.add(
        "tpdo.counter",
        Must,
        "the TPDO counter steps by one per TPDO (0..15, wrapping)",
        breaks == 0 && missing == 0,
        format!("{breaks} breaks in {} TPDOs", counters.len()),
    );
    let flagged = rest
        .iter()
        .flatten()
        .filter(|a| a.sample.status.range_error.iter().any(|&r| r) || a.sample.status.sensor_fault)
        .count();
    c.add(
        "tpdo.status",
        Should,
        "no range or sensor-fault flag on a tool at rest",
        flagged == 0,
        format!("{flagged} flagged samples"),
    );
    let settled = &rest[HOLD_CYCLES - AVERAGED..];
    let baseline: [(f64, f64, usize); AXES] = std::array::from_fn(|i| stats(settled, i));

    // A force step on each axis: sign, axis, when it acts.
    for axis in 0..AXES {
        let mut f = [0.0; AXES];
        f[axis] = force[axis];
        let step = kit.run(HOLD_CYCLES, Some((f, true)))?;
        let moved: [f64; AXES] =
            std::array::from_fn(|i| stats(&step[HOLD_CYCLES - AVERAGED..], i).0 - baseline[i].0);
        let other = 1 - axis;
        let (id, name) = if axis == 0 {
            ("rpdo.sign.radial", "radial")
        } else {
            ("rpdo.sign.tangential", "tangential")
        };
        c.add(
            id,
            Must,
            "a positive force moves that axis's tool in the positive direction (into the workpiece), by about force / stiffness, and not the other axis",
            moved[axis] > 0.25 * deflection[axis] && moved[other].abs() < 0.25 * deflection[axis],
            format!(
                "{name} {:.0} N: {name} moved {}, the other axis {} (force / stiffness {})",
                force[axis],
                um(moved[axis]),
                um(moved[other]),
                um(deflection[axis])
            ),
        );
        if axis == 0 {
            // The RPDO after SYNC k: in sync mode it acts at SYNC k+1, after sample k+1 was
            // taken, so sample k+1 shows nothing and k+2 the step; on arrival it acts before
            // SYNC k+1 (when the delay is under a period).
            let dev = |j: usize| {
                step.get(j)
                    .copied()
                    .flatten()
                    .map_or(f64::NAN, |a| a.sample.displacement_m[0] - baseline[0].0)
            };
            let (first, second) = (dev(1), dev(2));
            let small = 0.2 * deflection[0];
            let (pass, expected) = match can.amplifier_apply {
                AmplifierApply::Sync => (
                    first.abs() < small && second > 0.3 * deflection[0],
                    "sync: nothing in the sample of the next SYNC, the step in the one after",
                ),
                AmplifierApply::Arrival => (
                    first > 0.1 * deflection[0],
                    "arrival: the step already in the sample of the next SYNC",
                ),
            };
            c.add(
                "rpdo.apply_timing",
                Must,
                "the amplifier applies an RPDO as can.amplifier_apply says (at the next SYNC, or on arrival)",
                pass,
                format!(
                    "{expected}; measured {} then {} (force / stiffness {})",
                    um(first),
                    um(second),
                    um(deflection[0])
                ),
            );
            // A counter error while driving: EMCY 0x8200, and the command is not applied.
            let t_err = kit.now();
            kit.cycle(None)?;
            let skipped = CounterSequence::PDO.successor(kit.rpdo_counter.next_value());
            kit.rpdo(f, true, Some(skipped))?;
            kit.rpdo_counter = counter_after(skipped);
            // Well within the RPDO timeout (at least two periods).
            kit.run(1, None)?;
            kit.idle_ms(1)?;
            let emcy = kit.emcy_since(0x8200, Node::Amplifier, t_err);
            c.add(
                "rpdo.counter_error",
                Must,
                "an RPDO whose counter skips is not applied and is answered with EMCY 0x8200",
                emcy.is_some(),
                format!(
                    "EMCY 0x8200 {}",
                    emcy.map_or("not seen".to_owned(), |t| format!(
                        "after {} us",
                        (t - t_err) / 1000
                    ))
                ),
            );
            // RPDO timeout: drive, then stop sending RPDOs; SYNCs go on.
            kit.run(100, Some((f, true)))?;
            let last_rpdo = kit.now();
            let timeout_ns = u64::from(can.amplifier_rpdo_timeout_us) * 1_000;
            let give_up = last_rpdo + timeout_ns * 2 + 50 * kit.period_ns + hb_timeout_ns;
            while kit.emcy_since(0x8250, Node::Amplifier, last_rpdo).is_none()
                && kit.now() < give_up
            {
                kit.cycle(None)?;
            }
            let emcy = kit.emcy_since(0x8250, Node::Amplifier, last_rpdo);
            let after = kit.run(HOLD_CYCLES, None)?;
            let rest_again = stats(&after[HOLD_CYCLES - AVERAGED..], 0).0 - baseline[0].0;
            let delay = emcy.map(|t| t.saturating_sub(last_rpdo));
            let slack = if can.emulated_bus { 4 } else { 2 };
            let on_time = delay.is_some_and(|d| {
                d * 10 >= timeout_ns * 9
                    && d <= timeout_ns * slack / 2 + 2 * kit.period_ns + hb_timeout_ns / 10
            });
            c.add(
                "rpdo.timeout.emcy",
                Must,
                "with no RPDO for amplifier_rpdo_timeout_us: EMCY 0x8250 once the timeout has passed",
                on_time,
                format!(
                    "{} (timeout {} us)",
                    delay.map_or("no EMCY 0x8250".to_owned(), |d| format!("EMCY 0x8250 {} us after the last RPDO", d / 1000)),
                    can.amplifier_rpdo_timeout_us
                ),
            );
            c.add(
                "rpdo.timeout.zero",
                Must,
                "after an RPDO timeout the amplifier outputs zero force",
                rest_again.abs() < 0.25 * deflection[0],
                format!("radial {} from rest after the timeout", um(rest_again)),
            );
            // Back to a clean sequence at rest: the next counter is taken as is after a timeout.
            kit.run(50, Some(([0.0; AXES], false)))?;
        } else {
            kit.run(HOLD_CYCLES, Some(([0.0; AXES], false)))?;
        }
    }

    // NMT reset of the amplifier while driving: zero force, and no return of the old command.
    let mut f = [0.0; AXES];
    f[0] = force[0];
    kit.run(HOLD_CYCLES / 2, Some((f, true)))?;
    let t_amp = kit.now();
    kit.nmt(NmtCommand::ResetNode, Some(Node::Amplifier))?;
    // The RPDOs go on, enabled: an amplifier that is not operational must ignore them.
    let reset = kit.run(HOLD_CYCLES, Some((f, true)))?;
    let booted = kit
        .state_since(Node::Amplifier, t_amp)
        .contains(&NmtState::BootUp);
    let moved = stats(&reset[HOLD_CYCLES - AVERAGED..], 0).0 - baseline[0].0;
    c.add(
        "nmt.reset.zero",
        Must,
        "after an NMT reset the amplifier outputs zero force and ignores RPDOs until started",
        booted && moved.abs() < 0.25 * deflection[0],
        format!("boot-up seen: {booted}; radial {} from rest", um(moved)),
    );
    let t_restart = kit.now();
    kit.nmt(NmtCommand::Start, Some(Node::Amplifier))?;
    kit.rpdo_counter = CounterProducer::new(CounterSequence::PDO);
    let restarted = kit.await_state(
        Node::Amplifier,
        NmtState::Operational,
        t_restart,
        hb_timeout_ns,
    )?;
    let after = kit.run(HOLD_CYCLES, None)?;
    let moved = stats(&after[HOLD_CYCLES - AVERAGED..], 0).0 - baseline[0].0;
    c.add(
        "nmt.reset.forgets_command",
        Must,
        "restarted after a reset, the amplifier does not resume its last enabled command",
        restarted.is_some() && moved.abs() < 0.25 * deflection[0],
        format!(
            "operational again: {}; radial {} from rest without a new RPDO",
            restarted.is_some(),
            um(moved)
        ),
    );

    // NMT stop: stopped, and the probe silent.
    kit.run(5, Some(([0.0; AXES], false)))?;
    let t_stop = kit.now();
    kit.nmt(NmtCommand::Stop, None)?;
    let mut stopped = Vec::new();
    for n in nodes {
        stopped.push(kit.await_state(n, NmtState::Stopped, t_stop, hb_timeout_ns)?);
    }
    kit.idle_ms(5)?;
    let answered = kit.silent_syncs(20, gap_ns)?;
    c.add(
        "nmt.stop",
        Must,
        "after NMT stop: heartbeat stopped (0x04), and no TPDO on SYNC",
        stopped.iter().all(Option::is_some) && answered == 0,
        format!(
            "stopped: {} / {}; {answered} TPDOs on 20 SYNCs",
            stopped[0].is_some(),
            stopped[1].is_some()
        ),
    );

    // Over the whole run.
    c.add(
        "tpdo.only_on_sync",
        Must,
        "no TPDO outside a SYNC's window (none unasked, never two for one SYNC)",
        kit.extra_tpdos == 0,
        format!("{} TPDOs outside a window", kit.extra_tpdos),
    );
    let unexpected: Vec<String> = kit
        .emcys
        .iter()
        .filter(|e| !matches!(e.what, 0x8200 | 0x8250) && e.what >> 8 != 0)
        .map(|e| format!("{:#06x} from the {}", e.what, e.node))
        .collect();
    c.add(
        "emcy.only_on_faults",
        Must,
        "EMCY frames decode (8 bytes) and report only the faults provoked here",
        kit.undecodable.is_empty() && unexpected.is_empty(),
        format!(
            "EMCYs {:?}; undecodable frames {:?}; others {:?}",
            kit.emcys
                .iter()
                .map(|e| format!("{:#06x}", e.what))
                .collect::<Vec<_>>(),
            kit.undecodable
                .iter()
                .map(|id| format!("{id:#05x}"))
                .collect::<Vec<_>>(),
            unexpected
        ),
    );
    c.add(
        "bus.no_other_master",
        Must,
        "the device sends no SYNC, RPDO or NMT (only the master does)",
        kit.foreign == 0,
        format!("{} such frames", kit.foreign),
    );
    Ok(c.0)
}

/// A producer whose next value follows `counter`.
fn counter_after(counter: u8) -> CounterProducer {
    let mut producer = CounterProducer::new(CounterSequence::PDO);
    while producer.next_value() != counter {}
    producer
}

fn dedup(states: &[NmtState]) -> Vec<NmtState> {
    let mut out: Vec<NmtState> = Vec::new();
    for &s in states {
        if out.last() != Some(&s) {
            out.push(s);
        }
    }
    out
}
