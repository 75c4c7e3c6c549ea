//! The measured frequency response: per axis, from the force commanded (u) and the probe
//! reading (y) over the measured periods of the excitation, the H1 estimate at each excited
//! line, H1 = sum_p Y_p U_p* / sum_p |U_p|^2, its coherence
//! gamma^2 = |sum_p Y_p U_p*|^2 / (sum_p |U_p|^2 sum_p |Y_p|^2), and its standard deviation
//! |H1| sqrt((1 - gamma^2) / (2 P gamma^2)) (Bendat and Piersol). The excitation is periodic,
//! so each period's DFT has no leakage at the lines.

use nalgebra::Complex;
use rustfft::FftPlanner;

/// The response of one axis at its lines.
#[derive(Debug, Clone, Default)]
pub struct Frf {
    /// Frequencies, Hz.
    pub frequency_hz: Vec<f64>,
    /// H1, m/N.
    pub h1: Vec<Complex<f64>>,
    /// Coherence, 0..1.
    pub coherence: Vec<f64>,
    /// Standard deviation of H1, m/N.
    pub sigma: Vec<f64>,
    /// Periods averaged.
    pub periods: usize,
}

/// H1 from `y` and `u` (one sample per cycle), over `periods` periods of `period` samples
/// starting at `start`, at the DFT bins `lines`, with the loop rate `rate_hz`.
pub fn estimate(
    y: &[f64],
    u: &[f64],
    start: usize,
    period: usize,
    periods: usize,
    lines: &[usize],
    rate_hz: f64,
) -> Frf {
    let fft = FftPlanner::<f64>::new().plan_fft_forward(period);
    let mut yu = vec![Complex::new(0.0, 0.0); lines.len()];
    let mut uu = vec![0.0; lines.len()];
    let mut yy = vec![0.0; lines.len()];
    let mut by = vec![Complex::new(0.0, 0.0); period];
    let mut bu = vec![Complex::new(0.0, 0.0); period];
    let mut used = 0;
    for p in 0..periods {
        let a = start + p * period;
        let (Some(ys), Some(us)) = (y.get(a..a + period), u.get(a..a + period)) else {
            break;
        };
        for (b, v) in by.iter_mut().zip(ys) {
            *b = Complex::new(*v, 0.0);
        }
        for (b, v) in bu.iter_mut().zip(us) {
            *b = Complex::new(*v, 0.0);
        }
        fft.process(&mut by);
        fft.process(&mut bu);
        for (j, &k) in lines.iter().enumerate() {
            yu[j] += by[k] * bu[k].conj();
            uu[j] += bu[k].norm_sqr();
            yy[j] += by[k].norm_sqr();
        }
        used += 1;
    }
    let df = rate_hz / period as f64;
    let mut out = Frf {
        periods: used,
        ..Frf::default()
    };
    for (j, &k) in lines.iter().enumerate() {
        if uu[j] <= 0.0 || yy[j] <= 0.0 {
            continue;
        }
        let h = yu[j] / uu[j];
        let gamma2 = (yu[j].norm_sqr() / (uu[j] * yy[j])).clamp(0.0, 1.0);
        let rel = ((1.0 - gamma2) / (2.0 * used.max(1) as f64 * gamma2.max(1e-12))).sqrt();
        out.frequency_hz.push(k as f64 * df);
        out.h1.push(h);
        out.coherence.push(gamma2);
        out.sigma.push(h.norm() * rel.max(1e-4));
    }
    out
}
