//! The sample rate the status line and the scope show.

use lathe_control::clock::monotonic_ns;

/// Samples per second, measured over one-second windows; until the first window is complete,
/// over the samples so far (so the first status line does not say 0 while samples arrive).
#[derive(Debug, Default)]
pub(super) struct RateMeter {
    window_start_ns: u64,
    last_ns: u64,
    count: u64,
    per_s: Option<f64>,
}

impl RateMeter {
    /// Time since the last sample (since start when none came), s.
    pub(super) fn silent_for_s(&self) -> f64 {
        if self.last_ns == 0 {
            return 0.0;
        }
        monotonic_ns().saturating_sub(self.last_ns) as f64 / 1e9
    }

    /// The rate now.
    pub(super) fn per_s(&self) -> f64 {
        self.per_s_at(monotonic_ns())
    }

    /// The rate at `now_ns`; 0 once no sample came for two seconds.
    fn per_s_at(&self, now_ns: u64) -> f64 {
        if self.last_ns == 0 || now_ns.saturating_sub(self.last_ns) > 2_000_000_000 {
            return 0.0;
        }
        if let Some(r) = self.per_s {
            return r;
        }
        // The first window: the intervals between the samples seen so far.
        let elapsed = self.last_ns.saturating_sub(self.window_start_ns);
        if self.count >= 2 && elapsed > 0 {
            (self.count - 1) as f64 * 1e9 / elapsed as f64
        } else {
            0.0
        }
    }

    pub(super) fn tick(&mut self) {
        self.tick_at(monotonic_ns());
    }

    fn tick_at(&mut self, now: u64) {
        self.last_ns = now;
        if self.window_start_ns == 0 {
            self.window_start_ns = now;
        }
        self.count += 1;
        let elapsed = now - self.window_start_ns;
        if elapsed >= 1_000_000_000 {
            self.per_s = Some(self.count as f64 * 1e9 / elapsed as f64);
            self.window_start_ns = now;
            self.count = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_is_known_before_the_first_full_second() {
        let mut rate = RateMeter::default();
        let start = 5_000_000_000_u64;
        // 10 kHz for half a second.
        for k in 0..5000_u64 {
            rate.tick_at(start + k * 100_000);
        }
        let now = start + 500_000_000;
        let r = rate.per_s_at(now);
        assert!((r - 10_000.0).abs() < 1.0, "rate {r} after 0.5 s at 10 kHz");
        // After whole windows: the last window's rate.
        for k in 5000..25_000_u64 {
            rate.tick_at(start + k * 100_000);
        }
        let r = rate.per_s_at(start + 2_500_000_000);
        assert!((r - 10_000.0).abs() < 10.0, "rate {r}");
        // Silence for more than two seconds: 0.
        assert_eq!(rate.per_s_at(start + 5_000_000_000), 0.0);
        assert_eq!(RateMeter::default().per_s_at(start), 0.0);
    }
}
