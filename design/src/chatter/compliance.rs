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
//!
//! The same formula gives the compliance at the probe ([`CompliancePoint::Probe`]: a force on
//! the holder, the probe's reading), what commissioning measures through the actuator; with
//! the probe on the holder and no tool mode the two are one.

use crate::model::{ContinuousStructure, InputDelay, ModelError, Structure, discretize_delayed};
use crate::plqg::ControllerSystem;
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

/// Where a compliance is taken: the force acts there and the displacement is read there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompliancePoint {
    /// The cutting edge: a force on the edge, the edge's displacement (what the cut sees).
    Edge,
    /// The probe: a force on the holder, where the actuator acts, and the probe's reading (what
    /// a commissioning run measures through the actuator).
    Probe,
}

/// The exact pulse transfer P_d(z) from the command (held from its sample's instant plus the
/// delay, every alias included) to the sampled probe: the plant as the discrete law sees it.
#[derive(Debug, Clone)]
pub struct PulseTransfer {
    /// Phi with the columns Gamma0 (the newer command) and Gamma1 (the older), to the probe.
    plant: Resolvent,
    /// The continuous structure from the command to the probe.
    continuous: Resolvent,
    whole_ticks: i32,
    tick_s: f64,
    delay_s: f64,
}

impl PulseTransfer {
    /// The command-to-probe pulse transfer of `structure` at `tick_s` with `delay_s`.
    pub fn new(structure: &Structure, tick_s: f64, delay_s: f64) -> Result<Self, ModelError> {
        Ok(Self::of(&Discretized::new(structure, tick_s, delay_s)?))
    }

    fn of(d: &Discretized) -> Self {
        let (s, zoh) = (&d.structure, &d.zoh);
        let mut gammas = DMatrix::zeros(s.states(), 2);
        gammas.set_column(0, &zoh.gamma0.column(0));
        gammas.set_column(1, &zoh.gamma1.column(0));
        Self {
            plant: Resolvent::new(&zoh.phi, &gammas, &s.c_probe),
            continuous: Resolvent::new(&s.a, &s.b_command, &s.c_probe),
            whole_ticks: d.delay.whole_ticks as i32,
            tick_s: d.tick_s,
            delay_s: d.delay_s,
        }
    }

    /// P_d at `z`, m/N.
    pub fn at_z(&self, z: C64) -> C64 {
        let mut pv = [C64::new(0.0, 0.0); 2];
        self.plant.eval(z, &mut pv);
        let zinv = z.inv();
        pv[0] * zinv.powi(self.whole_ticks) + pv[1] * zinv.powi(self.whole_ticks + 1)
    }

    /// P_d at `f_hz` (z = e^(j 2 pi f T)), m/N.
    pub fn at(&self, f_hz: f64) -> C64 {
        self.at_z(C64::from_polar(1.0, 2.0 * PI * f_hz * self.tick_s))
    }

    /// The fundamental of P_d at `f_hz`, its term without the aliases: the continuous response
    /// to the command times the held command's fundamental ([`held_command`]), m/N.
    pub fn fundamental(&self, f_hz: f64) -> C64 {
        let w = 2.0 * PI * f_hz;
        let mut g = [C64::new(0.0, 0.0); 1];
        self.continuous.eval(C64::new(0.0, w), &mut g);
        g[0] * held_command(w, self.tick_s, self.delay_s)
    }
}

/// A structure with its delayed zero-order hold at one tick: what the pulse transfer and the
/// sampled loop are both built from.
struct Discretized {
    structure: ContinuousStructure,
    delay: InputDelay,
    zoh: crate::model::DelayedZoh,
    tick_s: f64,
    delay_s: f64,
}

impl Discretized {
    fn new(structure: &Structure, tick_s: f64, delay_s: f64) -> Result<Self, ModelError> {
        structure.check()?;
        let s = structure.continuous();
        let delay = InputDelay::new(delay_s, tick_s)?;
        let zoh = discretize_delayed(&s.a, &s.b_command, &delay)?;
        Ok(Self {
            structure: s,
            delay,
            zoh,
            tick_s,
            delay_s,
        })
    }
}

/// The discrete law K(z) from the probe's reading to the command, ready to evaluate.
#[derive(Debug, Clone)]
pub struct LawResponse {
    controller: Resolvent,
    d: f64,
    tick_s: f64,
}

impl LawResponse {
    /// `controller` at `tick_s`.
    pub fn new(controller: &ControllerSystem, tick_s: f64) -> Self {
        Self {
            controller: Resolvent::new(&controller.a, &controller.b, &controller.c),
            d: controller.d,
            tick_s,
        }
    }

    /// K at `z`, N/m.
    pub fn at_z(&self, z: C64) -> C64 {
        let mut kv = [C64::new(0.0, 0.0); 1];
        self.controller.eval(z, &mut kv);
        kv[0] + self.d
    }

    /// K at `f_hz`, N/m.
    pub fn at(&self, f_hz: f64) -> C64 {
        self.at_z(C64::from_polar(1.0, 2.0 * PI * f_hz * self.tick_s))
    }
}

/// The edge's compliance (or the probe's, [`CompliancePoint`]), ready to evaluate at any
/// frequency.
#[derive(Debug, Clone)]
pub struct EdgeCompliance {
    tick_s: f64,
    /// The structure's continuous responses: rows the point, the probe; columns a force at the
    /// point, the command.
    structure: Resolvent,
    controlled: Option<Sampled>,
    /// The largest pole modulus of the sampled loop without the cut (the law on the tool out of
    /// the cut); the lobes hold only where it is below 1.
    loop_spectral_radius: Option<f64>,
}

/// The discrete parts of the controlled loop.
#[derive(Debug, Clone)]
struct Sampled {
    law: LawResponse,
    plant: PulseTransfer,
    delay_s: f64,
}

impl EdgeCompliance {
    /// The passive tool's (the actuator holds no force): the structure's alone.
    pub fn passive(structure: &Structure, tick_s: f64) -> Result<Self, ModelError> {
        Self::passive_at(structure, tick_s, CompliancePoint::Edge)
    }

    /// The passive tool's at `point`.
    pub fn passive_at(
        structure: &Structure,
        tick_s: f64,
        point: CompliancePoint,
    ) -> Result<Self, ModelError> {
        structure.check()?;
        Ok(Self {
            tick_s,
            structure: structure_resolvent(&structure.continuous(), point),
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
        Self::controlled_at(structure, tick_s, lp, CompliancePoint::Edge)
    }

    /// The tool's with `lp` closed, at `point`.
    pub fn controlled_at(
        structure: &Structure,
        tick_s: f64,
        lp: &ControlledLoop<'_>,
        point: CompliancePoint,
    ) -> Result<Self, ModelError> {
        let d = Discretized::new(structure, tick_s, lp.delay_s)?;
        Ok(Self {
            tick_s,
            loop_spectral_radius: Some(loop_spectral_radius(&d, lp.controller)?),
            structure: structure_resolvent(&d.structure, point),
            controlled: Some(Sampled {
                law: LawResponse::new(lp.controller, tick_s),
                plant: PulseTransfer::of(&d),
                delay_s: lp.delay_s,
            }),
        })
    }

    /// The compliance at `f_hz`, m/N (the fundamental of the response, see the module
    /// documentation).
    pub fn at(&self, f_hz: f64) -> C64 {
        let w = 2.0 * PI * f_hz;
        let s = C64::new(0.0, w);
        // [point, probe] x [force at the point, command].
        let mut g = [C64::new(0.0, 0.0); 4];
        self.structure.eval(s, &mut g);
        let (g_ee, g_eu, g_pe) = (g[0], g[1], g[2]);
        let Some(l) = &self.controlled else {
            return g_ee;
        };
        let z = C64::from_polar(1.0, w * self.tick_s);
        let k = l.law.at_z(z);
        let p_d = l.plant.at_z(z);
        g_ee + g_eu * held_command(w, self.tick_s, l.delay_s) * k / (1.0 - k * p_d) * g_pe
    }
}

/// The largest pole modulus of the sampled loop of `d` and the law `k` without the cut.
fn loop_spectral_radius(d: &Discretized, k: &ControllerSystem) -> Result<f64, ModelError> {
    crate::linalg::spectral_radius(&sampled_loop(&d.structure, &d.zoh, &d.delay, k)).map_err(
        |source| ModelError::Numerics {
            what: "the poles of the controlled loop without the cut".into(),
            source,
        },
    )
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

/// A compliance measured at lines, ready to evaluate between them: a model of it times the
/// measured-over-model ratio, interpolated linearly (as a complex number) in frequency between
/// neighbouring lines. A resonance sharper than the lines' spacing keeps the model's shape
/// (its frequency and damping fitted to the same measurement), and whatever the measurement
/// shows beyond the model (a mode the model has not) comes in through the ratio, as smooth as
/// the lines resolve it. Outside the lines the ratio is held at the nearest line's; callers
/// keep to the lines' band ([`MeasuredCompliance::band_hz`]).
#[derive(Debug, Clone)]
pub struct MeasuredCompliance {
    model: EdgeCompliance,
    f_hz: Vec<f64>,
    ratio: Vec<C64>,
}

impl MeasuredCompliance {
    /// The compliance `measured` at the ascending lines `f_hz` (m/N), about `model`. None
    /// without lines, with lines out of order, or where the model is zero or not finite.
    pub fn new(model: EdgeCompliance, f_hz: &[f64], measured: &[C64]) -> Option<Self> {
        let ascending = f_hz.windows(2).all(|w| w[0] < w[1]);
        if f_hz.is_empty() || f_hz.len() != measured.len() || !ascending {
            return None;
        }
        let ratio: Vec<C64> = f_hz
            .iter()
            .zip(measured)
            .map(|(&f, m)| m / model.at(f))
            .collect();
        ratio
            .iter()
            .all(|r| r.re.is_finite() && r.im.is_finite())
            .then(|| Self {
                model,
                f_hz: f_hz.to_vec(),
                ratio,
            })
    }

    /// The model the measurement is about.
    pub fn model(&self) -> &EdgeCompliance {
        &self.model
    }

    /// The lines' band, Hz.
    pub fn band_hz(&self) -> (f64, f64) {
        (self.f_hz[0], self.f_hz[self.f_hz.len() - 1])
    }

    /// The compliance at `f_hz`, m/N.
    pub fn at(&self, f_hz: f64) -> C64 {
        let j = self.f_hz.partition_point(|&f| f < f_hz);
        let r = if j == 0 {
            self.ratio[0]
        } else if j >= self.f_hz.len() {
            self.ratio[self.f_hz.len() - 1]
        } else {
            let (f0, f1) = (self.f_hz[j - 1], self.f_hz[j]);
            let t = (f_hz - f0) / (f1 - f0);
            self.ratio[j - 1] * (1.0 - t) + self.ratio[j] * t
        };
        self.model.at(f_hz) * r
    }
}

/// The fundamental of a command held over a tick from `delay_s` after its sample, per unit
/// of the command's sequence: e^(-jw tau) (1 - e^(-jwT)) / (jwT).
pub fn held_command(w_rad_s: f64, tick_s: f64, delay_s: f64) -> C64 {
    let hold = if w_rad_s == 0.0 {
        C64::new(1.0, 0.0)
    } else {
        (1.0 - C64::from_polar(1.0, -w_rad_s * tick_s)) / C64::new(0.0, w_rad_s * tick_s)
    };
    C64::from_polar(1.0, -w_rad_s * delay_s) * hold
}

/// The structure's responses: rows [the point, the probe], columns [a force at the point,
/// the command].
fn structure_resolvent(s: &ContinuousStructure, point: CompliancePoint) -> Resolvent {
    let (b_point, c_point) = match point {
        CompliancePoint::Edge => (&s.b_edge, &s.c_edge),
        CompliancePoint::Probe => (&s.b_holder, &s.c_probe),
    };
    let n = s.states();
    let mut b = DMatrix::zeros(n, 2);
    b.set_column(0, &b_point.column(0));
    b.set_column(1, &s.b_command.column(0));
    let mut c = DMatrix::zeros(2, n);
    c.set_row(0, &c_point.row(0));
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
    fn at_the_probe_on_the_holder_the_shank_is_not_seen() {
        let mode = crate::model::shank_mode();
        let s = Structure {
            modes: vec![mode],
            ..Structure::rigid(tool())
        };
        let probe = EdgeCompliance::passive_at(&s, 1e-4, CompliancePoint::Probe).unwrap();
        let edge = EdgeCompliance::passive(&s, 1e-4).unwrap();
        let g0 = probe.at(1e-3).re * 14.6e6;
        assert!((g0 - 1.0).abs() < 1e-9, "{g0}");
        let want = 1.0 / 14.6e6 + 1.0 / mode.stiffness_n_per_m();
        assert!((edge.at(1e-3).re / want - 1.0).abs() < 1e-9);
        // The holder's antiresonance: at the mode's frequency the tip holds the holder still
        // (a mass alone would fall as 1 / f^2 from 2 to 3 kHz, to 0.44).
        let dip = probe.at(3000.0).norm() / probe.at(2000.0).norm();
        assert!(dip < 0.5 * (2.0_f64 / 3.0).powi(2), "{dip}");
    }

    #[test]
    fn the_pulse_transfer_is_its_fundamental_and_the_aliases() {
        // Below a tenth of the rate the aliases of a mass-spring tool through a hold are small;
        // near Nyquist they are not.
        let s = Structure {
            actuator_bandwidth_hz: Some(2500.0),
            ..Structure::rigid(tool())
        };
        let p = PulseTransfer::new(&s, 1e-4, 30e-6).unwrap();
        let low = (p.at(200.0) / p.fundamental(200.0) - 1.0).norm();
        let high = (p.at(4500.0) / p.fundamental(4500.0) - 1.0).norm();
        assert!(low < 1e-3 && high > 1e-2, "{low} {high}");
        // Statically the held command is the force: P_d(1) = 1 / k.
        assert!((p.at(0.0).re * 14.6e6 - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_measured_compliance_is_the_model_times_the_interpolated_ratio() {
        // Measured: the model 10 % stiffer above 1 kHz, smoothly; lines 20 Hz apart.
        let model = EdgeCompliance::passive(&Structure::rigid(tool()), 1e-4).unwrap();
        let departure = |f: f64| C64::new(1.0 - 0.1 / (1.0 + (1000.0 / f).powi(4)), 0.0);
        let f: Vec<f64> = (1..200).map(|i| 20.0 * i as f64).collect();
        let measured: Vec<C64> = f.iter().map(|&f| model.at(f) * departure(f)).collect();
        let m = MeasuredCompliance::new(model.clone(), &f, &measured).unwrap();
        // At the resonance, between lines, the model's peak is kept.
        for x in [834.7, 1507.0, 3333.3] {
            let want = model.at(x) * departure(x);
            assert!((m.at(x) / want - 1.0).norm() < 1e-3, "{x}");
        }
        assert_eq!(m.band_hz(), (20.0, 3980.0));
        assert!(MeasuredCompliance::new(model, &[2.0, 1.0], &measured[..2]).is_none());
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
