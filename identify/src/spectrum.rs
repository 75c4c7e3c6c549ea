//! Power spectral densities by Welch's method: Hann-windowed segments with 50 % overlap, each
//! segment's mean removed, periodograms averaged, one-sided density in unit^2/Hz (so that the
//! density integrated over 0..fs/2 is the signal's variance).

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;
use std::f64::consts::PI;

/// Fewest segments averaged (a density from fewer is too noisy to find peaks in).
pub const MIN_SEGMENTS: usize = 4;

/// A one-sided power spectral density.
#[derive(Debug, Clone, PartialEq)]
pub struct Psd {
    /// Bin frequencies, Hz (0 to fs/2).
    pub frequency_hz: Vec<f64>,
    /// Density per bin, unit^2/Hz.
    pub density: Vec<f64>,
    /// Bin spacing, Hz.
    pub resolution_hz: f64,
    /// Segment length, samples.
    pub segment_len: usize,
    /// Segments averaged.
    pub segments: usize,
}

/// Why a density could not be estimated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpectrumError {
    /// The record is too short for the resolution.
    #[error(
        "{samples} samples are too few: {MIN_SEGMENTS} half-overlapping segments of {segment_len} need {needed}"
    )]
    TooShort {
        /// Samples given.
        samples: usize,
        /// Segment length asked for.
        segment_len: usize,
        /// Samples needed.
        needed: usize,
    },
    /// A sample is not finite.
    #[error("sample {index} is not a finite number")]
    NotFinite {
        /// Its index.
        index: usize,
    },
    /// The sample rate is not usable.
    #[error("sample rate {0} Hz: expected a finite rate > 0")]
    Rate(f64),
}

/// The longest power-of-two segment that still gives [`MIN_SEGMENTS`] half-overlapping
/// segments of `samples`, but no longer than needed for `target_resolution_hz` at `fs_hz`.
pub fn segment_len_for(samples: usize, fs_hz: f64, target_resolution_hz: f64) -> usize {
    // MIN_SEGMENTS segments with 50 % overlap span (MIN_SEGMENTS + 1) / 2 segment lengths.
    let longest = 2 * samples / (MIN_SEGMENTS + 1);
    let wanted = (fs_hz / target_resolution_hz).ceil().max(16.0) as usize;
    let cap = wanted.next_power_of_two();
    let mut len = 16;
    while len * 2 <= longest && len * 2 <= cap {
        len *= 2;
    }
    len
}

/// Welch's estimate of `x` sampled at `fs_hz` with segments of `segment_len` samples.
pub fn welch(x: &[f64], fs_hz: f64, segment_len: usize) -> Result<Psd, SpectrumError> {
    if !(fs_hz.is_finite() && fs_hz > 0.0) {
        return Err(SpectrumError::Rate(fs_hz));
    }
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(SpectrumError::NotFinite { index });
    }
    let n = segment_len.max(16);
    let step = n / 2;
    let needed = n + (MIN_SEGMENTS - 1) * step;
    if x.len() < needed {
        return Err(SpectrumError::TooShort {
            samples: x.len(),
            segment_len: n,
            needed,
        });
    }
    let window: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
        .collect();
    let window_power: f64 = window.iter().map(|w| w * w).sum();
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let bins = n / 2 + 1;
    let mut sum = vec![0.0; bins];
    let mut buf = vec![Complex::new(0.0, 0.0); n];
    let mut segments = 0;
    let mut start = 0;
    while start + n <= x.len() {
        let seg = &x[start..start + n];
        let mean = seg.iter().sum::<f64>() / n as f64;
        for ((b, &v), &w) in buf.iter_mut().zip(seg).zip(&window) {
            *b = Complex::new((v - mean) * w, 0.0);
        }
        fft.process(&mut buf);
        for (s, b) in sum.iter_mut().zip(&buf) {
            *s += b.norm_sqr();
        }
        segments += 1;
        start += step;
    }
    let scale = 1.0 / (fs_hz * window_power * segments as f64);
    let density = sum
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let one_sided = if k == 0 || (n.is_multiple_of(2) && k == bins - 1) {
                1.0
            } else {
                2.0
            };
            s * scale * one_sided
        })
        .collect();
    let resolution_hz = fs_hz / n as f64;
    Ok(Psd {
        frequency_hz: (0..bins).map(|k| k as f64 * resolution_hz).collect(),
        density,
        resolution_hz,
        segment_len: n,
        segments,
    })
}

/// The spectral window of Welch's Hann segments as seen by one bin: the weight with which
/// a density at `offset_bins` from a bin's centre enters that bin's estimate (normalized to
/// a unit sum over the offsets it is sampled at by [`hann_kernel`]).
fn hann_window_power(offset_bins: f64) -> f64 {
    let sinc = |b: f64| {
        if b.abs() < 1e-12 {
            1.0
        } else {
            (PI * b).sin() / (PI * b)
        }
    };
    let w =
        0.5 * sinc(offset_bins) + 0.25 * sinc(offset_bins - 1.0) + 0.25 * sinc(offset_bins + 1.0);
    w * w
}

/// The Hann spectral kernel sampled at `per_bin` points per bin over +/- `half_width_bins`:
/// (offset in bins, weight), weights summing to 1. The expected Welch estimate at a bin is
/// the true density convolved with it.
pub fn hann_kernel(half_width_bins: usize, per_bin: usize) -> Vec<(f64, f64)> {
    let steps = half_width_bins * per_bin;
    let points: Vec<(f64, f64)> = (0..=2 * steps)
        .map(|i| {
            let b = (i as f64 - steps as f64) / per_bin as f64;
            (b, hann_window_power(b))
        })
        .collect();
    let total: f64 = points.iter().map(|p| p.1).sum();
    points.into_iter().map(|(b, w)| (b, w / total)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_noise_density_integrates_to_its_variance_and_a_sine_lands_in_its_bin() {
        // A deterministic pseudo-random sequence (LCG), uniform in [-1, 1): variance 1/3.
        let mut state = 12345_u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let fs = 1000.0;
        let x: Vec<f64> = (0..200_000).map(|_| next()).collect();
        let p = welch(&x, fs, 1024).unwrap();
        let var: f64 = p.density.iter().sum::<f64>() * p.resolution_hz;
        assert!((var / (1.0 / 3.0) - 1.0).abs() < 0.02, "variance {var}");
        let sine: Vec<f64> = (0..200_000)
            .map(|k| 2.0 * (2.0 * PI * 125.0 * k as f64 / fs).sin())
            .collect();
        let p = welch(&sine, fs, 1024).unwrap();
        let peak = p
            .density
            .iter()
            .enumerate()
            .fold((0, 0.0), |b, (i, &d)| if d > b.1 { (i, d) } else { b });
        assert!((p.frequency_hz[peak.0] - 125.0).abs() <= p.resolution_hz);
        let power: f64 = p.density.iter().sum::<f64>() * p.resolution_hz;
        assert!(
            (power / 2.0 - 1.0).abs() < 0.01,
            "a sine of amplitude 2 has variance 2: {power}"
        );
        assert!(welch(&x[..100], fs, 1024).is_err());
        assert_eq!(segment_len_for(100_000, 1e4, 0.25), 32768);
        assert_eq!(segment_len_for(100_000, 1e4, 5.0), 2048);
    }
}
