//! The loop's clock: CLOCK_MONOTONIC, absolute sleeps (clock_nanosleep with TIMER_ABSTIME), and
//! a schedule that skips ahead by whole periods when a deadline is missed, so the loop never
//! drifts and never bursts to catch up.

/// Nanoseconds per second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// Now on CLOCK_MONOTONIC, ns. Never fails on Linux (the clock id is valid); a failure reads 0.
#[inline]
pub fn monotonic_ns() -> u64 {
    read_clock(libc::CLOCK_MONOTONIC)
}

/// CLOCK_REALTIME now, ns since the epoch (only to make run identifiers unique).
pub fn realtime_ns() -> u64 {
    read_clock(libc::CLOCK_REALTIME)
}

#[inline]
fn read_clock(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; clock_gettime only writes into it.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(NS_PER_S)
        .saturating_add(ts.tv_nsec as u64)
}

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC (returns at once if it has passed). Restarts
/// after a signal interrupts it, so a signal never shortens a period.
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / NS_PER_S) as libc::time_t,
        tv_nsec: (deadline_ns % NS_PER_S) as libc::c_long,
    };
    loop {
        // SAFETY: a valid timespec; the remaining-time pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Absolute deadlines every `period_ns`.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    period_ns: u64,
    next_ns: u64,
}

impl Schedule {
    /// The first deadline is one period after `start_ns`.
    pub fn new(start_ns: u64, period_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            next_ns: start_ns + period_ns.max(1),
        }
    }

    /// The deadline the loop waits for next.
    pub fn deadline_ns(&self) -> u64 {
        self.next_ns
    }

    /// Called after a cycle's work finished at `now_ns`: moves to the next deadline and returns
    /// how many deadlines were missed (0 when on time). A late cycle skips the deadlines that
    /// already passed instead of running them back to back.
    pub fn advance(&mut self, now_ns: u64) -> u64 {
        self.next_ns += self.period_ns;
        if now_ns < self.next_ns {
            return 0;
        }
        let missed = (now_ns - self.next_ns) / self.period_ns + 1;
        self.next_ns += missed * self.period_ns;
        missed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_time_cycles_miss_nothing() {
        let mut s = Schedule::new(0, 100);
        assert_eq!(s.deadline_ns(), 100);
        assert_eq!(s.advance(150), 0);
        assert_eq!(s.deadline_ns(), 200);
    }

    #[test]
    fn late_cycle_skips_ahead_by_whole_periods() {
        let mut s = Schedule::new(0, 100);
        // Work for the deadline at 100 finished at 450: deadlines 200, 300, 400 passed.
        assert_eq!(s.advance(450), 3);
        assert_eq!(s.deadline_ns(), 500);
        // Phase is kept: deadlines stay on multiples of the period.
        assert_eq!(s.advance(520), 0);
        assert_eq!(s.deadline_ns(), 600);
    }

    #[test]
    fn sleep_until_the_past_returns() {
        let now = monotonic_ns();
        sleep_until_ns(now.saturating_sub(1_000));
        assert!(monotonic_ns() >= now);
    }
}
