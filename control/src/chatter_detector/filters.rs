//! The detector's signal blocks: biquads, a fractional-delay ring, and the spindle-period
//! search. Each is allocated once, when built; stepping never allocates.

use std::f64::consts::PI;

/// A second-order section in direct form II transposed.
#[derive(Debug, Clone, Copy)]
pub(super) struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
}

impl Biquad {
    /// A Butterworth (Q = 1/sqrt 2) high-pass (`high` true) or low-pass at `corner_hz`, by the
    /// bilinear transform prewarped at the corner (RBJ's cookbook forms).
    pub(super) fn butterworth(corner_hz: f64, sample_rate_hz: f64, high: bool) -> Self {
        let w0 = 2.0 * PI * corner_hz / sample_rate_hz;
        let (sin, cos) = w0.sin_cos();
        let alpha = sin / std::f64::consts::SQRT_2;
        let a0 = 1.0 + alpha;
        let (b0, b1) = if high {
            ((1.0 + cos) / 2.0, -(1.0 + cos))
        } else {
            ((1.0 - cos) / 2.0, 1.0 - cos)
        };
        Self {
            b: [b0 / a0, b1 / a0, b0 / a0],
            a: [-2.0 * cos / a0, (1.0 - alpha) / a0],
            z: [0.0; 2],
        }
    }

    pub(super) fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// A ring of the last samples, read back at a fractional delay.
#[derive(Debug, Clone)]
pub(super) struct DelayLine {
    line: Vec<f64>,
    newest: usize,
}

impl DelayLine {
    pub(super) fn new(len: usize) -> Self {
        Self {
            line: vec![0.0; len.max(4)],
            newest: 0,
        }
    }

    pub(super) fn len(&self) -> usize {
        self.line.len()
    }

    pub(super) fn clear(&mut self) {
        self.line.iter_mut().for_each(|v| *v = 0.0);
    }

    pub(super) fn push(&mut self, v: f64) {
        self.newest = (self.newest + 1) % self.line.len();
        self.line[self.newest] = v;
    }

    /// The sample `k` pushes back (0: the newest), `k` < len.
    pub(super) fn back(&self, k: usize) -> f64 {
        let n = self.line.len();
        self.line[(self.newest + n - k % n) % n]
    }

    /// The signal `delay` samples before the next push (1: the newest), by four-point Lagrange
    /// interpolation: flat within 1 % to a fifth of the sample rate, where a linear one loses 5 %
    /// at half a sample.
    pub(super) fn at(&self, delay: f64) -> f64 {
        let d = delay - 1.0;
        let k = d.floor().max(1.0);
        let u = d - k;
        let k = k as usize;
        let (p0, p1, p2, p3) = (
            self.back(k - 1),
            self.back(k),
            self.back(k + 1),
            self.back(k + 2),
        );
        // Nodes at -1, 0, 1, 2 (in samples back from k), evaluated at u.
        let c0 = -u * (u - 1.0) * (u - 2.0) / 6.0;
        let c1 = (u + 1.0) * (u - 1.0) * (u - 2.0) / 2.0;
        let c2 = -(u + 1.0) * u * (u - 2.0) / 2.0;
        let c3 = (u + 1.0) * u * (u - 1.0) / 6.0;
        c0 * p0 + c1 * p1 + c2 * p2 + c3 * p3
    }
}

/// Points on either side of the highest correlation the period's parabola is fitted to.
const FIT_HALF_WIDTH: usize = 5;

/// The vertex of the least-squares parabola a + b u + c u^2 from the sums `s[k]` of u^k and
/// `t[k]` of u^k y; `None` when it opens upwards or the points do not fix it.
fn parabola_vertex(s: [f64; 5], t: [f64; 3]) -> Option<f64> {
    let m = nalgebra::Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]);
    let x = m.lu().solve(&nalgebra::Vector3::new(t[0], t[1], t[2]))?;
    (x[2] < 0.0).then(|| -x[1] / (2.0 * x[2]))
}

/// The most lags the period search correlates at once (its cost per sample).
pub(super) const MAX_LAGS: usize = 129;

/// The spindle period from the signal's own harmonics: the normalized autocorrelation of the
/// low band (where runout and the forced vibration of the spindle's first orders sit) at lags
/// within a tolerance of the set period. A signal periodic with the spindle correlates with
/// itself one revolution back (rho near 1); random vibration does not.
#[derive(Debug, Clone)]
pub(super) struct PeriodSearch {
    low: [Biquad; 3],
    history: DelayLine,
    products: [f64; MAX_LAGS],
    energy: f64,
    first_lag: usize,
    stride: usize,
    lags: usize,
    alpha: f64,
}

impl PeriodSearch {
    /// The search over `max_lag` samples at most, the correlations averaged over `time_constant`
    /// samples, the low band below `corner_hz` (fourth order, so that chatter above it hardly
    /// leaks in; DC removed at 1/50 of it).
    pub(super) fn new(max_lag: usize, corner_hz: f64, rate_hz: f64, time_constant: f64) -> Self {
        Self {
            low: [
                Biquad::butterworth(corner_hz / 50.0, rate_hz, true),
                Biquad::butterworth(corner_hz, rate_hz, false),
                Biquad::butterworth(corner_hz, rate_hz, false),
            ],
            history: DelayLine::new(max_lag + 2),
            products: [0.0; MAX_LAGS],
            energy: 0.0,
            first_lag: 1,
            stride: 1,
            lags: 0,
            alpha: 1.0 / time_constant.max(1.0),
        }
    }

    /// Forgets the signal and averages the correlations over `time_constant` samples from now
    /// on (in place: a speed set at run time allocates nothing).
    pub(super) fn restart(&mut self, time_constant: f64) {
        for f in &mut self.low {
            f.z = [0.0; 2];
        }
        self.history.clear();
        self.products = [0.0; MAX_LAGS];
        self.energy = 0.0;
        self.alpha = 1.0 / time_constant.max(1.0);
    }

    /// Centres the search on `period` samples, +/- `tolerance` of it; forgets the correlations.
    pub(super) fn centre(&mut self, period: f64, tolerance: f64) {
        let max = self.history.len() - 2;
        let lo = ((period * (1.0 - tolerance)).floor() as usize).clamp(1, max);
        let hi = ((period * (1.0 + tolerance)).ceil() as usize).clamp(lo, max);
        self.stride = (hi - lo).div_ceil(MAX_LAGS - 1).max(1);
        self.first_lag = lo;
        self.lags = ((hi - lo) / self.stride + 1).min(MAX_LAGS);
        self.products = [0.0; MAX_LAGS];
        self.energy = 0.0;
    }

    pub(super) fn push(&mut self, x: f64) {
        let y = self.low.iter_mut().fold(x, |v, f| f.step(v));
        self.history.push(y);
        let a = self.alpha;
        self.energy += a * (y * y - self.energy);
        for (j, p) in self.products[..self.lags].iter_mut().enumerate() {
            let lagged = self.history.back(self.first_lag + j * self.stride);
            *p += a * (y * lagged - *p);
        }
    }

    /// The lag (samples, refined between the grid's points by the least-squares parabola
    /// through the correlations within `FIT_HALF_WIDTH` points of the highest: the peak is
    /// as wide as the low band's period, so a three-point parabola follows the noise) and the
    /// highest correlation; `None` before any energy.
    pub(super) fn best(&self) -> Option<(f64, f64)> {
        if self.lags == 0 || self.energy <= 0.0 {
            return None;
        }
        let rho = |j: usize| self.products[j] / self.energy;
        let j = (0..self.lags).max_by(|a, b| rho(*a).total_cmp(&rho(*b)))?;
        let lo = j.saturating_sub(FIT_HALF_WIDTH);
        let hi = (j + FIT_HALF_WIDTH).min(self.lags - 1);
        // Sums of u^k and u^k rho for u = i - j over the window.
        let (mut s, mut t) = ([0.0; 5], [0.0; 3]);
        for i in lo..=hi {
            let u = i as f64 - j as f64;
            let r = rho(i);
            let mut p = 1.0;
            for (k, sk) in s.iter_mut().enumerate() {
                *sk += p;
                if k < 3 {
                    t[k] += p * r;
                }
                p *= u;
            }
        }
        let shift = parabola_vertex(s, t).unwrap_or(0.0).clamp(-1.0, 1.0);
        let lag = self.first_lag as f64 + (j as f64 + shift) * self.stride as f64;
        Some((lag, rho(j)))
    }

    /// The correlation at the lag nearest `lag`.
    pub(super) fn at(&self, lag: f64) -> Option<f64> {
        if self.lags == 0 || self.energy <= 0.0 {
            return None;
        }
        let j = ((lag - self.first_lag as f64) / self.stride as f64).round();
        (j >= 0.0 && (j as usize) < self.lags).then(|| self.products[j as usize] / self.energy)
    }
}
