//! Sequence-gap accounting for subscribers.
//!
//! Within one run of the publisher (`run_id`), `sequence` advances by exactly 1 per sample, so
//! any jump is a loss: in the daemon's ring (then `dropped_samples` grows by the same amount) or
//! in this subscriber's iceoryx2 buffer. A new `run_id` (or a sequence that goes back) is a
//! publisher restart: accounting starts again from the new run's first sample, without a gap.

use super::sample::TelemetrySample;
use serde::Serialize;

/// Ranges kept for the final report; later ones are only counted.
const MAX_RANGES: usize = 1000;

/// Missing sequence numbers `first..=last` in one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct GapRange {
    /// Run in which the samples went missing.
    pub run_id: u64,
    /// First missing sequence number.
    pub first: u64,
    /// Last missing sequence number.
    pub last: u64,
}

impl GapRange {
    /// Number of missing samples.
    pub fn len(&self) -> u64 {
        self.last - self.first + 1
    }

    /// Never true (a range holds at least one sample); here for clippy's `len` convention.
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// What one received sample meant for the accounting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observation {
    /// The first sample seen.
    First,
    /// The expected next sample.
    InOrder,
    /// Samples were missing before this one.
    Gap(GapRange),
    /// The publisher restarted (new `run_id`, or the sequence went back).
    Restart {
        /// Previous run.
        previous_run_id: u64,
    },
    /// A sequence number already seen in this run (should not happen).
    Duplicate,
}

/// Counts received samples, gaps and restarts.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GapTracker {
    run_id: Option<u64>,
    next_sequence: u64,
    first_dropped_in_run: u64,
    last_dropped_in_run: u64,
    /// Samples received.
    pub received: u64,
    /// Samples missing (sum of the gap lengths).
    pub missing: u64,
    /// Number of gaps.
    pub gaps: u64,
    /// Publisher restarts seen.
    pub restarts: u64,
    /// Duplicate sequence numbers seen.
    pub duplicates: u64,
    /// Ring drops reported by the publisher over the runs seen (from `dropped_samples`).
    pub ring_drops_reported: u64,
    /// The first `MAX_RANGES` gaps.
    pub ranges: Vec<GapRange>,
}

impl GapTracker {
    /// A tracker that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Accounts for one received sample.
    pub fn observe(&mut self, s: &TelemetrySample) -> Observation {
        self.received += 1;
        let Some(run_id) = self.run_id else {
            self.start_run(s);
            return Observation::First;
        };
        if s.run_id != run_id || s.sequence + 1 < self.next_sequence {
            self.close_run();
            self.restarts += 1;
            self.start_run(s);
            return Observation::Restart {
                previous_run_id: run_id,
            };
        }
        self.last_dropped_in_run = s.dropped_samples;
        if s.sequence < self.next_sequence {
            self.duplicates += 1;
            return Observation::Duplicate;
        }
        let expected = self.next_sequence;
        self.next_sequence = s.sequence + 1;
        if s.sequence == expected {
            return Observation::InOrder;
        }
        let range = GapRange {
            run_id,
            first: expected,
            last: s.sequence - 1,
        };
        self.record(range);
        Observation::Gap(range)
    }

    fn start_run(&mut self, s: &TelemetrySample) {
        self.run_id = Some(s.run_id);
        self.next_sequence = s.sequence + 1;
        self.first_dropped_in_run = s.dropped_samples;
        self.last_dropped_in_run = s.dropped_samples;
    }

    fn close_run(&mut self) {
        self.ring_drops_reported += self.last_dropped_in_run - self.first_dropped_in_run;
    }

    fn record(&mut self, range: GapRange) {
        self.gaps += 1;
        self.missing += range.len();
        if self.ranges.len() < MAX_RANGES {
            self.ranges.push(range);
        }
    }

    /// Ring drops reported so far, including the current run.
    pub fn ring_drops(&self) -> u64 {
        self.ring_drops_reported + (self.last_dropped_in_run - self.first_dropped_in_run)
    }

    /// Sequence number of the last in-order sample of the current run, if any.
    pub fn last_sequence(&self) -> Option<u64> {
        self.run_id.map(|_| self.next_sequence - 1)
    }

    /// The current run id, if any sample was seen.
    pub fn run_id(&self) -> Option<u64> {
        self.run_id
    }

    /// A multi-line report: totals, then the ranges.
    pub fn report(&self) -> String {
        use std::fmt::Write;
        let mut out = format!(
            "received {} samples; {} missing in {} gaps ({} dropped in the daemon's ring, the rest lost in this subscriber's buffer); {} publisher restarts; {} duplicates\n",
            self.received,
            self.missing,
            self.gaps,
            self.ring_drops().min(self.missing),
            self.restarts,
            self.duplicates
        );
        for r in &self.ranges {
            let _ = writeln!(
                out,
                "  gap: sequence {}..={} ({} samples) in run {}",
                r.first,
                r.last,
                r.len(),
                r.run_id
            );
        }
        if self.gaps > self.ranges.len() as u64 {
            let _ = writeln!(
                out,
                "  ... and {} more gaps",
                self.gaps - self.ranges.len() as u64
            );
        }
        out
    }
}
