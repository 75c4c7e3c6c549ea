//! An independent check of the lobes: the spectral radius of the simulated lathe's own linear
//! map over one tick (the lifted discrete-time system), at one depth and one speed.
//!
//! The map is the truth plant's step, linearized (in the cut, no hardness scatter, the
//! actuator at its small-signal gain), written out state by state: the structure integrated
//! exactly over each truth step of h = T / N with the cut's feed-through continuous and the
//! rest of the cut held; the force model sampled at the tick; the commands applied at their
//! instants (the older until the delay's fraction, the newer after); the law of the
//! controller; and the surface memory, one (sigma, sigma') pair per truth step of the last
//! revolution, read back by the same cubic Hermite interpolation the truth plant uses (the held
//! value the mid-step value minus h^2/24 of its second derivative). Every harmonic of the tick
//! is in it, which the lobes' fundamental leaves out; nothing of the lobes' sweep is shared.
//! The cut is stable where every eigenvalue is inside the unit circle.
//!
//! Its size is the surface memory's: two states per truth step of the spindle period, so it is
//! for a few speeds, not a grid (8000 rev/min at 40 kHz: about 640 states).

use super::lobes::CutDynamics;
use crate::linalg::{self, LinalgError};
use crate::model::{InputDelay, ModelError, Structure};
use crate::plqg::ControllerSystem;
use nalgebra::{DMatrix, DVector};

/// The controlled loop of the check (None in [`LiftedCheck::new`]: the passive tool).
#[derive(Debug, Clone, Copy)]
pub struct LiftedLoop<'a> {
    /// The law.
    pub controller: &'a ControllerSystem,
    /// The sample-to-actuation delay, s.
    pub delay_s: f64,
}

/// The linear truth over one tick at one depth and speed.
#[derive(Debug, Clone)]
pub struct LiftedCheck {
    /// The one-tick map.
    pub map: DMatrix<f64>,
}

/// Where each part sits in the lifted state.
struct Layout {
    ns: usize,
    nf: usize,
    nc: usize,
    np: usize,
    /// Points of the surface memory.
    line: usize,
}

impl Layout {
    fn force(&self) -> usize {
        self.ns
    }
    fn controller(&self) -> usize {
        self.ns + self.nf
    }
    fn past(&self) -> usize {
        self.controller() + self.nc
    }
    fn surface(&self) -> usize {
        self.past() + self.np
    }
    fn n(&self) -> usize {
        self.surface() + 2 * self.line
    }
}

/// What one substep needs.
struct Parts {
    n_sub: usize,
    h_s: f64,
    /// The structure with the cut's continuous stiffness, exact over a whole truth step and
    /// over the two pieces a command's instant splits one into: (A, [B_u, B_e]).
    whole: (DMatrix<f64>, DMatrix<f64>),
    first: (DMatrix<f64>, DMatrix<f64>),
    rest: (DMatrix<f64>, DMatrix<f64>),
    /// Which truth step the command's instant falls in, and where in it (s from its start).
    split: (usize, f64),
    c_probe: DMatrix<f64>,
    c_edge: DMatrix<f64>,
    c_edge_rate: DMatrix<f64>,
    /// b / b0.
    depth_ratio: f64,
    mu: f64,
    /// The spindle period in truth steps.
    delay_steps: f64,
}

impl LiftedCheck {
    /// The map of `structure` cutting `depth_mm` at `speed_rpm` (the force model of `cut`), with
    /// `oversample` truth steps per tick and the loop `lp` closed (None: the passive tool).
    pub fn new(
        structure: &Structure,
        cut: &CutDynamics<'_>,
        oversample: usize,
        depth_mm: f64,
        speed_rpm: f64,
        lp: Option<&LiftedLoop<'_>>,
    ) -> Result<Self, ModelError> {
        structure.check()?;
        let n_sub = oversample.max(1);
        let h_s = cut.tick_s / n_sub as f64;
        let delay_steps = 60.0 / speed_rpm / h_s;
        let depth_ratio = depth_mm / cut.identified_depth_mm;
        let k_cut = cut.force.ss.d[(0, 0)] * depth_ratio;
        let s = structure.continuous().with_edge_stiffness(k_cut);
        let ns = s.states();
        let mut b = DMatrix::zeros(ns, 2);
        b.set_column(0, &s.b_command.column(0));
        b.set_column(1, &s.b_edge.column(0));
        let delay = InputDelay::new(lp.map_or(0.0, |l| l.delay_s), cut.tick_s)?;
        let frac_s = delay.fraction_s;
        let split = (
            (frac_s / h_s).floor() as usize,
            frac_s - (frac_s / h_s).floor() * h_s,
        );
        let zoh = |t: f64| {
            linalg::zoh(&s.a, &b, t).map_err(|source| ModelError::Numerics {
                what: "the lifted check's step".into(),
                source,
            })
        };
        // A command's instant on a step boundary splits nothing (the pieces are never used).
        let piece = |t: f64| if t > 0.0 && t < h_s { zoh(t) } else { zoh(h_s) };
        let mut c_edge_rate = DMatrix::zeros(1, ns);
        let edge = (0..ns).find(|&j| s.c_edge[(0, j)] == 1.0).unwrap_or(0);
        c_edge_rate[(0, edge + 1)] = 1.0;
        let parts = Parts {
            n_sub,
            h_s,
            whole: zoh(h_s)?,
            first: piece(split.1)?,
            rest: piece(h_s - split.1)?,
            split,
            c_probe: s.c_probe.clone(),
            c_edge: s.c_edge.clone(),
            c_edge_rate,
            depth_ratio,
            mu: cut.overlap,
            delay_steps,
        };
        let layout = Layout {
            ns,
            nf: cut.force.states(),
            nc: lp.map_or(0, |l| l.controller.a.nrows()),
            np: if lp.is_some() {
                delay.past_inputs() + 1
            } else {
                0
            },
            line: delay_steps.ceil() as usize + 3,
        };
        let n = layout.n();
        let mut map = DMatrix::zeros(n, n);
        for j in 0..n {
            let mut e = DVector::zeros(n);
            e[j] = 1.0;
            let next = step_tick(&e, &layout, &parts, cut, lp, &delay);
            map.set_column(j, &next);
        }
        Ok(Self { map })
    }

    /// Largest eigenvalue modulus of the map (the cut is stable below 1).
    pub fn spectral_radius(&self) -> Result<f64, LinalgError> {
        linalg::spectral_radius(&self.map)
    }
}

/// The surface one revolution back at `back` steps before the newest point, by cubic Hermite
/// interpolation between the stored points: its value, and its second derivative in the
/// normalized time of a step (d^2 / dtau^2).
fn surface_back(x: &DVector<f64>, layout: &Layout, p: &Parts, back: f64) -> (f64, f64) {
    let k = back.floor();
    let t = 1.0 - (back - k);
    let k = k as usize;
    let point = |j: usize| {
        let i = layout.surface() + 2 * j;
        (x[i], x[i + 1] * p.h_s)
    };
    let (p0, m0) = point(k + 1);
    let (p1, m1) = point(k);
    let (t2, t3) = (t * t, t * t * t);
    let value = (2.0 * t3 - 3.0 * t2 + 1.0) * p0
        + (t3 - 2.0 * t2 + t) * m0
        + (-2.0 * t3 + 3.0 * t2) * p1
        + (t3 - t2) * m1;
    let second = (12.0 * t - 6.0) * p0
        + (6.0 * t - 4.0) * m0
        + (-12.0 * t + 6.0) * p1
        + (6.0 * t - 2.0) * m1;
    (value, second)
}

/// The lifted state after one tick.
fn step_tick(
    x0: &DVector<f64>,
    layout: &Layout,
    p: &Parts,
    cut: &CutDynamics<'_>,
    lp: Option<&LiftedLoop<'_>>,
    delay: &InputDelay,
) -> DVector<f64> {
    let mut x = x0.clone();
    let ns = layout.ns;
    let fm = &cut.force.ss;
    let struct_of = |x: &DVector<f64>| x.rows(0, ns).into_owned();
    // The probe sample, the law, the commands of this tick.
    let y = (&p.c_probe * struct_of(&x))[(0, 0)];
    let (u, z_next) = match lp {
        Some(l) => {
            let z = x.rows(layout.controller(), layout.nc).into_owned();
            let u = (&l.controller.c * &z)[(0, 0)] + l.controller.d * y;
            (u, Some(&l.controller.a * &z + &l.controller.b * y))
        }
        None => (0.0, None),
    };
    // p_j = u[k-j]; the command over [t_k, t_k + f) is u[k-d-1], after it u[k-d].
    let past = |j: usize| if j == 0 { u } else { x[layout.past() + j - 1] };
    let d = delay.whole_ticks as usize;
    let (older, newer) = if lp.is_some() {
        (past(d + 1), past(d))
    } else {
        (0.0, 0.0)
    };
    // The force model's sample: the chip thickness at the tick's start.
    let x_e = (&p.c_edge * struct_of(&x))[(0, 0)];
    let (surface_now, _) = surface_back(&x, layout, p, p.delay_steps);
    let chip = x_e - p.mu * surface_now;
    let xf = x.rows(layout.force(), layout.nf).into_owned();
    let f_states = (&fm.c * &xf)[(0, 0)] * p.depth_ratio;
    let xf_next = &fm.a * &xf + &fm.b * chip;
    for n in 0..p.n_sub {
        // The delayed surface held over this step (the truth plant's value), the cut on it.
        let (mid, second) = surface_back(&x, layout, p, p.delay_steps - 0.5);
        let held = mid - second / 24.0;
        let edge_force = -(f_states - fm.d[(0, 0)] * p.depth_ratio * p.mu * held);
        let mut s = struct_of(&x);
        let command_at = |fraction_done: bool| if fraction_done { newer } else { older };
        let split_here = delay.has_fraction() && n == p.split.0 && p.split.1 > 0.0;
        if split_here {
            s = &p.first.0 * &s
                + column(&p.first.1, 0) * older
                + column(&p.first.1, 1) * edge_force;
            s = &p.rest.0 * &s + column(&p.rest.1, 0) * newer + column(&p.rest.1, 1) * edge_force;
        } else {
            let after =
                !delay.has_fraction() || n > p.split.0 || (n == p.split.0 && p.split.1 == 0.0);
            s = &p.whole.0 * &s
                + column(&p.whole.1, 0) * command_at(after)
                + column(&p.whole.1, 1) * edge_force;
        }
        x.rows_mut(0, ns).copy_from(&s);
        push_surface(&mut x, layout, p);
    }
    x.rows_mut(layout.force(), layout.nf).copy_from(&xf_next);
    if let Some(z) = z_next {
        x.rows_mut(layout.controller(), layout.nc).copy_from(&z);
        for j in (1..layout.np).rev() {
            x[layout.past() + j] = x[layout.past() + j - 1];
        }
        if layout.np > 0 {
            x[layout.past()] = u;
        }
    }
    x
}

fn column(m: &DMatrix<f64>, j: usize) -> DVector<f64> {
    m.column(j).into_owned()
}

/// Shifts the surface memory by one step, the edge's position and rate at the front (in the
/// cut, the surface is where the edge is).
fn push_surface(x: &mut DVector<f64>, layout: &Layout, p: &Parts) {
    let s = x.rows(0, layout.ns).into_owned();
    let sigma = (&p.c_edge * &s)[(0, 0)];
    let rate = (&p.c_edge_rate * &s)[(0, 0)];
    let base = layout.surface();
    for j in (1..layout.line).rev() {
        x[base + 2 * j] = x[base + 2 * (j - 1)];
        x[base + 2 * j + 1] = x[base + 2 * (j - 1) + 1];
    }
    x[base] = sigma;
    x[base + 1] = rate;
}
