//! The two memories of the cut: the surface the last revolution left (regenerative chatter) and
//! the actuator's rate-independent hysteresis. Both are allocated once, when the plant is
//! built; stepping them never allocates.

/// The surface the tool left, one revolution back: the edge's displacement about its operating
/// point (and its rate) at every truth step of the last revolution, read back at the spindle
/// period by cubic Hermite interpolation (fourth order in the step, so the fractional delay is
/// kept, not rounded to a step).
///
/// Where the tool was out of the cut the surface is the one before, one feed deeper
/// (`sigma(t) = sigma(t - T) - h0`), so the next revolution meets the material it left.
#[derive(Debug, Clone)]
pub struct SurfaceMemory {
    /// (sigma m, sigma' m/s) per truth step, a ring; `newest` is the current instant.
    line: Vec<[f64; 2]>,
    newest: usize,
    /// The spindle period in truth steps (D >= 2).
    delay_steps: f64,
    step_s: f64,
}

/// The cubic Hermite segment between two stored points, in normalized time tau in [0, 1].
struct Segment {
    p0: f64,
    m0: f64,
    p1: f64,
    m1: f64,
}

impl Segment {
    fn value(&self, t: f64) -> f64 {
        let (t2, t3) = (t * t, t * t * t);
        (2.0 * t3 - 3.0 * t2 + 1.0) * self.p0
            + (t3 - 2.0 * t2 + t) * self.m0
            + (-2.0 * t3 + 3.0 * t2) * self.p1
            + (t3 - t2) * self.m1
    }

    /// d/dtau.
    fn slope(&self, t: f64) -> f64 {
        let t2 = t * t;
        (6.0 * t2 - 6.0 * t) * self.p0
            + (3.0 * t2 - 4.0 * t + 1.0) * self.m0
            + (-6.0 * t2 + 6.0 * t) * self.p1
            + (3.0 * t2 - 2.0 * t) * self.m1
    }

    /// d^2/dtau^2.
    fn second(&self, t: f64) -> f64 {
        (12.0 * t - 6.0) * self.p0
            + (6.0 * t - 4.0) * self.m0
            + (-12.0 * t + 6.0) * self.p1
            + (6.0 * t - 2.0) * self.m1
    }
}

impl SurfaceMemory {
    /// A memory of `period_s` at the truth step `step_s`, with room for revolutions up to
    /// `longest_s` (a wandering spindle's: [`SurfaceMemory::set_period_s`]), the surface at
    /// first the nominal one (the workpiece was turned round before). `None` when the period
    /// is under two steps.
    pub fn new(period_s: f64, longest_s: f64, step_s: f64) -> Option<Self> {
        let delay_steps = period_s / step_s;
        if !(delay_steps.is_finite() && delay_steps >= 2.0 && longest_s >= period_s) {
            return None;
        }
        let len = (longest_s / step_s).ceil() as usize + 3;
        Some(Self {
            line: vec![[0.0; 2]; len],
            newest: 0,
            delay_steps,
            step_s,
        })
    }

    /// The surface is read back `period_s` from now on (the last revolution's length), held
    /// within the memory's room.
    pub fn set_period_s(&mut self, period_s: f64) {
        let most = (self.line.len() - 3) as f64;
        self.delay_steps = (period_s / self.step_s).clamp(2.0, most);
    }

    /// The stored point `k` steps before the newest.
    fn point(&self, k: usize) -> [f64; 2] {
        let len = self.line.len();
        self.line[(self.newest + len - k % len) % len]
    }

    /// The segment that holds the instant `back` steps before the newest, and its tau.
    fn segment(&self, back: f64) -> (Segment, f64) {
        let k = back.floor();
        let u = back - k;
        let k = k as usize;
        let (late, early) = (self.point(k), self.point(k + 1));
        let h = self.step_s;
        (
            Segment {
                p0: early[0],
                m0: early[1] * h,
                p1: late[0],
                m1: late[1] * h,
            },
            1.0 - u,
        )
    }

    /// The surface one revolution before the instant `ahead` steps after the newest (0..=1),
    /// m, and its rate, m/s.
    pub fn delayed(&self, ahead: f64) -> (f64, f64) {
        let (seg, t) = self.segment(self.delay_steps - ahead);
        (seg.value(t), seg.slope(t) / self.step_s)
    }

    /// The value to hold over the next truth step for the surface one revolution before it,
    /// m: the mid-step value minus h^2 / 24 of its second derivative. A held value v stands for
    /// the continuous signal through its fundamental sinc(w h / 2) v; this one is the mid-step
    /// value divided by that sinc to fourth order, so that the held regeneration neither lags
    /// (an end value would, by h / 2) nor weakens (a mean would, by (w h)^2 / 12).
    pub fn delayed_held_over_step(&self) -> f64 {
        let (seg, t) = self.segment(self.delay_steps - 0.5);
        seg.value(t) - seg.second(t) / 24.0
    }

    /// Records the surface at the new instant (one step after the newest).
    pub fn push(&mut self, sigma_m: f64, rate_m_s: f64) {
        self.newest = (self.newest + 1) % self.line.len();
        self.line[self.newest] = [sigma_m, rate_m_s];
    }
}

/// Play operators in the hysteresis model.
const PLAYS: usize = 16;

/// A Prandtl-Ishlinskii hysteresis of the actuator's force: y = (1 - w) F + sum_i w_i P_ri[F],
/// P_r the play (backlash) operator of half-width r. The widths halve from the force limit
/// down (16 of them, to 1/32768 of it) with weights proportional to the width, an even density
/// of widths as in Rayleigh's law: minor loops grow with the square of their amplitude, and the
/// small-signal gain is 1 - w.
#[derive(Debug, Clone)]
pub struct Hysteresis {
    linear: f64,
    widths_n: [f64; PLAYS],
    weights: [f64; PLAYS],
    outputs_n: [f64; PLAYS],
}

impl Hysteresis {
    /// The model with the hysteretic part `fraction` (w) of a force range +/- `limit_n`.
    pub fn new(fraction: f64, limit_n: f64) -> Self {
        let widths_n: [f64; PLAYS] = std::array::from_fn(|i| limit_n * 0.5f64.powi(i as i32));
        let total: f64 = widths_n.iter().sum();
        let weights = std::array::from_fn(|i| {
            if total > 0.0 {
                fraction * widths_n[i] / total
            } else {
                0.0
            }
        });
        Self {
            linear: 1.0 - fraction,
            widths_n,
            weights,
            outputs_n: [0.0; PLAYS],
        }
    }

    /// The force the actuator gives for the force `f_n` it is driven to, N.
    pub fn apply(&mut self, f_n: f64) -> f64 {
        let mut y = self.linear * f_n;
        for ((out, r), w) in self
            .outputs_n
            .iter_mut()
            .zip(&self.widths_n)
            .zip(&self.weights)
        {
            *out = out.clamp(f_n - r, f_n + r);
            y += w * *out;
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_surface_of_a_sinusoid_comes_back_one_period_later() {
        // x(t) = sin(w t) sampled at 40 kHz, read back 27.27 ms (2200 rpm) later: the
        // fractional delay within 1e-6 of the amplitude at 835 Hz.
        let h = 2.5e-5;
        let period = 60.0 / 2200.0;
        let w = 2.0 * std::f64::consts::PI * 835.0;
        let mut m = SurfaceMemory::new(period, period, h).unwrap();
        let steps = 3000;
        for n in 1..=steps {
            let t = n as f64 * h;
            m.push((w * t).sin(), w * (w * t).cos());
        }
        let now = steps as f64 * h;
        for ahead in [0.0, 0.3, 1.0] {
            let t = now + ahead * h - period;
            let (v, r) = m.delayed(ahead);
            assert!((v - (w * t).sin()).abs() < 1e-6, "{ahead}: {v}");
            assert!((r / w - (w * t).cos()).abs() < 1e-4, "{ahead}: {r}");
        }
        // Held over a step, the value whose fundamental is the signal's: the mid-step value
        // over sinc(w h / 2), to the cubic's accuracy in its second derivative ((w h)^4 = 3e-4
        // here, so a few 1e-6).
        let mid = now + 0.5 * h - period;
        let x = 0.5 * w * h;
        let want = (w * mid).sin() * x / x.sin();
        let held = m.delayed_held_over_step();
        assert!((held - want).abs() < 5e-6, "{held} vs {want}");
        // A mean or an end value would be off by (w h)^2 / 12 = 1.4e-3 or by the phase w h / 2.
        assert!((held - (w * mid).sin()).abs() > 1e-4);
    }

    #[test]
    fn a_longer_revolution_is_read_back_at_its_own_length_within_the_room() {
        // Room for 0.8 % longer revolutions; a revolution 0.5 % longer is read back exactly
        // (the fractional delay as before), one past the room at the room's end.
        let h = 2.5e-5;
        let period = 60.0 / 2200.0;
        let w = 2.0 * std::f64::consts::PI * 835.0;
        let mut m = SurfaceMemory::new(period, 1.008 * period, h).unwrap();
        let steps = 3000;
        for n in 1..=steps {
            let t = n as f64 * h;
            m.push((w * t).sin(), w * (w * t).cos());
        }
        let now = steps as f64 * h;
        m.set_period_s(1.005 * period);
        let (v, _) = m.delayed(0.0);
        assert!((v - (w * (now - 1.005 * period)).sin()).abs() < 1e-6, "{v}");
        m.set_period_s(1.1 * period);
        let room_s = (1.008 * period / h).ceil() * h;
        let (v, _) = m.delayed(0.0);
        assert!((v - (w * (now - room_s)).sin()).abs() < 1e-6, "{v}");
        assert!(SurfaceMemory::new(period, 0.9 * period, h).is_none());
    }

    #[test]
    fn hysteresis_is_a_gain_for_small_forces_and_a_loop_for_large_ones() {
        let mut h = Hysteresis::new(0.1, 365.0);
        // A force within the narrowest play moves none of them much: the gain is 1 - w.
        let small = h.apply(0.005);
        assert!((small / 0.005 - 0.9).abs() < 1e-3, "{small}");
        // A full cycle: the descending branch lies above the ascending one at zero force.
        let mut up = 0.0;
        let mut down = 0.0;
        for i in 0..=400 {
            let f = 365.0 * (i as f64 / 100.0 * std::f64::consts::PI / 2.0).sin();
            let y = h.apply(f);
            if i == 200 {
                down = y;
            }
            if i == 400 {
                up = y;
            }
        }
        assert!(
            down > 0.0 && up < 0.0 && (down + up).abs() < 1e-9 * 365.0,
            "{down} {up}"
        );
        // Rayleigh: a loop of a tenth of the amplitude is a hundredth as wide.
        let width = |h: &mut Hysteresis, a: f64| {
            let wave = |i: i32| (f64::from(i) / 100.0 * std::f64::consts::PI / 2.0).sin();
            // A whole cycle ends at zero on the rising branch, half of one on the falling one.
            for i in 0..=400 {
                h.apply(a * wave(i));
            }
            let rising = h.apply(0.0);
            for i in 0..=200 {
                h.apply(a * wave(i));
            }
            h.apply(0.0) - rising
        };
        let big = width(&mut Hysteresis::new(0.1, 365.0), 36.5);
        let tiny = width(&mut Hysteresis::new(0.1, 365.0), 3.65);
        assert!(big > 0.0 && (tiny / big) < 0.2, "{big} {tiny}");
    }
}
