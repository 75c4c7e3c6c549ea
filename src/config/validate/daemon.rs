//! The checks of the truth plant, the daemon's tables and the CAN bus.

use super::*;

/// The CAN table's own checks (for any backend: a [can] table next to the sim backend is
/// checked for sense); whether the bus carries the loop is the socketcan backend's rule.
pub(super) fn check_can(v: &mut Checks, config: &Config) {
    let can = config.can_config();
    if let Err(errors) = can.validate() {
        for e in errors.0 {
            v.fail(&format!("can.{}", e.key), e.problem);
        }
        return;
    }
    if can.emulated_bus && config.realtime.require_realtime {
        v.fail(
            "can.emulated_bus",
            "true (timing of an emulated bus means nothing) contradicts realtime.require_realtime = true: a real machine needs emulated_bus = false".into(),
        );
    }
}

pub(super) fn check_sim(v: &mut Checks, s: &SimConfig) {
    if !(1..=64).contains(&s.oversample) {
        v.fail(
            "sim.oversample",
            format!(
                "expected an integer in [1, 64] truth steps per tick, got {}",
                s.oversample
            ),
        );
    }
    v.within(
        "sim.stiffness_factor",
        s.stiffness_factor,
        0.1,
        10.0,
        "a stiffness ratio",
    );
    v.within("sim.mass_factor", s.mass_factor, 0.1, 10.0, "a mass ratio");
    v.within(
        "sim.probe_noise_factor",
        s.probe_noise_factor,
        0.0,
        100.0,
        "a noise ratio",
    );
    v.within(
        "sim.idle_vibration_factor",
        s.idle_vibration_factor,
        0.0,
        1.0,
        "a fraction of the cut's vibration",
    );
    v.within(
        "sim.spindle_speed_wander",
        s.spindle_speed_wander,
        0.0,
        0.05,
        "a fraction of the set speed",
    );
    v.within(
        "sim.spindle_speed_wander_s",
        s.spindle_speed_wander_s,
        1e-3,
        1e3,
        "a correlation time",
    );
}

pub(super) fn check_runtime(v: &mut Checks, c: &Config) {
    if !(1..=99).contains(&c.realtime.priority) {
        v.fail(
            "realtime.priority",
            format!(
                "expected a SCHED_FIFO priority in [1, 99], got {}",
                c.realtime.priority
            ),
        );
    }
    let s = &c.supervisor;
    for (key, n) in [
        ("supervisor.probe_stale_cycles", s.probe_stale_cycles),
        ("supervisor.probe_stuck_cycles", s.probe_stuck_cycles),
        ("supervisor.limit_exceeded_cycles", s.limit_exceeded_cycles),
        (
            "supervisor.missed_deadline_streak",
            s.missed_deadline_streak,
        ),
        (
            "supervisor.vibration_window_cycles",
            s.vibration_window_cycles,
        ),
    ] {
        if n == 0 {
            v.fail(key, "expected a number of cycles >= 1, got 0".into());
        }
    }
    if !(s.vibration_limit_m.is_finite() && s.vibration_limit_m >= 0.0) {
        v.fail(
            "supervisor.vibration_limit_m",
            format!(
                "expected a displacement RMS in m, finite and >= 0 (0 = off), got {}",
                s.vibration_limit_m
            ),
        );
    }
    if let Err(e) = c.chatter.settings(c.controller.loop_rate_hz).check() {
        v.fail("chatter", e.0);
    }
    let t = &c.telemetry;
    if t.service_name.trim().is_empty() {
        v.fail(
            "telemetry.service_name",
            "expected a non-empty iceoryx2 service name".into(),
        );
    }
    if t.decimation == 0 {
        v.fail(
            "telemetry.decimation",
            "expected a decimation factor >= 1 (1 = every cycle), got 0".into(),
        );
    }
    if !(16..=1 << 22).contains(&t.ring_capacity) {
        v.fail(
            "telemetry.ring_capacity",
            format!(
                "expected a number of samples in [16, 4194304], got {}",
                t.ring_capacity
            ),
        );
    }
    let g = &c.gateway;
    if !g.endpoint.starts_with("opc.tcp://") {
        v.fail(
            "gateway.endpoint",
            format!("expected opc.tcp://HOST:PORT, got {:?}", g.endpoint),
        );
    }
    if !(g.offline_timeout_s.is_finite() && g.offline_timeout_s > 0.1) {
        v.fail(
            "gateway.offline_timeout_s",
            format!(
                "expected seconds > 0.1 (the update period), got {}",
                g.offline_timeout_s
            ),
        );
    }
}
