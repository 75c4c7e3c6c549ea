//! Validation of the timing: the timeouts against the frames' time on the bus, and the
//! probe-timed cycle's window and drift tolerance.

use super::{AmplifierApply, CanConfig, ConfigError, MAX_NODE_TIME_US, MAX_TIME_DILATION, push};
use crate::can::wire::CycleMode;

impl CanConfig {
    pub(super) fn check_timing(&self, errors: &mut Vec<ConfigError>) {
        let budget = self.cycle_budget();
        let reply_us = budget.sync_then_tpdo_s() * 1e6;
        if self.cycle == CycleMode::Sync && f64::from(self.tpdo_timeout_us) < reply_us {
            push(
                errors,
                "tpdo_timeout_us",
                format!(
                    "{} us is shorter than SYNC plus TPDO on the wire ({reply_us:.1} us worst case): every TPDO would be late",
                    self.tpdo_timeout_us
                ),
            );
        }
        for (key, us) in [
            ("amplifier_processing_us", self.amplifier_processing_us),
            ("compute_allowance_us", self.compute_allowance_us),
        ] {
            if us > MAX_NODE_TIME_US {
                push(
                    errors,
                    key,
                    format!(
                        "{us} us is beyond {MAX_NODE_TIME_US} us: no usable amplifier or daemon takes that long"
                    ),
                );
            }
        }
        self.check_probe_cycle(errors);
        if self.heartbeat_period_ms == 0 {
            push(
                errors,
                "heartbeat_period_ms",
                "0 disables heartbeats, but the daemon monitors them".to_owned(),
            );
        }
        if self.heartbeat_timeout_ms <= self.heartbeat_period_ms {
            push(
                errors,
                "heartbeat_timeout_ms",
                format!(
                    "{} ms must exceed heartbeat_period_ms ({} ms), or every heartbeat is late",
                    self.heartbeat_timeout_ms, self.heartbeat_period_ms
                ),
            );
        }
    }

    pub(super) fn check_probe_cycle(&self, errors: &mut Vec<ConfigError>) {
        if self.time_dilation == 0 || self.time_dilation > MAX_TIME_DILATION {
            push(
                errors,
                "time_dilation",
                format!(
                    "{} is outside 1..={MAX_TIME_DILATION} (1 = real time)",
                    self.time_dilation
                ),
            );
        } else if self.time_dilation > 1 && !self.emulated_bus {
            push(
                errors,
                "time_dilation",
                format!(
                    "{} slows the CAN clocks down, which only a bus inside a software-emulated machine may do: set emulated_bus = true, or 1 on a real bus",
                    self.time_dilation
                ),
            );
        }
        if !self.listen_before_talk && !self.emulated_bus {
            push(
                errors,
                "listen_before_talk",
                "false lets a starting daemon send before it listened for another master, and its first frame stops that master's cut: only a test may do that (emulated_bus = true)".to_owned(),
            );
        }
        let (late, early) = (self.probe_late_fraction, self.probe_early_fraction);
        for (key, f) in [
            ("probe_late_fraction", late),
            ("probe_early_fraction", early),
        ] {
            if !(f > 0.0 && f < 1.0) {
                push(
                    errors,
                    key,
                    format!("{f} is outside (0, 1) (a fraction of the loop period)"),
                );
            }
        }
        if late + early >= 1.0 {
            push(
                errors,
                "probe_early_fraction",
                format!(
                    "probe_late_fraction + probe_early_fraction = {} must stay below 1, or the windows of two cycles overlap",
                    late + early
                ),
            );
        }
        let ppm = self.probe_drift_tolerance_ppm;
        if !(ppm > 0.0 && ppm <= 100_000.0) {
            push(
                errors,
                "probe_drift_tolerance_ppm",
                format!("{ppm} is outside (0, 100000] ppm"),
            );
        }
        if self.probe_lost_cycles == 0 || self.probe_lost_cycles > 1000 {
            push(
                errors,
                "probe_lost_cycles",
                format!("{} is outside 1..=1000 cycles", self.probe_lost_cycles),
            );
        }
        if self.cycle == CycleMode::Probe && self.amplifier_apply != AmplifierApply::Arrival {
            push(
                errors,
                "amplifier_apply",
                "\"sync\" needs a SYNC to latch at, and a probe-timed cycle (cycle = \"probe\") sends none: use \"arrival\"".to_owned(),
            );
        }
    }
}
