//! The spindle's own clock: its speed wanders about the set one as a drive's speed loop lets
//! it (load steps, the belt, the regulator's ripple), so the spindle's angle runs ahead of or
//! behind the set speed's, and one revolution lasts a little more or less than the set period.
//! The spindle's orders turn with the angle and the regenerative delay is the last revolution's
//! length, so that the chatter detector's comb and speed refinement meet a real spindle's line
//! widths, not ideal harmonics. Built once; a tick never allocates.

use super::spec::SpindleWander;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The speed deviation is held within this many of its RMS: a drive's speed loop bounds it
/// (and the surface memory is sized for the longest revolution this allows).
pub const WANDER_BOUND_RMS: f64 = 4.0;

/// The spindle's speed deviation and the time its angle is ahead of the set speed's.
#[derive(Debug, Clone)]
pub struct SpindleClock {
    period_s: f64,
    tick_s: f64,
    rms: f64,
    /// The deviation's correlation over one tick, e^(-tick / tau).
    carry: f64,
    rng: ChaCha8Rng,
    /// The relative speed deviation over the current tick.
    deviation: f64,
    /// How far the spindle's angle is ahead at the current tick's start, as time at the set
    /// speed, s.
    lead_s: f64,
    /// `lead_s` at the start of each of the last ticks, a ring over one set revolution and a
    /// tick.
    history: Vec<f64>,
    newest: usize,
}

impl SpindleClock {
    /// A spindle turning once per `period_s` on average, wandering as `wander` says, its
    /// deviation drawn from the random stream `stream` of `seed`.
    pub fn new(period_s: f64, tick_s: f64, wander: SpindleWander, seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let on = wander.rms_fraction > 0.0 && wander.correlation_s > 0.0 && period_s > 0.0;
        let rms = if on { wander.rms_fraction } else { 0.0 };
        let carry = if on {
            (-tick_s / wander.correlation_s).exp()
        } else {
            0.0
        };
        let deviation = if on {
            rms * clamp_normal(StandardNormal.sample(&mut rng))
        } else {
            0.0
        };
        // One set revolution back and the tick before it: what `last_revolution_s` reads.
        let ticks = if on {
            (period_s / tick_s).ceil() as usize + 2
        } else {
            1
        };
        Self {
            period_s,
            tick_s,
            rms,
            carry,
            rng,
            deviation,
            lead_s: 0.0,
            history: vec![0.0; ticks],
            newest: 0,
        }
    }

    /// The longest revolution a spindle of `period_s` wandering by `rms` makes, s.
    pub fn longest_period(period_s: f64, rms: f64) -> f64 {
        period_s / (1.0 - WANDER_BOUND_RMS * rms).max(0.5)
    }

    /// The spindle's time at the clock's `t_s` within the current tick (which started at
    /// `tick_start_s`): the time at which the set speed would have turned it as far, s.
    pub fn angle_time_s(&self, t_s: f64, tick_start_s: f64) -> f64 {
        t_s + self.lead_s + self.deviation * (t_s - tick_start_s)
    }

    /// How long the revolution that ends at the current tick's start took, s: the set period
    /// less what the angle gained over it.
    pub fn last_revolution_s(&self) -> f64 {
        if self.rms == 0.0 {
            return self.period_s;
        }
        let back = self.period_s / self.tick_s;
        let k = back.floor() as usize;
        let u = back - back.floor();
        let at = |j: usize| {
            let len = self.history.len();
            self.history[(self.newest + len - j) % len]
        };
        let then = at(k) * (1.0 - u) + at(k + 1) * u;
        self.period_s - (self.lead_s - then)
    }

    /// Ends the current tick: the angle gains the tick's deviation, and the next tick's is
    /// drawn (a first-order Gauss-Markov process, exact at the tick).
    pub fn end_tick(&mut self) {
        if self.rms == 0.0 {
            return;
        }
        self.lead_s += self.deviation * self.tick_s;
        self.newest = (self.newest + 1) % self.history.len();
        self.history[self.newest] = self.lead_s;
        let fresh: f64 = StandardNormal.sample(&mut self.rng);
        let next =
            self.carry * self.deviation / self.rms + (1.0 - self.carry * self.carry).sqrt() * fresh;
        self.deviation = self.rms * clamp_normal(next);
    }

    /// The relative speed deviation over the current tick.
    #[cfg(test)]
    pub fn deviation(&self) -> f64 {
        self.deviation
    }
}

fn clamp_normal(z: f64) -> f64 {
    z.clamp(-WANDER_BOUND_RMS, WANDER_BOUND_RMS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_speed_keeps_the_clock_and_the_period() {
        let mut c = SpindleClock::new(0.03, 1e-4, SpindleWander::default(), 1, 40);
        for _ in 0..1000 {
            c.end_tick();
        }
        assert_eq!(c.angle_time_s(0.2, 0.1999), 0.2);
        assert_eq!(c.last_revolution_s(), 0.03);
    }

    #[test]
    fn a_wandering_speed_has_its_rms_and_its_revolutions_follow_it() {
        let wander = SpindleWander {
            rms_fraction: 0.002,
            correlation_s: 0.2,
        };
        let (period_s, tick_s) = (60.0 / 2200.0, 1e-4);
        let mut c = SpindleClock::new(period_s, tick_s, wander, 3, 40);
        let (mut sum2, mut n) = (0.0, 0.0);
        let mut worst_rev_error: f64 = 0.0;
        let mut deviations = Vec::new();
        for tick in 0..2_000_000 {
            deviations.push(c.deviation());
            sum2 += c.deviation() * c.deviation();
            n += 1.0;
            c.end_tick();
            let back = (period_s / tick_s).round() as usize;
            if tick > back + 2 && tick % 1000 == 0 {
                // The mean speed over the last revolution sets its length.
                let mean: f64 =
                    deviations[deviations.len() - back..].iter().sum::<f64>() / back as f64;
                let expected = period_s * (1.0 - mean);
                worst_rev_error = worst_rev_error.max((c.last_revolution_s() - expected).abs());
            }
        }
        let rms = (sum2 / n).sqrt();
        // 200 s over a 0.2 s correlation: ~1000 independent stretches, so ~2 % scatter.
        assert!((rms / 0.002 - 1.0).abs() < 0.1, "{rms}");
        // Within a few % of the deviation's own effect on one revolution (5.5e-5 s RMS).
        assert!(worst_rev_error < 2e-6, "{worst_rev_error}");
    }
}
