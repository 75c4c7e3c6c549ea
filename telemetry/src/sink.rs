//! The control loop's side of telemetry: turns each cycle's record into a [`TelemetrySample`]
//! and pushes it into the producer's ring (no allocation, no locks, no iceoryx2 call).

use super::ring::TelemetryProducer;
use super::sample::{
    AxisTelemetry, FLAG_CHATTER, FLAG_FORCE_SATURATED, FLAG_MEASUREMENT_USED, FLAG_PASSIVE,
    FLAG_PROBE_FAULT, FLAG_STROKE_LIMITED, TELEMETRY_AXES, TELEMETRY_MAX_STATES, TelemetrySample,
};
use lathe_control::chatter_detector::ChatterShared;
use lathe_control::{ControllerState, CycleRecord, TelemetrySink};
use std::sync::Arc;

/// A [`TelemetrySink`] over the producer end of the telemetry ring.
pub struct LoopTelemetry {
    producer: TelemetryProducer,
    force_limits_n: [f64; TELEMETRY_AXES],
    loop_rate_hz: f64,
    passive: bool,
    chatter: Option<Arc<ChatterShared>>,
    sample: TelemetrySample,
}

impl LoopTelemetry {
    /// Wraps `producer`; the force limits and loop rate are constant for a run.
    pub fn new(
        producer: TelemetryProducer,
        force_limits_n: [f64; TELEMETRY_AXES],
        loop_rate_hz: f64,
    ) -> Self {
        Self {
            producer,
            force_limits_n,
            loop_rate_hz,
            passive: false,
            chatter: None,
            sample: TelemetrySample::default(),
        }
    }

    /// Marks every sample as passive ([`FLAG_PASSIVE`]): the daemon runs with the output off.
    pub fn passive(mut self, passive: bool) -> Self {
        self.passive = passive;
        self
    }

    /// Carries the chatter detector's verdicts (`chatter_*`, [`FLAG_CHATTER`]) from `shared`.
    pub fn chatter(mut self, shared: Arc<ChatterShared>) -> Self {
        self.chatter = Some(shared);
        self
    }
}

impl TelemetrySink for LoopTelemetry {
    #[inline]
    fn push(&mut self, r: &CycleRecord<'_>) {
        let s = &mut self.sample;
        s.cycle = r.cycle;
        s.timestamp_ns = r.timestamp_ns;
        s.state = r.state as u32;
        s.fault_code = r.fault_code;
        s.missed_deadlines = r.missed_deadlines;
        s.wake_latency_ns = u32::try_from(r.wake_latency_ns).unwrap_or(u32::MAX);
        s.compute_ns = u32::try_from(r.compute_ns).unwrap_or(u32::MAX);
        s.loop_rate_hz = self.loop_rate_hz;
        s.spindle_speed_rpm = self.chatter.as_ref().map_or(0.0, |c| c.speed_rpm());
        for (i, axis) in s.axes.iter_mut().enumerate() {
            fill_axis(axis, r, i, self.force_limits_n[i]);
            axis.flags |= flag(self.passive, FLAG_PASSIVE);
            if let Some(c) = &self.chatter {
                let status = c.status(i);
                axis.chatter_frequency_hz = status.frequency_hz;
                axis.chatter_severity = status.severity;
                axis.chatter_since_ns = status.since_ns;
                axis.flags |= flag(status.detected, FLAG_CHATTER);
            }
        }
        self.producer.notify_state(s.state, s.fault_code);
        let _ = self.producer.push(s);
    }

    fn state(&mut self, state: ControllerState, fault_code: u32) {
        self.producer.notify_state(state as u32, fault_code);
    }
}

fn fill_axis(t: &mut AxisTelemetry, r: &CycleRecord<'_>, i: usize, force_limit_n: f64) {
    let o = &r.outputs[i];
    let reading = &r.reading.axes[i];
    let n = usize::from(o.n_states).min(TELEMETRY_MAX_STATES);
    t.measured_m = o.measured_m;
    t.states = [0.0; TELEMETRY_MAX_STATES];
    t.states[..n].copy_from_slice(&o.states[..n]);
    t.n_states = n as u32;
    t.flags = flag(o.measurement_used, FLAG_MEASUREMENT_USED)
        | flag(o.force_saturated, FLAG_FORCE_SATURATED)
        | flag(o.stroke_limited, FLAG_STROKE_LIMITED)
        | flag(reading.device_fault || !reading.fresh, FLAG_PROBE_FAULT);
    t.force_lqg_n = o.force_lqg_n;
    t.force_p_n = o.force_p_n;
    t.force_applied_n = r.command.force_n[i];
    t.force_limit_n = force_limit_n;
    t.estimated_cutting_force_n = o.estimated_cutting_force_n;
    t.estimated_disturbance_n = o.estimated_disturbance_n;
}

fn flag(on: bool, bit: u32) -> u32 {
    if on { bit } else { 0 }
}
