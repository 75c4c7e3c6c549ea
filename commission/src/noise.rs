//! The probe's noise floor from the quiet record (the amplifiers armed at zero force): the
//! probe's white noise is the flat part of the reading's density at high frequency, where the
//! tool's own motion is negligible (from 0.6 to 0.95 of Nyquist, away from the tool mode).
//! Its variance is that level times fs / 2; the floor is what is left after the quantization
//! (step^2 / 12) and the relative noise (r^2 / 3 of the reading's mean square), both from the
//! configuration.

use lathe_identify::spectrum::{Psd, SpectrumError, segment_len_for, welch};

/// The noise estimate of one axis.
#[derive(Debug, Clone, serde::Serialize)]
pub struct NoiseEstimate {
    /// The white noise's RMS in the reading, m.
    pub white_rms_m: f64,
    /// The floor (the additive part, `probe.noise_floor_m`), m.
    pub floor_m: f64,
    /// Its 95 % half-width, m (from the scatter of the density in the band).
    pub floor_ci95_m: f64,
    /// The reading's RMS over the quiet record, m.
    pub reading_rms_m: f64,
    /// Bins the level was taken over.
    pub bins: usize,
    /// The density, for the figure.
    #[serde(skip)]
    pub psd: Option<Psd>,
}

/// The floor from `y` at `rate_hz`, with the tool mode at `tool_mode_hz` and the configured
/// quantization `resolution_m` and `relative_noise`.
pub fn estimate_noise(
    y: &[f64],
    rate_hz: f64,
    tool_mode_hz: f64,
    resolution_m: f64,
    relative_noise: f64,
) -> Result<NoiseEstimate, SpectrumError> {
    let segment = segment_len_for(y.len(), rate_hz, 20.0);
    let psd = welch(y, rate_hz, segment)?;
    let nyquist = 0.5 * rate_hz;
    let mut band: Vec<f64> = psd
        .frequency_hz
        .iter()
        .zip(&psd.density)
        .filter(|(f, _)| {
            **f >= 0.6 * nyquist
                && **f <= 0.95 * nyquist
                && (**f - tool_mode_hz).abs() > 0.2 * tool_mode_hz
        })
        .map(|(_, d)| *d)
        .collect();
    band.sort_by(f64::total_cmp);
    let n = band.len().max(1);
    // The mean of the band (the median of a chi-square density underestimates its mean).
    let level = band.iter().sum::<f64>() / n as f64;
    let white_var = level * nyquist;
    let mean_square = y.iter().map(|v| v * v).sum::<f64>() / y.len().max(1) as f64;
    let known = resolution_m.powi(2) / 12.0 + relative_noise.powi(2) * mean_square / 3.0;
    let floor_var = (white_var - known).max(0.0);
    // Each Welch bin is a chi-square with 2 x segments degrees of freedom; the band mean's
    // relative standard deviation is 1 / sqrt(segments n).
    let rel_sd = 1.0 / ((psd.segments * n) as f64).sqrt();
    let floor_m = floor_var.sqrt();
    let floor_ci95_m = if floor_m > 0.0 {
        1.96 * 0.5 * rel_sd * white_var / floor_m
    } else {
        f64::NAN
    };
    Ok(NoiseEstimate {
        white_rms_m: white_var.sqrt(),
        floor_m,
        floor_ci95_m,
        reading_rms_m: mean_square.sqrt(),
        bins: n,
        psd: Some(psd),
    })
}
