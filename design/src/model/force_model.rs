//! Eqs. 23 and 28: the linearized dynamic cutting-force model, a discrete state-space model from
//! the tool displacement (m) to the dynamic cutting force (N).

use super::state_space::matrix_from_rows;
use super::{DiscreteStateSpace, ModelError};
use crate::linalg;

/// Relative difference of sample rates below which a model counts as identified at the loop rate.
const SAME_RATE_TOLERANCE: f64 = 1e-9;

/// The force model at the loop rate, with the output scale folded into C and D.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceModel {
    /// X[k+1] = A X[k] + B x[k], f[k] = C X[k] + D x[k].
    pub ss: DiscreteStateSpace,
    /// Mean cutting force at the operating point, N.
    pub static_force_n: f64,
    /// True when the configured model was resampled from another rate.
    pub resampled_from_hz: Option<f64>,
}

/// A force model as identified (`[axes.<name>.force_model]`): its matrices as rows, at its
/// own sample rate.
#[derive(Debug, Clone, Copy)]
pub struct ForceModelRows<'a> {
    /// The rate the model was identified at, Hz.
    pub sample_rate_hz: f64,
    /// A (n rows of n).
    pub a: &'a [Vec<f64>],
    /// B (n rows of 1).
    pub b: &'a [Vec<f64>],
    /// C (1 row of n).
    pub c: &'a [Vec<f64>],
    /// D (1 row of 1).
    pub d: &'a [Vec<f64>],
    /// Scale of the output (C and D), to N.
    pub output_scale: f64,
    /// The static cutting force, N.
    pub static_force_n: f64,
}

impl ForceModel {
    /// Builds the model from its configuration, resampling it to `loop_rate_hz` when it was
    /// identified at another rate (by an exact zero-order-hold d2c/c2d round trip; a model with
    /// a pole on the negative real axis has no such equivalent and is refused).
    pub fn from_rows(c: &ForceModelRows<'_>, loop_rate_hz: f64) -> Result<Self, ModelError> {
        let n = c.a.len();
        let shape = |what: &str, rows, cols| ModelError::Shape {
            what: what.to_string(),
            rows,
            cols,
        };
        let a = matrix_from_rows(c.a, n, n).ok_or_else(|| shape("force_model.a", n, n))?;
        let b = matrix_from_rows(c.b, n, 1).ok_or_else(|| shape("force_model.b", n, 1))?;
        let c_row = matrix_from_rows(c.c, 1, n).ok_or_else(|| shape("force_model.c", 1, n))?;
        let d = matrix_from_rows(c.d, 1, 1).ok_or_else(|| shape("force_model.d", 1, 1))?;
        let ts_s = 1.0 / loop_rate_hz;
        let same_rate =
            ((c.sample_rate_hz - loop_rate_hz) / loop_rate_hz).abs() < SAME_RATE_TOLERANCE;
        let (a, b, resampled_from_hz) =
            if same_rate {
                (a, b, None)
            } else {
                let (a_r, b_r) = linalg::resample_zoh(&a, &b, 1.0 / c.sample_rate_hz, ts_s)
                    .map_err(|source| ModelError::Resample {
                        model_rate_hz: c.sample_rate_hz,
                        loop_rate_hz,
                        source,
                    })?;
                (a_r, b_r, Some(c.sample_rate_hz))
            };
        let ss = DiscreteStateSpace {
            a,
            b,
            c: c_row * c.output_scale,
            d: d * c.output_scale,
            ts_s,
        };
        Ok(Self {
            ss,
            static_force_n: c.static_force_n,
            resampled_from_hz,
        })
    }

    /// Number of force-model states.
    pub fn states(&self) -> usize {
        self.ss.states()
    }

    /// Static cutting stiffness: the dynamic force per metre of steady displacement, N/m.
    pub fn static_stiffness_n_per_m(&self) -> Option<f64> {
        self.ss.dc_gain().map(|g| g[(0, 0)])
    }
}
