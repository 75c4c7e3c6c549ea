//! The excitation: a periodic multisine per axis, on interleaved frequency lines (so both axes
//! are measured at once), with Schroeder phases (a low crest factor), band-limited below
//! Nyquist, with its amplitude a safe fraction of the force and stroke limits, ramped in and
//! out.
//!
//! Timeline, in loop cycles: a quiet record with the amplifiers armed at zero force (the probe
//! noise floor), one period ramped in, one period to settle (the tool's transient), the
//! measured periods, one period ramped out.
//!
//! Lines: a broad band every 8 bins from 10 Hz to 0.45 of the loop rate, and every other bin
//! where the tool's resonance may lie (0.6 to 1.5 times its modelled frequency, wide enough for
//! a tool 30 % stiffer or softer, 20 % heavier or lighter than its model). The radial axis
//! takes the even lines, the tangential the odd ones.
//!
//! Amplitudes: flat in force in the broad band; near the resonance each line is held to the
//! displacement a broad-band line gives at the static compliance, at the largest compliance
//! the tool could have there (the model's resonance with half its damping, anywhere in the
//! band). The whole signal is then scaled so that its peak force is at most the asked
//! amplitude and [`DISPLACEMENT_CREST`] times its RMS displacement at those largest
//! compliances stays below [`PEAK_DISPLACEMENT_OF_STROKE`] of the half stroke (the lines'
//! phases are spread, so the displacement's peaks are a few RMS; the stroke guard and the
//! supervisor stop anything beyond).

use lathe_hal::AXES;
use std::f64::consts::PI;

/// Target line spacing, Hz (the tool's half-power bandwidth is about 3 Hz).
const LINE_SPACING_HZ: f64 = 0.6;
/// Lowest line, Hz.
const LOWEST_HZ: f64 = 10.0;
/// Highest line, as a fraction of the loop rate.
const HIGHEST_OF_RATE: f64 = 0.45;
/// Broad-band lines every this many bins (per axis every twice that, interleaved).
const BROAD_STEP: usize = 8;
/// The resonance band, as factors of the modelled natural frequency.
const RESONANCE_BAND: (f64, f64) = (0.6, 1.5);
/// The displacement bound of the whole signal, as a fraction of the half stroke.
pub const PEAK_DISPLACEMENT_OF_STROKE: f64 = 0.5;
/// Peak over RMS assumed for the displacement (a multisine with spread phases stays near 3).
pub const DISPLACEMENT_CREST: f64 = 4.0;
/// The damping the tool may have at least, as a fraction of its model's.
const LEAST_DAMPING: f64 = 0.5;

/// The tool an axis's excitation is designed for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    /// Moving mass of the model, kg.
    pub mass_kg: f64,
    /// Stiffness of the model (actuator alone: the spindle is stopped), N/m.
    pub stiffness_n_per_m: f64,
    /// Damping of the model, N s/m.
    pub damping_n_s_per_m: f64,
    /// The amplifier's force limit, N.
    pub force_limit_n: f64,
    /// Half stroke, m.
    pub stroke_limit_m: f64,
}

impl AxisLimits {
    /// The largest compliance the tool could have at `f_hz`, m/N: its model's, or at
    /// resonance with half its damping where the resonance may lie.
    fn worst_compliance(&self, f_hz: f64) -> f64 {
        let w = 2.0 * PI * f_hz;
        let f_n = (self.stiffness_n_per_m / self.mass_kg).sqrt() / (2.0 * PI);
        let b = LEAST_DAMPING * self.damping_n_s_per_m;
        let in_band = f_hz >= RESONANCE_BAND.0 * f_n && f_hz <= RESONANCE_BAND.1 * f_n;
        let model = {
            let re = self.stiffness_n_per_m - self.mass_kg * w * w;
            1.0 / (re * re + (b * w).powi(2)).sqrt()
        };
        if in_band {
            model.max(1.0 / (b * w))
        } else {
            model
        }
    }
}

/// The period at `rate_hz`: the power of two nearest to a line spacing of
/// `LINE_SPACING_HZ`.
pub fn period_for(rate_hz: f64) -> usize {
    let exact = (rate_hz / LINE_SPACING_HZ).max(16.0);
    1usize << (exact.log2().round() as u32)
}

/// The whole excitation of a commissioning run.
#[derive(Debug, Clone)]
pub struct ExcitationSignal {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Samples per period (a power of two).
    pub period: usize,
    /// Cycles of the quiet record before the excitation.
    pub quiet_cycles: usize,
    /// Periods measured (after the ramp-in and the settling period).
    pub measured_periods: usize,
    /// Per axis, the DFT bins excited (empty for an axis not commissioned).
    pub lines: [Vec<usize>; AXES],
    /// Per axis, the force amplitude of each line, N.
    pub amplitudes_n: [Vec<f64>; AXES],
    /// The forces, one per cycle, quiet record included.
    pub samples: Vec<[f64; AXES]>,
    /// Per axis, the peak force of the signal, N.
    pub peak_force_n: [f64; AXES],
    /// Per axis, the displacement bound (crest x RMS at the largest compliances), m.
    pub worst_displacement_m: [f64; AXES],
}

impl ExcitationSignal {
    /// The first cycle of the measured periods.
    pub fn measured_start(&self) -> usize {
        self.quiet_cycles + 2 * self.period
    }

    /// Cycles in all.
    pub fn cycles(&self) -> usize {
        self.samples.len()
    }

    /// The frequency of DFT bin `k`, Hz.
    pub fn frequency_hz(&self, k: usize) -> f64 {
        k as f64 * self.rate_hz / self.period as f64
    }
}

/// Why no safe excitation exists.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExcitationError {
    /// The amplitude asked for is above what the amplifier may give.
    #[error(
        "axis {axis}: --amplitude-n {asked} N is above its force limit {limit} N (actuator.force_limit_N)"
    )]
    AboveForceLimit {
        /// Axis name.
        axis: &'static str,
        /// The amplitude asked for, N.
        asked: f64,
        /// The limit, N.
        limit: f64,
    },
    /// The amplitude is not a usable number.
    #[error("--amplitude-n {0}: expected a force in N, finite and > 0")]
    Amplitude(f64),
}

/// What the displacement bound assumes of an axis's tool.
#[derive(Clone, Copy)]
pub enum Bound<'a> {
    /// The open tool: at each line its model's compliance, or the resonance with half its
    /// damping where the resonance may lie; [`DISPLACEMENT_CREST`] x RMS within
    /// [`PEAK_DISPLACEMENT_OF_STROKE`] of the half stroke.
    Open,
    /// The loop closed: at each line at most `compliance` (m/N at a frequency in Hz: a margin
    /// times the model's controlled compliance), the open bound's stroke rule, and the RMS
    /// within `rms_limit_m` (below the supervisor's vibration limit, which watches the law's
    /// loop).
    Closed {
        /// The largest compliance the controlled tool may have, m/N at a frequency.
        compliance: &'a dyn Fn(f64) -> f64,
        /// The displacement's RMS at most, m.
        rms_limit_m: f64,
    },
}

/// One axis to excite.
#[derive(Clone, Copy)]
pub struct AxisExcitation<'a> {
    /// "radial" or "tangential".
    pub name: &'static str,
    /// Its tool and limits.
    pub limits: AxisLimits,
    /// What the displacement bound assumes.
    pub bound: Bound<'a>,
}

impl AxisExcitation<'_> {
    fn worst_compliance(&self, f_hz: f64) -> f64 {
        match self.bound {
            Bound::Open => self.limits.worst_compliance(f_hz),
            Bound::Closed { compliance, .. } => compliance(f_hz),
        }
    }
}

/// One axis's multisine over one period: its lines, amplitudes and samples.
struct AxisSignal {
    lines: Vec<usize>,
    amplitudes_n: Vec<f64>,
    period_n: Vec<f64>,
    peak_force_n: f64,
    worst_displacement_m: f64,
}

/// The DFT bins of axis `i` (module documentation) for a period of `period` at `rate_hz`.
fn axis_lines(rate_hz: f64, period: usize, i: usize, limits: &AxisLimits) -> Vec<usize> {
    let df = rate_hz / period as f64;
    let k_lo = (LOWEST_HZ / df).ceil() as usize;
    let k_hi = (HIGHEST_OF_RATE * rate_hz / df).floor() as usize;
    let f_n = (limits.stiffness_n_per_m / limits.mass_kg).sqrt() / (2.0 * PI);
    let (band_lo, band_hi) = (RESONANCE_BAND.0 * f_n, RESONANCE_BAND.1 * f_n);
    (k_lo..=k_hi)
        .filter(|&k| {
            let f = k as f64 * df;
            if f >= band_lo && f <= band_hi {
                k % 2 == i
            } else {
                k % (2 * BROAD_STEP) == i * BROAD_STEP
            }
        })
        .collect()
}

/// Axis `i`'s signal at `rate_hz` over a period of `period`, with a peak force of at most
/// `amplitude_n` and the displacement bound of `axis`.
fn axis_signal(
    rate_hz: f64,
    period: usize,
    i: usize,
    axis: &AxisExcitation<'_>,
    amplitude_n: f64,
) -> AxisSignal {
    let df = rate_hz / period as f64;
    let ks = axis_lines(rate_hz, period, i, &axis.limits);
    let worst: Vec<f64> = ks
        .iter()
        .map(|&k| axis.worst_compliance(k as f64 * df))
        .collect();
    // Relative amplitudes: 1 in the broad band, held near the resonance to a broad-band
    // line's static displacement.
    let low_compliance = 1.0 / axis.limits.stiffness_n_per_m;
    let rel: Vec<f64> = worst
        .iter()
        .map(|w| (low_compliance / w).min(1.0))
        .collect();
    let phases: Vec<f64> = (0..ks.len())
        .map(|j| -PI * (j * (j + 1)) as f64 / ks.len() as f64)
        .collect();
    let period_signal: Vec<f64> = (0..period)
        .map(|n| {
            ks.iter()
                .zip(&rel)
                .zip(&phases)
                .map(|((&k, &a), &p)| a * (2.0 * PI * (k * n) as f64 / period as f64 + p).cos())
                .sum()
        })
        .collect();
    let peak_rel = period_signal.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let rms_rel = rel
        .iter()
        .zip(&worst)
        .map(|(a, w)| (a * w).powi(2) / 2.0)
        .sum::<f64>()
        .sqrt();
    // The scale that meets every bound.
    let mut scale = (amplitude_n / peak_rel).min(
        PEAK_DISPLACEMENT_OF_STROKE * axis.limits.stroke_limit_m / (DISPLACEMENT_CREST * rms_rel),
    );
    if let Bound::Closed { rms_limit_m, .. } = axis.bound {
        scale = scale.min(rms_limit_m / rms_rel);
    }
    AxisSignal {
        amplitudes_n: rel.iter().map(|a| a * scale).collect(),
        period_n: period_signal.iter().map(|v| v * scale).collect(),
        peak_force_n: scale * peak_rel,
        worst_displacement_m: scale * DISPLACEMENT_CREST * rms_rel,
        lines: ks,
    }
}

/// The envelope at cycle `t` after the quiet record: one period ramped in, the measured ones
/// (after one to settle) at full amplitude, one ramped out.
fn envelope(t: usize, period: usize, measured_periods: usize) -> f64 {
    let p = t / period;
    let within = (t % period) as f64 / period as f64;
    if p == 0 {
        0.5 - 0.5 * (PI * within).cos()
    } else if p == 2 + measured_periods {
        0.5 + 0.5 * (PI * within).cos()
    } else {
        1.0
    }
}

/// The excitation at `rate_hz` for the axes given (None: not commissioned), with a peak
/// force of at most `amplitude_n` (default a quarter of the force limit), `quiet_s` of quiet
/// record and `measured_periods` periods measured.
pub fn build(
    rate_hz: f64,
    axes: [Option<AxisExcitation<'_>>; AXES],
    amplitude_n: Option<f64>,
    quiet_s: f64,
    measured_periods: usize,
) -> Result<ExcitationSignal, ExcitationError> {
    let period = period_for(rate_hz);
    let measured_periods = measured_periods.max(1);
    let quiet_cycles = (quiet_s.max(0.0) * rate_hz).round() as usize;
    let total = quiet_cycles + (3 + measured_periods) * period;
    let mut excitation = ExcitationSignal {
        rate_hz,
        period,
        quiet_cycles,
        measured_periods,
        lines: Default::default(),
        amplitudes_n: Default::default(),
        samples: vec![[0.0; AXES]; total],
        peak_force_n: [0.0; AXES],
        worst_displacement_m: [0.0; AXES],
    };
    for (i, axis) in axes.iter().enumerate() {
        let Some(axis) = axis else { continue };
        let limit = axis.limits.force_limit_n;
        let amplitude = amplitude_n.unwrap_or(0.25 * limit);
        if !(amplitude.is_finite() && amplitude > 0.0) {
            return Err(ExcitationError::Amplitude(amplitude));
        }
        if amplitude > limit {
            return Err(ExcitationError::AboveForceLimit {
                axis: axis.name,
                asked: amplitude,
                limit,
            });
        }
        let signal = axis_signal(rate_hz, period, i, axis, amplitude);
        for (n, s) in excitation.samples.iter_mut().enumerate().skip(quiet_cycles) {
            let t = n - quiet_cycles;
            s[i] = envelope(t, period, measured_periods) * signal.period_n[t % period];
        }
        excitation.peak_force_n[i] = signal.peak_force_n;
        excitation.worst_displacement_m[i] = signal.worst_displacement_m;
        excitation.amplitudes_n[i] = signal.amplitudes_n;
        excitation.lines[i] = signal.lines;
    }
    Ok(excitation)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tool() -> AxisLimits {
        AxisLimits {
            mass_kg: 0.53,
            stiffness_n_per_m: 14.6e6,
            damping_n_s_per_m: 10.0,
            force_limit_n: 365.0,
            stroke_limit_m: 25e-6,
        }
    }

    #[test]
    fn the_excitation_keeps_its_bounds_and_interleaves_the_axes() {
        let axis = |name| {
            Some(AxisExcitation {
                name,
                limits: tool(),
                bound: Bound::Open,
            })
        };
        let p = build(1e4, [axis("radial"), axis("tangential")], None, 2.0, 8)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.period, 16384);
        assert!(
            p.lines[0]
                .iter()
                .all(|k| p.lines[1].binary_search(k).is_err()),
            "disjoint lines"
        );
        for i in 0..2 {
            let peak = p.samples.iter().map(|s| s[i].abs()).fold(0.0, f64::max);
            assert!(peak <= 0.25 * 365.0 + 1e-9 && (peak - p.peak_force_n[i]).abs() < 1e-9);
            assert!(
                p.worst_displacement_m[i] <= PEAK_DISPLACEMENT_OF_STROKE * 25e-6 * (1.0 + 1e-12)
            );
            assert!(
                p.samples[..p.quiet_cycles].iter().all(|s| s[i] == 0.0),
                "quiet first"
            );
            assert_eq!(
                p.samples.last().map(|s| s[i].abs() < 1e-6 * peak),
                Some(true),
                "ramped out"
            );
        }
        assert!(
            p.cycles() as f64 / 1e4 < 30.0,
            "{} s",
            p.cycles() as f64 / 1e4
        );
        assert!(matches!(
            build(1e4, [axis("radial"), None], Some(400.0), 2.0, 8),
            Err(ExcitationError::AboveForceLimit { .. })
        ));
    }

    #[test]
    fn with_the_loop_closed_the_rms_stays_below_its_limit() {
        // A flat controlled compliance of 2e-8 m/N: the RMS bound binds before the force.
        let flat = |_: f64| 2e-8;
        let closed = AxisExcitation {
            name: "radial",
            limits: tool(),
            bound: Bound::Closed {
                compliance: &flat,
                rms_limit_m: 0.5e-6,
            },
        };
        let p = build(1e4, [Some(closed), None], None, 0.0, 2).unwrap_or_else(|e| panic!("{e}"));
        let rms = (p.amplitudes_n[0]
            .iter()
            .map(|a| (a * 2e-8).powi(2) / 2.0)
            .sum::<f64>())
        .sqrt();
        assert!((rms / 0.5e-6 - 1.0).abs() < 1e-9, "{rms}");
        assert!(p.peak_force_n[0] < 0.25 * 365.0);
    }
}
