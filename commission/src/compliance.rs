//! The compliances commissioning measures: at the probe (a force on the holder, the probe's
//! reading), passive and with the loop closed, from the responses to the command.
//!
//! The excitation is a command, so the measured responses carry the actuator's path (the lag,
//! the delay, the hold and its aliases). The fitted structure F takes it out: a measured pulse
//! transfer P (the command to the sampled probe) is rho = P / P_F times the fit's, and the
//! holder's compliance is rho G_F, G_F the fit's compliance at the probe. Where the fit
//! matches the measurement this is the fit's compliance; where the measurement departs (a mode
//! the fit has not), rho carries the departure.
//!
//! With the law K(z) closed around it the compliance is (the fundamental of the response, as
//! in `lathe_design::chatter::compliance`) G_cl = rho G_F (1 + rho P_c,F K S), P_c,F the
//! fundamental of P_F (its term without aliases) and S = 1 / (1 - K P) the loop's
//! sensitivity. The closed-loop record gives P: M = Y / E (the probe per excitation E added
//! to the command) is P S and the command is E + K Y, so S = 1 + K M and P = M / S.
//!
//! Every compliance is per commanded N (the command is the only force commissioning knows:
//! see [`crate::fit`]).

use crate::fit::PlantFit;
use lathe_design::chatter::{CompliancePoint, EdgeCompliance, PulseTransfer};
use lathe_design::model::ModelError;
use nalgebra::Complex;

type C64 = Complex<f64>;

/// The fitted structure's responses at the lines: what turns a measured pulse transfer into
/// compliances.
#[derive(Debug, Clone)]
pub struct Deconvolution {
    /// P_F at each line.
    pulse: Vec<C64>,
    /// Its fundamental.
    fundamental: Vec<C64>,
    /// G_F at the probe.
    compliance: Vec<C64>,
}

impl Deconvolution {
    /// The responses of `fit` (with its tool mode) at `f_hz` at tick `tick_s`.
    pub fn new(fit: &PlantFit, tick_s: f64, f_hz: &[f64]) -> Result<Self, ModelError> {
        let structure = fit.structure();
        let p = PulseTransfer::new(&structure, tick_s, fit.delay_s.value)?;
        let g = EdgeCompliance::passive_at(&structure, tick_s, CompliancePoint::Probe)?;
        Ok(Self {
            pulse: f_hz.iter().map(|&f| p.at(f)).collect(),
            fundamental: f_hz.iter().map(|&f| p.fundamental(f)).collect(),
            compliance: f_hz.iter().map(|&f| g.at(f)).collect(),
        })
    }

    /// The holder's passive compliance from the measured pulse transfer `p`, m/N.
    pub fn passive(&self, p: &[C64]) -> Vec<C64> {
        p.iter()
            .zip(&self.pulse)
            .zip(&self.compliance)
            .map(|((p, pf), g)| p / pf * g)
            .collect()
    }

    /// The holder's compliance with the law `k` (N/m at each line) closed around the measured
    /// pulse transfer `p`, m/N.
    pub fn controlled(&self, p: &[C64], k: &[C64]) -> Vec<C64> {
        p.iter()
            .zip(k)
            .enumerate()
            .map(|(i, (p, k))| {
                let rho = p / self.pulse[i];
                let s = 1.0 / (1.0 - k * p);
                rho * self.compliance[i] * (1.0 + rho * self.fundamental[i] * k * s)
            })
            .collect()
    }
}

/// The plant's pulse transfer inside a closed loop, P = M / (1 + K M), from the probe's
/// response `m` to the excitation added to the command and the law `k`.
pub fn plant_in_loop(m: &[C64], k: &[C64]) -> Vec<C64> {
    m.iter().zip(k).map(|(m, k)| m / (1.0 + k * m)).collect()
}
