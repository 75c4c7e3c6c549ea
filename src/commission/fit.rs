//! The tool-actuator's parameters from its measured frequency response: m, k, b and the
//! sample-to-actuation delay tau, by a weighted least-squares fit of the exact sampled model,
//! G(z) = C (zI - Phi)^-1 (Gamma0 z^-d + Gamma1 z^-(d+1)) (the ZOH discretization with the
//! delay's modified z-transform, what the loop really sees), to H1 at every line, each weighted
//! by its standard deviation.
//!
//! The delay first from the phase slope: a scan of tau over 0 to 4 periods on the lines above
//! twice the modelled resonance, where the tool is mass-like and the phase is the delay's;
//! then Levenberg-Marquardt on (ln m, ln k, ln b, tau / T) from the configuration's values.
//! The 95 % confidence intervals are 1.96 standard deviations of the parameters, from
//! s^2 (J'J)^-1 with s^2 the reduced chi-square.

use super::frf::Frf;
use lathe_design::model::{InputDelay, ToolActuator, discretize_delayed};
use nalgebra::{Complex, DMatrix, DVector};

/// The scan's step of the delay, in periods.
const DELAY_SCAN_STEP: f64 = 0.02;
/// The longest delay scanned, periods.
const DELAY_SCAN_MAX: f64 = 4.0;
/// Levenberg-Marquardt iterations at most.
const MAX_ITERATIONS: usize = 100;

/// A fitted parameter and its 95 % confidence half-width.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// The value.
    pub value: f64,
    /// 95 % confidence half-width, in the value's unit.
    pub ci95: f64,
}

/// The fitted tool of one axis.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[allow(non_snake_case)]
pub struct PlantFit {
    /// Moving mass, kg.
    pub mass_kg: Estimate,
    /// Stiffness, N/m.
    pub stiffness_N_per_m: Estimate,
    /// Damping, N s/m.
    pub damping_N_s_per_m: Estimate,
    /// Sample-to-actuation delay, s.
    pub delay_s: Estimate,
    /// Reduced chi-square of the fit (about 1 when the model fits within the noise).
    pub reduced_chi_square: f64,
    /// Lines fitted.
    pub lines: usize,
}

impl PlantFit {
    /// The fitted tool.
    pub fn tool(&self) -> ToolActuator {
        ToolActuator {
            mass_kg: self.mass_kg.value,
            stiffness_n_per_m: self.stiffness_N_per_m.value,
            damping_n_s_per_m: self.damping_N_s_per_m.value,
        }
    }
}

/// Why the fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Too few usable lines.
    #[error("only {0} lines with a usable response: the excitation did not reach the probe")]
    TooFewLines(usize),
    /// The model could not be evaluated.
    #[error("the tool model could not be discretized at m = {mass_kg} kg, k = {stiffness} N/m")]
    Model {
        /// Mass tried, kg.
        mass_kg: f64,
        /// Stiffness tried, N/m.
        stiffness: f64,
    },
}

/// The sampled tool's response at `f_hz` with the delay `delay_s` at tick `tick_s`.
pub fn model_response(
    tool: &ToolActuator,
    delay_s: f64,
    tick_s: f64,
    f_hz: &[f64],
) -> Option<Vec<Complex<f64>>> {
    let delay = InputDelay::new(delay_s.max(0.0), tick_s).ok()?;
    let (a, b) = tool.continuous();
    let z = discretize_delayed(&a, &b, &delay).ok()?;
    let d = delay.whole_ticks as i32;
    Some(
        f_hz.iter()
            .map(|&f| {
                let zc = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * f * tick_s);
                // (zI - Phi)^-1 for the 2 x 2 Phi, first row (C = [1 0]).
                let p = &z.phi;
                let (a11, a12, a21, a22) = (zc - p[(0, 0)], -p[(0, 1)], -p[(1, 0)], zc - p[(1, 1)]);
                let det = a11 * a22 - a12 * a21;
                let row = [a22 / det, -a12 / det];
                let zi = zc.powi(-d);
                let gam = |k: usize| z.gamma0[(k, 0)] * zi + z.gamma1[(k, 0)] * zi / zc;
                row[0] * gam(0) + row[1] * gam(1)
            })
            .collect(),
    )
}

/// Fits the tool to `frf` at tick `tick_s`, from the model `start`.
pub fn fit_plant(frf: &Frf, tick_s: f64, start: &ToolActuator) -> Result<PlantFit, FitError> {
    let usable: Vec<usize> = (0..frf.h1.len())
        .filter(|&i| frf.coherence[i] > 0.1 && frf.sigma[i] > 0.0 && frf.h1[i].norm() > 0.0)
        .collect();
    if usable.len() < 8 {
        return Err(FitError::TooFewLines(usable.len()));
    }
    let f: Vec<f64> = usable.iter().map(|&i| frf.frequency_hz[i]).collect();
    let h: Vec<Complex<f64>> = usable.iter().map(|&i| frf.h1[i]).collect();
    let sigma: Vec<f64> = usable.iter().map(|&i| frf.sigma[i]).collect();
    let residuals = |theta: &[f64; 4]| -> Option<DVector<f64>> {
        let tool = ToolActuator {
            mass_kg: theta[0].exp(),
            stiffness_n_per_m: theta[1].exp(),
            damping_n_s_per_m: theta[2].exp(),
        };
        let g = model_response(&tool, theta[3] * tick_s, tick_s, &f)?;
        let mut r = DVector::zeros(2 * f.len());
        for (i, (gi, hi)) in g.iter().zip(&h).enumerate() {
            let e = (gi - hi) / sigma[i];
            r[2 * i] = e.re;
            r[2 * i + 1] = e.im;
        }
        Some(r)
    };
    let mut theta = [
        start.mass_kg.ln(),
        start.stiffness_n_per_m.ln(),
        start.damping_n_s_per_m.max(1e-6).ln(),
        0.0,
    ];
    theta[3] = scan_delay(&f, &h, &sigma, start, tick_s);
    let model_err = || FitError::Model {
        mass_kg: start.mass_kg,
        stiffness: start.stiffness_n_per_m,
    };
    let mut r = residuals(&theta).ok_or_else(model_err)?;
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    for _ in 0..MAX_ITERATIONS {
        let j = jacobian(&residuals, &theta, &r).ok_or_else(model_err)?;
        let jtj = j.transpose() * &j;
        let jtr = j.transpose() * &r;
        let mut improved = false;
        for _ in 0..20 {
            let mut a = jtj.clone();
            for d in 0..4 {
                a[(d, d)] += lambda * jtj[(d, d)].max(1e-300);
            }
            let Some(step) = a.lu().solve(&(-&jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let mut next = theta;
            for d in 0..4 {
                next[d] += step[d];
            }
            next[3] = next[3].max(0.0);
            if let Some(rn) = residuals(&next) {
                let c = rn.norm_squared();
                if c < cost {
                    let rel = (cost - c) / cost;
                    theta = next;
                    r = rn;
                    cost = c;
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = rel > 1e-12;
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let j = jacobian(&residuals, &theta, &r).ok_or_else(model_err)?;
    let dof = (r.len() as f64 - 4.0).max(1.0);
    let s2 = cost / dof;
    let cov = (j.transpose() * &j)
        .try_inverse()
        .unwrap_or_else(|| DMatrix::from_element(4, 4, f64::NAN))
        * s2;
    let half = |d: usize| 1.96 * cov[(d, d)].max(0.0).sqrt();
    let log_estimate = |d: usize| Estimate {
        value: theta[d].exp(),
        ci95: theta[d].exp() * half(d),
    };
    Ok(PlantFit {
        mass_kg: log_estimate(0),
        stiffness_N_per_m: log_estimate(1),
        damping_N_s_per_m: log_estimate(2),
        delay_s: Estimate {
            value: theta[3] * tick_s,
            ci95: half(3) * tick_s,
        },
        reduced_chi_square: s2,
        lines: f.len(),
    })
}

/// Central-difference Jacobian of the residuals.
fn jacobian(
    residuals: &dyn Fn(&[f64; 4]) -> Option<DVector<f64>>,
    theta: &[f64; 4],
    r: &DVector<f64>,
) -> Option<DMatrix<f64>> {
    let mut j = DMatrix::zeros(r.len(), 4);
    for d in 0..4 {
        let h = if d == 3 { 1e-5 } else { 1e-6 };
        let (mut up, mut down) = (*theta, *theta);
        up[d] += h;
        down[d] = (down[d] - h).max(if d == 3 { 0.0 } else { f64::NEG_INFINITY });
        let (ru, rd) = (residuals(&up)?, residuals(&down)?);
        j.set_column(d, &((ru - rd) / (up[d] - down[d])));
    }
    Some(j)
}

/// The delay (in periods) whose model phase best matches the lines above twice the model's
/// resonance (the phase there is the delay's; the mass and stiffness barely matter).
fn scan_delay(
    f: &[f64],
    h: &[Complex<f64>],
    sigma: &[f64],
    tool: &ToolActuator,
    tick_s: f64,
) -> f64 {
    let f_n = tool.natural_frequency_hz();
    let high: Vec<usize> = (0..f.len()).filter(|&i| f[i] > 2.0 * f_n).collect();
    let idx: Vec<usize> = if high.len() >= 8 {
        high
    } else {
        (0..f.len()).collect()
    };
    let fs: Vec<f64> = idx.iter().map(|&i| f[i]).collect();
    let mut best = (f64::INFINITY, 0.0);
    let steps = (DELAY_SCAN_MAX / DELAY_SCAN_STEP) as usize;
    for s in 0..=steps {
        let ticks = s as f64 * DELAY_SCAN_STEP;
        let Some(g) = model_response(tool, ticks * tick_s, tick_s, &fs) else {
            continue;
        };
        // Phase only: compare unit phasors, weighted by each line's relative precision.
        let cost: f64 = idx
            .iter()
            .zip(&g)
            .map(|(&i, gi)| {
                let w = h[i].norm() / sigma[i];
                let e = gi / gi.norm() - h[i] / h[i].norm();
                w * w * e.norm_sqr()
            })
            .sum();
        if cost < best.0 {
            best = (cost, ticks);
        }
    }
    best.1
}
