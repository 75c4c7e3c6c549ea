//! The controller's model of the forces on the tool that it cannot measure, as shaping filters
//! driven by white noise (the internal-model principle: a filter that carries a model of the
//! disturbance can predict it, and the regulator can cancel what it predicts):
//!
//! - a **resonator** per narrow-band machine-structure mode (figure 8):
//!   s'' + 2 zeta w s' + w^2 s = w^2 e, states [s (N), s' (N/s)], force s;
//! - a **hardness** force (section 2's random cutting force): first-order Gauss-Markov,
//!   h[k+1] = phi h[k] + w, phi = exp(-T / tau);
//! - a **bias**: a random walk b[k+1] = b[k] + w that takes up the mean force (the static
//!   cutting force), so the mean deflection goes to zero.
//!
//! Each force acts on the tool like the actuator's, held over the tick. And on the probe's side:
//!
//! - a **probe resonator** per band of the probe signal the filter is to treat as noise rather
//!   than as the tool's motion (the same shaping filter, its output added to the reading, in
//!   m): the tool's own structural modes beyond the model, whose motion the controller must not
//!   feed back (spillover). The filter explains that band by the noise state, so the law's
//!   gain there falls: a roll-off that holds whatever the mode's exact frequency within the
//!   band.
//!
//! The parameters come from `[axes.<axis>.disturbance_model]`, never from the truth plant's
//! `machine_mode` or `tool_mode` tables.

use super::ModelError;
use crate::linalg;
use nalgebra::DMatrix;
use std::f64::consts::PI;

/// A narrow-band force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resonator {
    /// Natural frequency, Hz.
    pub frequency_hz: f64,
    /// Damping ratio.
    pub damping_ratio: f64,
    /// Stationary RMS of the force, N.
    pub force_rms_n: f64,
}

/// A band of the probe signal modelled as noise (m), not as motion of the tool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeResonator {
    /// Centre frequency, Hz.
    pub frequency_hz: f64,
    /// Damping ratio (the band's width: about 2 zeta f).
    pub damping_ratio: f64,
    /// Stationary RMS, m.
    pub rms_m: f64,
}

/// A first-order Gauss-Markov force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkov {
    /// Correlation time, s.
    pub time_constant_s: f64,
    /// Stationary RMS, N.
    pub force_rms_n: f64,
}

/// The disturbance model of one axis.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DisturbanceModel {
    /// Narrow-band forces.
    pub resonators: Vec<Resonator>,
    /// Bands of the probe signal treated as noise.
    pub probe_resonators: Vec<ProbeResonator>,
    /// The random hardness force.
    pub hardness: Option<GaussMarkov>,
    /// Drift intensity of the bias (random walk), N/sqrt(s).
    pub bias_drift_n_per_sqrt_s: Option<f64>,
}

/// The disturbance model at the tick: x_w[k+1] = A x_w\[k\] + w, cov w = Q, force = output x_w.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteDisturbance {
    /// State matrix (block diagonal).
    pub a: DMatrix<f64>,
    /// Covariance of the driving noise per tick.
    pub q: DMatrix<f64>,
    /// The force on the tool, N (1 x states).
    pub output: DMatrix<f64>,
    /// What adds to the probe's reading, m (1 x states; the probe resonators).
    pub measurement: DMatrix<f64>,
    /// State names (for reports), with units.
    pub names: Vec<String>,
    /// Index of the bias state, when there is one.
    pub bias_index: Option<usize>,
}

impl DisturbanceModel {
    /// Number of states.
    pub fn states(&self) -> usize {
        2 * (self.resonators.len() + self.probe_resonators.len())
            + usize::from(self.hardness.is_some())
            + usize::from(self.bias_drift_n_per_sqrt_s.is_some())
    }

    /// The same model with every resonator's frequency times `factor` (the robustness screen).
    pub fn with_frequencies_scaled(&self, factor: f64) -> Self {
        let mut m = self.clone();
        for r in &mut m.resonators {
            r.frequency_hz *= factor;
        }
        m
    }

    /// The stationary forces on the tool: without the bias, whose random walk has no
    /// stationary variance, and without the probe resonators, which are the filter's device,
    /// not forces (the truth the screen and the predictions drive).
    pub fn stationary(&self) -> Self {
        Self {
            bias_drift_n_per_sqrt_s: None,
            probe_resonators: Vec::new(),
            ..self.clone()
        }
    }

    /// The model at tick `tick_s`, with exactly discretized noise (Van Loan).
    pub fn discretize(&self, tick_s: f64) -> Result<DiscreteDisturbance, ModelError> {
        let n = self.states();
        let mut a = DMatrix::zeros(n, n);
        let mut q = DMatrix::zeros(n, n);
        let mut output = DMatrix::zeros(1, n);
        let mut measurement = DMatrix::zeros(1, n);
        let mut names = Vec::with_capacity(n);
        let mut i = 0;
        for r in &self.resonators {
            let (ad, qd) =
                resonator_at_tick(r.frequency_hz, r.damping_ratio, r.force_rms_n, tick_s)?;
            a.view_mut((i, i), (2, 2)).copy_from(&ad);
            q.view_mut((i, i), (2, 2)).copy_from(&qd);
            output[(0, i)] = 1.0;
            names.push(format!("resonator_{:.1}Hz_N", r.frequency_hz));
            names.push(format!("resonator_{:.1}Hz_N_per_s", r.frequency_hz));
            i += 2;
        }
        for r in &self.probe_resonators {
            let (ad, qd) = resonator_at_tick(r.frequency_hz, r.damping_ratio, r.rms_m, tick_s)?;
            a.view_mut((i, i), (2, 2)).copy_from(&ad);
            q.view_mut((i, i), (2, 2)).copy_from(&qd);
            measurement[(0, i)] = 1.0;
            names.push(format!("probe_resonator_{:.1}Hz_m", r.frequency_hz));
            names.push(format!("probe_resonator_{:.1}Hz_m_per_s", r.frequency_hz));
            i += 2;
        }
        if let Some(h) = self.hardness {
            let phi = (-tick_s / h.time_constant_s).exp();
            a[(i, i)] = phi;
            q[(i, i)] = h.force_rms_n.powi(2) * (1.0 - phi * phi);
            output[(0, i)] = 1.0;
            names.push("hardness_N".into());
            i += 1;
        }
        let mut bias_index = None;
        if let Some(drift) = self.bias_drift_n_per_sqrt_s {
            a[(i, i)] = 1.0;
            q[(i, i)] = drift * drift * tick_s;
            output[(0, i)] = 1.0;
            names.push("bias_N".into());
            bias_index = Some(i);
        }
        Ok(DiscreteDisturbance {
            a,
            q,
            output,
            measurement,
            names,
            bias_index,
        })
    }
}

/// A resonator of `frequency_hz`, `zeta` and stationary RMS `rms` at the tick: A_d = e^(A T) and
/// the covariance of its driving noise per tick, from continuous white noise of the intensity
/// that gives that RMS (var s = q w / (4 zeta), so q = 4 zeta rms^2 / w).
fn resonator_at_tick(
    frequency_hz: f64,
    zeta: f64,
    rms: f64,
    tick_s: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), ModelError> {
    let w = 2.0 * PI * frequency_hz;
    let a_c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w * w, -2.0 * zeta * w]);
    let intensity = 4.0 * zeta * rms.powi(2) / w;
    let g = DMatrix::from_row_slice(2, 1, &[0.0, w * w]);
    let gqg = &g * g.transpose() * intensity;
    // Van Loan: expm([[-A, G q G'], [0, A']] T) = [[., F12], [0, F22]]; A_d = F22', Q_d = A_d F12.
    let mut m = DMatrix::zeros(4, 4);
    m.view_mut((0, 0), (2, 2)).copy_from(&(-&a_c * tick_s));
    m.view_mut((0, 2), (2, 2)).copy_from(&(gqg * tick_s));
    m.view_mut((2, 2), (2, 2))
        .copy_from(&(a_c.transpose() * tick_s));
    let e = linalg::expm(&m).map_err(|source| ModelError::Numerics {
        what: format!("discretizing the {frequency_hz:.1} Hz resonator"),
        source,
    })?;
    let a_d = e.view((2, 2), (2, 2)).transpose();
    let q_d = &a_d * e.view((0, 2), (2, 2));
    let q_d = 0.5 * (&q_d + q_d.transpose());
    Ok((a_d, q_d))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The discrete resonator's stationary variance is the configured RMS squared: the noise
    /// discretization is exact, so the discrete process has the continuous one's statistics.
    #[test]
    fn resonator_noise_gives_the_configured_rms() {
        for (f, zeta, rms, rate) in [
            (48.0, 0.03, 1.5, 1e4),
            (36.7, 0.01, 1.0, 2800.0),
            (420.0, 0.2, 0.3, 1e4),
        ] {
            let m = DisturbanceModel {
                resonators: vec![Resonator {
                    frequency_hz: f,
                    damping_ratio: zeta,
                    force_rms_n: rms,
                }],
                ..Default::default()
            };
            let d = m.discretize(1.0 / rate).unwrap();
            // P = A P A' + Q  <=>  solve_stein(A', Q).
            let p = linalg::solve_stein(&d.a.transpose(), &d.q).unwrap();
            let got = p[(0, 0)].sqrt();
            assert!(
                (got / rms - 1.0).abs() < 1e-9,
                "{f} Hz: rms {got}, want {rms}"
            );
        }
    }

    #[test]
    fn gauss_markov_and_bias_blocks() {
        let m = DisturbanceModel {
            resonators: vec![],
            probe_resonators: vec![],
            hardness: Some(GaussMarkov {
                time_constant_s: 1e-3,
                force_rms_n: 0.5,
            }),
            bias_drift_n_per_sqrt_s: Some(2.0),
        };
        let d = m.discretize(1e-4).unwrap();
        let phi = (-0.1f64).exp();
        assert!((d.a[(0, 0)] - phi).abs() < 1e-15);
        assert!((d.q[(0, 0)] - 0.25 * (1.0 - phi * phi)).abs() < 1e-15);
        assert_eq!(d.a[(1, 1)], 1.0);
        assert!((d.q[(1, 1)] - 4e-4).abs() < 1e-18);
        assert_eq!(d.bias_index, Some(1));
        assert_eq!(m.stationary().states(), 1);
    }
}
