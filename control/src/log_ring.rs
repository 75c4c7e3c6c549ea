//! Logging from the control thread without locks or allocation: the thread pushes small `Copy`
//! events into a lock-free single-producer ring; a logger thread drains it and emits `tracing`
//! events (filtered by RUST_LOG like every other log).

use crate::supervisor::{ControllerState, Fault};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// What the control thread has to say.
#[derive(Debug, Clone, PartialEq)]
pub enum LogEvent {
    /// The state machine moved.
    State {
        /// Cycle number.
        cycle: u64,
        /// New state.
        to: ControllerState,
    },
    /// A fault was latched.
    Fault {
        /// Cycle number.
        cycle: u64,
        /// The fault.
        fault: Fault,
    },
    /// Deadlines were missed.
    Missed {
        /// Cycle number.
        cycle: u64,
        /// Deadlines skipped.
        missed: u64,
        /// How late the cycle finished, ns past its next deadline.
        late_ns: u64,
    },
    /// A fault reset was honoured (true) or refused because nothing was latched (false).
    Reset {
        /// Cycle number.
        cycle: u64,
        /// Whether it took effect.
        done: bool,
    },
}

/// The control thread's end.
pub struct LogProducer {
    ring: rtrb::Producer<LogEvent>,
    dropped: Arc<AtomicU64>,
}

impl LogProducer {
    /// Pushes an event; when the ring is full the event is dropped and counted. Never blocks.
    #[inline]
    pub fn push(&mut self, event: LogEvent) {
        if self.ring.push(event).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// A ring of `capacity` events: the producer for the control thread and a logger thread.
pub fn spawn_logger(
    capacity: usize,
    stop: Arc<AtomicBool>,
) -> std::io::Result<(LogProducer, std::thread::JoinHandle<()>)> {
    let (producer, consumer) = rtrb::RingBuffer::new(capacity);
    let dropped = Arc::new(AtomicU64::new(0));
    let dropped_seen = Arc::clone(&dropped);
    let handle = std::thread::Builder::new()
        .name("lathe-avc-log".into())
        .spawn(move || drain(consumer, &stop, &dropped_seen))?;
    Ok((
        LogProducer {
            ring: producer,
            dropped,
        },
        handle,
    ))
}

fn drain(mut consumer: rtrb::Consumer<LogEvent>, stop: &AtomicBool, dropped: &AtomicU64) {
    let mut missed = MissSummary::default();
    let mut reported_drops = 0;
    loop {
        let stopping = stop.load(Ordering::Acquire);
        while let Ok(event) = consumer.pop() {
            emit(event, &mut missed);
        }
        missed.flush_if_due();
        let drops = dropped.load(Ordering::Relaxed);
        if drops > reported_drops {
            tracing::warn!(
                "the control thread's log ring was full: {} events dropped",
                drops - reported_drops
            );
            reported_drops = drops;
        }
        if stopping && consumer.is_empty() {
            missed.flush();
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn emit(event: LogEvent, missed: &mut MissSummary) {
    match event {
        LogEvent::State { cycle, to } => tracing::info!(cycle, "controller state: {to:?}"),
        LogEvent::Fault { cycle, fault } => tracing::error!(
            cycle,
            code = fault.code(),
            "FAULT latched, actuators at zero force: {fault}"
        ),
        LogEvent::Missed {
            cycle,
            missed: n,
            late_ns,
        } => missed.add(cycle, n, late_ns),
        LogEvent::Reset { cycle, done: true } => tracing::warn!(cycle, "fault reset: re-arming"),
        LogEvent::Reset { cycle, done: false } => {
            tracing::info!(cycle, "reset requested but no fault is latched")
        }
    }
}

/// Deadline misses are summarized once a second instead of logged one by one.
#[derive(Default)]
struct MissSummary {
    events: u64,
    deadlines: u64,
    worst_late_ns: u64,
    last_cycle: u64,
    last_flush: Option<std::time::Instant>,
}

impl MissSummary {
    fn add(&mut self, cycle: u64, missed: u64, late_ns: u64) {
        if self.events == 0 && self.last_flush.is_none() {
            tracing::warn!(
                cycle,
                "first missed deadline: {missed} skipped, {:.1} us late",
                late_ns as f64 / 1e3
            );
            self.last_flush = Some(std::time::Instant::now());
            return;
        }
        self.events += 1;
        self.deadlines += missed;
        self.worst_late_ns = self.worst_late_ns.max(late_ns);
        self.last_cycle = cycle;
    }

    fn flush_if_due(&mut self) {
        if self
            .last_flush
            .is_some_and(|t| t.elapsed() >= Duration::from_secs(1))
        {
            self.flush();
        }
    }

    fn flush(&mut self) {
        if self.events > 0 {
            tracing::warn!(
                cycle = self.last_cycle,
                "{} late cycles ({} deadlines skipped) in the last second, worst {:.1} us late",
                self.events,
                self.deadlines,
                self.worst_late_ns as f64 / 1e3
            );
        }
        self.events = 0;
        self.deadlines = 0;
        self.worst_late_ns = 0;
        self.last_flush = Some(std::time::Instant::now());
    }
}
