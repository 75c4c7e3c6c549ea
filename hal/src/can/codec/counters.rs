//! The rolling counters of SYNC and the PDOs: producing them, and checking a received
//! sequence for stale and lost frames.

use thiserror::Error;

/// A cyclic counter sequence `first, first + 1, ..., last, first, ...`.
///
/// PDO counters run 0..=15 ([`CounterSequence::PDO`]); the CiA 301 SYNC counter runs
/// 1..=overflow ([`CounterSequence::sync`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CounterSequence {
    first: u8,
    last: u8,
}

impl CounterSequence {
    /// The 4-bit PDO counter: 0..=15.
    pub const PDO: CounterSequence = CounterSequence { first: 0, last: 15 };

    /// The sequence `first..=last`, or `None` when `first > last`.
    pub const fn new(first: u8, last: u8) -> Option<Self> {
        if first <= last {
            Some(CounterSequence { first, last })
        } else {
            None
        }
    }

    /// The SYNC counter for a `sync_counter_overflow` value: 1..=overflow, or `None`
    /// for 0 (no counter) and for the reserved value 1.
    pub const fn sync(overflow: u8) -> Option<Self> {
        if overflow >= 2 {
            CounterSequence::new(1, overflow)
        } else {
            None
        }
    }

    /// First value.
    pub const fn first(&self) -> u8 {
        self.first
    }

    /// Last value, after which the sequence wraps to `first`.
    pub const fn last(&self) -> u8 {
        self.last
    }

    /// Whether `counter` belongs to the sequence.
    pub const fn contains(&self, counter: u8) -> bool {
        counter >= self.first && counter <= self.last
    }

    /// The value after `counter` (wrapping after `last`).
    pub const fn successor(&self, counter: u8) -> u8 {
        if counter >= self.last || counter < self.first {
            self.first
        } else {
            counter + 1
        }
    }

    /// Number of distinct values.
    pub const fn period(&self) -> u16 {
        (self.last - self.first) as u16 + 1
    }

    /// How many steps forward lead from `from` to `to` (both in the sequence).
    fn steps(&self, from: u8, to: u8) -> u16 {
        let period = self.period();
        (u16::from(to) + period - u16::from(from)) % period
    }
}

/// Produces a counter sequence: one value per frame sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CounterProducer {
    sequence: CounterSequence,
    next: u8,
}

impl CounterProducer {
    /// A producer whose first value is `sequence.first()`.
    pub const fn new(sequence: CounterSequence) -> Self {
        CounterProducer {
            sequence,
            next: sequence.first,
        }
    }

    /// The value for the next frame; the one after wraps within the sequence.
    pub fn next_value(&mut self) -> u8 {
        let value = self.next;
        self.next = self.sequence.successor(value);
        value
    }
}

/// Checks a received counter sequence: each value must follow the previous one.
///
/// The first value after [`CounterCheck::new`] or [`CounterCheck::reset`] is taken as
/// is. A repeated value is stale (the producer did not update); a jump is a skip (frames
/// lost), after which the checker follows the new value. A 4-bit counter cannot see a
/// loss of a whole multiple of 16 frames: the daemon's timeouts catch those.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CounterCheck {
    sequence: CounterSequence,
    last: Option<u8>,
}

/// What is wrong with a received counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum CounterError {
    /// The counter is not part of the sequence at all.
    #[error("counter {counter} outside {first}..={last}")]
    OutOfRange {
        /// Received value.
        counter: u8,
        /// First value of the sequence.
        first: u8,
        /// Last value of the sequence.
        last: u8,
    },
    /// The counter repeats the previous value: stale data.
    #[error("stale counter: {counter} again")]
    Stale {
        /// Received (repeated) value.
        counter: u8,
    },
    /// Values between the previous and this one are missing.
    #[error("counter skipped: expected {expected}, got {got} ({missed} missing)")]
    Skipped {
        /// The value that should have come.
        expected: u8,
        /// The value that came.
        got: u8,
        /// How many values are missing (modulo the sequence's period).
        missed: u16,
    },
}

impl CounterCheck {
    /// A checker that takes its first value as is.
    pub const fn new(sequence: CounterSequence) -> Self {
        CounterCheck {
            sequence,
            last: None,
        }
    }

    /// Forget the last value (after a restart of the producer).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// The last accepted value (or the last one after a skip).
    pub fn last(&self) -> Option<u8> {
        self.last
    }

    /// Checks `counter` against the previous one and remembers it (unless stale or out
    /// of range).
    pub fn check(&mut self, counter: u8) -> Result<(), CounterError> {
        let sequence = self.sequence;
        if !sequence.contains(counter) {
            return Err(CounterError::OutOfRange {
                counter,
                first: sequence.first,
                last: sequence.last,
            });
        }
        let Some(last) = self.last else {
            self.last = Some(counter);
            return Ok(());
        };
        if counter == last {
            return Err(CounterError::Stale { counter });
        }
        self.last = Some(counter);
        let expected = sequence.successor(last);
        if counter == expected {
            Ok(())
        } else {
            Err(CounterError::Skipped {
                expected,
                got: counter,
                missed: sequence.steps(expected, counter),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counter_sequence_steps_wrap() {
        let sync = CounterSequence::sync(240).expect("valid overflow");
        assert_eq!(sync.successor(240), 1);
        assert_eq!(sync.steps(239, 2), 3);
        assert_eq!(CounterSequence::PDO.steps(14, 1), 3);
        assert!(CounterSequence::sync(1).is_none());
    }
}
