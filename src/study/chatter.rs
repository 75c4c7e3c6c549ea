//! Whether a run chattered, from the simulated lathe's own trace of the cutting edge (the truth,
//! not the probe): the criterion `simulate --json` reports as `chatter_open` and
//! `chatter_closed`.
//!
//! Regenerative chatter is a self-excited vibration: it grows from the forced level until the
//! cut's nonlinearities bound it (the edge leaves the cut, the holder hits the actuator's end
//! stops). A run chattered when, after the start-up transient,
//!
//! - the edge's vibration grew: the RMS about its own mean per spindle revolution, over the
//!   last fifth of the run, is more than twice that over the second fifth; or
//! - the edge left the cut (chip thickness <= 0, or the cutting force down to zero) in more
//!   than 0.1 % of the truth steps; or
//! - the holder sat on an end stop in more than 0.1 % of the ticks.
//!
//! Its frequency is the highest peak of the edge's spectrum over the last half of the run away
//! from the spindle's harmonics (forced vibration and runout sit on them; chatter does not),
//! and its growth per revolution the exponential fitted to the per-revolution RMS.

use crate::chatter::{LobeOptions, LobeSource, axis_curves};
use crate::spectrum::{segment_len_for, welch};
use serde::Serialize;

/// The part of the truth steps out of the cut, or of the ticks on an end stop, above which a
/// run chattered.
const NONLINEAR_FRACTION: f64 = 1e-3;
/// The growth of the per-revolution RMS from the second to the last fifth above which a run
/// chattered; on a ramp, a revolution's RMS over the first fifth's above which it chatters.
pub const GROWTH_RATIO: f64 = 2.0;

/// The verdict on one run of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Chatter {
    /// Whether the run chattered (module documentation).
    pub detected: bool,
    /// The chatter frequency: the edge spectrum's highest peak away from the spindle
    /// harmonics over the last half of the run, Hz.
    pub frequency_hz: Option<f64>,
    /// The fitted growth of the per-revolution RMS, per revolution (1: steady).
    pub growth_per_rev: f64,
    /// RMS over the last fifth / over the second fifth.
    pub growth_ratio: f64,
    /// The part of the truth steps with the edge out of the cut.
    pub out_of_cut_fraction: f64,
    /// The part of the ticks with the holder on an end stop.
    pub end_stop_fraction: f64,
    /// On a depth ramp: when the edge started to chatter ([`onset`]), s from the run's start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onset_s: Option<f64>,
    /// On a depth ramp: the depth cut then, mm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onset_depth_mm: Option<f64>,
}

/// What the detector reads of one run of one axis, from the tick after the transient on.
#[derive(Debug, Clone, Copy)]
pub struct EdgeTrace<'a> {
    /// The edge's true displacement per tick, m.
    pub edge_m: &'a [f64],
    /// Per tick, the part of its truth steps out of the cut.
    pub out_of_cut: &'a [f64],
    /// Per tick, whether the holder hit an end stop.
    pub end_stop: &'a [bool],
}

/// The verdict on `trace` at the tick `tick_s`, the spindle turning once per `period_s`.
pub fn detect(trace: &EdgeTrace<'_>, tick_s: f64, period_s: f64) -> Chatter {
    let n = trace.edge_m.len();
    let per_rev = ((period_s / tick_s).round() as usize).max(1);
    let rms: Vec<f64> = trace
        .edge_m
        .chunks_exact(per_rev)
        .map(dynamic_rms)
        .collect();
    let fifth = |k: usize| {
        let (a, b) = (k * rms.len() / 5, (k + 1) * rms.len() / 5);
        let part = &rms[a..b.max(a + 1).min(rms.len())];
        (part.iter().map(|r| r * r).sum::<f64>() / part.len().max(1) as f64).sqrt()
    };
    let growth_ratio = if rms.len() >= 5 {
        fifth(4) / fifth(1)
    } else {
        1.0
    };
    let out_of_cut_fraction = trace.out_of_cut.iter().sum::<f64>() / n.max(1) as f64;
    let end_stop_fraction = trace.end_stop.iter().filter(|h| **h).count() as f64 / n.max(1) as f64;
    let detected = growth_ratio > GROWTH_RATIO
        || out_of_cut_fraction > NONLINEAR_FRACTION
        || end_stop_fraction > NONLINEAR_FRACTION;
    Chatter {
        detected,
        frequency_hz: detected
            .then(|| peak_off_harmonics(&trace.edge_m[n / 2..], tick_s, period_s))
            .flatten(),
        growth_per_rev: growth_per_rev(&rms),
        growth_ratio,
        out_of_cut_fraction,
        end_stop_fraction,
        onset_s: None,
        onset_depth_mm: None,
    }
}

/// Where a run on a growing depth starts to chatter, the criterion above adapted to a ramp:
/// the first revolution from which on every revolution chatters, one chattering when its RMS
/// about its mean is more than twice that of the ramp's first fifth (shallow, stable), or the
/// edge leaves the cut or the holder hits an end stop in it. The tick of that revolution's
/// start, or `None` when the run does not end chattering.
pub fn onset(trace: &EdgeTrace<'_>, tick_s: f64, period_s: f64) -> Option<usize> {
    onset_at_ratio(trace, tick_s, period_s, GROWTH_RATIO)
}

/// [`onset`] with `ratio` in place of [`GROWTH_RATIO`]: how far the onset moves with the
/// criterion's threshold.
pub fn onset_at_ratio(
    trace: &EdgeTrace<'_>,
    tick_s: f64,
    period_s: f64,
    ratio: f64,
) -> Option<usize> {
    let per_rev = ((period_s / tick_s).round() as usize).max(1);
    let revs = trace.edge_m.len() / per_rev;
    if revs < 5 {
        return None;
    }
    let rms: Vec<f64> = trace
        .edge_m
        .chunks_exact(per_rev)
        .map(dynamic_rms)
        .collect();
    let first = &rms[..revs / 5];
    let reference = (first.iter().map(|r| r * r).sum::<f64>() / first.len() as f64).sqrt();
    let chatters = |j: usize| {
        let ticks = j * per_rev..(j + 1) * per_rev;
        rms[j] > ratio * reference
            || trace.out_of_cut[ticks.clone()].iter().any(|f| *f > 0.0)
            || trace.end_stop[ticks].iter().any(|h| *h)
    };
    let last_quiet = (0..revs).rev().find(|j| !chatters(*j));
    match last_quiet {
        None => Some(0),
        Some(j) if j + 1 < revs => Some((j + 1) * per_rev),
        Some(_) => None,
    }
}

/// RMS about the mean.
fn dynamic_rms(x: &[f64]) -> f64 {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

/// exp of the least-squares slope of ln(rms) over the revolutions.
fn growth_per_rev(rms: &[f64]) -> f64 {
    let points: Vec<(f64, f64)> = rms
        .iter()
        .enumerate()
        .filter(|(_, r)| **r > 0.0)
        .map(|(j, r)| (j as f64, r.ln()))
        .collect();
    let m = points.len() as f64;
    if m < 2.0 {
        return 1.0;
    }
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / m, sy / m);
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx).powi(2))
    });
    (sxy / sxx).exp()
}

/// The highest peak of the spectrum of `x` off the spindle's harmonics (more than 2 bins from
/// each, where they are at least 8 bins apart: closer, a harmonic cannot be told from a
/// neighbour), refined between its bins by the parabola through the log densities of the peak
/// and its neighbours.
fn peak_off_harmonics(x: &[f64], tick_s: f64, period_s: f64) -> Option<f64> {
    let fs = 1.0 / tick_s;
    let psd = welch(x, fs, segment_len_for(x.len(), fs, 1.0)).ok()?;
    let spindle_hz = 1.0 / period_s;
    let clear = if spindle_hz >= 8.0 * psd.resolution_hz {
        2.0 * psd.resolution_hz
    } else {
        0.0
    };
    let (k, _) = psd
        .frequency_hz
        .iter()
        .zip(&psd.density)
        .enumerate()
        .filter(|(_, (f, _))| {
            let off = (*f - (*f / spindle_hz).round() * spindle_hz).abs();
            **f > 0.0 && (clear == 0.0 || off > clear)
        })
        .max_by(|a, b| a.1.1.total_cmp(b.1.1))?;
    let f = psd.frequency_hz[k];
    let (Some(lo), Some(hi)) = (
        k.checked_sub(1).map(|j| psd.density[j]),
        psd.density.get(k + 1),
    ) else {
        return Some(f);
    };
    let (a, b, c) = (lo.ln(), psd.density[k].ln(), hi.ln());
    let denom = a - 2.0 * b + c;
    let shift = if denom < 0.0 {
        0.5 * (a - c) / denom
    } else {
        0.0
    };
    Some(f + shift.clamp(-0.5, 0.5) * psd.resolution_hz)
}

/// One run of the time-domain check: the simulated lathe cutting a multiple of the lobes'
/// limit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeDomainRun {
    /// "radial" or "tangential".
    pub axis: &'static str,
    /// "passive" or "controlled".
    pub state: &'static str,
    /// Spindle speed, rev/min.
    pub spindle_speed_rpm: f64,
    /// The lobes' limit there (the truth's), mm.
    pub depth_limit_mm: f64,
    /// The depth cut: `factor` times the limit, mm.
    pub depth_of_cut_mm: f64,
    /// The multiple of the limit cut.
    pub factor: f64,
    /// Simulated time, s.
    pub duration_s: f64,
    /// What the simulated lathe did (`study::chatter`'s criterion).
    pub chatter: Chatter,
}

/// Cut at `factors` times the truth's lobes' limit at each of `speeds_rpm`, passive (20 s: the
/// passive tool's forced vibration builds up over seconds near its limit) and controlled (5 s),
/// on the simulated lathe of `loaded`, both axes: where the simulated lathe starts to chatter
/// against where the lobes say. The supervisor's vibration check looks away: near its limit the
/// cut amplifies the forced vibration many times over, and the check would stop the loop and
/// leave a passive tool to chatter.
pub fn time_domain_check(
    loaded: &crate::config::LoadedConfig,
    design: &crate::config_design::Design,
    speeds_rpm: &[f64],
    factors: &[f64],
) -> Result<Vec<TimeDomainRun>, Box<dyn std::error::Error>> {
    let mut loaded = loaded.clone();
    loaded.config.supervisor.vibration_limit_m = 0.0;
    let config = loaded.config.clone();
    let opts = LobeOptions {
        source: LobeSource::Truth,
        ..LobeOptions::DEFAULT
    };
    let mut out = Vec::new();
    for (i, ((name, axis), d)) in config.axes.iter().into_iter().zip(&design.axes).enumerate() {
        let curves = axis_curves(&config, design, axis, d, &opts)?;
        for &speed in speeds_rpm {
            for (state, curve, controlled, duration_s) in [
                ("passive", &curves.passive, false, 20.0),
                ("controlled", &curves.controlled, true, 5.0),
            ] {
                let limit = curve.at(speed).depth_limit_mm;
                for &factor in factors {
                    let cut = crate::plant::Cut {
                        depth_of_cut_mm: factor * limit,
                        spindle_speed_rpm: speed,
                        overlap_factor: config.cutting.overlap_factor,
                    };
                    let c = crate::study::chatter_of_cut(&loaded, &cut, controlled, duration_s, 1)?;
                    out.push(TimeDomainRun {
                        axis: name,
                        state,
                        spindle_speed_rpm: speed,
                        depth_limit_mm: limit,
                        depth_of_cut_mm: cut.depth_of_cut_mm,
                        factor,
                        duration_s,
                        chatter: c[i],
                    });
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(f: impl Fn(f64) -> f64, seconds: f64) -> Vec<f64> {
        (0..(seconds * 1e4) as usize)
            .map(|k| f(k as f64 * 1e-4))
            .collect()
    }

    #[test]
    fn a_growing_vibration_off_the_harmonics_is_chatter_at_its_frequency() {
        let x = trace(
            |t| 1e-9 * (2.0 * t).exp() * (2.0 * std::f64::consts::PI * 833.0 * t).sin(),
            2.0,
        );
        let none = vec![0.0; x.len()];
        let stops = vec![false; x.len()];
        let c = detect(
            &EdgeTrace {
                edge_m: &x,
                out_of_cut: &none,
                end_stop: &stops,
            },
            1e-4,
            60.0 / 2200.0,
        );
        assert!(c.detected, "{c:?}");
        let f = c.frequency_hz.unwrap_or(0.0);
        assert!((f - 833.0).abs() < 3.0, "{f}");
        // e^(2 t) over one revolution of 27.3 ms.
        assert!((c.growth_per_rev / (2.0 * 60.0 / 2200.0f64).exp() - 1.0).abs() < 0.01);
    }

    #[test]
    fn a_steady_forced_vibration_is_not() {
        let x = trace(
            |t| 1e-7 * (2.0 * std::f64::consts::PI * 833.0 * t).sin(),
            2.0,
        );
        let none = vec![0.0; x.len()];
        let stops = vec![false; x.len()];
        let c = detect(
            &EdgeTrace {
                edge_m: &x,
                out_of_cut: &none,
                end_stop: &stops,
            },
            1e-4,
            60.0 / 2200.0,
        );
        assert!(!c.detected && c.frequency_hz.is_none(), "{c:?}");
        assert!((c.growth_per_rev - 1.0).abs() < 1e-3);
    }

    #[test]
    fn the_onset_moves_with_its_ratio_as_the_growth_says() {
        // Steady for 5 s, then growing as e^(t - 5): a revolution's RMS passes r times the
        // first fifth's at 5 + ln r s.
        let envelope = |t: f64| (t - 5.0).max(0.0).exp();
        let x = trace(
            |t| 1e-9 * envelope(t) * (2.0 * std::f64::consts::PI * 833.0 * t).sin(),
            10.0,
        );
        let none = vec![0.0; x.len()];
        let stops = vec![false; x.len()];
        let edge = EdgeTrace {
            edge_m: &x,
            out_of_cut: &none,
            end_stop: &stops,
        };
        let period_s = 60.0 / 2200.0;
        for ratio in [1.8, GROWTH_RATIO, 2.2] {
            let k = onset_at_ratio(&edge, 1e-4, period_s, ratio).unwrap_or(0);
            let expected_s = 5.0 + f64::ln(ratio);
            // Read per revolution: the revolution that holds the crossing, or the next.
            let t = k as f64 * 1e-4;
            assert!(
                t > expected_s - period_s && t < expected_s + period_s,
                "{ratio}: {t} s"
            );
        }
        assert_eq!(
            onset(&edge, 1e-4, period_s),
            onset_at_ratio(&edge, 1e-4, period_s, 2.0)
        );
    }
}
