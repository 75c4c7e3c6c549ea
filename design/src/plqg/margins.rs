//! Classical stability margins of the P-LQG loop, broken at the plant input (the actuator
//! force), on the physical plant with its actuation delay.
//!
//! The controller of figure 7 in current-estimator form, from the measured displacement y to
//! the force u, is the discrete system of [`super::law::ControllerSystem`]; the plant is the
//! physical part of the augmented model, G(z) = C (zI - A)^-1 B (tool, force model and the
//! delay's past inputs). The loop gain is L(z) = -K(z) G(z) (negative feedback), evaluated on
//! the unit circle from 0.1 Hz to Nyquist.
//!
//! - gain margin: the factor by which |L| may grow at a phase crossover (-180 deg);
//! - phase margin: 180 deg + arg L at the gain crossovers, the smallest in magnitude;
//! - delay margin: the extra delay the loop survives, min over gain crossovers of the phase
//!   margin (wrapped to [0, 360) deg) / (360 x the crossover frequency), in s and ticks;
//! - modulus margin: the smallest distance of L to -1, min |1 + L| = 1 / max |S|, with
//!   S = 1 / (1 + L) and T = L / (1 + L).

use super::AxisDesign;
use super::law::ControllerSystem;
use nalgebra::{Complex, DMatrix};

const GRID_POINTS: usize = 4000;
const LOWEST_HZ: f64 = 0.1;
const BISECTION_STEPS: usize = 60;
const GOLDEN_STEPS: usize = 60;

/// The margins of one axis.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Margins {
    /// Smallest factor (dB) by which the loop gain may grow before instability; `None` when the
    /// phase never crosses -180 deg with |L| < 1.
    pub gain_margin_db: Option<f64>,
    /// Frequency of that phase crossover, Hz.
    pub gain_margin_hz: Option<f64>,
    /// Largest factor (dB, negative) by which the loop gain may shrink (conditionally stable
    /// loops); `None` when there is no such crossover.
    pub gain_reduction_margin_db: Option<f64>,
    /// Smallest phase margin over all gain crossovers, degrees.
    pub phase_margin_deg: Option<f64>,
    /// Frequency of that gain crossover, Hz.
    pub phase_margin_hz: Option<f64>,
    /// Extra delay the loop survives (beyond the modelled one), s; `None` without a gain
    /// crossover.
    pub delay_margin_s: Option<f64>,
    /// The same in loop periods.
    pub delay_margin_ticks: Option<f64>,
    /// Frequency of the crossover that sets it, Hz.
    pub delay_margin_hz: Option<f64>,
    /// min |1 + L| (1 is the distance of a loop with L = 0).
    pub modulus_margin: f64,
    /// Where |1 + L| is smallest, Hz.
    pub modulus_margin_hz: f64,
    /// max |S| = 1 / modulus margin, dB.
    pub sensitivity_peak_db: f64,
    /// max |T|, dB.
    pub complementary_peak_db: f64,
}

/// The loop's frequency response on a grid (for plots).
#[derive(Debug, Clone)]
pub struct LoopResponse {
    /// Frequencies, Hz.
    pub frequency_hz: Vec<f64>,
    /// L at each frequency.
    pub loop_gain: Vec<Complex<f64>>,
}

impl LoopResponse {
    /// S = 1 / (1 + L).
    pub fn sensitivity(&self) -> Vec<Complex<f64>> {
        self.loop_gain.iter().map(|l| 1.0 / (1.0 + l)).collect()
    }

    /// T = L / (1 + L).
    pub fn complementary(&self) -> Vec<Complex<f64>> {
        self.loop_gain.iter().map(|l| l / (1.0 + l)).collect()
    }
}

/// The loop gain of an axis, ready to evaluate.
pub struct LoopGain {
    ts_s: f64,
    plant: (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>),
    controller: ControllerSystem,
}

impl LoopGain {
    /// The loop of `axis` on its own physical plant.
    pub fn new(axis: &AxisDesign) -> Self {
        Self::against(axis, axis.model.physical())
    }

    /// The loop of `axis`'s controller on another physical plant (A, B, C).
    pub fn against(axis: &AxisDesign, plant: (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)) -> Self {
        Self {
            ts_s: axis.model.ss.ts_s,
            plant,
            controller: axis.law().controller(),
        }
    }

    /// L at `f_hz`.
    pub fn at(&self, f_hz: f64) -> Complex<f64> {
        let z = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * f_hz * self.ts_s);
        let (a, b, c) = &self.plant;
        let g = transfer(z, a, b, c, 0.0);
        let k = &self.controller;
        let k = transfer(z, &k.a, &k.b, &k.c, k.d);
        -(k * g)
    }

    /// Nyquist frequency, Hz.
    pub fn nyquist_hz(&self) -> f64 {
        0.5 / self.ts_s
    }

    /// L on the log grid from 0.1 Hz to just below Nyquist.
    pub fn response(&self) -> LoopResponse {
        let nyquist_hz = self.nyquist_hz();
        let frequency_hz: Vec<f64> = (0..GRID_POINTS)
            .map(|i| {
                LOWEST_HZ
                    * (nyquist_hz * 0.999_999 / LOWEST_HZ).powf(i as f64 / (GRID_POINTS - 1) as f64)
            })
            .collect();
        let loop_gain = frequency_hz.iter().map(|&f| self.at(f)).collect();
        LoopResponse {
            frequency_hz,
            loop_gain,
        }
    }
}

/// The margins of `axis`'s loop on its own model.
pub fn margins(axis: &AxisDesign) -> Margins {
    margins_of(&LoopGain::new(axis))
}

/// The margins of a loop gain.
pub fn margins_of(loop_gain: &LoopGain) -> Margins {
    let resp = loop_gain.response();
    let (grid, values) = (&resp.frequency_hz, &resp.loop_gain);
    let mut out = Margins {
        gain_margin_db: None,
        gain_margin_hz: None,
        gain_reduction_margin_db: None,
        phase_margin_deg: None,
        phase_margin_hz: None,
        delay_margin_s: None,
        delay_margin_ticks: None,
        delay_margin_hz: None,
        modulus_margin: f64::INFINITY,
        modulus_margin_hz: 0.0,
        sensitivity_peak_db: f64::NEG_INFINITY,
        complementary_peak_db: f64::NEG_INFINITY,
    };
    for i in 1..grid.len() {
        let (l0, l1) = (values[i - 1], values[i]);
        // Phase crossover: L real and negative.
        if l0.im.signum() != l1.im.signum() && (l0.re < 0.0 || l1.re < 0.0) {
            let f = bisect(loop_gain, grid[i - 1], grid[i], |l| l.im);
            let l = loop_gain.at(f);
            if l.re < 0.0 {
                record_gain_crossing(&mut out, f, l.norm());
            }
        }
        // Gain crossover: |L| = 1.
        if (l0.norm() - 1.0).signum() != (l1.norm() - 1.0).signum() {
            let f = bisect(loop_gain, grid[i - 1], grid[i], |l| l.norm() - 1.0);
            record_phase_crossing(&mut out, f, loop_gain.at(f), loop_gain.ts_s);
        }
    }
    let (f_min, distance) = smallest_distance_to_minus_one(loop_gain, grid, values);
    out.modulus_margin = distance;
    out.modulus_margin_hz = f_min;
    out.sensitivity_peak_db = -20.0 * distance.log10();
    out.complementary_peak_db = values
        .iter()
        .map(|l| 20.0 * (l / (1.0 + l)).norm().log10())
        .fold(f64::NEG_INFINITY, f64::max);
    out
}

fn record_gain_crossing(out: &mut Margins, f_hz: f64, magnitude: f64) {
    let db = -20.0 * magnitude.log10();
    if db > 0.0 {
        if out.gain_margin_db.is_none_or(|best| db < best) {
            out.gain_margin_db = Some(db);
            out.gain_margin_hz = Some(f_hz);
        }
    } else if out.gain_reduction_margin_db.is_none_or(|best| db > best) {
        out.gain_reduction_margin_db = Some(db);
    }
}

fn record_phase_crossing(out: &mut Margins, f_hz: f64, l: Complex<f64>, ts_s: f64) {
    let pm = 180.0 + l.arg().to_degrees();
    let pm = if pm > 180.0 { pm - 360.0 } else { pm };
    if out
        .phase_margin_deg
        .is_none_or(|best| pm.abs() < best.abs())
    {
        out.phase_margin_deg = Some(pm);
        out.phase_margin_hz = Some(f_hz);
    }
    // Extra delay rotates the phase by -360 f tau degrees: it reaches -180 deg after the
    // phase margin wrapped to [0, 360).
    let delay_s = pm.rem_euclid(360.0) / (360.0 * f_hz);
    if out.delay_margin_s.is_none_or(|best| delay_s < best) {
        out.delay_margin_s = Some(delay_s);
        out.delay_margin_ticks = Some(delay_s / ts_s);
        out.delay_margin_hz = Some(f_hz);
    }
}

/// min |1 + L| over the grid, refined by golden-section search around the best grid point.
fn smallest_distance_to_minus_one(
    loop_gain: &LoopGain,
    grid: &[f64],
    values: &[Complex<f64>],
) -> (f64, f64) {
    let distance = |l: Complex<f64>| (1.0 + l).norm();
    let (i_min, _) = values
        .iter()
        .enumerate()
        .map(|(i, l)| (i, distance(*l)))
        .fold(
            (0, f64::INFINITY),
            |best, (i, d)| if d < best.1 { (i, d) } else { best },
        );
    let lo = grid[i_min.saturating_sub(1)];
    let hi = grid[(i_min + 1).min(grid.len() - 1)];
    let g = |f: f64| distance(loop_gain.at(f));
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (lo, hi);
    for _ in 0..GOLDEN_STEPS {
        let c = b - ratio * (b - a);
        let d = a + ratio * (b - a);
        if g(c) < g(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let f = 0.5 * (a + b);
    let refined = g(f);
    let grid_best = distance(values[i_min]);
    if refined < grid_best {
        (f, refined)
    } else {
        (grid[i_min], grid_best)
    }
}

/// Refines a sign change of `g(L(f))` between `lo` and `hi` by bisection.
fn bisect(loop_gain: &LoopGain, mut lo: f64, mut hi: f64, g: impl Fn(Complex<f64>) -> f64) -> f64 {
    let s_lo = g(loop_gain.at(lo)).signum();
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if g(loop_gain.at(mid)).signum() == s_lo {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// C (zI - A)^-1 B + D for a SISO system; NaN when zI - A is singular.
fn transfer(
    z: Complex<f64>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: f64,
) -> Complex<f64> {
    let n = a.nrows();
    let m = DMatrix::from_fn(
        n,
        n,
        |i, j| if i == j { z } else { Complex::new(0.0, 0.0) } - Complex::new(a[(i, j)], 0.0),
    );
    let rhs = DMatrix::from_fn(n, 1, |i, _| Complex::new(b[(i, 0)], 0.0));
    match m.lu().solve(&rhs) {
        Some(x) => {
            (0..n)
                .map(|i| Complex::new(c[(0, i)], 0.0) * x[(i, 0)])
                .sum::<Complex<f64>>()
                + d
        }
        None => Complex::new(f64::NAN, f64::NAN),
    }
}
