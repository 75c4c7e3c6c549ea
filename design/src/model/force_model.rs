//! Eqs. 23 and 28: the linearized dynamic cutting-force model, a discrete state-space model from
//! the tool displacement (m) to the dynamic cutting force (N).

use super::state_space::matrix_from_rows;
use super::{DiscreteStateSpace, ModelError};
use crate::linalg;

/// Relative difference of sample rates below which a model counts as identified at the loop rate.
const SAME_RATE_TOLERANCE: f64 = 1e-9;

/// [`ForceModel::minimal`] removes the states whose Hankel singular value is at most this
/// fraction of the largest. Uncontrollable or unobservable states have 0 (computed to about
/// 1e-16 of the largest), so they go, and so does a pole that a zero cancels to within about
/// 1e-7; the response changes by at most 2 (n - 1) 1e-7 = 1.6e-6 of its peak gain at n = 9,
/// far below what an identification resolves, while every state with a real share in the
/// response (the published model's smallest is 0.11 of its largest) stays.
pub const MINIMAL_REALIZATION_RTOL: f64 = 1e-7;

/// The force model at the loop rate, with the output scale folded into C and D.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceModel {
    /// X[k+1] = A X\[k\] + B x\[k\], f\[k\] = C X\[k\] + D x\[k\].
    pub ss: DiscreteStateSpace,
    /// Mean cutting force at the operating point, N.
    pub static_force_n: f64,
    /// True when the configured model was resampled from another rate.
    pub resampled_from_hz: Option<f64>,
    /// Set by [`ForceModel::minimal`]: the order given and its Hankel singular values.
    pub realization: Option<Realization>,
}

/// What the reduction to a minimal realization found ([`ForceModel::minimal`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Realization {
    /// States of the model as given (at the loop rate, before the reduction).
    pub states_given: usize,
    /// Its Hankel singular values, largest first, N/m.
    pub hankel_singular_values: Vec<f64>,
    /// The bound 2 (sum of the removed Hankel singular values) on the change of the frequency
    /// response, N/m (0 when nothing was removed).
    pub error_bound_n_per_m: f64,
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
            realization: None,
        })
    }

    /// The model as a minimal realization: balanced truncation at [`MINIMAL_REALIZATION_RTOL`]
    /// removes its uncontrollable and unobservable states and any that a near-cancelling
    /// pole-zero pair leaves almost without effect. A model that is minimal already is kept
    /// as given (in its own state basis); a reduced one is balanced. D is kept.
    pub fn minimal(self) -> Result<Self, ModelError> {
        let ss = &self.ss;
        let t = linalg::balanced_truncation(&ss.a, &ss.b, &ss.c, MINIMAL_REALIZATION_RTOL)
            .map_err(|source| ModelError::Numerics {
                what: "reducing the force model to a minimal realization".into(),
                source,
            })?;
        let states_given = ss.states();
        let realization = Some(Realization {
            states_given,
            hankel_singular_values: t.hankel_singular_values.clone(),
            error_bound_n_per_m: if t.states() < states_given {
                t.error_bound
            } else {
                0.0
            },
        });
        if t.states() >= states_given {
            return Ok(Self {
                realization,
                ..self
            });
        }
        let ss = DiscreteStateSpace {
            a: t.a,
            b: t.b,
            c: t.c,
            d: self.ss.d.clone(),
            ts_s: self.ss.ts_s,
        };
        Ok(Self {
            ss,
            realization,
            ..self
        })
    }

    /// States removed by [`ForceModel::minimal`] (0 when it was not run or kept them all).
    pub fn states_removed(&self) -> usize {
        self.realization
            .as_ref()
            .map_or(0, |r| r.states_given - self.states())
    }

    /// The same model with its force (output row, feed-through, static force) times `factor`:
    /// a cut `factor` times as deep, or none (0).
    pub fn scaled(&self, factor: f64) -> Self {
        let mut m = self.clone();
        m.ss.c *= factor;
        m.ss.d *= factor;
        m.static_force_n *= factor;
        m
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Complex, DMatrix};

    /// The force model of k (z - z0) / ((z - 0.5)(z - p)) in controllable canonical form, at
    /// 10 kHz: its states mix both poles, so a reduction has to find the near-cancelling pair.
    fn pole_zero_model(p: f64, z0: f64, k: f64) -> ForceModel {
        let a = vec![vec![0.5 + p, -0.5 * p], vec![1.0, 0.0]];
        let b = vec![vec![1.0], vec![0.0]];
        let c = vec![vec![k, -k * z0]];
        let d = vec![vec![0.0]];
        let rows = ForceModelRows {
            sample_rate_hz: 1e4,
            a: &a,
            b: &b,
            c: &c,
            d: &d,
            output_scale: 1.0,
            static_force_n: 0.0,
        };
        ForceModel::from_rows(&rows, 1e4).unwrap()
    }

    /// C (zI - A)^-1 B + D at z = exp(i w).
    fn response(m: &ForceModel, w: f64) -> Complex<f64> {
        let n = m.states();
        let z = Complex::from_polar(1.0, w);
        let cplx = |x: &DMatrix<f64>| x.map(|v| Complex::new(v, 0.0));
        let resolvent = DMatrix::<Complex<f64>>::identity(n, n) * z - cplx(&m.ss.a);
        let x = resolvent.lu().solve(&cplx(&m.ss.b)).unwrap();
        (cplx(&m.ss.c) * x)[(0, 0)] + m.ss.d[(0, 0)]
    }

    #[test]
    fn a_near_cancelling_pole_zero_pair_is_removed_within_its_bound() {
        let given = pole_zero_model(0.8, 0.8 + 1e-9, 1e5);
        let reduced = given.clone().minimal().unwrap();
        assert_eq!(reduced.states(), 1);
        assert_eq!(reduced.states_removed(), 1);
        let r = reduced.realization.as_ref().unwrap();
        // The pole left is 0.5, and the response is the given one within the stated bound.
        assert!(
            (reduced.ss.a[(0, 0)] - 0.5).abs() < 1e-6,
            "{}",
            reduced.ss.a
        );
        let worst = (0..=400)
            .map(|i| std::f64::consts::PI * i as f64 / 400.0)
            .map(|w| (response(&given, w) - response(&reduced, w)).norm())
            .fold(0.0, f64::max);
        assert!(
            r.error_bound_n_per_m > 0.0 && worst <= r.error_bound_n_per_m,
            "{worst} vs {r:?}"
        );
        let (k0, k1) = (
            given.static_stiffness_n_per_m().unwrap(),
            reduced.static_stiffness_n_per_m().unwrap(),
        );
        assert!((k0 - k1).abs() <= r.error_bound_n_per_m, "{k0} vs {k1}");
    }

    #[test]
    fn a_pair_a_thousandth_apart_is_a_real_mode_and_stays() {
        let given = pole_zero_model(0.8, 0.8 + 1e-3, 1e5);
        let kept = given.clone().minimal().unwrap();
        assert_eq!(kept.states(), 2);
        assert_eq!(kept.ss, given.ss, "a minimal model is kept as given");
        let r = kept.realization.unwrap();
        assert_eq!((r.states_given, r.error_bound_n_per_m), (2, 0.0));
        let s = &r.hankel_singular_values;
        assert!(s[1] > MINIMAL_REALIZATION_RTOL * s[0], "{s:?}");
    }
}
