//! The cutting edge's compliance: the edge's displacement per force on the edge at a frequency,
//! for the passive tool and with the P-LQG loop closed.
//!
//! With the loop closed the system is sampled-data: the probe is sampled at the ticks, the law
//! K(z) computes the command, and the amplifier holds it from the sample's instant plus the
//! actuation delay tau. For a force F e^(jwt) on the edge the fundamental of the response is
//!
//!   G(jw) = G_ee + G_eu e^(-jw tau) (Z(jw) / T) K / (1 - K P_d) G_pe,
//!
//! with G_ee, G_eu, G_pe the structure's continuous responses (edge per edge force, edge per
//! command, probe per edge force), Z(jw) = (1 - e^(-jwT)) / (jw) the hold, P_d(z) the exact
//! pulse transfer from the command to the sampled probe (the modified z-transform of the
//! delayed hold, every alias included), g the actuator's small-signal gain (its hysteresis).
//! The discrete loop is exact; what the fundamental leaves out is the response to the
//! harmonics of the tick that the hold makes, at w + 2 pi m / T (the truth has them; the
//! independent check [`super::lifted`] includes them).

use crate::design::ControllerSystem;
use crate::model::{ContinuousStructure, InputDelay, ModelError, Structure, discretize_delayed};
use nalgebra::{Complex, DMatrix};
use std::f64::consts::PI;

type C64 = Complex<f64>;

/// A state-space system in Hessenberg form, to evaluate c (zI - A)^-1 b at many z in O(n^2)
/// each.
#[derive(Debug, Clone)]
pub(crate) struct Resolvent {
    h: DMatrix<f64>,
    /// The input columns, in the Hessenberg basis.
    b: DMatrix<f64>,
    /// The output rows, in the Hessenberg basis.
    c: DMatrix<f64>,
}

impl Resolvent {
    /// A with input columns `b` and output rows `c`.
    pub(crate) fn new(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> Self {
        let (q, h) = a.clone().hessenberg().unpack();
        Self {
            b: q.transpose() * b,
            c: c * &q,
            h,
        }
    }

    /// c_i (zI - A)^-1 b_j for every output row i and input column j, row-major in `out`
    /// (rows x columns); NaN where zI - A is singular.
    pub(crate) fn eval(&self, z: C64, out: &mut [C64]) {
        let n = self.h.nrows();
        let (ni, nj) = (self.c.nrows(), self.b.ncols());
        for j in 0..nj {
            let x = solve_hessenberg(&self.h, z, self.b.column(j).iter().copied(), n);
            for i in 0..ni {
                let mut v = C64::new(0.0, 0.0);
                for (k, xk) in x.iter().enumerate().take(n) {
                    v += xk * self.c[(i, k)];
                }
                out[i * nj + j] = v;
            }
        }
    }
}

/// (zI - H) x = b for upper Hessenberg H, by Gaussian elimination with partial pivoting
/// between neighbouring rows (the only ones below the diagonal that are not zero).
fn solve_hessenberg(h: &DMatrix<f64>, z: C64, b: impl Iterator<Item = f64>, n: usize) -> Vec<C64> {
    let zero = C64::new(0.0, 0.0);
    // M = zI - H, row-major; only the Hessenberg band is filled.
    let mut m = vec![zero; n * n];
    let mut x: Vec<C64> = b.take(n).map(|v| C64::new(v, 0.0)).collect();
    for i in 0..n {
        for j in i.saturating_sub(1)..n {
            let d = if i == j { z } else { zero };
            m[i * n + j] = d - h[(i, j)];
        }
    }
    for k in 0..n.saturating_sub(1) {
        if m[(k + 1) * n + k].norm() > m[k * n + k].norm() {
            for j in k..n {
                m.swap(k * n + j, (k + 1) * n + j);
            }
            x.swap(k, k + 1);
        }
        let pivot = m[k * n + k];
        if pivot.norm() == 0.0 {
            return vec![C64::new(f64::NAN, f64::NAN); n];
        }
        let factor = m[(k + 1) * n + k] / pivot;
        if factor != zero {
            for j in k..n {
                let v = m[k * n + j];
                m[(k + 1) * n + j] -= factor * v;
            }
            let r = x[k];
            x[k + 1] -= factor * r;
        }
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for j in i + 1..n {
            v -= m[i * n + j] * x[j];
        }
        x[i] = v / m[i * n + i];
    }
    x
}

/// The P-LQG loop around the tool, for the controlled compliance.
#[derive(Debug, Clone, Copy)]
pub struct ControlledLoop<'a> {
    /// The law from the probe's reading to the command.
    pub controller: &'a ControllerSystem,
    /// The sample-to-actuation delay of the machine.
    pub delay_s: f64,
}

/// The edge's compliance, ready to evaluate at any frequency.
#[derive(Debug, Clone)]
pub struct EdgeCompliance {
    tick_s: f64,
    /// The structure's continuous responses: rows edge, probe; columns edge force, command.
    structure: Resolvent,
    controlled: Option<Sampled>,
    /// The largest pole modulus of the sampled loop without the cut (the law on the tool out of
    /// the cut); the lobes hold only where it is below 1.
    loop_spectral_radius: Option<f64>,
}

/// The discrete parts of the controlled loop.
#[derive(Debug, Clone)]
struct Sampled {
    controller: Resolvent,
    controller_d: f64,
    /// The plant from the command (held, delayed) to the sampled probe: Phi with the columns
    /// Gamma0 (the newer command) and Gamma1 (the older).
    plant: Resolvent,
    whole_ticks: i32,
    delay_s: f64,
}

impl EdgeCompliance {
    /// The passive tool's (the actuator holds no force): the structure's alone.
    pub fn passive(structure: &Structure, tick_s: f64) -> Result<Self, ModelError> {
        structure.check()?;
        Ok(Self {
            tick_s,
            structure: structure_resolvent(&structure.continuous()),
            controlled: None,
            loop_spectral_radius: None,
        })
    }

    /// The largest pole modulus of the controlled loop without the cut (None for the passive
    /// tool, which is stable): at or above 1 the loop is unstable before the tool touches the
    /// workpiece, and no lobe means anything.
    pub fn loop_spectral_radius(&self) -> Option<f64> {
        self.loop_spectral_radius
    }

    /// The tool's with `lp` closed, the law discrete at `tick_s`.
    pub fn controlled(
        structure: &Structure,
        tick_s: f64,
        lp: &ControlledLoop<'_>,
    ) -> Result<Self, ModelError> {
        structure.check()?;
        let s = structure.continuous();
        let delay = InputDelay::new(lp.delay_s, tick_s)?;
        let zoh = discretize_delayed(&s.a, &s.b_command, &delay)?;
        let mut gammas = DMatrix::zeros(s.states(), 2);
        gammas.set_column(0, &zoh.gamma0.column(0));
        gammas.set_column(1, &zoh.gamma1.column(0));
        let k = lp.controller;
        let radius = crate::linalg::spectral_radius(&sampled_loop(&s, &zoh, &delay, k)).map_err(
            |source| ModelError::Numerics {
                what: "the poles of the controlled loop without the cut".into(),
                source,
            },
        )?;
        Ok(Self {
            tick_s,
            loop_spectral_radius: Some(radius),
            structure: structure_resolvent(&s),
            controlled: Some(Sampled {
                controller: Resolvent::new(&k.a, &k.b, &k.c),
                controller_d: k.d,
                plant: Resolvent::new(&zoh.phi, &gammas, &s.c_probe),
                whole_ticks: delay.whole_ticks as i32,
                delay_s: lp.delay_s,
            }),
        })
    }

    /// The compliance at `f_hz`, m/N (the fundamental of the response, see the module
    /// documentation).
    pub fn at(&self, f_hz: f64) -> C64 {
        let w = 2.0 * PI * f_hz;
        let s = C64::new(0.0, w);
        // [edge, probe] x [edge force, command].
        let mut g = [C64::new(0.0, 0.0); 4];
        self.structure.eval(s, &mut g);
        let (g_ee, g_eu, g_pe) = (g[0], g[1], g[2]);
        let Some(l) = &self.controlled else {
            return g_ee;
        };
        let t = self.tick_s;
        let z = C64::from_polar(1.0, w * t);
        let mut kv = [C64::new(0.0, 0.0); 1];
        l.controller.eval(z, &mut kv);
        let k = kv[0] + l.controller_d;
        let mut pv = [C64::new(0.0, 0.0); 2];
        l.plant.eval(z, &mut pv);
        let zinv = z.inv();
        let p_d = pv[0] * zinv.powi(l.whole_ticks) + pv[1] * zinv.powi(l.whole_ticks + 1);
        let hold = if w == 0.0 {
            C64::new(1.0, 0.0)
        } else {
            (1.0 - C64::from_polar(1.0, -w * t)) / C64::new(0.0, w * t)
        };
        let delay = C64::from_polar(1.0, -w * l.delay_s);
        g_ee + g_eu * delay * hold * k / (1.0 - k * p_d) * g_pe
    }
}

/// The sampled loop of the structure `s` (discretized with its delay as `zoh`) and the law `k`,
/// on the states [structure; u[k-1] ... u[k-d-1]; the law's].
fn sampled_loop(
    s: &ContinuousStructure,
    zoh: &crate::model::DelayedZoh,
    delay: &InputDelay,
    k: &ControllerSystem,
) -> DMatrix<f64> {
    let ns = s.states();
    let d = delay.whole_ticks as usize;
    let np = d + 1;
    let nc = k.a.nrows();
    let n = ns + np + nc;
    let (p0, z0) = (ns, ns + np);
    let mut m = DMatrix::zeros(n, n);
    // u = C_c z + D_c c_p x: its row over the loop's states.
    let mut u = DMatrix::zeros(1, n);
    u.view_mut((0, 0), (1, ns)).copy_from(&(&s.c_probe * k.d));
    u.view_mut((0, z0), (1, nc)).copy_from(&k.c);
    m.view_mut((0, 0), (ns, ns)).copy_from(&zoh.phi);
    // The newer command u[k-d] (u itself when d = 0), the older u[k-d-1].
    let newer = if d == 0 {
        u.clone()
    } else {
        let mut r = DMatrix::zeros(1, n);
        r[(0, p0 + d - 1)] = 1.0;
        r
    };
    let mut older = DMatrix::zeros(1, n);
    older[(0, p0 + d)] = 1.0;
    let plant_rows = &zoh.gamma0 * newer + &zoh.gamma1 * older;
    let top = m.view((0, 0), (ns, n)) + plant_rows;
    m.view_mut((0, 0), (ns, n)).copy_from(&top);
    m.view_mut((p0, 0), (1, n)).copy_from(&u);
    for j in 1..np {
        m[(p0 + j, p0 + j - 1)] = 1.0;
    }
    m.view_mut((z0, 0), (nc, ns))
        .copy_from(&(&k.b * &s.c_probe));
    m.view_mut((z0, z0), (nc, nc)).copy_from(&k.a);
    m
}

/// The structure's responses: rows [edge, probe], columns [edge force, command].
fn structure_resolvent(s: &ContinuousStructure) -> Resolvent {
    let n = s.states();
    let mut b = DMatrix::zeros(n, 2);
    b.set_column(0, &s.b_edge.column(0));
    b.set_column(1, &s.b_command.column(0));
    let mut c = DMatrix::zeros(2, n);
    c.set_row(0, &s.c_edge.row(0));
    c.set_row(1, &s.c_probe.row(0));
    Resolvent::new(&s.a, &b, &c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ToolActuator;

    fn tool() -> ToolActuator {
        ToolActuator {
            mass_kg: 0.53,
            stiffness_n_per_m: 14.6e6,
            damping_n_s_per_m: 10.0,
        }
    }

    #[test]
    fn the_passive_compliance_is_the_single_mode_one() {
        let g = EdgeCompliance::passive(&Structure::rigid(tool()), 1e-4).unwrap();
        for f in [0.0, 100.0, 835.0, 3000.0] {
            let w = 2.0 * PI * f;
            let want = 1.0 / C64::new(14.6e6 - 0.53 * w * w, 10.0 * w);
            assert!((g.at(f) - want).norm() < 1e-12 * want.norm(), "{f}");
        }
    }

    #[test]
    fn a_static_proportional_law_stiffens_the_tool_at_low_frequency() {
        // u = -P y with no delay: at low frequency the tool sees k + P.
        let p = 2.0e6;
        let k = ControllerSystem {
            a: DMatrix::zeros(1, 1),
            b: DMatrix::zeros(1, 1),
            c: DMatrix::zeros(1, 1),
            d: -p,
        };
        let lp = ControlledLoop {
            controller: &k,
            delay_s: 0.0,
        };
        let g = EdgeCompliance::controlled(&Structure::rigid(tool()), 1e-4, &lp).unwrap();
        let g0 = g.at(1e-3);
        assert!((g0.re * (14.6e6 + p) - 1.0).abs() < 1e-6, "{g0}");
    }
}
