//! How the detector runs beside the control thread without touching its timing: the control
//! thread's telemetry sink is wrapped in a [`ChatterTap`] that pushes each cycle's probe
//! readings into a lock-free ring (16 bytes and a timestamp, never blocking: a full ring drops
//! and counts); a non-real-time thread drains the ring through the [`ChatterDetector`] and
//! writes the verdicts into [`ChatterShared`], whose atomics the telemetry sample reads.
//!
//! [`ChatterDetector`]: super::ChatterDetector

use super::ChatterStatus;
use crate::control_loop::{CycleRecord, TelemetrySink};
use crate::supervisor::ControllerState;
use lathe_hal::AXES;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// One cycle's probe readings for the detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeSample {
    /// The control cycle.
    pub cycle: u64,
    /// When the cycle woke, CLOCK_MONOTONIC ns.
    pub timestamp_ns: u64,
    /// The reading per axis, m (the last usable one held over a cycle without one).
    pub displacement_m: [f64; AXES],
    /// Whether the cycle's command drove the actuators (false: zero force, a fault or passive).
    pub driving: bool,
}

/// One axis's published verdict.
#[derive(Debug, Default)]
struct AxisShared {
    detected: AtomicBool,
    frequency_hz: AtomicU64,
    severity: AtomicU64,
    since_ns: AtomicU64,
}

/// The detector's verdicts and the spindle speed it is told, shared between the detector's
/// thread (writes the verdicts), the telemetry sink (reads them) and the supervisor (writes
/// a speed the CNC or the gateway sent). Atomics only: reading never blocks.
#[derive(Debug, Default)]
pub struct ChatterShared {
    axes: [AxisShared; AXES],
    /// A requested spindle speed, rev/min as f64 bits; 0 when none is waiting.
    speed_request: AtomicU64,
    /// The spindle speed the daemon was told last (configured, or requested), rev/min bits.
    speed_rpm: AtomicU64,
}

/// One axis's verdict as [`ChatterShared`] holds it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PublishedStatus {
    /// Whether the axis chatters.
    pub detected: bool,
    /// The detector's frequency, Hz.
    pub frequency_hz: f64,
    /// The detector's severity.
    pub severity: f64,
    /// CLOCK_MONOTONIC ns of the reading the episode began at; 0 while none runs.
    pub since_ns: u64,
}

impl ChatterShared {
    /// The verdicts of a detector told the spindle turns at `spindle_speed_rpm`.
    pub fn new(spindle_speed_rpm: f64) -> Self {
        let s = Self::default();
        s.speed_rpm
            .store(spindle_speed_rpm.to_bits(), Ordering::Relaxed);
        s
    }

    /// The spindle speed the daemon was told last (configured, or requested), rev/min.
    pub fn speed_rpm(&self) -> f64 {
        f64::from_bits(self.speed_rpm.load(Ordering::Relaxed))
    }

    /// Publishes `status` of `axis`; `since_ns` the episode's start (0: none).
    pub fn publish(&self, axis: usize, status: &ChatterStatus, since_ns: u64) {
        let Some(a) = self.axes.get(axis) else {
            return;
        };
        a.frequency_hz
            .store(status.frequency_hz.to_bits(), Ordering::Relaxed);
        a.severity
            .store(status.severity.to_bits(), Ordering::Relaxed);
        a.since_ns.store(since_ns, Ordering::Relaxed);
        a.detected.store(status.detected, Ordering::Release);
    }

    /// The verdict of `axis` (default for an axis out of range).
    pub fn status(&self, axis: usize) -> PublishedStatus {
        let Some(a) = self.axes.get(axis) else {
            return PublishedStatus::default();
        };
        let detected = a.detected.load(Ordering::Acquire);
        PublishedStatus {
            detected,
            frequency_hz: f64::from_bits(a.frequency_hz.load(Ordering::Relaxed)),
            severity: f64::from_bits(a.severity.load(Ordering::Relaxed)),
            since_ns: a.since_ns.load(Ordering::Relaxed),
        }
    }

    /// Asks the detector to take `rpm` as the spindle speed (the CNC's or the gateway's word).
    pub fn request_speed_rpm(&self, rpm: f64) {
        let rpm = if rpm.is_finite() { rpm.max(0.0) } else { 0.0 };
        self.speed_rpm.store(rpm.to_bits(), Ordering::Relaxed);
        // 0 means "none waiting": a stopped spindle is sent as the smallest positive value.
        let rpm = if rpm == 0.0 { f64::MIN_POSITIVE } else { rpm };
        self.speed_request.store(rpm.to_bits(), Ordering::Release);
    }

    /// The speed requested since the last call, if any.
    pub fn take_speed_request_rpm(&self) -> Option<f64> {
        let bits = self.speed_request.swap(0, Ordering::AcqRel);
        (bits != 0).then(|| f64::from_bits(bits))
    }
}

/// A telemetry sink that also feeds the detector's ring (module documentation); `S` the sink
/// it wraps.
pub struct ChatterTap<S> {
    inner: S,
    ring: rtrb::Producer<ProbeSample>,
    held_m: [f64; AXES],
    dropped: Arc<AtomicU64>,
}

/// The detector's end of the ring: the samples and the count the tap dropped (ring full).
pub struct ChatterFeed {
    /// The samples, oldest first.
    pub ring: rtrb::Consumer<ProbeSample>,
    /// Samples the tap could not push.
    pub dropped: Arc<AtomicU64>,
}

impl<S: TelemetrySink> ChatterTap<S> {
    /// Wraps `inner`; the ring holds `capacity` samples (the detector thread's slack).
    pub fn new(inner: S, capacity: usize) -> (Self, ChatterFeed) {
        let (producer, consumer) = rtrb::RingBuffer::new(capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let tap = Self {
            inner,
            ring: producer,
            held_m: [0.0; AXES],
            dropped: Arc::clone(&dropped),
        };
        (
            tap,
            ChatterFeed {
                ring: consumer,
                dropped,
            },
        )
    }
}

impl<S: TelemetrySink> TelemetrySink for ChatterTap<S> {
    #[inline]
    fn push(&mut self, record: &CycleRecord<'_>) {
        for (held, out) in self.held_m.iter_mut().zip(record.outputs) {
            if out.measured_m.is_finite() {
                *held = out.measured_m;
            }
        }
        let sample = ProbeSample {
            cycle: record.cycle,
            timestamp_ns: record.timestamp_ns,
            displacement_m: self.held_m,
            driving: record.command.enable,
        };
        if self.ring.push(sample).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        self.inner.push(record);
    }

    fn state(&mut self, state: ControllerState, fault_code: u32) {
        self.inner.state(state, fault_code);
    }
}
