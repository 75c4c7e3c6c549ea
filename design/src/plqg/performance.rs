//! What the loop should achieve, from covariances instead of simulation: the stationary
//! variance of the tool's displacement, passive and controlled, when the forces on the tool are
//! the disturbance model's and the probe adds its noise.
//!
//! With the truth z+ = A_t z + B_t u + w (cov w = W: the disturbance's driving noise), y =
//! C_t z + v, and the law of [`super::law`], the loop [z; x_pred] is x+ = A_cl x + G n, and its
//! covariance solves the Stein equation S = A_cl S A_cl' + G cov(n) G'. The probe noise is
//! treated as white with the variance of its floor, its quantization (step^2 / 12) and its
//! relative part (uniform in +/- r |x|: r^2 E[x^2] / 3), which depends on the result, so the
//! equation is solved a few times to a fixed point.

use super::AxisDesign;
use crate::linalg::{self, LinalgError};
use crate::model::AugmentedModel;
use nalgebra::DMatrix;

/// Fixed-point passes for the relative probe noise (each changes the variance by the
/// relative noise squared over three, ~0.3 % for 10 %: three passes settle it).
const NOISE_PASSES: usize = 3;

/// The probe's error model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeNoise {
    /// RMS of the additive floor, m.
    pub floor_m: f64,
    /// Uniform noise in +/- this fraction of the reading.
    pub relative_noise: f64,
    /// Quantization step, m.
    pub resolution_m: f64,
}

impl ProbeNoise {
    /// The noise variance when the reading's mean square is `signal_m2`, m^2.
    pub fn variance_m2(&self, signal_m2: f64) -> f64 {
        self.floor_m.powi(2)
            + self.resolution_m.powi(2) / 12.0
            + self.relative_noise.powi(2) * signal_m2 / 3.0
    }
}

/// The predicted displacement RMS of one axis.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Prediction {
    /// The passive tool (actuator at zero force), m RMS; `None` when the passive tool is
    /// unstable on this truth (it chatters: the cutting force's dynamics against the tool's).
    pub passive_rms_m: Option<f64>,
    /// The controlled tool, m RMS.
    pub closed_rms_m: f64,
    /// 100 (1 - closed / passive), percent; against `reference_passive_rms_m` when the
    /// passive tool is unstable.
    pub reduction_percent: f64,
}

/// The stationary displacement RMS of `axis`'s law on `truth` (whose disturbance states, if
/// any, must be stationary: no bias). Fails when the loop is unstable. When the passive tool
/// is unstable on `truth`, the reduction is against `reference_passive_rms_m` (the nominal
/// machine's), if given.
pub fn predict(
    axis: &AxisDesign,
    truth: &AugmentedModel,
    noise: &ProbeNoise,
    reference_passive_rms_m: Option<f64>,
) -> Result<Prediction, LinalgError> {
    let (a_t, b_t) = (&truth.ss.a, &truth.ss.b);
    let c_t = truth.measurement_row();
    let w = 0.5 * (&truth.process_noise + truth.process_noise.transpose());
    let passive = match linalg::stationary_covariance(a_t, &w) {
        Ok(s) => Some(s[(0, 0)].max(0.0).sqrt()),
        Err(LinalgError::SteinUnsupported { .. }) => None,
        Err(e) => return Err(e),
    };
    let law = axis.law();
    let a_cl = law.loop_matrix(a_t, b_t, &c_t);
    let g_v = law.noise_column(b_t);
    let nt = a_t.nrows();
    let mut q = DMatrix::zeros(a_cl.nrows(), a_cl.nrows());
    q.view_mut((0, 0), (nt, nt)).copy_from(&w);
    let vv = g_v.clone() * g_v.transpose();
    let mut closed = 0.0;
    for _ in 0..NOISE_PASSES {
        let total = &q + &vv * noise.variance_m2(closed);
        closed = linalg::stationary_covariance(&a_cl, &total)?[(0, 0)];
    }
    let closed_rms_m = closed.max(0.0).sqrt();
    let reference = passive.or(reference_passive_rms_m).unwrap_or(0.0);
    Ok(Prediction {
        passive_rms_m: passive,
        closed_rms_m,
        reduction_percent: if reference > 0.0 {
            100.0 * (1.0 - closed_rms_m / reference)
        } else {
            0.0
        },
    })
}
