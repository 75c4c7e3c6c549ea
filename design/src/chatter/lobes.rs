//! Stability lobes: the limiting depth of cut over spindle speed.
//!
//! The cut pushes the edge out with F = (b / b0) K(jw) h, h = (1 - mu e^(-jw T)) x_edge the
//! chip thickness' variation and K the force model's stiffness at the identification depth b0
//! (its feed-through, continuous, and its states, sampled at the ticks and held: the
//! fundamental of that is K_s(e^(jwT)) Z(jw) / T). With the edge's compliance G (passive, or
//! with the loop closed, [`super::compliance`]) the cut is on the edge of stability where
//!
//!   1 + b G1(w) (1 - mu e^(-jw T)) = 0,   G1 = K G / b0 (per mm of depth).
//!
//! For each chatter frequency w that fixes 1 - mu e^(-jw T) = -1 / (b G1): a point of the
//! circle of centre 1 and radius mu on the ray of angle alpha = arg(-1 / G1), at the distances
//! rho from the origin that solve rho^2 - 2 rho cos(alpha) + 1 - mu^2 = 0 (for mu = 1:
//! rho = 2 cos(alpha), so b = -1 / (2 Re G1), the classic lobes). Each rho > 0 gives a depth
//! b = 1 / (|G1| rho) and a phase eps = -arg((1 - rho e^(j alpha)) / mu) in [0, 2 pi): the
//! spindle period is T = (eps / 2 pi + k) / f for every lobe k = 0, 1, 2, .... The limiting
//! depth at a speed is the least b over every lobe that passes through it (the lower envelope);
//! its floor over all speeds is min_w b(w).
//!
//! The frequency grid refines itself where the phase or the magnitude of G1 moves fast (near
//! the modes), so a mode with 0.2 % damping is resolved as well as a broad one.

use super::compliance::{EdgeCompliance, held_command};
use crate::model::ForceModel;
use nalgebra::{Complex, DMatrix};
use std::f64::consts::PI;

type C64 = Complex<f64>;

/// Points of the first, logarithmic frequency grid.
const BASE_POINTS: usize = 512;
/// The grid is refined until neighbours differ by less than this phase of G1, rad...
const MAX_PHASE_STEP_RAD: f64 = 0.03;
/// ... and this ratio of magnitudes.
const MAX_MAGNITUDE_STEP: f64 = 1.03;
/// The most points the refined grid may have.
const MAX_POINTS: usize = 60_000;

/// The cut at the force model's identification depth.
#[derive(Debug, Clone, Copy)]
pub struct CutDynamics<'a> {
    /// The force model at the loop rate: the dynamic force per chip-thickness variation, at
    /// the identification depth.
    pub force: &'a ForceModel,
    /// The loop's tick (the force model's sample period), s.
    pub tick_s: f64,
    /// The depth the force model was identified at, mm.
    pub identified_depth_mm: f64,
    /// mu: the overlap factor times the axis's regeneration factor.
    pub overlap: f64,
}

impl CutDynamics<'_> {
    /// The fundamental of the cutting stiffness at `f_hz` per mm of depth, N/m/mm.
    pub fn stiffness_per_mm(&self, f_hz: f64) -> C64 {
        let ss = &self.force.ss;
        let w = 2.0 * PI * f_hz;
        let t = self.tick_s;
        let z = C64::from_polar(1.0, w * t);
        let n = ss.states();
        let states = if n == 0 || ss.c.iter().all(|c| *c == 0.0) {
            C64::new(0.0, 0.0)
        } else {
            let m = DMatrix::from_fn(n, n, |i, j| {
                let d = if i == j { z } else { C64::new(0.0, 0.0) };
                d - ss.a[(i, j)]
            });
            let rhs = DMatrix::from_fn(n, 1, |i, _| C64::new(ss.b[(i, 0)], 0.0));
            match m.lu().solve(&rhs) {
                Some(x) => (0..n).map(|i| x[(i, 0)] * ss.c[(0, i)]).sum(),
                None => C64::new(f64::NAN, f64::NAN),
            }
        };
        (ss.d[(0, 0)] + states * held_command(w, t, 0.0)) / self.identified_depth_mm
    }
}

/// The limiting depth at one spindle speed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DepthLimit {
    /// Spindle speed, rev/min.
    pub spindle_speed_rpm: f64,
    /// The deepest stable cut, mm (infinite: stable at any depth).
    pub depth_limit_mm: f64,
    /// The frequency the tool chatters at beyond it, Hz (NaN without a limit).
    pub chatter_frequency_hz: f64,
}

/// Speeds [`LobeCurve::least_within`] samples across a wander's band.
pub const WANDER_SAMPLES: usize = 161;

/// The lobes of one tool state over a speed grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Lobes {
    /// mu used.
    pub overlap: f64,
    /// The speeds, rev/min.
    pub spindle_speed_rpm: Vec<f64>,
    /// The limiting depth at each, mm.
    pub depth_limit_mm: Vec<f64>,
    /// The chatter frequency at each, Hz.
    pub chatter_frequency_hz: Vec<f64>,
    /// The least depth limit over the grid, mm.
    pub min_depth_limit_mm: f64,
    /// The floor over every speed, min over the frequency of b (the lobes' asymptote at low
    /// speed), mm.
    pub floor_depth_mm: f64,
    /// The chatter frequency at the floor, Hz.
    pub floor_frequency_hz: f64,
}

/// One frequency sample of the characteristic equation: up to two crossings (b mm, eps/2pi).
#[derive(Debug, Clone, Copy)]
struct Sample {
    f_hz: f64,
    branch: [Option<(f64, f64)>; 2],
}

/// The frequency samples of a tool state and a cut, ready for any speed grid.
#[derive(Debug, Clone)]
pub struct LobeCurve {
    overlap: f64,
    samples: Vec<Sample>,
}

impl LobeCurve {
    /// Samples the characteristic equation of `g` and `cut` over `band_hz`.
    pub fn new(g: &EdgeCompliance, cut: &CutDynamics<'_>, band_hz: (f64, f64)) -> Self {
        Self::of(|f| g.at(f), cut, band_hz)
    }

    /// [`LobeCurve::new`] for any compliance `g` (m/N at a frequency in Hz): a measured one,
    /// interpolated between its lines (`lathe-avc lobes --frf`).
    pub fn of(g: impl Fn(f64) -> C64, cut: &CutDynamics<'_>, band_hz: (f64, f64)) -> Self {
        let g1 = |f: f64| cut.stiffness_per_mm(f) * g(f);
        let grid = refined_grid(&g1, band_hz);
        let samples = grid
            .into_iter()
            .map(|(f, v)| Sample {
                f_hz: f,
                branch: crossings(v, cut.overlap),
            })
            .collect();
        Self {
            overlap: cut.overlap,
            samples,
        }
    }

    /// The floor: min over the frequency of b, mm, and its frequency.
    pub fn floor(&self) -> (f64, f64) {
        let mut best = (f64::INFINITY, f64::NAN);
        for s in &self.samples {
            for (b, _) in s.branch.iter().flatten() {
                if *b < best.0 {
                    best = (*b, s.f_hz);
                }
            }
        }
        best
    }

    /// The lower envelope of every lobe on the (ascending) `speeds_rpm`.
    pub fn envelope(&self, speeds_rpm: &[f64]) -> Lobes {
        let mut depth = vec![f64::INFINITY; speeds_rpm.len()];
        let mut freq = vec![f64::NAN; speeds_rpm.len()];
        if let (Some(&lo), Some(&hi)) = (speeds_rpm.first(), speeds_rpm.last()) {
            // The pieces come shallowest first: once one is deeper than the envelope's highest
            // point, none after it can lower the envelope. (The highest point only falls, so
            // checking it now and then is safe.)
            let mut worst = f64::INFINITY;
            for (i, seg) in self.segments_by_depth().iter().enumerate() {
                if i % 256 == 0 {
                    worst = depth.iter().copied().fold(0.0, f64::max);
                }
                if seg.min_depth() >= worst {
                    break;
                }
                seg.apply(speeds_rpm, (lo, hi), &mut depth, &mut freq);
            }
        }
        let min_depth_limit_mm = depth.iter().copied().fold(f64::INFINITY, f64::min);
        let (floor_depth_mm, floor_frequency_hz) = self.floor();
        Lobes {
            overlap: self.overlap,
            spindle_speed_rpm: speeds_rpm.to_vec(),
            depth_limit_mm: depth,
            chatter_frequency_hz: freq,
            min_depth_limit_mm,
            floor_depth_mm,
            floor_frequency_hz,
        }
    }

    /// The limiting depth at one speed.
    pub fn at(&self, speed_rpm: f64) -> DepthLimit {
        let l = self.envelope(&[speed_rpm]);
        DepthLimit {
            spindle_speed_rpm: speed_rpm,
            depth_limit_mm: l.depth_limit_mm[0],
            chatter_frequency_hz: l.chatter_frequency_hz[0],
        }
    }

    /// The least limiting depth over the speeds within `fraction` of `speed_rpm` (those a
    /// spindle whose speed wanders that far visits; at low speeds the lobes are a few rev/min
    /// wide, so a pocket's peak is not a depth such a spindle can cut), sampled at
    /// [`WANDER_SAMPLES`] speeds across the band; the limit at `speed_rpm` itself when
    /// `fraction` is 0. Its `spindle_speed_rpm` is `speed_rpm`.
    pub fn least_within(&self, speed_rpm: f64, fraction: f64) -> DepthLimit {
        if fraction <= 0.0 {
            return self.at(speed_rpm);
        }
        let last = (WANDER_SAMPLES - 1) as f64;
        let speeds: Vec<f64> = (0..WANDER_SAMPLES)
            .map(|i| speed_rpm * (1.0 + fraction * (2.0 * i as f64 / last - 1.0)))
            .collect();
        let l = self.envelope(&speeds);
        let least = (0..speeds.len())
            .min_by(|&a, &b| l.depth_limit_mm[a].total_cmp(&l.depth_limit_mm[b]))
            .unwrap_or(0);
        DepthLimit {
            spindle_speed_rpm: speed_rpm,
            depth_limit_mm: l.depth_limit_mm[least],
            chatter_frequency_hz: l.chatter_frequency_hz[least],
        }
    }

    /// Every piece of a lobe between two neighbouring frequencies, the shallowest first.
    fn segments_by_depth(&self) -> Vec<Segment> {
        let mut out = Vec::new();
        for w in self.samples.windows(2) {
            for br in 0..2 {
                if let (Some(a), Some(b)) = (w[0].branch[br], w[1].branch[br]) {
                    // A jump of eps through 2 pi is not a piece of one lobe.
                    if (a.1 - b.1).abs() < 0.5 {
                        out.push(Segment {
                            f: (w[0].f_hz, w[1].f_hz),
                            depth: (a.0, b.0),
                            phase: (a.1, b.1),
                        });
                    }
                }
            }
        }
        out.sort_by(|x, y| x.min_depth().total_cmp(&y.min_depth()));
        out
    }
}

/// A piece of a lobe between two frequency samples.
#[derive(Debug, Clone, Copy)]
struct Segment {
    f: (f64, f64),
    depth: (f64, f64),
    phase: (f64, f64),
}

impl Segment {
    fn min_depth(&self) -> f64 {
        self.depth.0.min(self.depth.1)
    }

    /// Lowers `depth` (and sets `freq`) at the grid speeds this piece passes through, for
    /// every lobe number k that reaches the grid's range `(lo, hi)`.
    fn apply(&self, speeds: &[f64], (lo, hi): (f64, f64), depth: &mut [f64], freq: &mut [f64]) {
        let speed = |f: f64, e: f64, k: f64| 60.0 * f / (k + e);
        let (f_min, f_max) = (self.f.0.min(self.f.1), self.f.0.max(self.f.1));
        let (e_min, e_max) = (
            self.phase.0.min(self.phase.1),
            self.phase.0.max(self.phase.1),
        );
        let k_first = (60.0 * f_min / hi - e_max).ceil().max(0.0);
        let k_last = (60.0 * f_max / lo - e_min).floor();
        let mut k = k_first;
        while k <= k_last {
            let na = speed(self.f.0, self.phase.0, k);
            let nb = speed(self.f.1, self.phase.1, k);
            let (n_lo, n_hi) = (na.min(nb), na.max(nb));
            let start = speeds.partition_point(|&n| n < n_lo);
            for j in start..speeds.len() {
                let n = speeds[j];
                if n > n_hi {
                    break;
                }
                let t = if nb == na { 0.0 } else { (n - na) / (nb - na) };
                let b = self.depth.0 + t * (self.depth.1 - self.depth.0);
                if b < depth[j] {
                    depth[j] = b;
                    freq[j] = self.f.0 + t * (self.f.1 - self.f.0);
                }
            }
            k += 1.0;
        }
    }
}

/// The crossings of the characteristic equation at one frequency, G1 = `g1` per mm: up to
/// two (depth mm, eps / 2 pi in [0, 1)).
fn crossings(g1: C64, mu: f64) -> [Option<(f64, f64)>; 2] {
    let mut out = [None, None];
    if !(g1.norm() > 0.0 && g1.norm().is_finite() && mu > 0.0) {
        return out;
    }
    let w = -g1.inv();
    let alpha = w.arg();
    let cos = alpha.cos();
    let disc = cos * cos - 1.0 + mu * mu;
    if disc < 0.0 {
        return out;
    }
    let root = disc.sqrt();
    for (i, rho) in [cos + root, cos - root].into_iter().enumerate() {
        if rho > 1e-12 {
            let point = C64::from_polar(rho, alpha);
            let eps = (-((C64::new(1.0, 0.0) - point) / mu).arg()).rem_euclid(2.0 * PI);
            out[i] = Some((w.norm() / rho, eps / (2.0 * PI)));
        }
        if mu >= 1.0 {
            // The second root is the origin (no crossing).
            break;
        }
    }
    out
}

/// A logarithmic grid over `band` refined by bisection where `g1` moves fast, each base
/// interval at most [`MAX_DEPTH`] times (a zero of `g1` or a jump never converges).
fn refined_grid(g1: &impl Fn(f64) -> C64, (lo, hi): (f64, f64)) -> Vec<(f64, C64)> {
    let base: Vec<(f64, C64)> = (0..BASE_POINTS)
        .map(|i| {
            let f = lo * (hi / lo).powf(i as f64 / (BASE_POINTS - 1) as f64);
            (f, g1(f))
        })
        .collect();
    let mut grid = Vec::with_capacity(4 * BASE_POINTS);
    for w in base.windows(2) {
        grid.push(w[0]);
        refine(g1, w[0], w[1], 0, &mut grid);
    }
    if let Some(last) = base.last() {
        grid.push(*last);
    }
    grid
}

/// Bisections of one base interval at most.
const MAX_DEPTH: u32 = 14;

/// Pushes the points strictly between `a` and `b` that resolve `g1` there, in order.
fn refine(
    g1: &impl Fn(f64) -> C64,
    a: (f64, C64),
    b: (f64, C64),
    depth: u32,
    out: &mut Vec<(f64, C64)>,
) {
    let phase = (b.1 / a.1).arg().abs();
    let ratio = (b.1.norm() / a.1.norm()).max(a.1.norm() / b.1.norm());
    // A NaN ratio (a zero of g1) counts as fast, up to the depth limit.
    let fast = phase > MAX_PHASE_STEP_RAD || ratio.is_nan() || ratio > MAX_MAGNITUDE_STEP;
    if !fast || depth >= MAX_DEPTH || out.len() >= MAX_POINTS {
        return;
    }
    let f = 0.5 * (a.0 + b.0);
    let mid = (f, g1(f));
    refine(g1, a, mid, depth + 1, out);
    out.push(mid);
    refine(g1, mid, b, depth + 1, out);
}

/// The lobes of `g` and `cut` on `speeds_rpm` (ascending), the chatter frequencies searched
/// over `band_hz`.
pub fn lobes(
    g: &EdgeCompliance,
    cut: &CutDynamics<'_>,
    speeds_rpm: &[f64],
    band_hz: (f64, f64),
) -> Lobes {
    LobeCurve::new(g, cut, band_hz).envelope(speeds_rpm)
}

/// The limiting depth of `g` and `cut` at `speed_rpm`.
pub fn depth_limit_at(
    g: &EdgeCompliance,
    cut: &CutDynamics<'_>,
    speed_rpm: f64,
    band_hz: (f64, f64),
) -> DepthLimit {
    LobeCurve::new(g, cut, band_hz).at(speed_rpm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{DiscreteStateSpace, Structure, ToolActuator};

    fn tool() -> ToolActuator {
        ToolActuator {
            mass_kg: 0.53,
            stiffness_n_per_m: 14.6e6,
            damping_n_s_per_m: 10.0,
        }
    }

    /// A pure cutting stiffness: D = k_c at the identification depth, no states.
    fn stiffness(k_n_per_m: f64) -> ForceModel {
        ForceModel {
            ss: DiscreteStateSpace {
                a: DMatrix::zeros(0, 0),
                b: DMatrix::zeros(0, 1),
                c: DMatrix::zeros(1, 0),
                d: DMatrix::from_element(1, 1, k_n_per_m),
                ts_s: 1e-4,
            },
            static_force_n: 8.0,
            resampled_from_hz: None,
            realization: None,
        }
    }

    /// The lobes of the rigid tool on a pure cutting stiffness at mu = 1, over 100..5000 Hz.
    fn one_mode_curve() -> LobeCurve {
        let force = stiffness(1.346e5);
        let cut = CutDynamics {
            force: &force,
            tick_s: 1e-4,
            identified_depth_mm: 0.4,
            overlap: 1.0,
        };
        let g = EdgeCompliance::passive(&Structure::rigid(tool()), 1e-4).unwrap();
        LobeCurve::new(&g, &cut, (100.0, 5000.0))
    }

    #[test]
    fn the_floor_of_one_mode_is_2_k_zeta_over_k_c() {
        let curve = one_mode_curve();
        let (floor, f) = curve.floor();
        let t = tool();
        let zeta = t.damping_ratio();
        let k_c = 1.346e5 / 0.4;
        let want = 2.0 * t.stiffness_n_per_m * zeta * (1.0 + zeta) / k_c;
        assert!((floor / want - 1.0).abs() < 1e-3, "{floor} mm vs {want} mm");
        assert!((f / t.natural_frequency_hz() - 1.0).abs() < 0.01, "{f} Hz");
        // At low speed the lobes crowd down to the floor; at high speed they rise above it.
        let speeds: Vec<f64> = (0..2000).map(|i| 300.0 + i as f64 * 3.85).collect();
        let lobes = curve.envelope(&speeds);
        eprintln!(
            "floor {floor} mm, grid min {} mm, at 300 rpm {} mm",
            lobes.min_depth_limit_mm, lobes.depth_limit_mm[0]
        );
        assert!((lobes.min_depth_limit_mm / want - 1.0).abs() < 0.05);
        assert!(
            lobes
                .depth_limit_mm
                .iter()
                .all(|b| *b >= floor * (1.0 - 1e-9))
        );
        let peak = lobes.depth_limit_mm.iter().copied().fold(0.0, f64::max);
        assert!(peak > 3.0 * floor, "{peak}");
    }

    #[test]
    fn a_wandering_speed_cuts_no_deeper_than_the_shallowest_lobe_it_visits() {
        let curve = one_mode_curve();
        // Over 792..808 rev/min on a fine grid, against the band of +/- 1 % of 800.
        let fine: Vec<f64> = (0..=1600).map(|i| 792.0 + i as f64 * 0.01).collect();
        let lobes = curve.envelope(&fine);
        let least = lobes
            .depth_limit_mm
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let w = curve.least_within(800.0, 0.01);
        assert_eq!(w.spindle_speed_rpm, 800.0);
        // Sampled every 0.1 rev/min, the band's trough within a small part of it.
        assert!(w.depth_limit_mm >= least * (1.0 - 1e-9), "{w:?} vs {least}");
        assert!(w.depth_limit_mm < least * 1.02, "{w:?} vs {least}");
        // The pockets at 800 lie well above that trough; no band, the limit at the speed.
        let at = curve.at(800.0);
        assert_eq!(curve.least_within(800.0, 0.0), at);
        assert!(at.depth_limit_mm >= w.depth_limit_mm);
        assert!(lobes.depth_limit_mm.iter().copied().fold(0.0, f64::max) > 2.0 * least);
    }

    #[test]
    fn the_lobe_pockets_sit_where_the_tooth_frequency_divides_the_chatter_frequency() {
        // For one mode the pocket of lobe k is just above f_n 60 / (k + 1/2) ... sweep a
        // range and check that the deepest stable cut sits between lobes k and k + 1.
        let force = stiffness(1.346e5);
        let cut = CutDynamics {
            force: &force,
            tick_s: 1e-4,
            identified_depth_mm: 0.4,
            overlap: 1.0,
        };
        let g = EdgeCompliance::passive(&Structure::rigid(tool()), 1e-4).unwrap();
        let fn_hz = tool().natural_frequency_hz();
        let speeds: Vec<f64> = (0..4000).map(|i| 12_000.0 + i as f64 * 2.0).collect();
        let lobes = lobes(&g, &cut, &speeds, (100.0, 5000.0));
        let (j, _) = lobes
            .depth_limit_mm
            .iter()
            .enumerate()
            .fold((0, 0.0), |b, (j, d)| if *d > b.1 { (j, *d) } else { b });
        let n = speeds[j];
        // Between lobe 2 (60 f / 2.x) and lobe 3: f / n * 60 = k + eps, the pocket at eps ~ 1.
        let revs = 60.0 * fn_hz / n;
        assert!(
            (revs - revs.round()).abs() < 0.15,
            "pocket at {n} rpm: {revs} waves per rev"
        );
    }
}
