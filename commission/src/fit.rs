//! The tool holder's parameters from its measured frequency response: eq. 25's m, k and b, the
//! sample-to-actuation delay tau, the amplifier's first-order lag, and a tool mode when the
//! measurement shows one, by a weighted least-squares fit of the exact sampled model to H1 at
//! every line, each weighted by its standard deviation. The model is the pulse transfer from
//! the held, delayed command to the sampled probe (`lathe_design::chatter::PulseTransfer`: the
//! structure's ZOH discretization with the delay's modified z-transform, what the loop sees).
//!
//! The delay and the lag are two things and the fit keeps them apart:
//! - the delay is a pure time shift from the probe's sampling instant to the command acting
//!   (computation, the bus, the amplifier's input stage): phase -w tau, no change of magnitude;
//! - the lag is the amplifier and coil as a first-order low-pass 1 / (1 + s tau_b) (its
//!   bandwidth 1 / (2 pi tau_b)): magnitude 1 / sqrt(1 + (w tau_b)^2), phase -atan(w tau_b).
//!
//! Well below the bandwidth the lag's phase is a delay of tau_b, so the phase alone cannot
//! tell them apart; its magnitude roll-off can (-3 dB at the bandwidth, -1 dB at half of it),
//! and above the bandwidth its phase bends away from the delay's straight line. A fit without
//! the lag measures tau + tau_b as the delay; this one measures both (from 0, they are fitted
//! as |theta| ticks).
//!
//! Steps: the delay from the phase slope (a scan over 0 to 4 periods on the lines above twice
//! the modelled resonance, where the phase is the delay's and the lag's); Levenberg-Marquardt
//! ([`lathe_identify::lm`]) on (ln m, ln k, ln b, tau / T, tau_b / T) from the configuration's
//! values; then the residual of that model ([`Residual`]): where it departs significantly from
//! the measurement beyond the actuator's resonance, a tool mode (the shank and insert beyond
//! the holder, the probe on the holder: an antiresonance at the mode's frequency and a
//! resonance above it) is added from the residual's dip and peak and everything is fitted
//! again; the mode is kept when it explains at least half of the misfit. The 95 % confidence
//! intervals are 1.96 standard deviations of the parameters, from s^2 (J'J)^-1 with s^2 the
//! reduced chi-square.
//!
//! The command is the only force the fit knows (no force sensor): an actuator that gives g N
//! per commanded N is fitted as a tool of m / g, k / g, b / g (and the mode's mass / g), the
//! same response to the command, which is what the loop sees. A Terfenol-D actuator's
//! hysteresis makes g its small-signal gain, 1 - `actuator.hysteresis_fraction` and a little
//! more at larger forces.

use crate::frf::Frf;
use lathe_design::chatter::PulseTransfer;
use lathe_design::model::{Structure, ToolActuator, ToolMode};
use lathe_identify::lm::{LmOptions, LmProblem, minimize};
use nalgebra::{Complex, DMatrix, DVector};
use std::f64::consts::PI;

/// The scan's step of the delay, in periods.
const DELAY_SCAN_STEP: f64 = 0.02;
/// The longest delay scanned, periods.
const DELAY_SCAN_MAX: f64 = 4.0;
/// Levenberg-Marquardt steps at most.
const MAX_ITERATIONS: usize = 200;
/// Below this many ticks the lag is none (its bandwidth would be above 160 MHz at 10 kHz).
const NO_LAG_TICKS: f64 = 1e-6;
/// A residual line counts when it departs from the model by more than this many standard
/// deviations...
const RESIDUAL_SIGMA: f64 = 5.0;
/// ... and by more than this, dB...
const RESIDUAL_DB: f64 = 1.0;
/// ... on at least this many neighbouring lines.
const SUSTAINED_LINES: usize = 3;
/// A tool mode is looked for above this multiple of the fitted resonance.
const MODE_ABOVE_RESONANCE: f64 = 1.3;
/// The tool mode is kept when it leaves at most this fraction of the chi-square without it.
const MODE_KEEPS_CHI_SQUARE: f64 = 0.5;
/// The damping ratio a tool mode's fit starts from (a clamped joint, 2-5 %).
const MODE_START_DAMPING: f64 = 0.03;

/// A fitted parameter and its 95 % confidence half-width.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Estimate {
    /// The value.
    pub value: f64,
    /// 95 % confidence half-width, in the value's unit (NaN, written null, when the fit could
    /// not tell).
    #[serde(deserialize_with = "nan_if_null")]
    pub ci95: f64,
}

/// A number of report.json, where JSON's null stands for NaN (serde_json writes NaN so).
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    use serde::Deserialize;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A structural mode of the tool beyond the actuator's, seen at the probe on the holder.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModeFit {
    /// Its frequency with the holder held still (the antiresonance at the holder), Hz.
    pub frequency_hz: Estimate,
    /// Damping ratio.
    pub damping_ratio: Estimate,
    /// The mass beyond its spring (per commanded force, as m), kg.
    pub mass_kg: Estimate,
}

impl ModeFit {
    /// As a structure's tool mode (the probe on the holder).
    pub fn tool_mode(&self) -> ToolMode {
        ToolMode {
            frequency_hz: self.frequency_hz.value,
            damping_ratio: self.damping_ratio.value,
            mass_kg: self.mass_kg.value,
            probe_fraction: 0.0,
        }
    }
}

/// The single-mode fit the residual is taken against: eq. 25, the lag (when the best fit has
/// one) and the delay, fitted alone.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(non_snake_case)]
pub struct SingleMode {
    /// Moving mass, kg.
    pub mass_kg: f64,
    /// Stiffness, N/m.
    pub stiffness_N_per_m: f64,
    /// Damping, N s/m.
    pub damping_N_s_per_m: f64,
    /// Delay, s.
    pub delay_s: f64,
    /// The lag's time constant, s (None: no lag).
    pub lag_time_constant_s: Option<f64>,
}

impl SingleMode {
    /// Its structure (eq. 25 and the lag).
    pub fn structure(&self) -> Structure {
        Structure {
            actuator_bandwidth_hz: self
                .lag_time_constant_s
                .filter(|t| *t > 0.0)
                .map(|t| 1.0 / (2.0 * PI * t)),
            ..Structure::rigid(ToolActuator {
                mass_kg: self.mass_kg,
                stiffness_n_per_m: self.stiffness_N_per_m,
                damping_n_s_per_m: self.damping_N_s_per_m,
            })
        }
    }
}

/// What a single mode (eq. 25 with the lag and the delay: the model the controller is
/// designed on) leaves unexplained in the measured response: the largest sustained
/// departure, at least `SUSTAINED_LINES` neighbouring lines each more than
/// `RESIDUAL_SIGMA` standard deviations and `RESIDUAL_DB` dB from the model (one line
/// alone can be the noise's tail; a mode spans many).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Residual {
    /// The single-mode model.
    pub model: SingleMode,
    /// Its reduced chi-square on the lines.
    pub reduced_chi_square: f64,
    /// The line of the largest sustained departure in dB (without one: the line that departs
    /// most in standard deviations), Hz.
    pub peak_frequency_hz: f64,
    /// 20 log10 |H1 / model| there, dB.
    pub peak_db: f64,
    /// |H1 - model| there, in standard deviations of the line.
    pub peak_sigma: f64,
    /// A sustained departure was found.
    pub significant: bool,
}

/// The fitted tool holder of one axis.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(non_snake_case)]
pub struct PlantFit {
    /// Moving mass (per commanded force), kg.
    pub mass_kg: Estimate,
    /// Stiffness, N/m.
    pub stiffness_N_per_m: Estimate,
    /// Damping, N s/m.
    pub damping_N_s_per_m: Estimate,
    /// Sample-to-actuation delay (the pure time shift), s.
    pub delay_s: Estimate,
    /// The amplifier's first-order lag, its time constant, s (None: a lag does not fit the
    /// measurement significantly better than none).
    pub lag_time_constant_s: Option<Estimate>,
    /// A tool mode, when the residual showed one and it explains the misfit.
    pub tool_mode: Option<ModeFit>,
    /// What a single mode leaves unexplained.
    pub residual: Residual,
    /// Reduced chi-square of the fitted model (with the tool mode when there is one; about 1
    /// when the model fits within the noise).
    pub reduced_chi_square: f64,
    /// Lines fitted.
    pub lines: usize,
}

impl PlantFit {
    /// The fitted eq. 25.
    pub fn tool(&self) -> ToolActuator {
        ToolActuator {
            mass_kg: self.mass_kg.value,
            stiffness_n_per_m: self.stiffness_N_per_m.value,
            damping_n_s_per_m: self.damping_N_s_per_m.value,
        }
    }

    /// The amplifier's bandwidth, Hz, when the fit has a lag.
    pub fn bandwidth_hz(&self) -> Option<Estimate> {
        let t = self.lag_time_constant_s?;
        (t.value > 0.0).then(|| {
            let value = 1.0 / (2.0 * PI * t.value);
            Estimate {
                value,
                ci95: value * t.ci95 / t.value,
            }
        })
    }

    /// The design model: eq. 25 and the lag (the controller models no tool mode).
    pub fn design_structure(&self) -> Structure {
        Structure {
            actuator_bandwidth_hz: self.bandwidth_hz().map(|b| b.value),
            ..Structure::rigid(self.tool())
        }
    }

    /// Everything fitted: the design model and the tool mode.
    pub fn structure(&self) -> Structure {
        Structure {
            modes: self.tool_mode.iter().map(ModeFit::tool_mode).collect(),
            ..self.design_structure()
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

/// The sampled response of `structure` (command to probe) at `f_hz` with the delay `delay_s`
/// at tick `tick_s`.
pub fn model_response(
    structure: &Structure,
    delay_s: f64,
    tick_s: f64,
    f_hz: &[f64],
) -> Option<Vec<Complex<f64>>> {
    let p = PulseTransfer::new(structure, tick_s, delay_s.max(0.0)).ok()?;
    Some(f_hz.iter().map(|&f| p.at(f)).collect())
}

/// The usable lines of a response: frequency, H1, standard deviation.
struct Lines {
    f: Vec<f64>,
    h: Vec<Complex<f64>>,
    sigma: Vec<f64>,
}

/// Which parameters a fit frees besides eq. 25 and the delay.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layout {
    /// The amplifier's lag.
    lag: bool,
    /// One tool mode.
    mode: bool,
}

impl Layout {
    /// Where the mode's parameters start. The vector is [ln m, ln k, ln b, tau / T], then
    /// tau_b / T with the lag, then [ln f_j, ln zeta_j, ln m_j] with the mode.
    fn mode_at(self) -> usize {
        4 + usize::from(self.lag)
    }

    /// Whether parameter `d` enters as |theta| (the delay and the lag, from zero).
    fn unsigned(self, d: usize) -> bool {
        d == 3 || (self.lag && d == 4)
    }
}

/// The least-squares problem on a parameter vector of `layout` (module documentation).
struct Problem<'a> {
    lines: &'a Lines,
    tick_s: f64,
    layout: Layout,
}

impl Problem<'_> {
    /// The structure and the delay of `p`.
    fn model(&self, p: &DVector<f64>) -> (Structure, f64) {
        let tool = ToolActuator {
            mass_kg: p[0].exp(),
            stiffness_n_per_m: p[1].exp(),
            damping_n_s_per_m: p[2].exp(),
        };
        let lag_ticks = if self.layout.lag { p[4].abs() } else { 0.0 };
        let j = self.layout.mode_at();
        let modes = if self.layout.mode {
            vec![ToolMode {
                frequency_hz: p[j].exp(),
                damping_ratio: p[j + 1].exp(),
                mass_kg: p[j + 2].exp(),
                probe_fraction: 0.0,
            }]
        } else {
            Vec::new()
        };
        let structure = Structure {
            modes,
            actuator_bandwidth_hz: (lag_ticks > NO_LAG_TICKS)
                .then(|| 1.0 / (2.0 * PI * lag_ticks * self.tick_s)),
            ..Structure::rigid(tool)
        };
        (structure, p[3].abs() * self.tick_s)
    }

    fn response(&self, p: &DVector<f64>) -> Option<Vec<Complex<f64>>> {
        let (structure, delay_s) = self.model(p);
        model_response(&structure, delay_s, self.tick_s, &self.lines.f)
    }

    /// The same lines with another layout.
    fn with(&self, layout: Layout) -> Self {
        Problem { layout, ..*self }
    }
}

impl LmProblem for Problem<'_> {
    fn residuals(&self, p: &DVector<f64>) -> Option<DVector<f64>> {
        let g = self.response(p)?;
        let l = self.lines;
        let mut r = DVector::zeros(2 * l.f.len());
        for (i, (gi, hi)) in g.iter().zip(&l.h).enumerate() {
            let e = (gi - hi) / l.sigma[i];
            r[2 * i] = e.re;
            r[2 * i + 1] = e.im;
        }
        Some(r)
    }

    /// Central differences (one-sided where a side is not admissible). The delay and the lag
    /// enter as |theta|: their columns are the slope in |theta| (from the right at zero),
    /// signed as theta.
    fn jacobian(&self, p: &DVector<f64>) -> DMatrix<f64> {
        let n = 2 * self.lines.f.len();
        let mut j = DMatrix::zeros(n, p.len());
        let center = self.residuals(p);
        for d in 0..p.len() {
            let unsigned = self.layout.unsigned(d);
            let (h, sign) = if unsigned {
                (1e-5, if p[d] < 0.0 { -1.0 } else { 1.0 })
            } else {
                (1e-6, 1.0)
            };
            let at = |x: f64| {
                let mut q = p.clone();
                q[d] = x;
                self.residuals(&q)
            };
            let x = if unsigned { p[d].abs() } else { p[d] };
            let below = if unsigned && x < h { None } else { at(x - h) };
            let column = match (at(x + h), below, &center) {
                (Some(u), Some(w), _) => (u - w) / (2.0 * h),
                (Some(u), None, Some(r)) => (u - r) / h,
                (None, Some(w), Some(r)) => (r - w) / h,
                _ => DVector::zeros(n),
            };
            j.set_column(d, &(column * sign));
        }
        j
    }
}

/// A converged fit: its layout, parameters, chi-square and degrees of freedom.
struct Solved {
    layout: Layout,
    p: DVector<f64>,
    chi_square: f64,
    dof: f64,
}

impl Solved {
    fn reduced(&self) -> f64 {
        self.chi_square / self.dof
    }

    /// The same fit's parameters in `layout`: a lag dropped is added to the delay (where
    /// the phase wants it), a lag added starts at a tenth of a tick; a mode dropped or added
    /// from `mode`.
    fn start_for(&self, layout: Layout, mode: Option<[f64; 3]>) -> DVector<f64> {
        let mut p: Vec<f64> = self.p.iter().take(4).copied().collect();
        let lag = if self.layout.lag {
            self.p[4].abs()
        } else {
            0.0
        };
        if layout.lag {
            p.push(if self.layout.lag { lag } else { 0.1 });
        } else {
            p[3] = p[3].abs() + lag;
        }
        if layout.mode {
            let j = self.layout.mode_at();
            let own = self
                .layout
                .mode
                .then(|| [self.p[j], self.p[j + 1], self.p[j + 2]]);
            p.extend(own.or(mode).unwrap_or_default());
        }
        DVector::from_vec(p)
    }
}

fn solve(problem: &Problem<'_>, p0: DVector<f64>) -> Option<Solved> {
    let opts = LmOptions {
        max_iterations: MAX_ITERATIONS,
        relative_tolerance: 1e-12,
        progress_label: None,
    };
    let report = minimize(problem, p0, &opts);
    let chi_square = 2.0 * report.cost;
    chi_square.is_finite().then(|| Solved {
        layout: problem.layout,
        dof: (2.0 * problem.lines.f.len() as f64 - report.params.len() as f64).max(1.0),
        p: report.params,
        chi_square,
    })
}

/// Fits the tool holder to `frf` at tick `tick_s`, from the model `start` (its eq. 25 and
/// lag; its tool modes are not used).
pub fn fit_plant(frf: &Frf, tick_s: f64, start: &Structure) -> Result<PlantFit, FitError> {
    let usable: Vec<usize> = (0..frf.h1.len())
        .filter(|&i| frf.coherence[i] > 0.1 && frf.sigma[i] > 0.0 && frf.h1[i].norm() > 0.0)
        .collect();
    if usable.len() < 12 {
        return Err(FitError::TooFewLines(usable.len()));
    }
    let lines = Lines {
        f: usable.iter().map(|&i| frf.frequency_hz[i]).collect(),
        h: usable.iter().map(|&i| frf.h1[i]).collect(),
        sigma: usable.iter().map(|&i| frf.sigma[i]).collect(),
    };
    let holder_layout = Layout {
        lag: true,
        mode: false,
    };
    let problem = Problem {
        lines: &lines,
        tick_s,
        layout: holder_layout,
    };
    let model_err = || FitError::Model {
        mass_kg: start.tool.mass_kg,
        stiffness: start.tool.stiffness_n_per_m,
    };
    let holder = solve(&problem, start_vector(&lines, start, tick_s)).ok_or_else(model_err)?;
    let mode_layout = Layout {
        mode: true,
        ..holder_layout
    };
    let with_mode = mode_start(&problem, &holder)
        .and_then(|m| {
            solve(
                &problem.with(mode_layout),
                holder.start_for(mode_layout, Some(m)),
            )
        })
        .filter(|m| m.chi_square < MODE_KEEPS_CHI_SQUARE * holder.chi_square);
    let chosen = with_mode.unwrap_or(holder_model(&problem, &holder));
    let best = without_unresolved_lag(&problem, chosen);
    // What a single mode (eq. 25 with the lag the best fit kept) leaves unexplained.
    let one_mode = Layout {
        mode: false,
        ..best.layout
    };
    let single = if best.layout == one_mode {
        None
    } else {
        let p = problem.with(one_mode);
        solve(&p, best.start_for(one_mode, None))
    };
    let single = single.as_ref().unwrap_or(&best);
    let residual = residual(&problem.with(single.layout), single).ok_or_else(model_err)?;
    Ok(plant_fit(&problem.with(best.layout), &best, residual))
}

/// A copy of the holder's fit (the solve is kept by value below).
fn holder_model(problem: &Problem<'_>, holder: &Solved) -> Solved {
    Solved {
        layout: problem.layout,
        p: holder.p.clone(),
        chi_square: holder.chi_square,
        dof: holder.dof,
    }
}

/// `fit` without its lag when the lag does not lower the chi-square significantly (by less
/// than 3.84 reduced chi-squares, the 95 % point of one degree of freedom): at zero the lag
/// and the delay are one parameter to first order, and the lag's interval means nothing.
fn without_unresolved_lag(problem: &Problem<'_>, fit: Solved) -> Solved {
    if !fit.layout.lag {
        return fit;
    }
    let layout = Layout {
        lag: false,
        ..fit.layout
    };
    match solve(&problem.with(layout), fit.start_for(layout, None)) {
        Some(no_lag) if no_lag.chi_square - fit.chi_square < 3.84 * fit.reduced() => no_lag,
        _ => fit,
    }
}

/// The first parameter vector: the configuration's tool and lag, the delay from the phase.
fn start_vector(lines: &Lines, start: &Structure, tick_s: f64) -> DVector<f64> {
    // A lag always starts above zero: |theta| has no slope at zero.
    let lag_ticks = start
        .actuator_bandwidth_hz
        .map_or(0.1, |bw| 1.0 / (2.0 * PI * bw * tick_s));
    let rigid = Structure {
        modes: Vec::new(),
        ..start.clone()
    };
    DVector::from_vec(vec![
        start.tool.mass_kg.ln(),
        start.tool.stiffness_n_per_m.ln(),
        start.tool.damping_n_s_per_m.max(1e-6).ln(),
        scan_delay(lines, &rigid, tick_s).max(0.05),
        lag_ticks,
    ])
}

/// The parameters of `s` as a [`PlantFit`] with their intervals.
fn plant_fit(problem: &Problem<'_>, s: &Solved, residual: Residual) -> PlantFit {
    let j = problem.jacobian(&s.p);
    let n = s.p.len();
    let cov = (j.transpose() * &j)
        .try_inverse()
        .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN))
        * s.reduced();
    let half = |d: usize| 1.96 * cov[(d, d)].max(0.0).sqrt();
    let log_estimate = |d: usize| Estimate {
        value: s.p[d].exp(),
        ci95: s.p[d].exp() * half(d),
    };
    let ticks = |d: usize| Estimate {
        value: s.p[d].abs() * problem.tick_s,
        ci95: half(d) * problem.tick_s,
    };
    let m = s.layout.mode_at();
    PlantFit {
        mass_kg: log_estimate(0),
        stiffness_N_per_m: log_estimate(1),
        damping_N_s_per_m: log_estimate(2),
        delay_s: ticks(3),
        lag_time_constant_s: s.layout.lag.then(|| ticks(4)),
        tool_mode: s.layout.mode.then(|| ModeFit {
            frequency_hz: log_estimate(m),
            damping_ratio: log_estimate(m + 1),
            mass_kg: log_estimate(m + 2),
        }),
        residual,
        reduced_chi_square: s.reduced(),
        lines: problem.lines.f.len(),
    }
}

/// Per line, 20 log10 |H / model| and |H - model| / sigma.
fn departures(lines: &Lines, model: &[Complex<f64>]) -> Vec<(f64, f64)> {
    lines
        .h
        .iter()
        .zip(model)
        .zip(&lines.sigma)
        .map(|((h, m), s)| {
            let db = 20.0 * (h.norm() / m.norm().max(f64::MIN_POSITIVE)).log10();
            (db, (h - m).norm() / s)
        })
        .collect()
}

/// Whether each line departs significantly from the model: it and its neighbours on either
/// side, [`SUSTAINED_LINES`] in a row, each more than [`RESIDUAL_SIGMA`] deviations and
/// [`RESIDUAL_DB`] dB away.
fn sustained(d: &[(f64, f64)]) -> Vec<bool> {
    let flagged: Vec<bool> = d
        .iter()
        .map(|(db, s)| *s > RESIDUAL_SIGMA && db.abs() > RESIDUAL_DB)
        .collect();
    let half = SUSTAINED_LINES / 2;
    (0..d.len())
        .map(|i| i >= half && i + half < d.len() && flagged[i - half..=i + half].iter().all(|f| *f))
        .collect()
}

/// What the single mode `s` (of `problem`'s layout) leaves unexplained on the lines.
fn residual(problem: &Problem<'_>, s: &Solved) -> Option<Residual> {
    let lines = problem.lines;
    let model = problem.response(&s.p)?;
    let d = departures(lines, &model);
    let chi_square: f64 = d.iter().map(|(_, x)| x * x).sum();
    let held = sustained(&d);
    let peak = (0..d.len())
        .filter(|&i| held[i])
        .max_by(|&a, &b| d[a].0.abs().total_cmp(&d[b].0.abs()));
    let i = peak.or_else(|| (0..d.len()).max_by(|&a, &b| d[a].1.total_cmp(&d[b].1)))?;
    let (structure, delay_s) = problem.model(&s.p);
    Some(Residual {
        model: SingleMode {
            mass_kg: structure.tool.mass_kg,
            stiffness_N_per_m: structure.tool.stiffness_n_per_m,
            damping_N_s_per_m: structure.tool.damping_n_s_per_m,
            delay_s,
            lag_time_constant_s: structure
                .actuator_bandwidth_hz
                .map(|b| 1.0 / (2.0 * PI * b)),
        },
        reduced_chi_square: chi_square / s.dof,
        peak_frequency_hz: lines.f[i],
        peak_db: d[i].0,
        peak_sigma: d[i].1,
        significant: peak.is_some(),
    })
}

/// The start of a fit with a tool mode, from the residual of the holder's fit `holder` above
/// its resonance: the mode's frequency at the residual's dip (the antiresonance at the
/// holder), its mass from the peak above it (f_peak^2 = f_mode^2 (1 + m_mode / m_holder) when
/// the holder is mass-like there). None when the residual shows nothing significant there.
fn mode_start(problem: &Problem<'_>, holder: &Solved) -> Option<[f64; 3]> {
    let lines = problem.lines;
    let model = problem.response(&holder.p)?;
    let f_n = (holder.p[1] - holder.p[0]).exp().sqrt() / (2.0 * PI);
    let d = departures(lines, &model);
    let held = sustained(&d);
    let significant: Vec<usize> = (0..d.len())
        .filter(|&i| lines.f[i] > MODE_ABOVE_RESONANCE * f_n && held[i])
        .collect();
    let extreme = |better: fn(f64, f64) -> bool| {
        significant
            .iter()
            .copied()
            .reduce(|a, b| if better(d[b].0, d[a].0) { b } else { a })
    };
    let dip = extreme(|x, y| x < y);
    let peak = extreme(|x, y| x > y);
    let (f_mode, ratio) = match (dip, peak) {
        (Some(a), Some(b)) if lines.f[b] > lines.f[a] && d[a].0 < 0.0 => {
            (lines.f[a], (lines.f[b] / lines.f[a]).powi(2) - 1.0)
        }
        (_, Some(b)) => (lines.f[b] / 1.1, 0.2),
        (Some(a), None) => (lines.f[a], 0.2),
        (None, None) => return None,
    };
    let m = holder.p[0].exp();
    let ratio = ratio.clamp(0.02, 3.0);
    Some([
        f_mode.ln(),
        MODE_START_DAMPING.ln(),
        (m * ratio / (1.0 + ratio)).ln(),
    ])
}

/// The delay (in periods) whose model phase best matches the lines above twice the model's
/// resonance (the phase there is the delay's and the lag's; the mass and stiffness barely
/// matter).
fn scan_delay(lines: &Lines, structure: &Structure, tick_s: f64) -> f64 {
    let f_n = structure.tool.natural_frequency_hz();
    let high: Vec<usize> = (0..lines.f.len())
        .filter(|&i| lines.f[i] > 2.0 * f_n)
        .collect();
    let idx: Vec<usize> = if high.len() >= 8 {
        high
    } else {
        (0..lines.f.len()).collect()
    };
    let fs: Vec<f64> = idx.iter().map(|&i| lines.f[i]).collect();
    let mut best = (f64::INFINITY, 0.0);
    let steps = (DELAY_SCAN_MAX / DELAY_SCAN_STEP) as usize;
    for s in 0..=steps {
        let ticks = s as f64 * DELAY_SCAN_STEP;
        let Some(g) = model_response(structure, ticks * tick_s, tick_s, &fs) else {
            continue;
        };
        // Phase only: compare unit phasors, weighted by each line's relative precision.
        let cost: f64 = idx
            .iter()
            .zip(&g)
            .map(|(&i, gi)| {
                let w = lines.h[i].norm() / lines.sigma[i];
                let e = gi / gi.norm() - lines.h[i] / lines.h[i].norm();
                w * w * e.norm_sqr()
            })
            .sum();
        if cost < best.0 {
            best = (cost, ticks);
        }
    }
    best.1
}
