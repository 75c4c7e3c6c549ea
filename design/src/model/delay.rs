//! The sample-to-actuation delay: the time from the probe's sampling instant to the force taking
//! effect, and the exact discretization of a continuous plant with that input delay (the
//! modified z-transform).
//!
//! A delay tau = d T + f (whole ticks d >= 0, fraction 0 <= f < T) means that the force
//! computed from the sample at t_k acts from t_k + tau on. Over the tick [t_k, t_k+1) the plant
//! then feels u[k-d-1] until t_k + f and u[k-d] after it, so
//!
//!   x[k+1] = Phi x[k] + Gamma1 u[k-d-1] + Gamma0 u[k-d],
//!   Phi = e^(A T), Gamma0 = int_0^(T-f) e^(A s) ds B, Gamma1 = e^(A (T-f)) int_0^f e^(A s) ds B.
//!
//! The past inputs become states of the augmented model (see [`super::augmented`]).

use super::ModelError;
use crate::linalg;
use nalgebra::DMatrix;

/// A fraction of a tick below this (relative to T) counts as zero: the delay is whole ticks.
const WHOLE_TICK_TOLERANCE: f64 = 1e-9;

/// The largest delay a model may carry, in ticks (the augmented model then has this many past
/// inputs, plus one for a fraction). The configuration allows half of it, so that the
/// robustness screen can model 1.5 times any configured delay.
pub const MAX_DELAY_TICKS: u32 = 8;

/// A sample-to-actuation delay split into whole ticks and a fraction of one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputDelay {
    /// The delay, s.
    pub delay_s: f64,
    /// The tick, s.
    pub tick_s: f64,
    /// Whole ticks d.
    pub whole_ticks: u32,
    /// The rest f, s (0 <= f < T).
    pub fraction_s: f64,
}

impl InputDelay {
    /// Splits `delay_s` at tick `tick_s`. A fraction within `WHOLE_TICK_TOLERANCE` of a tick
    /// boundary snaps to it, so that `1.0 / rate` delays are whole ticks whatever the rounding.
    pub fn new(delay_s: f64, tick_s: f64) -> Result<Self, ModelError> {
        if !(delay_s.is_finite() && delay_s >= 0.0 && tick_s.is_finite() && tick_s > 0.0) {
            return Err(ModelError::Delay {
                delay_s,
                tick_s,
                reason: "expected a finite delay >= 0 s and a tick > 0 s",
            });
        }
        let ticks = delay_s / tick_s;
        let nearest = ticks.round();
        let (whole, fraction_s) = if (ticks - nearest).abs() < WHOLE_TICK_TOLERANCE {
            (nearest, 0.0)
        } else {
            let whole = ticks.floor();
            (whole, delay_s - whole * tick_s)
        };
        if whole > f64::from(MAX_DELAY_TICKS)
            || (whole == f64::from(MAX_DELAY_TICKS) && fraction_s > 0.0)
        {
            return Err(ModelError::Delay {
                delay_s,
                tick_s,
                reason: "longer than the 8 ticks a model may carry",
            });
        }
        Ok(Self {
            delay_s,
            tick_s,
            whole_ticks: whole as u32,
            fraction_s,
        })
    }

    /// No delay at all.
    pub fn none(tick_s: f64) -> Self {
        Self {
            delay_s: 0.0,
            tick_s,
            whole_ticks: 0,
            fraction_s: 0.0,
        }
    }

    /// The delay in ticks (fractional).
    pub fn ticks(&self) -> f64 {
        self.delay_s / self.tick_s
    }

    /// Whether part of a tick is left over (then Gamma1 is non-zero).
    pub fn has_fraction(&self) -> bool {
        self.fraction_s > 0.0
    }

    /// Past inputs the augmented model must carry: u[k-1] .. u[k-d], and u[k-d-1] with a
    /// fraction.
    pub fn past_inputs(&self) -> usize {
        self.whole_ticks as usize + usize::from(self.has_fraction())
    }
}

/// Phi, Gamma0 and Gamma1 of the modified z-transform (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct DelayedZoh {
    /// e^(A T).
    pub phi: DMatrix<f64>,
    /// The input that acts in the second part of the tick, u[k-d].
    pub gamma0: DMatrix<f64>,
    /// The input that acts in the first part of the tick, u[k-d-1] (zero without a fraction).
    pub gamma1: DMatrix<f64>,
    /// The whole-tick input matrix int_0^T e^(A s) ds B (an input with no delay, such as the
    /// cutting force or a disturbance force held over the tick).
    pub gamma_full: DMatrix<f64>,
}

/// The exact discretization of x' = A x + B u with input delay `delay`.
pub fn discretize_delayed(
    a_c: &DMatrix<f64>,
    b_c: &DMatrix<f64>,
    delay: &InputDelay,
) -> Result<DelayedZoh, ModelError> {
    let numerics = |what: &str| {
        let what = what.to_string();
        move |source| ModelError::Numerics { what, source }
    };
    let t = delay.tick_s;
    let (phi, gamma_full) =
        linalg::zoh(a_c, b_c, t).map_err(numerics("discretizing over one tick"))?;
    if !delay.has_fraction() {
        let gamma1 = DMatrix::zeros(b_c.nrows(), b_c.ncols());
        return Ok(DelayedZoh {
            phi,
            gamma0: gamma_full.clone(),
            gamma1,
            gamma_full,
        });
    }
    let f = delay.fraction_s;
    let (phi_rest, gamma0) = linalg::zoh(a_c, b_c, t - f).map_err(numerics(
        "discretizing the part of the tick after the delay",
    ))?;
    let (_, gamma_f) = linalg::zoh(a_c, b_c, f).map_err(numerics(
        "discretizing the part of the tick before the delay",
    ))?;
    Ok(DelayedZoh {
        phi,
        gamma0,
        gamma1: phi_rest * gamma_f,
        gamma_full,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_whole_ticks_and_fractions() {
        let t = 1e-4;
        let d = InputDelay::new(1.7e-4, t).unwrap();
        assert_eq!(d.whole_ticks, 1);
        assert!((d.fraction_s - 0.7e-4).abs() < 1e-18);
        assert_eq!(d.past_inputs(), 2);
        let one = InputDelay::new(1.0 / 2800.0, 1.0 / 2800.0).unwrap();
        assert_eq!((one.whole_ticks, one.fraction_s), (1, 0.0));
        assert_eq!(one.past_inputs(), 1);
        assert_eq!(InputDelay::new(0.0, t).unwrap().past_inputs(), 0);
        assert!(InputDelay::new(-1e-6, t).is_err());
        assert!(InputDelay::new(f64::NAN, t).is_err());
        assert!(InputDelay::new(8.5e-4, t).is_err());
        assert!(InputDelay::new(8e-4, t).is_ok());
    }
}
