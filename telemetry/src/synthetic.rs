//! A synthetic publisher for tests and demos, without the daemon: a fake control loop at the
//! configured rate (absolute CLOCK_MONOTONIC deadlines, skip-ahead on a miss, like the daemon)
//! that pushes made-up but plausible samples through the real producer, ring and publisher.

use super::TelemetryError;
use super::publisher::{PublisherConfig, PublisherStats, spawn_publisher};
use super::ring::{PushOutcome, RingConfig, TelemetryProducer, telemetry_channel};
use super::sample::{
    AxisTelemetry, ControllerState, FLAG_FORCE_SATURATED, FLAG_MEASUREMENT_USED, TELEMETRY_AXES,
    TelemetrySample,
};
use lathe_control::clock::{NS_PER_S, monotonic_ns, sleep_until_ns};
use serde::Serialize;
use std::f64::consts::TAU;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Fault code the synthetic loop raises at `fault_after_s`.
pub const SYNTHETIC_FAULT_CODE: u32 = 7;
/// Cycles spent armed before running.
const ARMED_CYCLES: u64 = 100;
/// Tool natural frequency used for the fake vibration, Hz.
const TOOL_FREQUENCY_HZ: f64 = 835.3;
/// Actuator force limit in the fake samples, N.
const FORCE_LIMIT_N: f64 = 60.0;

/// Settings of the synthetic loop.
#[derive(Debug, Clone)]
pub struct SyntheticConfig {
    /// The iceoryx2 service name.
    pub service_name: String,
    /// Decimation and ring capacity.
    pub ring: RingConfig,
    /// Loop rate, Hz.
    pub loop_rate_hz: f64,
    /// Stop after this long, s (`None`: until shutdown).
    pub duration_s: Option<f64>,
    /// Raise a latched fault after this long, s.
    pub fault_after_s: Option<f64>,
    /// Drain period of the telemetry thread, ns.
    pub drain_period_ns: u64,
}

impl SyntheticConfig {
    /// 10 kHz on `service_name`, every cycle published, until shutdown.
    pub fn new(service_name: &str) -> Self {
        Self {
            service_name: service_name.to_string(),
            ring: RingConfig::default(),
            loop_rate_hz: 10_000.0,
            duration_s: None,
            fault_after_s: None,
            drain_period_ns: super::publisher::DEFAULT_DRAIN_PERIOD_NS,
        }
    }
}

/// What the synthetic loop did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SyntheticReport {
    /// Control cycles run (including the ones skipped after misses).
    pub cycles: u64,
    /// Samples queued in the ring.
    pub queued: u64,
    /// Samples dropped because the ring was full.
    pub ring_dropped: u64,
    /// Missed deadlines (cycles skipped).
    pub missed_deadlines: u64,
    /// Largest wake latency, ns.
    pub max_wake_latency_ns: u64,
    /// The telemetry thread's statistics.
    pub publisher: PublisherStats,
}

/// Runs the loop on the calling thread until `duration_s` or `shutdown`, then stops the
/// telemetry thread after it drained the ring.
pub fn run_synthetic(
    config: &SyntheticConfig,
    shutdown: &AtomicBool,
) -> Result<SyntheticReport, TelemetryError> {
    if !(config.loop_rate_hz.is_finite() && config.loop_rate_hz > 0.0) {
        return Err(TelemetryError::Config {
            key: "loop_rate_hz",
            reason: format!("expected a positive rate, got {}", config.loop_rate_hz),
        });
    }
    let (producer, consumer) = telemetry_channel(&config.ring)?;
    let mut publisher_config = PublisherConfig::new(&config.service_name);
    publisher_config.drain_period_ns = config.drain_period_ns;
    let stop_publisher = Arc::new(AtomicBool::new(false));
    let handle = spawn_publisher(publisher_config, consumer, Arc::clone(&stop_publisher))?;
    let mut report = control_loop(config, producer, shutdown, &handle);
    stop_publisher.store(true, Ordering::Release);
    report.publisher = handle
        .join()
        .map_err(|_| TelemetryError::ThreadPanicked("the telemetry publisher"))??;
    Ok(report)
}

/// The fake control loop; ends early if the telemetry thread ended (it failed to start).
fn control_loop(
    config: &SyntheticConfig,
    mut producer: TelemetryProducer,
    shutdown: &AtomicBool,
    publisher: &std::thread::JoinHandle<Result<PublisherStats, TelemetryError>>,
) -> SyntheticReport {
    let period_ns = (NS_PER_S as f64 / config.loop_rate_hz).round().max(1.0) as u64;
    let to_cycles = |s: f64| (s * config.loop_rate_hz).round() as u64;
    let end_cycle = config.duration_s.map(to_cycles);
    let fault_cycle = config.fault_after_s.map(to_cycles);
    let mut report = SyntheticReport::default();
    let mut fake = FakePlant::new(config.loop_rate_hz);
    let start_ns = monotonic_ns() + period_ns;
    let mut cycle = 0u64;
    while !shutdown.load(Ordering::Relaxed) && end_cycle.is_none_or(|end| cycle < end) {
        let deadline_ns = start_ns + cycle * period_ns;
        sleep_until_ns(deadline_ns);
        let wake_ns = monotonic_ns();
        let state = controller_state(cycle, fault_cycle);
        producer.notify_state(state as u32, fault_code(state));
        let mut sample = fake.sample(cycle, state);
        sample.timestamp_ns = wake_ns;
        sample.wake_latency_ns = clamp_u32(wake_ns.saturating_sub(deadline_ns));
        sample.missed_deadlines = report.missed_deadlines;
        sample.compute_ns = clamp_u32(monotonic_ns().saturating_sub(wake_ns));
        match producer.push(&sample) {
            PushOutcome::Queued => report.queued += 1,
            PushOutcome::Dropped => report.ring_dropped += 1,
            PushOutcome::Decimated => {}
        }
        report.max_wake_latency_ns = report
            .max_wake_latency_ns
            .max(wake_ns.saturating_sub(deadline_ns));
        let skipped = monotonic_ns().saturating_sub(deadline_ns) / period_ns;
        report.missed_deadlines += skipped;
        cycle += 1 + skipped;
        if cycle.is_multiple_of(1024) && publisher.is_finished() {
            break;
        }
    }
    producer.notify_state(ControllerState::Stopped as u32, 0);
    report.cycles = cycle;
    report
}

fn clamp_u32(v: u64) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}

fn controller_state(cycle: u64, fault_cycle: Option<u64>) -> ControllerState {
    if fault_cycle.is_some_and(|f| cycle >= f) {
        ControllerState::Faulted
    } else if cycle < ARMED_CYCLES {
        ControllerState::Armed
    } else {
        ControllerState::Running
    }
}

fn fault_code(state: ControllerState) -> u32 {
    if state == ControllerState::Faulted {
        SYNTHETIC_FAULT_CODE
    } else {
        0
    }
}

/// Made-up tool motion and forces: a beating vibration near the tool's natural frequency, a
/// noisy probe, an LQG + P force that saturates on the peaks.
struct FakePlant {
    dt_s: f64,
    noise: u64,
}

impl FakePlant {
    fn new(loop_rate_hz: f64) -> Self {
        Self {
            dt_s: 1.0 / loop_rate_hz,
            noise: 0x2545_f491_4f6c_dd1d,
        }
    }

    /// Uniform noise in [-1, 1) (xorshift64).
    fn noise(&mut self) -> f64 {
        self.noise ^= self.noise << 13;
        self.noise ^= self.noise >> 7;
        self.noise ^= self.noise << 17;
        (self.noise >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    fn sample(&mut self, cycle: u64, state: ControllerState) -> TelemetrySample {
        let t = cycle as f64 * self.dt_s;
        let mut s = TelemetrySample {
            cycle,
            state: state as u32,
            fault_code: fault_code(state),
            loop_rate_hz: 1.0 / self.dt_s,
            ..TelemetrySample::default()
        };
        let active = state == ControllerState::Running;
        for axis in 0..TELEMETRY_AXES {
            s.axes[axis] = self.axis(t, axis, active);
        }
        s
    }

    fn axis(&mut self, t: f64, axis: usize, active: bool) -> AxisTelemetry {
        let amplitude_m = [2.0e-6, 1.0e-6][axis] * (1.0 + 0.5 * (TAU * 3.0 * t).sin());
        let phase = TAU * TOOL_FREQUENCY_HZ * t;
        let x_m = amplitude_m * phase.sin();
        let v_m_s = amplitude_m * TAU * TOOL_FREQUENCY_HZ * phase.cos();
        let cutting_n = [220.0, 140.0][axis] * (1.0 + 0.1 * (TAU * 7.0 * t).sin());
        let lqg_n = if active {
            -2.0e7 * x_m - 4.0e3 * v_m_s
        } else {
            0.0
        };
        let p_n = if active { -5.0e6 * x_m } else { 0.0 };
        let applied_n = (lqg_n + p_n).clamp(-FORCE_LIMIT_N, FORCE_LIMIT_N);
        let saturated = active && applied_n != lqg_n + p_n;
        let disturbance_n = 5.0 * self.noise();
        let mut states = [0.0; super::TELEMETRY_MAX_STATES];
        states[..6].copy_from_slice(&[x_m, v_m_s, cutting_n, 0.5 * cutting_n, 0.0, disturbance_n]);
        AxisTelemetry {
            measured_m: x_m + 2.0e-8 * self.noise(),
            states,
            n_states: 6,
            flags: FLAG_MEASUREMENT_USED | if saturated { FLAG_FORCE_SATURATED } else { 0 },
            force_lqg_n: lqg_n,
            force_p_n: p_n,
            force_applied_n: applied_n,
            force_limit_n: FORCE_LIMIT_N,
            estimated_cutting_force_n: cutting_n,
            estimated_disturbance_n: disturbance_n,
            ..AxisTelemetry::default()
        }
    }
}
