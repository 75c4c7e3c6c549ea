//! One axis's P-LQG law on fixed-size matrices.

use nalgebra::{SMatrix, SVector};

/// The largest augmented state the controller supports: tool 2 + force model up to 9 +
/// disturbance (resonators, hardness, bias) + the past commands of the actuation delay.
pub const MAX_STATES: usize = 24;

/// The gains and model of one axis, for `N` augmented states.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisGains<const N: usize> {
    /// Augmented model A.
    pub a: SMatrix<f64, N, N>,
    /// Augmented model B (actuator force).
    pub b: SVector<f64, N>,
    /// LQR gain K_R (as a column).
    pub k: SVector<f64, N>,
    /// Kalman filter gain M.
    pub m: SVector<f64, N>,
    /// The dynamic cutting-force output row (as a column).
    pub cutting_force_row: SVector<f64, N>,
    /// The modelled disturbance force on the tool, N, as a row over the states (as a column;
    /// zero without a disturbance model).
    pub disturbance_row: SVector<f64, N>,
    /// P of figure 7, N/m.
    pub proportional_gain_n_per_m: f64,
    /// Force limit, N.
    pub force_limit_n: f64,
    /// Half stroke, m.
    pub stroke_limit_m: f64,
}

/// What one tick computed for one axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisOutput {
    /// The probe reading used (NaN when none was usable), m.
    pub measured_m: f64,
    /// Whether the measurement update ran.
    pub measurement_used: bool,
    /// y - C x_pred, m (0 when no update).
    pub innovation_m: f64,
    /// The filtered state x_f (first `n_states` entries).
    pub states: [f64; MAX_STATES],
    /// Number of augmented states.
    pub n_states: u8,
    /// Estimated dynamic cutting force C_f x_f, N.
    pub estimated_cutting_force_n: f64,
    /// Estimated disturbance force, N (0 without a disturbance state).
    pub estimated_disturbance_n: f64,
    /// -K_R x_f, N.
    pub force_lqg_n: f64,
    /// -P y, N.
    pub force_p_n: f64,
    /// The force commanded after saturation and the stroke guard, N.
    pub force_applied_n: f64,
    /// The force limit clipped the command this tick.
    pub force_saturated: bool,
    /// The stroke guard clipped the command this tick.
    pub stroke_limited: bool,
}

/// What force a tick commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Demand {
    /// The P-LQG law's.
    Law,
    /// None (passive, faulted): zero.
    Zero,
    /// A force given from outside (commissioning's excitation), N.
    Force(f64),
}

/// The law's state for one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisLaw<const N: usize> {
    gains: AxisGains<N>,
    x_pred: SVector<f64, N>,
}

impl<const N: usize> AxisLaw<N> {
    /// A law at rest (estimate zero).
    pub fn new(gains: AxisGains<N>) -> Self {
        Self {
            gains,
            x_pred: SVector::zeros(),
        }
    }

    /// The gains.
    pub fn gains(&self) -> &AxisGains<N> {
        &self.gains
    }

    /// Forgets the estimate (after a fault reset).
    pub fn reset(&mut self) {
        self.x_pred = SVector::zeros();
    }

    /// One tick. `reading` is the probe value (None or non-finite: no measurement this tick);
    /// with `enabled` false the command is zero and the estimator is told so.
    pub fn tick(&mut self, reading: Option<f64>, enabled: bool) -> AxisOutput {
        self.tick_with(reading, if enabled { Demand::Law } else { Demand::Zero })
    }

    /// One tick with the force `demand` says (the law's, zero, or one given from outside, as
    /// an excitation); the force limit and the stroke guard apply to any force, and the
    /// estimator is told the force applied.
    pub fn tick_with(&mut self, reading: Option<f64>, demand: Demand) -> AxisOutput {
        let g = &self.gains;
        let usable = reading.filter(|y| y.is_finite());
        let innovation = usable.map_or(0.0, |y| y - self.x_pred[0]);
        let x_f = self.x_pred + g.m * innovation;
        let (force_lqg, force_p, wanted) = match demand {
            Demand::Law => {
                let force_lqg = -g.k.dot(&x_f);
                // The P loop acts on the measured position error; without a reading, on the
                // estimate.
                let position = usable.unwrap_or(x_f[0]);
                let force_p = -g.proportional_gain_n_per_m * position;
                (force_lqg, force_p, Some(force_lqg + force_p))
            }
            Demand::Zero => (0.0, 0.0, None),
            Demand::Force(f) => (0.0, 0.0, Some(f)),
        };
        let (applied, force_saturated, stroke_limited) = match wanted {
            Some(f) => limit(f, x_f[0], g.force_limit_n, g.stroke_limit_m),
            None => (0.0, false, false),
        };
        self.x_pred = g.a * x_f + g.b * applied;
        self.output(
            x_f,
            usable,
            innovation,
            force_lqg,
            force_p,
            applied,
            force_saturated,
            stroke_limited,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn output(
        &self,
        x_f: SVector<f64, N>,
        usable: Option<f64>,
        innovation_m: f64,
        force_lqg_n: f64,
        force_p_n: f64,
        force_applied_n: f64,
        force_saturated: bool,
        stroke_limited: bool,
    ) -> AxisOutput {
        let mut states = [0.0; MAX_STATES];
        for (dst, src) in states.iter_mut().zip(x_f.iter()) {
            *dst = *src;
        }
        AxisOutput {
            measured_m: usable.unwrap_or(f64::NAN),
            measurement_used: usable.is_some(),
            innovation_m,
            states,
            n_states: N as u8,
            estimated_cutting_force_n: self.gains.cutting_force_row.dot(&x_f),
            estimated_disturbance_n: self.gains.disturbance_row.dot(&x_f),
            force_lqg_n,
            force_p_n,
            force_applied_n,
            force_saturated,
            stroke_limited,
        }
    }
}

/// Saturation at the force limit, then the stroke guard: at or beyond an end stop, no force
/// that pushes further out. A non-finite command becomes zero. Returns (force, saturated,
/// stroke_limited).
fn limit(
    force_n: f64,
    displacement_m: f64,
    force_limit_n: f64,
    stroke_limit_m: f64,
) -> (f64, bool, bool) {
    if !force_n.is_finite() {
        return (0.0, true, false);
    }
    let clipped = force_n.clamp(-force_limit_n, force_limit_n);
    let saturated = clipped != force_n;
    let pushing_out = (displacement_m >= stroke_limit_m && clipped > 0.0)
        || (displacement_m <= -stroke_limit_m && clipped < 0.0);
    if pushing_out {
        (0.0, saturated, true)
    } else {
        (clipped, saturated, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limit_clips_force_and_guards_stroke() {
        assert_eq!(limit(500.0, 0.0, 365.0, 25e-6), (365.0, true, false));
        assert_eq!(limit(-10.0, 0.0, 365.0, 25e-6), (-10.0, false, false));
        assert_eq!(limit(10.0, 30e-6, 365.0, 25e-6), (0.0, false, true));
        assert_eq!(limit(-10.0, 30e-6, 365.0, 25e-6), (-10.0, false, false));
        assert_eq!(limit(f64::NAN, 0.0, 365.0, 25e-6), (0.0, true, false));
    }
}
