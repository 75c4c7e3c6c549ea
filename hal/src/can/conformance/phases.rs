//! The sequence of checks (see the module documentation of [`crate::can::conformance`]), one
//! function per phase of the device's life: presence, reset, heartbeat, start, the cycle at
//! rest, a force step per axis (on the radial one also the apply timing, a counter error and
//! the RPDO timeout), a reset of the amplifier while driving, stop, and the whole run. The
//! phases run in this order because each starts from the state the one before left.

use super::kit::{Answer, Kit};
use super::report::{CheckResult, Checks, Level::Must, Level::Should};
use crate::AXES;
use crate::can::{
    AmplifierApply, CanConfig, CanIo, CounterProducer, CounterSequence, NmtCommand, NmtState, Node,
};

/// Cycles of each settled phase, and the part of it averaged.
const HOLD_CYCLES: usize = 400;
const AVERAGED: usize = 200;

/// The two nodes, probe first.
const NODES: [Node; 2] = [Node::Probe, Node::Amplifier];

/// What every phase needs: the bus's time limits and the force step with the deflection it
/// should cause.
struct Setup {
    can: CanConfig,
    hb_period_ns: u64,
    hb_timeout_ns: u64,
    force: [f64; AXES],
    deflection: [f64; AXES],
}

/// Mean displacement per axis of the tool at rest, m: what the steps are measured from.
type Baseline = [f64; AXES];

/// Runs every phase in order; stops after the presence check when a node is not heard.
pub(super) fn run_all<I: CanIo>(
    kit: &mut Kit<I>,
    force: [f64; AXES],
    deflection: [f64; AXES],
) -> Result<Vec<CheckResult>, String> {
    let can = kit.can.clone();
    let setup = Setup {
        hb_period_ns: u64::from(can.heartbeat_period_ms) * 1_000_000,
        hb_timeout_ns: u64::from(can.heartbeat_timeout_ms) * 1_000_000,
        can,
        force,
        deflection,
    };
    let mut c = Checks(Vec::new());
    if !presence(kit, &mut c, &setup)? {
        return Ok(c.0);
    }
    reset_to_boot_up(kit, &mut c, &setup)?;
    heartbeat_period(kit, &mut c, &setup)?;
    silent_when_not_operational(kit, &mut c)?;
    start(kit, &mut c, &setup)?;
    let baseline = at_rest(kit, &mut c, &setup)?;
    for axis in 0..AXES {
        force_step(kit, &mut c, &setup, axis, &baseline)?;
    }
    amplifier_reset(kit, &mut c, &setup, &baseline)?;
    stop(kit, &mut c, &setup)?;
    whole_run(kit, &mut c);
    Ok(c.0)
}

/// Presence: a heartbeat from each node, in whatever state it is. False when one is missing
/// (nothing else can be checked then).
fn presence<I: CanIo>(kit: &mut Kit<I>, c: &mut Checks, p: &Setup) -> Result<bool, String> {
    let t0 = kit.now();
    let deadline = t0 + p.hb_timeout_ns;
    while NODES.iter().any(|&n| kit.state_since(n, t0).is_empty()) && kit.now() < deadline {
        let until = (kit.now() + 10_000_000).min(deadline);
        kit.idle_until(until)?;
    }
    let heard: Vec<bool> = NODES
        .iter()
        .map(|&n| !kit.state_since(n, t0).is_empty())
        .collect();
    let all = heard.iter().all(|&h| h);
    c.add(
        "heartbeat.present",
        Must,
        "each node sends its heartbeat (any state)",
        all,
        format!("probe {}, amplifier {}", heard[0], heard[1]),
    );
    Ok(all)
}

/// When each node reported `state` after `command` was sent to all, us after it (None: not
/// within the heartbeat timeout).
fn command_all<I: CanIo>(
    kit: &mut Kit<I>,
    p: &Setup,
    command: NmtCommand,
    state: NmtState,
) -> Result<Vec<Option<u64>>, String> {
    let t = kit.now();
    kit.nmt(command, None)?;
    NODES
        .iter()
        .map(|&n| kit.await_state(n, state, t, p.hb_timeout_ns))
        .collect()
}

/// `after {:?} / {:?} us` of the two nodes' reaction times.
fn reaction_us(times: &[Option<u64>]) -> String {
    format!(
        "after {:?} / {:?} us",
        times[0].map(|t| t / 1000),
        times[1].map(|t| t / 1000)
    )
}

/// NMT reset: boot-up, then pre-operational, with its heartbeat.
fn reset_to_boot_up<I: CanIo>(kit: &mut Kit<I>, c: &mut Checks, p: &Setup) -> Result<(), String> {
    let boot = command_all(kit, p, NmtCommand::ResetNode, NmtState::BootUp)?;
    c.add(
        "nmt.reset.bootup",
        Must,
        "after NMT reset node: a boot-up message (0x00)",
        boot.iter().all(Option::is_some),
        reaction_us(&boot),
    );
    Ok(())
}

/// Heartbeat period, in pre-operational.
fn heartbeat_period<I: CanIo>(kit: &mut Kit<I>, c: &mut Checks, p: &Setup) -> Result<(), String> {
    let t_hb = kit.now();
    let window_ns = (12 * p.hb_period_ns).max(1_000_000_000);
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
        let within = median.abs_diff(p.hb_period_ns) * 10 <= p.hb_period_ns;
        c.add(
            id,
            Must,
            "heartbeat every heartbeat_period_ms (median within 10 %, no gap beyond heartbeat_timeout_ms), state pre-operational (0x7F) after a reset",
            gaps.len() >= 3 && within && largest < p.hb_timeout_ns && preop,
            format!(
                "{} beats, median {:.1} ms, largest gap {:.1} ms, states {:?}",
                times.len(),
                median as f64 / 1e6,
                largest as f64 / 1e6,
                dedup(&states)
            ),
        );
    }
    Ok(())
}

/// The gap between the SYNCs sent to a node that must stay silent: a period, at least 5 ms
/// (so that a late answer still falls before the next SYNC).
fn silent_sync_gap_ns<I: CanIo>(kit: &Kit<I>) -> u64 {
    kit.period_ns.max(5_000_000)
}

/// SYNC while pre-operational: no answer.
fn silent_when_not_operational<I: CanIo>(kit: &mut Kit<I>, c: &mut Checks) -> Result<(), String> {
    let answered = kit.silent_syncs(20, silent_sync_gap_ns(kit))?;
    c.add(
        "probe.silent_when_not_operational",
        Must,
        "the probe sends no TPDO while pre-operational (20 SYNCs)",
        answered == 0,
        format!("{answered} TPDOs"),
    );
    Ok(())
}

/// NMT start: both operational, and (recommended) at once.
fn start<I: CanIo>(kit: &mut Kit<I>, c: &mut Checks, p: &Setup) -> Result<(), String> {
    let started = command_all(kit, p, NmtCommand::Start, NmtState::Operational)?;
    c.add(
        "nmt.start",
        Must,
        "after NMT start: heartbeat operational (0x05) within heartbeat_timeout_ms",
        started.iter().all(Option::is_some),
        reaction_us(&started),
    );
    let prompt = started
        .iter()
        .all(|t| t.is_some_and(|t| t * 2 < p.hb_period_ns));
    c.add(
        "nmt.start.heartbeat_at_once",
        Should,
        "a heartbeat at once after a state change (within half a heartbeat period)",
        prompt,
        reaction_us(&started),
    );
    Ok(())
}

/// At rest: the SYNC/TPDO cycle, counters, latency; returns the baseline.
fn at_rest<I: CanIo>(kit: &mut Kit<I>, c: &mut Checks, p: &Setup) -> Result<Baseline, String> {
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
            p.can.tpdo_timeout_us
        ),
    );
    tpdo_counters_and_status(c, &rest, missing);
    Ok(std::array::from_fn(|i| settled_mean(&rest, i)))
}

/// The TPDO counter from 0 stepping by one, and no flags, over the cycles at rest.
fn tpdo_counters_and_status(c: &mut Checks, rest: &[Option<Answer>], missing: usize) {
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
}

/// The force step on `axis` alone.
fn step_force(p: &Setup, axis: usize) -> [f64; AXES] {
    let mut f = [0.0; AXES];
    f[axis] = p.force[axis];
    f
}

/// A force step on one axis: sign, axis; on the radial axis also when it acts, a counter
/// error and the RPDO timeout. Ends at rest.
fn force_step<I: CanIo>(
    kit: &mut Kit<I>,
    c: &mut Checks,
    p: &Setup,
    axis: usize,
    baseline: &Baseline,
) -> Result<(), String> {
    let f = step_force(p, axis);
    let step = kit.run(HOLD_CYCLES, Some((f, true)))?;
    let moved: [f64; AXES] = std::array::from_fn(|i| settled_mean(&step, i) - baseline[i]);
    let other = 1 - axis;
    let (id, name) = if axis == 0 {
        ("rpdo.sign.radial", "radial")
    } else {
        ("rpdo.sign.tangential", "tangential")
    };
    let deflection = p.deflection[axis];
    c.add(
        id,
        Must,
        "a positive force moves that axis's tool in the positive direction (into the workpiece), by about force / stiffness, and not the other axis",
        moved[axis] > 0.25 * deflection && moved[other].abs() < 0.25 * deflection,
        format!(
            "{name} {:.0} N: {name} moved {}, the other axis {} (force / stiffness {})",
            p.force[axis],
            um(moved[axis]),
            um(moved[other]),
            um(deflection)
        ),
    );
    if axis == 0 {
        apply_timing(c, p, &step, baseline);
        counter_error(kit, c, f)?;
        rpdo_timeout(kit, c, p, f, baseline)?;
        // Back to a clean sequence at rest: the next counter is taken as is after a timeout.
        kit.run(50, Some(([0.0; AXES], false)))?;
    } else {
        kit.run(HOLD_CYCLES, Some(([0.0; AXES], false)))?;
    }
    Ok(())
}

/// When the radial step acts. The RPDO after SYNC k: in sync mode it acts at SYNC k+1, after
/// sample k+1 was taken, so sample k+1 shows nothing and k+2 the step; on arrival it acts
/// before SYNC k+1 (when the delay is under a period).
fn apply_timing(c: &mut Checks, p: &Setup, step: &[Option<Answer>], baseline: &Baseline) {
    let dev = |j: usize| {
        step.get(j)
            .copied()
            .flatten()
            .map_or(f64::NAN, |a| a.sample.displacement_m[0] - baseline[0])
    };
    let (first, second) = (dev(1), dev(2));
    let deflection = p.deflection[0];
    let small = 0.2 * deflection;
    let (pass, expected) = match p.can.amplifier_apply {
        AmplifierApply::Sync => (
            first.abs() < small && second > 0.3 * deflection,
            "sync: nothing in the sample of the next SYNC, the step in the one after",
        ),
        AmplifierApply::Arrival => (
            first > 0.1 * deflection,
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
            um(deflection)
        ),
    );
}

/// A counter error while driving: EMCY 0x8200, and the command is not applied.
fn counter_error<I: CanIo>(kit: &mut Kit<I>, c: &mut Checks, f: [f64; AXES]) -> Result<(), String> {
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
    Ok(())
}

/// RPDO timeout: drive, then stop sending RPDOs while the SYNCs go on; EMCY 0x8250 once the
/// timeout has passed, and zero force.
fn rpdo_timeout<I: CanIo>(
    kit: &mut Kit<I>,
    c: &mut Checks,
    p: &Setup,
    f: [f64; AXES],
    baseline: &Baseline,
) -> Result<(), String> {
    kit.run(100, Some((f, true)))?;
    let last_rpdo = kit.now();
    let timeout_ns = u64::from(p.can.amplifier_rpdo_timeout_us) * 1_000;
    let give_up = last_rpdo + timeout_ns * 2 + 50 * kit.period_ns + p.hb_timeout_ns;
    while kit.emcy_since(0x8250, Node::Amplifier, last_rpdo).is_none() && kit.now() < give_up {
        kit.cycle(None)?;
    }
    let emcy = kit.emcy_since(0x8250, Node::Amplifier, last_rpdo);
    let after = kit.run(HOLD_CYCLES, None)?;
    let rest_again = settled_mean(&after, 0) - baseline[0];
    let delay = emcy.map(|t| t.saturating_sub(last_rpdo));
    // Inside a software-emulated machine only sequence checks are tight: more slack there.
    let slack = if p.can.emulated_bus { 4 } else { 2 };
    let on_time = delay.is_some_and(|d| {
        d * 10 >= timeout_ns * 9
            && d <= timeout_ns * slack / 2 + 2 * kit.period_ns + p.hb_timeout_ns / 10
    });
    c.add(
        "rpdo.timeout.emcy",
        Must,
        "with no RPDO for amplifier_rpdo_timeout_us: EMCY 0x8250 once the timeout has passed",
        on_time,
        format!(
            "{} (timeout {} us)",
            delay.map_or("no EMCY 0x8250".to_owned(), |d| format!(
                "EMCY 0x8250 {} us after the last RPDO",
                d / 1000
            )),
            p.can.amplifier_rpdo_timeout_us
        ),
    );
    c.add(
        "rpdo.timeout.zero",
        Must,
        "after an RPDO timeout the amplifier outputs zero force",
        rest_again.abs() < 0.25 * p.deflection[0],
        format!("radial {} from rest after the timeout", um(rest_again)),
    );
    Ok(())
}

/// NMT reset of the amplifier while driving: zero force, and no return of the old command
/// once it is started again.
fn amplifier_reset<I: CanIo>(
    kit: &mut Kit<I>,
    c: &mut Checks,
    p: &Setup,
    baseline: &Baseline,
) -> Result<(), String> {
    let f = step_force(p, 0);
    let limit = 0.25 * p.deflection[0];
    kit.run(HOLD_CYCLES / 2, Some((f, true)))?;
    let t_amp = kit.now();
    kit.nmt(NmtCommand::ResetNode, Some(Node::Amplifier))?;
    // The RPDOs go on, enabled: an amplifier that is not operational must ignore them.
    let reset = kit.run(HOLD_CYCLES, Some((f, true)))?;
    let booted = kit
        .state_since(Node::Amplifier, t_amp)
        .contains(&NmtState::BootUp);
    let moved = settled_mean(&reset, 0) - baseline[0];
    c.add(
        "nmt.reset.zero",
        Must,
        "after an NMT reset the amplifier outputs zero force and ignores RPDOs until started",
        booted && moved.abs() < limit,
        format!("boot-up seen: {booted}; radial {} from rest", um(moved)),
    );
    let t_restart = kit.now();
    kit.nmt(NmtCommand::Start, Some(Node::Amplifier))?;
    kit.rpdo_counter = CounterProducer::new(CounterSequence::PDO);
    let restarted = kit.await_state(
        Node::Amplifier,
        NmtState::Operational,
        t_restart,
        p.hb_timeout_ns,
    )?;
    let after = kit.run(HOLD_CYCLES, None)?;
    let moved = settled_mean(&after, 0) - baseline[0];
    c.add(
        "nmt.reset.forgets_command",
        Must,
        "restarted after a reset, the amplifier does not resume its last enabled command",
        restarted.is_some() && moved.abs() < limit,
        format!(
            "operational again: {}; radial {} from rest without a new RPDO",
            restarted.is_some(),
            um(moved)
        ),
    );
    Ok(())
}

/// NMT stop: stopped, and the probe silent.
fn stop<I: CanIo>(kit: &mut Kit<I>, c: &mut Checks, p: &Setup) -> Result<(), String> {
    kit.run(5, Some(([0.0; AXES], false)))?;
    let stopped = command_all(kit, p, NmtCommand::Stop, NmtState::Stopped)?;
    kit.idle_ms(5)?;
    let answered = kit.silent_syncs(20, silent_sync_gap_ns(kit))?;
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
    Ok(())
}

/// Over the whole run: no stray TPDO, only the provoked EMCYs, no other master.
fn whole_run<I: CanIo>(kit: &Kit<I>, c: &mut Checks) {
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
}

/// The mean displacement of one axis over the settled part of a held phase (its last
/// [`AVERAGED`] cycles; cycles without an answer left out).
fn settled_mean(answers: &[Option<Answer>], axis: usize) -> f64 {
    let xs: Vec<f64> = answers[HOLD_CYCLES - AVERAGED..]
        .iter()
        .flatten()
        .map(|a| a.sample.displacement_m[axis])
        .collect();
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

fn um(m: f64) -> String {
    format!("{:.2} um", m * 1e6)
}

/// A producer whose next value follows `counter`.
fn counter_after(counter: u8) -> CounterProducer {
    let mut producer = CounterProducer::new(CounterSequence::PDO);
    while producer.next_value() != counter {}
    producer
}

/// The states in order, each repetition once.
fn dedup(states: &[NmtState]) -> Vec<NmtState> {
    let mut out: Vec<NmtState> = Vec::new();
    for &s in states {
        if out.last() != Some(&s) {
            out.push(s);
        }
    }
    out
}
