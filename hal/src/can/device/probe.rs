//! The probe node's side of the emulator: it samples the plant on SYNC, or on its own clock in
//! a probe-timed cycle, and answers with its TPDO.

use super::{DeviceAction, DeviceEmulator};
use crate::AXES;
use crate::can::codec::{NmtState, Node, ProbeSample, ProbeStatus};
use crate::can::wire::CycleMode;

impl DeviceEmulator {
    /// Probe-timed cycle: the probe samples every `period_ns` (the loop period) off by
    /// `drift_ppm` on its own clock: its period is `period_ns x (1 + drift_ppm 1e-6)`.
    pub fn set_probe_clock(&mut self, period_ns: u64, drift_ppm: f64) {
        let period = period_ns as f64 * (1.0 + drift_ppm * 1e-6);
        self.sample_period_ns = (period.is_finite() && period >= 1.0).then_some(period);
        self.report.probe_drift_ppm = drift_ppm;
    }

    /// Whether the probe's sampling clock is set (probe-timed cycle).
    pub fn has_probe_clock(&self) -> bool {
        self.sample_period_ns.is_some()
    }

    /// Probe-timed cycle: the probe samples when its clock says so (and arms its clock when
    /// it became operational).
    pub(super) fn run_probe_clock(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        let Some(period) = self.sample_period_ns else {
            return;
        };
        if self.cycle != CycleMode::Probe
            || self.silent
            || self.probe_clock_stopped
            || self.state(Node::Probe) != NmtState::Operational
        {
            self.next_sample_ns = None;
            return;
        }
        let Some(mut due) = self.next_sample_ns else {
            self.next_sample_ns = Some(now_ns as f64 + period);
            return;
        };
        if due + period < now_ns as f64 {
            // Behind by more than a period (the emulator's process stalled): the samples it
            // missed go out now, late, as a real probe's frames would after a blocked bus.
            // Its clock keeps its phase: a probe's clock does not jump because its frames
            // were late.
            self.report.probe_clock_stalls += 1;
        }
        while due <= now_ns as f64 && !self.probe_clock_stopped && !self.silent {
            let k = self.report.probe_samples;
            self.report.probe_samples += 1;
            self.sample(k, due as u64, out);
            due += if self.faults.early_tpdo_after == Some(k) {
                self.mark("the next TPDO half a period early", k);
                0.5 * period
            } else {
                period
            };
        }
        self.next_sample_ns = Some(due);
    }

    pub(super) fn on_sync(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if self.cycle == CycleMode::Probe {
            // A probe-timed probe answers no SYNC (and none should be on the bus).
            self.report.ignored_frames += 1;
            return;
        }
        let k = self.report.syncs;
        self.report.syncs += 1;
        self.sample(k, now_ns, out);
    }

    /// Sample `k` at `now_ns` (a SYNC, or the probe's own clock): the plant runs one tick to
    /// it, the latched command acts (sync mode), the probe answers.
    pub(super) fn sample(&mut self, k: u64, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if k > 0 {
            self.advance_plant();
        }
        let sample_s = self.plant.time_s();
        self.apply_latched_command(now_ns, sample_s);
        self.new_command = false;
        self.last_sync = Some((now_ns, sample_s));
        if self.inject_faults(k, out) {
            return;
        }
        // Sample every SYNC (the probe's noise stream then matches the simulated backend's,
        // which samples every cycle); answer only when operational.
        let mut sample = self.read_probe();
        if self.state(Node::Probe) != NmtState::Operational {
            return;
        }
        sample.counter = self
            .stale_counter
            .unwrap_or_else(|| self.tpdo_counter.next_value());
        self.send_spoofed_tpdo(&sample, k, out);
        self.send_tpdo(sample, k, out);
        self.faults_after_tpdo(k, out);
    }

    /// The probe's reading of both axes; its counter is set only when the probe answers.
    fn read_probe(&mut self) -> ProbeSample {
        let readings = [self.plant.probe(0), self.plant.probe(1)];
        ProbeSample {
            displacement_m: [readings[0].displacement_m, readings[1].displacement_m],
            status: ProbeStatus {
                range_error: [readings[0].device_fault, readings[1].device_fault],
                sensor_fault: self.sensor_fault,
            },
            counter: 0,
        }
    }

    /// The probe's TPDO (twice for [`super::DeviceFaults::duplicate_tpdo_after`]).
    fn send_tpdo(&mut self, sample: ProbeSample, k: u64, out: &mut Vec<DeviceAction>) {
        // NaN cannot come out of the plant's probe; a refused sample is simply not sent.
        let Ok(encoded) = self.codec.encode_tpdo(&sample) else {
            return;
        };
        out.push(DeviceAction::Send(encoded.frame));
        self.last_tpdo_counter = Some(sample.counter);
        self.report.tpdos_sent += 1;
        if self.faults.duplicate_tpdo_after == Some(k) {
            out.push(DeviceAction::Send(encoded.frame));
            self.mark("TPDO sent twice", k);
        }
    }

    /// The plant runs one tick, to this SYNC, with the commands scheduled so far.
    pub(super) fn advance_plant(&mut self) {
        if !self.new_command {
            self.report.ticks_without_new_rpdo += 1;
        }
        if self.state(Node::Amplifier) != NmtState::Operational {
            // A stopped or rebooted amplifier outputs nothing.
            let now_s = self.plant.time_s();
            self.plant.schedule_force(now_s, [0.0; AXES]);
        }
        self.plant.advance();
        let truth = self.plant.last_truth();
        let x = [truth[0].displacement_m, truth[1].displacement_m];
        self.stats.push(x);
        if let Some(trace) = self.trace.as_mut() {
            trace.push(x);
        }
    }
}
