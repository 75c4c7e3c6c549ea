//! The control thread's side of telemetry: a lock-free single-producer single-consumer ring
//! (`rtrb`, allocated once when the channel is made) and an atomic controller state cell.
//!
//! [`TelemetryProducer::push`] and [`TelemetryProducer::notify_state`] are real-time safe: they
//! never allocate, lock, block or make a system call (tests/telemetry_alloc.rs counts
//! allocations over pushes into a full ring). The [`TelemetryConsumer`] is drained by the
//! telemetry thread ([`crate::spawn_publisher`]).

use super::TelemetryError;
use super::sample::{TELEMETRY_SAMPLE_VERSION, TelemetrySample};
use lathe_control::clock::realtime_ns;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// What [`TelemetryProducer::push`] did with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PushOutcome {
    /// Queued for publication.
    Queued,
    /// Skipped by decimation (not a loss: `sequence` does not advance).
    Decimated,
    /// The ring was full: dropped and counted in `dropped_samples`.
    Dropped,
}

/// State shared by the two ends (atomics only).
#[derive(Debug)]
struct Shared {
    /// `state << 32 | fault_code`, written by the control thread.
    state_and_fault: AtomicU64,
    /// Number of changes of `state_and_fault`; the publisher turns each new value into events.
    state_changes: AtomicU64,
    /// Samples dropped because the ring was full (mirror of the producer's counter).
    dropped: AtomicU64,
    /// Samples offered to the ring after decimation (mirror of the producer's counter).
    offered: AtomicU64,
}

/// A controller state report as seen by the telemetry thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateReport {
    /// Number of [`TelemetryProducer::notify_state`] calls that changed the value so far.
    pub changes: u64,
    /// Controller state (wire value of [`super::ControllerState`]).
    pub state: u32,
    /// Fault code, 0 for none.
    pub fault_code: u32,
}

/// The control thread's end. Move it into the control thread (it is `Send`); only that thread
/// may call it.
///
/// Decimation is applied here: with `decimation = n`, one call in `n` (the first, then every
/// n-th) is queued and the others return [`PushOutcome::Decimated`].
#[derive(Debug)]
pub struct TelemetryProducer {
    ring: rtrb::Producer<TelemetrySample>,
    shared: Arc<Shared>,
    decimation: u32,
    cycles_to_next: u32,
    sequence: u64,
    dropped: u64,
    run_id: u64,
}

/// The telemetry thread's end, handed to [`crate::spawn_publisher`].
#[derive(Debug)]
pub struct TelemetryConsumer {
    ring: rtrb::Consumer<TelemetrySample>,
    shared: Arc<Shared>,
    capacity: usize,
}

/// The ring between the control thread and the telemetry thread (`[telemetry]`'s `decimation`
/// and `ring_capacity`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RingConfig {
    /// Publish every n-th cycle (1 = every cycle).
    pub decimation: u32,
    /// Samples buffered between the control thread and the publisher.
    pub ring_capacity: u32,
}

impl Default for RingConfig {
    /// Every cycle, 16384 samples (the configuration's defaults).
    fn default() -> Self {
        Self {
            decimation: 1,
            ring_capacity: 16384,
        }
    }
}

/// Makes the ring (this allocates `ring_capacity` samples, once) and its two ends.
pub fn telemetry_channel(
    config: &RingConfig,
) -> Result<(TelemetryProducer, TelemetryConsumer), TelemetryError> {
    if config.decimation == 0 {
        return Err(TelemetryError::Config {
            key: "telemetry.decimation",
            reason: "expected a decimation factor >= 1 (1 = every cycle), got 0".into(),
        });
    }
    if config.ring_capacity == 0 {
        return Err(TelemetryError::Config {
            key: "telemetry.ring_capacity",
            reason: "expected a ring of at least one sample, got 0".into(),
        });
    }
    let capacity = config.ring_capacity as usize;
    let (ring_tx, ring_rx) = rtrb::RingBuffer::new(capacity);
    let shared = Arc::new(Shared {
        state_and_fault: AtomicU64::new(0),
        state_changes: AtomicU64::new(0),
        dropped: AtomicU64::new(0),
        offered: AtomicU64::new(0),
    });
    let producer = TelemetryProducer {
        ring: ring_tx,
        shared: Arc::clone(&shared),
        decimation: config.decimation,
        cycles_to_next: 1,
        sequence: 0,
        dropped: 0,
        run_id: realtime_ns(),
    };
    let consumer = TelemetryConsumer {
        ring: ring_rx,
        shared,
        capacity,
    };
    Ok((producer, consumer))
}

impl TelemetryProducer {
    /// Offers one control cycle's sample; call it once per cycle from the control thread.
    ///
    /// Copies the sample into the ring, overwriting `sequence`, `dropped_samples`, `run_id`,
    /// `version` and `decimation` (the caller fills the rest). Never allocates or blocks: a full
    /// ring drops the sample and counts it.
    #[inline]
    pub fn push(&mut self, sample: &TelemetrySample) -> PushOutcome {
        if self.cycles_to_next > 1 {
            self.cycles_to_next -= 1;
            return PushOutcome::Decimated;
        }
        self.cycles_to_next = self.decimation;
        let mut s = *sample;
        s.sequence = self.sequence;
        s.dropped_samples = self.dropped;
        s.run_id = self.run_id;
        s.version = TELEMETRY_SAMPLE_VERSION;
        s.decimation = self.decimation;
        self.sequence += 1;
        self.shared.offered.store(self.sequence, Ordering::Relaxed);
        match self.ring.push(s) {
            Ok(()) => PushOutcome::Queued,
            Err(_) => {
                self.dropped += 1;
                self.shared.dropped.store(self.dropped, Ordering::Relaxed);
                PushOutcome::Dropped
            }
        }
    }

    /// Reports the controller state and fault code; the telemetry thread turns a change into an
    /// iceoryx2 event within about one drain period. Lock-free (two atomic operations); calling
    /// it every cycle with an unchanged value costs one atomic swap and emits nothing.
    #[inline]
    pub fn notify_state(&self, state: u32, fault_code: u32) {
        let packed = (u64::from(state) << 32) | u64::from(fault_code);
        let previous = self.shared.state_and_fault.swap(packed, Ordering::AcqRel);
        if previous != packed {
            self.shared.state_changes.fetch_add(1, Ordering::Release);
        }
    }

    /// Samples dropped so far because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Identifier of this run, carried in every sample's `run_id`.
    pub fn run_id(&self) -> u64 {
        self.run_id
    }
}

impl TelemetryConsumer {
    /// Takes the oldest queued sample, if any.
    #[inline]
    pub fn pop(&mut self) -> Option<TelemetrySample> {
        self.ring.pop().ok()
    }

    /// Number of samples waiting in the ring.
    pub fn queued(&self) -> usize {
        self.ring.slots()
    }

    /// Ring capacity, samples.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The latest controller state report.
    pub fn state_report(&self) -> StateReport {
        let changes = self.shared.state_changes.load(Ordering::Acquire);
        let packed = self.shared.state_and_fault.load(Ordering::Acquire);
        StateReport {
            changes,
            state: (packed >> 32) as u32,
            fault_code: packed as u32,
        }
    }

    /// Samples dropped so far in the ring.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Samples offered to the ring so far (after decimation).
    pub fn offered(&self) -> u64 {
        self.shared.offered.load(Ordering::Relaxed)
    }

    /// True once the producer is gone (the control thread ended).
    pub fn producer_gone(&self) -> bool {
        self.ring.is_abandoned()
    }
}
