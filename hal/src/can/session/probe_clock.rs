//! The probe clock lock of a probe-timed cycle: the daemon follows the probe's own clock, takes
//! a TPDO only within its window, counts missed cycles and measures the probe's drift.

use super::CanSession;
use crate::RtError;
use crate::can::CanFault;
use crate::can::codec::{CounterSequence, ProbeSample};
use crate::can::config::{CanConfig, PROBE_DRIFT_WINDOW_CYCLES};

/// The probe's clock as the daemon follows it in a probe-timed cycle: when the next TPDO is
/// due, the period, and the window a TPDO must fall in. Plain numbers, no allocation.
#[derive(Debug, Clone, Copy)]
pub(super) struct ProbeClock {
    /// The loop period, ns.
    nominal_ns: f64,
    /// The probe's period as measured, ns (the nominal one until the first window is full).
    period_ns: f64,
    /// When the next TPDO is due; `None` before the first.
    expected_ns: Option<f64>,
    /// Before the first TPDO: wait for it until then.
    first_deadline_ns: u64,
    late_fraction: f64,
    early_fraction: f64,
    tolerance_ppm: f64,
    lost_cycles: u32,
    missed_streak: u32,
    last_counter: Option<u8>,
    /// Cycles since the first TPDO (taken or missed).
    slot: u64,
    /// The start of the current drift window: the locked arrival time of a TPDO taken, and
    /// its slot.
    window: Option<(f64, u64)>,
    /// TPDOs taken since the first (the lock's acquisition, see [`ACQUIRE_CYCLES`]).
    taken: u32,
    /// When the loop's first read began; `None` before it. A TPDO received earlier waited in
    /// the socket through the rest of activation and is no sample.
    first_read_ns: Option<u64>,
}

/// How much of a late TPDO's phase error the expected arrival follows (a first-order phase
/// lock: with a period error of d the arrivals settle d / LATE_PHASE_GAIN off the expected
/// time).
const LATE_PHASE_GAIN: f64 = 0.1;

/// How much of an early TPDO's phase error it follows. A frame's delay is one-sided (it waits
/// for the bus, the kernel, the reader; nothing makes it early), so an early arrival is nearer
/// the probe's own schedule than a late one: the lock follows it faster.
const EARLY_PHASE_GAIN: f64 = 0.5;

/// The first TPDOs only acquire the probe's phase: an early one is no fault, and the lock
/// follows it fully. Otherwise one late first frame (an arbitration loss, a slow wake) would set
/// a phase against which the next, punctual frames look early.
const ACQUIRE_CYCLES: u32 = 16;

impl ProbeClock {
    pub(super) fn new(config: &CanConfig) -> Self {
        ProbeClock {
            nominal_ns: 0.0,
            period_ns: 0.0,
            expected_ns: None,
            first_deadline_ns: 0,
            late_fraction: config.probe_late_fraction,
            early_fraction: config.probe_early_fraction,
            tolerance_ppm: config.probe_drift_tolerance_ppm,
            lost_cycles: config.probe_lost_cycles.max(1),
            missed_streak: 0,
            last_counter: None,
            slot: 0,
            window: None,
            taken: 0,
            first_read_ns: None,
        }
    }

    pub(super) fn restart(&mut self, first_deadline_ns: u64) {
        self.period_ns = self.nominal_ns;
        self.expected_ns = None;
        self.first_deadline_ns = first_deadline_ns;
        self.missed_streak = 0;
        self.last_counter = None;
        self.slot = 0;
        self.window = None;
        self.taken = 0;
        self.first_read_ns = None;
    }

    /// Whether a TPDO received at `received_ns` is start-up backlog: the lock has no TPDO yet
    /// and the frame came before the loop's first read. The lock starts from a fresh frame:
    /// the backlog's own spacing says nothing of the probe's phase now, and when it outgrew
    /// the socket's receive queue it has a gap the lock would read as missed cycles.
    fn is_backlog(&self, received_ns: u64) -> bool {
        self.expected_ns.is_none() && self.first_read_ns.is_none_or(|t| received_ns < t)
    }

    /// Whether `counter` is that of a cycle given up as missed since the last TPDO taken: the
    /// probe's counter steps once per sample, so the current cycle's is `missed_streak + 1`
    /// steps after the last one taken, and 1..=`missed_streak` steps are the missed ones.
    fn is_from_a_missed_cycle(&self, counter: u8) -> bool {
        let Some(last) = self.last_counter else {
            return false;
        };
        let pdo = CounterSequence::PDO;
        let mut c = last;
        (0..self.missed_streak.min(u32::from(pdo.last()))).any(|_| {
            c = pdo.successor(c);
            c == counter
        })
    }

    fn deadline_ns(&self) -> u64 {
        match self.expected_ns {
            Some(t) => (t + self.late_fraction * self.period_ns) as u64,
            None => self.first_deadline_ns,
        }
    }
}

impl CanSession {
    /// Sets the loop period the probe's clock must keep, ns (probe-timed cycle).
    pub fn set_loop_period_ns(&mut self, period_ns: u64) {
        self.probe.nominal_ns = period_ns as f64;
        self.probe.period_ns = period_ns as f64;
    }

    /// The loop period set, ns (0: none).
    pub fn loop_period_ns(&self) -> u64 {
        self.probe.nominal_ns as u64
    }

    /// Probe-timed cycle: a sample taken was superseded by a newer one (see
    /// [`super::SessionStats::samples_superseded`]).
    pub fn note_superseded_sample(&mut self) {
        self.stats.samples_superseded += 1;
    }

    /// Probe-timed cycle: the loop's read begins at `now_ns`; the first call marks where the
    /// start-up backlog ends (see `ProbeClock::is_backlog`). The first fresh TPDO and each
    /// node's next heartbeat are then awaited for a heartbeat timeout from that read, however
    /// long the start-up took: a backlog that outgrew the receive queue lost its newest
    /// frames, the heartbeats among them.
    pub fn probe_read_begins(&mut self, now_ns: u64) {
        if self.probe.first_read_ns.is_some() {
            return;
        }
        self.probe.first_read_ns = Some(now_ns);
        let deadline = now_ns.saturating_add(self.heartbeat_timeout_ns);
        self.probe.first_deadline_ns = self.probe.first_deadline_ns.max(deadline);
        for watch in &mut self.nodes {
            watch.heard_at(now_ns);
        }
    }

    /// Probe-timed cycle: whether the loop's first read has begun since the running phase
    /// started (a clock read per cycle is not needed after it).
    pub fn probe_read_begun(&self) -> bool {
        self.probe.first_read_ns.is_some()
    }

    /// Probe-timed cycle: until when `read` waits for this cycle's TPDO.
    pub fn probe_deadline_ns(&self) -> u64 {
        self.probe.deadline_ns()
    }

    /// Probe-timed cycle: the TPDO did not come by [`CanSession::probe_deadline_ns`] (at
    /// `now_ns`): a missed cycle, the next one due a period later, its counter taken as is.
    /// `can.probe_lost_cycles` in a row is [`CanFault::ProbeClockLost`]; no first TPDO at all
    /// is [`RtError::ProbeTimeout`].
    pub fn probe_missed(&mut self, now_ns: u64, started_ns: u64) -> Result<(), RtError> {
        self.stats.probe_missed_cycles += 1;
        let clock = &mut self.probe;
        let Some(expected) = clock.expected_ns else {
            return Err(RtError::ProbeTimeout {
                waited_us: u32::try_from(now_ns.saturating_sub(started_ns) / 1_000)
                    .unwrap_or(u32::MAX),
            });
        };
        self.miss_cycle(expected)
    }

    /// The cycle whose TPDO was expected at `expected` is missed: the next is due a period
    /// later, and its counter is taken as is. `can.probe_lost_cycles` in a row is
    /// [`CanFault::ProbeClockLost`].
    fn miss_cycle(&mut self, expected: f64) -> Result<(), RtError> {
        let clock = &mut self.probe;
        clock.expected_ns = Some(expected + clock.period_ns);
        clock.slot += 1;
        clock.missed_streak += 1;
        self.resync = true;
        if clock.missed_streak >= clock.lost_cycles {
            return Err(RtError::from(CanFault::ProbeClockLost {
                missed: clock.missed_streak,
            }));
        }
        Ok(())
    }

    /// Probe-timed cycle: a TPDO is this cycle's sample when it falls in the window around its
    /// expected arrival (see `PROTOCOL.md`, "Probe-timed cycle").
    pub(super) fn handle_probe_tpdo(
        &mut self,
        sample: ProbeSample,
        now_ns: u64,
    ) -> Result<Option<ProbeSample>, RtError> {
        if !self.running || self.probe.is_backlog(now_ns) {
            // The probe samples on its own clock from NMT start on.
            self.stats.tpdos_before_start += 1;
            return Ok(None);
        }
        let now = now_ns as f64;
        self.miss_passed_cycles(now)?;
        if !self.in_window(&sample, now)? {
            self.stats.tpdos_late_dropped += 1;
            return Ok(None);
        }
        self.check_tpdo_counter(sample.counter)?;
        let locked = self.lock_phase(sample.counter, now);
        self.stats.tpdos_accepted += 1;
        self.measure_drift(locked)?;
        Ok(Some(sample))
    }

    /// A TPDO stamped after its window closed (the kernel's receive time, while this thread
    /// was late to read it): the cycles it passed were missed, as if their wait had ended.
    fn miss_passed_cycles(&mut self, now: f64) -> Result<(), RtError> {
        while let Some(expected) = self.probe.expected_ns {
            if now <= expected + self.probe.late_fraction * self.probe.period_ns {
                break;
            }
            self.stats.probe_missed_cycles += 1;
            self.miss_cycle(expected)?;
        }
        Ok(())
    }

    /// Whether a TPDO at `now` is this cycle's sample (false: a missed cycle's, come late, to
    /// drop); a repeated counter is [`CanFault::TpdoDuplicate`], one too early (after the
    /// acquisition) [`CanFault::TpdoEarly`].
    fn in_window(&self, sample: &ProbeSample, now: f64) -> Result<bool, RtError> {
        let clock = &self.probe;
        let Some(expected) = clock.expected_ns else {
            return Ok(true);
        };
        if clock.last_counter == Some(sample.counter) {
            return Err(RtError::from(CanFault::TpdoDuplicate {
                counter: sample.counter,
            }));
        }
        if clock.is_from_a_missed_cycle(sample.counter) {
            // The probe counts every sample it takes: this counter is one of the cycles
            // given up as missed, come late (after a blocked bus, a stalled reader), not
            // this cycle's sample.
            return Ok(false);
        }
        let early_ns = expected - now;
        if early_ns <= clock.early_fraction * clock.period_ns {
            return Ok(true);
        }
        // The missed cycle's window opened here: a TPDO stamped since then is that
        // cycle's, stamped late or read after the cycle was given up (this thread was
        // late itself); too late to use, and no sign of a second producer.
        let previous_window_opened = expected - clock.period_ns * (1.0 + clock.early_fraction);
        if clock.missed_streak > 0 && now >= previous_window_opened {
            return Ok(false);
        }
        if clock.taken >= ACQUIRE_CYCLES {
            return Err(RtError::from(CanFault::TpdoEarly {
                counter: sample.counter,
                early_us: (early_ns / 1e3) as u32,
            }));
        }
        Ok(true)
    }

    /// The TPDO with `counter` at `now` was taken: the lock follows its phase error, and the
    /// next is expected a period after the locked arrival time it returns.
    fn lock_phase(&mut self, counter: u8, now: f64) -> f64 {
        let clock = &mut self.probe;
        clock.last_counter = Some(counter);
        clock.missed_streak = 0;
        let locked = match clock.expected_ns {
            Some(expected) => {
                clock.slot += 1;
                let error = now - expected;
                let gain = if clock.taken < ACQUIRE_CYCLES && error < 0.0 {
                    1.0
                } else if error < 0.0 {
                    EARLY_PHASE_GAIN
                } else {
                    LATE_PHASE_GAIN
                };
                expected + gain * error
            }
            None => now,
        };
        clock.expected_ns = Some(locked + clock.period_ns);
        clock.taken = clock.taken.saturating_add(1);
        locked
    }

    /// Once a drift window is full, the probe's period as measured from the `locked` arrival
    /// times; off the loop's by more than the tolerance is [`CanFault::ProbeClockDrift`].
    fn measure_drift(&mut self, locked: f64) -> Result<(), RtError> {
        // The drift is measured between locked times, not raw arrivals: one late frame at
        // either end of the window would otherwise read as drift.
        let clock = &mut self.probe;
        let Some((t0, slot0)) = clock.window else {
            clock.window = Some((locked, clock.slot));
            return Ok(());
        };
        if clock.slot - slot0 < PROBE_DRIFT_WINDOW_CYCLES {
            return Ok(());
        }
        let measured_ns = (locked - t0) / (clock.slot - slot0) as f64;
        let ppm = (measured_ns / clock.nominal_ns - 1.0) * 1e6;
        self.stats.probe_drift_ppm = ppm;
        clock.window = Some((locked, clock.slot));
        if ppm.abs() > clock.tolerance_ppm {
            return Err(RtError::from(CanFault::ProbeClockDrift {
                drift_ppm: ppm.round() as i32,
                tolerance_ppm: clock.tolerance_ppm.round() as u32,
            }));
        }
        clock.period_ns = measured_ns;
        Ok(())
    }
}
