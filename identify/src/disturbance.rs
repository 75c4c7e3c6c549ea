//! The disturbance model from a recorded passive probe signal: the narrow-band forces that
//! dominate the tool's motion, found as peaks of the displacement's power spectral density and
//! fitted, each, as a resonator force seen through the tool's compliance.
//!
//! 1. Welch PSD of the displacement about its mean ([`crate::spectrum`]).
//! 2. A baseline: the median density in bands a twelfth of a decade wide, interpolated.
//! 3. Candidates: local maxima standing at least `min_prominence_db` above the baseline,
//!    below 0.45 fs and below 0.9 times the tool's own resonance (which the broadband forces
//!    excite and which the tool model already carries; above it lie the tool's own modes and
//!    the cut's dynamics, not machine modes the controller could cancel).
//! 4. Per candidate, the density near the peak is fitted by
//!    S_x(f) = sigma^2 |G(f)|^2 S_1(f; f0, zeta) (*) W + B:
//!    S_1 the unit-variance one-sided density of s'' + 2 zeta w0 s' + w0^2 s = w0^2 e,
//!    G the tool's compliance 1 / (k - m w^2 + j b w) (k with the cutting stiffness), W the
//!    Hann window's spectral kernel (the estimate is the true density smeared by it), B the
//!    local floor. f0 and zeta by a grid search refined twice; sigma^2 and B by weighted
//!    linear least squares (relative errors) for each (f0, zeta).
//! 5. The strongest modes (by force variance) are kept.

use crate::spectrum::{Psd, SpectrumError, hann_kernel, segment_len_for, welch};
use std::f64::consts::PI;

/// Bands per decade of the baseline, and the quantile taken in each (a low quantile, so that
/// a peak filling part of its band does not lift the baseline).
const BASELINE_BANDS_PER_DECADE: f64 = 4.0;
const BASELINE_QUANTILE: f64 = 0.25;
/// Half width of the running mean that smooths the density for finding peaks, bins.
const SMOOTH_HALF_WIDTH: usize = 2;
/// Half width of the band a peak is fitted over, and within which weaker candidates are
/// taken as the same resonance, as a fraction of its frequency.
const PEAK_BAND: f64 = 0.15;
/// Half width of the tool-mode exclusion, as a fraction of its frequency.
const TOOL_EXCLUSION: f64 = 0.2;
/// Points per bin of the window kernel, and its half width in bins.
const KERNEL_PER_BIN: usize = 8;
const KERNEL_HALF_WIDTH: usize = 6;

/// The tool the record was taken on (its compliance turns displacement into force).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolCompliance {
    /// Moving mass, kg.
    pub mass_kg: f64,
    /// Stiffness including the cutting stiffness, N/m.
    pub stiffness_n_per_m: f64,
    /// Damping, N s/m.
    pub damping_n_s_per_m: f64,
}

impl ToolCompliance {
    /// |G(f)|^2, (m/N)^2.
    pub fn magnitude_squared(&self, f_hz: f64) -> f64 {
        let w = 2.0 * PI * f_hz;
        let re = self.stiffness_n_per_m - self.mass_kg * w * w;
        let im = self.damping_n_s_per_m * w;
        1.0 / (re * re + im * im)
    }

    /// Natural frequency, Hz.
    pub fn natural_frequency_hz(&self) -> f64 {
        (self.stiffness_n_per_m / self.mass_kg).sqrt() / (2.0 * PI)
    }
}

/// How to search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Most modes kept.
    pub max_modes: usize,
    /// Least height of a peak above the baseline, dB.
    pub min_prominence_db: f64,
    /// The resolution to aim for, Hz (the record's length may not allow it).
    pub target_resolution_hz: f64,
    /// Peaks are looked for below this multiple of the tool's natural frequency: the machine's
    /// modes that the controller can cancel lie below the tool's; above it the spectrum shows
    /// the tool's own modes and the cut's dynamics, which are not a disturbance to model.
    pub max_frequency_per_tool_mode: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            max_modes: 4,
            min_prominence_db: 10.0,
            target_resolution_hz: 0.25,
            max_frequency_per_tool_mode: 0.9,
        }
    }
}

/// One narrow-band force found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[allow(non_snake_case)]
pub struct FittedMode {
    /// Frequency, Hz.
    pub frequency_hz: f64,
    /// Damping ratio (of the force's shaping filter).
    pub damping_ratio: f64,
    /// RMS of the force, N.
    pub force_rms_N: f64,
    /// The displacement RMS it causes, m.
    pub displacement_rms_m: f64,
    /// Height of the peak above the baseline, dB.
    pub prominence_db: f64,
    /// RMS relative misfit of the density near the peak.
    pub relative_misfit: f64,
}

/// The result: the modes and the density they were found in.
#[derive(Debug, Clone)]
pub struct DisturbanceFit {
    /// Modes, strongest force first.
    pub modes: Vec<FittedMode>,
    /// The displacement's density, m^2/Hz.
    pub psd: Psd,
    /// The baseline the peaks were measured against, m^2/Hz.
    pub baseline: Vec<f64>,
    /// The tool mode that was left out, Hz.
    pub tool_mode_hz: f64,
}

/// Finds and fits the narrow-band forces in `displacement_m` sampled at `fs_hz`.
pub fn fit_disturbance(
    displacement_m: &[f64],
    fs_hz: f64,
    tool: &ToolCompliance,
    options: &FitOptions,
) -> Result<DisturbanceFit, SpectrumError> {
    let segment = segment_len_for(displacement_m.len(), fs_hz, options.target_resolution_hz);
    let psd = welch(displacement_m, fs_hz, segment)?;
    let baseline = baseline(&psd);
    let tool_mode_hz = tool.natural_frequency_hz();
    let kernel = hann_kernel(KERNEL_HALF_WIDTH, KERNEL_PER_BIN);
    let smooth = smoothed(&psd.density);
    // Strongest candidate first; each later one must still stand out once the modes already
    // fitted are added to the baseline (a bump on a strong mode's skirt is not a mode).
    let mut kept: Vec<FittedMode> = Vec::new();
    for (k, _) in candidates(&psd, &smooth, &baseline, tool_mode_hz, options) {
        let f = psd.frequency_hz[k];
        let explained: f64 = kept
            .iter()
            .map(|m| {
                m.force_rms_N.powi(2)
                    * tool.magnitude_squared(f)
                    * unit_resonator_density(f, m.frequency_hz, m.damping_ratio)
            })
            .sum();
        let prominence_db = 10.0 * (smooth[k] / (baseline[k] + explained)).log10();
        if prominence_db < options.min_prominence_db {
            continue;
        }
        if let Some(m) = fit_peak(&psd, &smooth, k, prominence_db, tool, &kernel) {
            kept.push(m);
        }
    }
    kept.sort_by(|a, b| b.force_rms_N.total_cmp(&a.force_rms_N));
    kept.truncate(options.max_modes);
    Ok(DisturbanceFit {
        modes: kept,
        psd,
        baseline,
        tool_mode_hz,
    })
}

/// A low quantile of the density in log-spaced bands, interpolated (in log) to every bin.
fn baseline(psd: &Psd) -> Vec<f64> {
    let df = psd.resolution_hz;
    let f_max = psd.frequency_hz.last().copied().unwrap_or(df);
    let mut centres = Vec::new();
    let mut medians = Vec::new();
    let ratio = 10f64.powf(1.0 / BASELINE_BANDS_PER_DECADE);
    let mut lo = df;
    while lo < f_max {
        let hi = lo * ratio;
        let mut band: Vec<f64> = psd
            .frequency_hz
            .iter()
            .zip(&psd.density)
            .filter(|(f, d)| **f >= lo && **f < hi && **d > 0.0)
            .map(|(_, d)| d.ln())
            .collect();
        if band.len() >= 3 {
            band.sort_by(f64::total_cmp);
            centres.push((lo * hi).sqrt().ln());
            medians.push(band[((band.len() - 1) as f64 * BASELINE_QUANTILE) as usize]);
        }
        lo = hi;
    }
    psd.frequency_hz
        .iter()
        .map(|&f| {
            if f <= 0.0 || centres.is_empty() {
                return psd.density.first().copied().unwrap_or(0.0);
            }
            let x = f.ln();
            let i = centres.partition_point(|&c| c < x);
            let v = match i {
                0 => medians[0],
                i if i >= centres.len() => medians[centres.len() - 1],
                i => {
                    let t = (x - centres[i - 1]) / (centres[i] - centres[i - 1]);
                    medians[i - 1] + t * (medians[i] - medians[i - 1])
                }
            };
            v.exp()
        })
        .collect()
}

/// The density averaged over +/- [`SMOOTH_HALF_WIDTH`] bins.
fn smoothed(d: &[f64]) -> Vec<f64> {
    (0..d.len())
        .map(|k| {
            let lo = k.saturating_sub(SMOOTH_HALF_WIDTH);
            let hi = (k + SMOOTH_HALF_WIDTH + 1).min(d.len());
            d[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
        })
        .collect()
}

/// Peaks of the smoothed density standing out of the baseline, with their prominence in dB,
/// highest first; a weaker maximum within [`PEAK_BAND`] of a higher one is the same
/// resonance's noise and is dropped.
fn candidates(
    psd: &Psd,
    smooth: &[f64],
    baseline: &[f64],
    tool_mode_hz: f64,
    options: &FitOptions,
) -> Vec<(usize, f64)> {
    let f_max = (0.45 * 2.0 * psd.frequency_hz.last().copied().unwrap_or(0.0))
        .min(options.max_frequency_per_tool_mode * tool_mode_hz);
    let reach = SMOOTH_HALF_WIDTH + 1;
    let mut peaks: Vec<(usize, f64)> = (reach..smooth.len().saturating_sub(reach))
        .filter(|&k| {
            let f = psd.frequency_hz[k];
            f < f_max
                && (f - tool_mode_hz).abs() > TOOL_EXCLUSION * tool_mode_hz
                && (k - reach..=k + reach).all(|j| j == k || smooth[j] < smooth[k])
        })
        .filter_map(|k| {
            let db = 10.0 * (smooth[k] / baseline[k]).log10();
            (db >= options.min_prominence_db).then_some((k, db))
        })
        .collect();
    peaks.sort_by(|a, b| smooth[b.0].total_cmp(&smooth[a.0]));
    let mut kept: Vec<(usize, f64)> = Vec::new();
    for (k, db) in peaks {
        let f = psd.frequency_hz[k];
        let near = kept
            .iter()
            .any(|&(j, _)| (psd.frequency_hz[j] - f).abs() < PEAK_BAND * psd.frequency_hz[j]);
        if !near {
            kept.push((k, db));
        }
    }
    kept
}

/// The unit-variance one-sided density of the resonator at `f_hz`: |H|^2 4 zeta / (pi f0).
fn unit_resonator_density(f_hz: f64, f0_hz: f64, zeta: f64) -> f64 {
    let r = f_hz / f0_hz;
    let re = 1.0 - r * r;
    let im = 2.0 * zeta * r;
    4.0 * zeta / (PI * f0_hz) / (re * re + im * im)
}

/// The shape of the peak's expected estimate at each bin in `bins` (before sigma^2).
fn shape(
    psd: &Psd,
    bins: &std::ops::Range<usize>,
    f0: f64,
    zeta: f64,
    tool: &ToolCompliance,
    kernel: &[(f64, f64)],
) -> Vec<f64> {
    bins.clone()
        .map(|k| {
            let fk = psd.frequency_hz[k];
            kernel
                .iter()
                .map(|&(b, w)| {
                    let f = (fk + b * psd.resolution_hz).max(1e-9);
                    w * tool.magnitude_squared(f) * unit_resonator_density(f, f0, zeta)
                })
                .sum()
        })
        .collect()
}

/// Weighted least squares of y ~ a s + c (weights 1/scale^2, scale the smoothed density: a
/// relative error that one noisy low bin cannot dominate): (a, c, RMS relative misfit).
fn amplitude_and_floor(y: &[f64], scale: &[f64], s: &[f64]) -> (f64, f64, f64) {
    let (mut sss, mut ss1, mut s11, mut sys, mut sy1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for ((&yi, &si), &sc) in y.iter().zip(s).zip(scale) {
        let w = 1.0 / (sc * sc).max(f64::MIN_POSITIVE);
        sss += w * si * si;
        ss1 += w * si;
        s11 += w;
        sys += w * yi * si;
        sy1 += w * yi;
    }
    let det = sss * s11 - ss1 * ss1;
    let (mut a, mut c) = if det.abs() > 0.0 {
        ((sys * s11 - sy1 * ss1) / det, (sss * sy1 - ss1 * sys) / det)
    } else {
        (0.0, 0.0)
    };
    if c < 0.0 {
        // A floor cannot be negative: refit the amplitude alone.
        c = 0.0;
        a = if sss > 0.0 { sys / sss } else { 0.0 };
    }
    let misfit = (y
        .iter()
        .zip(s)
        .zip(scale)
        .map(|((&yi, &si), &sc)| ((a * si + c - yi) / sc).powi(2))
        .sum::<f64>()
        / y.len().max(1) as f64)
        .sqrt();
    (a.max(0.0), c, misfit)
}

/// Fits the peak at bin `k`; `None` when no positive amplitude fits.
fn fit_peak(
    psd: &Psd,
    smooth: &[f64],
    k: usize,
    prominence_db: f64,
    tool: &ToolCompliance,
    kernel: &[(f64, f64)],
) -> Option<FittedMode> {
    let df = psd.resolution_hz;
    let fp = psd.frequency_hz[k];
    // One band for every trial, so that their misfits compare.
    let half = ((PEAK_BAND * fp / df).ceil() as usize).clamp(8, 2000);
    let bins = k.saturating_sub(half)..(k + half + 1).min(psd.density.len());
    let y = &psd.density[bins.clone()];
    let scale = &smooth[bins.clone()];
    let mut best = (f64::INFINITY, fp, 0.01, 0.0);
    let (mut f_lo, mut f_hi) = (fp - 2.0 * df, fp + 2.0 * df);
    let (mut z_lo, mut z_hi) = (1e-3_f64.ln(), 0.3_f64.ln());
    for _ in 0..3 {
        for i in 0..=16 {
            let f0 = f_lo + (f_hi - f_lo) * i as f64 / 16.0;
            for j in 0..=16 {
                let zeta = (z_lo + (z_hi - z_lo) * j as f64 / 16.0).exp();
                let s = shape(psd, &bins, f0, zeta, tool, kernel);
                let (a, _, misfit) = amplitude_and_floor(y, scale, &s);
                if a > 0.0 && misfit < best.0 {
                    best = (misfit, f0, zeta, a);
                }
            }
        }
        let (f_step, z_step) = ((f_hi - f_lo) / 16.0, (z_hi - z_lo) / 16.0);
        f_lo = best.1 - 2.0 * f_step;
        f_hi = best.1 + 2.0 * f_step;
        let lz = best.2.ln();
        z_lo = lz - 2.0 * z_step;
        z_hi = lz + 2.0 * z_step;
    }
    let (misfit, f0, zeta, variance) = best;
    (variance > 0.0 && misfit.is_finite()).then(|| FittedMode {
        frequency_hz: f0,
        damping_ratio: zeta,
        force_rms_N: variance.sqrt(),
        displacement_rms_m: (variance * tool.magnitude_squared(f0)).sqrt(),
        prominence_db,
        relative_misfit: misfit,
    })
}
