//! The online detector's figures on the simulated lathe: how late it sees chatter on a depth
//! ramp through the lobes' limit, and how often it cries chatter on a stable cut.
//!
//! Both run the daemon's loop on the truth of the configuration, the detector on the probe
//! trace as the daemon runs it (told a spindle speed that may be off, as a CNC's word can be),
//! one axis at a time: the ramp of an axis runs from `RAMP_FROM` to `RAMP_TO` times that
//! axis's limit at the speed (the truth's lobes), so that the onset depth can be read against
//! the lobes; the stable cut runs at a fraction of the cut's limit (the lower axis's), so that
//! both axes cut stably.

use super::ramp::{DepthRampMm, RampSpec, ramp_run, steady_alarms, truth_limits};
use serde::Serialize;

/// The ramp's first depth, times the axis's limit.
pub const RAMP_FROM: f64 = 0.5;
/// The ramp's last depth, times the axis's limit.
pub const RAMP_TO: f64 = 1.5;

/// One ramp of the detection check: one axis, one state, one speed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RampCheck {
    /// "radial" or "tangential".
    pub axis: &'static str,
    /// "passive" or "controlled".
    pub state: &'static str,
    /// Spindle speed, rev/min.
    pub spindle_speed_rpm: f64,
    /// The speed the detector was told, rev/min.
    pub detector_speed_rpm: f64,
    /// The truth's lobes' limit at the speed, mm.
    pub depth_limit_mm: f64,
    /// The ramp, mm.
    pub ramp_mm: DepthRampMm,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Seed of the disturbances.
    pub seed: u64,
    /// When the truth started to chatter (`study::chatter::onset`), s.
    pub truth_onset_s: Option<f64>,
    /// The depth then, mm.
    pub truth_onset_depth_mm: Option<f64>,
    /// The truth's onset with its criterion's ratio 10 % lower and 10 % higher
    /// (`study::ramp::ONSET_RATIO_SPREAD`), s: how sharp the onset is. A latency target
    /// narrower than this range is narrower than the onset's own definition.
    pub truth_onset_range_s: [Option<f64>; 2],
    /// The truth's onset depth against the lobes' limit, percent above it.
    pub onset_error_percent: Option<f64>,
    /// When the detector first declared chatter, s.
    pub detected_s: Option<f64>,
    /// The depth then, mm.
    pub detected_depth_mm: Option<f64>,
    /// Detection after the truth's onset, s (negative: before it).
    pub latency_s: Option<f64>,
    /// The same in spindle revolutions.
    pub latency_revolutions: Option<f64>,
    /// The frequency the detector gave, Hz.
    pub frequency_hz: Option<f64>,
    /// Whether the ramp meets the targets (`RampCheck::meets_targets`).
    pub meets_targets: bool,
}

impl RampCheck {
    /// The targets: detected within 0.1 s and 10 revolutions of the truth's onset, not
    /// on a stable cut (before both the lobes' limit and the truth's onset), and the truth's
    /// onset within 10 % of the lobes.
    fn meets_targets(&self) -> bool {
        let (Some(latency), Some(revs), Some(error), Some(depth), Some(onset_mm)) = (
            self.latency_s,
            self.latency_revolutions,
            self.onset_error_percent,
            self.detected_depth_mm,
            self.truth_onset_depth_mm,
        ) else {
            return false;
        };
        let chattering = depth >= self.depth_limit_mm.min(onset_mm);
        latency <= 0.1 && revs <= 10.0 && error.abs() <= 10.0 && chattering
    }
}

/// How the checks run.
#[derive(Debug, Clone, Copy)]
pub struct DetectionOptions {
    /// The detector is told the speed times `1 + speed_error` (0.05: 5 % off).
    pub speed_error: f64,
    /// How long a ramp grows, s.
    pub ramp_s: f64,
    /// How long a ramp cuts its start depth first, s.
    pub lead_in_s: f64,
    /// Seed of the disturbances.
    pub seed: u64,
}

impl Default for DetectionOptions {
    fn default() -> Self {
        Self {
            speed_error: 0.0,
            ramp_s: 20.0,
            lead_in_s: 0.0,
            seed: 1,
        }
    }
}

/// Ramps each axis through its limit at each of `speeds_rpm`, passive and controlled; `progress`
/// is told each run's name before it starts.
pub fn ramp_checks(
    loaded: &crate::config::LoadedConfig,
    speeds_rpm: &[f64],
    opts: &DetectionOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<RampCheck>, Box<dyn std::error::Error>> {
    let names = loaded.config.axes.iter().map(|(name, _)| name);
    let mut out = Vec::new();
    for &speed in speeds_rpm {
        let limits = truth_limits(loaded, speed)?;
        for (i, name) in names.iter().enumerate() {
            for (j, state) in ["passive", "controlled"].into_iter().enumerate() {
                progress(&format!("{name} {state} {speed:.0} rev/min"));
                let limit = limits[i][j].depth_limit_mm;
                out.push(ramp_check(loaded, name, i, state, speed, limit, opts)?);
            }
        }
    }
    Ok(out)
}

fn ramp_check(
    loaded: &crate::config::LoadedConfig,
    axis: &'static str,
    i: usize,
    state: &'static str,
    speed_rpm: f64,
    limit_mm: f64,
    opts: &DetectionOptions,
) -> Result<RampCheck, Box<dyn std::error::Error>> {
    let controlled = state == "controlled";
    let duration_s = opts.lead_in_s + opts.ramp_s;
    let ramp = DepthRampMm {
        start_mm: RAMP_FROM * limit_mm,
        end_mm: RAMP_TO * limit_mm,
        lead_in_s: opts.lead_in_s,
    };
    let spec = RampSpec {
        spindle_speed_rpm: speed_rpm,
        ramp,
        controlled,
        duration_s,
        seed: opts.seed,
        detector_speed_rpm: speed_rpm * (1.0 + opts.speed_error),
    };
    let run = ramp_run(loaded, &spec)?;
    let onset = run.onset[i];
    let d = run.detection[i];
    let latency_s = onset.zip(d.time_s).map(|((t, _), s)| s - t);
    let mut check = RampCheck {
        axis,
        state,
        spindle_speed_rpm: speed_rpm,
        detector_speed_rpm: spec.detector_speed_rpm,
        depth_limit_mm: limit_mm,
        ramp_mm: ramp,
        duration_s,
        seed: opts.seed,
        truth_onset_s: onset.map(|o| o.0),
        truth_onset_depth_mm: onset.map(|o| o.1),
        truth_onset_range_s: run.onset_range_s[i],
        onset_error_percent: onset.map(|o| 100.0 * (o.1 / limit_mm - 1.0)),
        detected_s: d.time_s,
        detected_depth_mm: d.depth_mm,
        latency_s,
        latency_revolutions: latency_s.map(|l| l * speed_rpm / 60.0),
        frequency_hz: d.frequency_hz,
        meets_targets: false,
    };
    check.meets_targets = check.meets_targets();
    Ok(check)
}

/// One stable cut of the false-alarm check: both axes, one state, one speed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuietCheck {
    /// "passive" or "controlled".
    pub state: &'static str,
    /// Spindle speed, rev/min.
    pub spindle_speed_rpm: f64,
    /// The speed the detector was told, rev/min.
    pub detector_speed_rpm: f64,
    /// The cut's limit (the lower axis's), mm.
    pub depth_limit_mm: f64,
    /// The depth cut, mm.
    pub depth_of_cut_mm: f64,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Seed of the disturbances.
    pub seed: u64,
    /// What the detector made of it.
    #[serde(flatten)]
    pub run: super::ramp::SteadyRun,
}

/// Cuts stably at `fraction` of the cut's limit for `duration_s` at each of `speeds_rpm`,
/// passive and controlled, and counts the detector's episodes.
pub fn quiet_checks(
    loaded: &crate::config::LoadedConfig,
    speeds_rpm: &[f64],
    fraction: f64,
    duration_s: f64,
    opts: &DetectionOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<QuietCheck>, Box<dyn std::error::Error>> {
    let mut out = Vec::new();
    for &speed in speeds_rpm {
        let limits = truth_limits(loaded, speed)?;
        for (j, state) in ["passive", "controlled"].into_iter().enumerate() {
            progress(&format!("{state} {speed:.0} rev/min, {duration_s} s"));
            let limit = limits[0][j].depth_limit_mm.min(limits[1][j].depth_limit_mm);
            let depth = fraction * limit;
            let spec = RampSpec {
                spindle_speed_rpm: speed,
                ramp: DepthRampMm {
                    start_mm: depth,
                    end_mm: depth,
                    lead_in_s: 0.0,
                },
                controlled: j == 1,
                duration_s,
                seed: opts.seed,
                detector_speed_rpm: speed * (1.0 + opts.speed_error),
            };
            let run = steady_alarms(loaded, &spec)?;
            out.push(QuietCheck {
                state,
                spindle_speed_rpm: speed,
                detector_speed_rpm: spec.detector_speed_rpm,
                depth_limit_mm: limit,
                depth_of_cut_mm: depth,
                duration_s,
                seed: opts.seed,
                run,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A controlled ramp at 2200 rev/min whose truth chatters from 0.95 mm, its limit 1 mm.
    fn check(detected_mm: f64, latency_s: f64) -> RampCheck {
        let mut c = RampCheck {
            axis: "radial",
            state: "controlled",
            spindle_speed_rpm: 2200.0,
            detector_speed_rpm: 2200.0,
            depth_limit_mm: 1.0,
            ramp_mm: DepthRampMm {
                start_mm: 0.5,
                end_mm: 1.5,
                lead_in_s: 0.0,
            },
            duration_s: 20.0,
            seed: 1,
            truth_onset_s: Some(9.0),
            truth_onset_depth_mm: Some(0.95),
            truth_onset_range_s: [Some(8.8), Some(9.2)],
            onset_error_percent: Some(-5.0),
            detected_s: Some(9.0 + latency_s),
            detected_depth_mm: Some(detected_mm),
            latency_s: Some(latency_s),
            latency_revolutions: Some(latency_s * 2200.0 / 60.0),
            frequency_hz: Some(840.0),
            meets_targets: false,
        };
        c.meets_targets = c.meets_targets();
        c
    }

    #[test]
    fn a_detection_where_the_truth_already_chatters_counts_though_below_the_lobes_limit() {
        assert!(check(0.955, 0.09).meets_targets);
        assert!(!check(0.955, 0.11).meets_targets, "0.11 s is past 0.1 s");
        assert!(
            !check(0.94, -0.2).meets_targets,
            "before the truth's onset and the limit"
        );
        let mut fast = check(0.955, 0.09);
        fast.latency_revolutions = Some(12.0);
        assert!(!fast.meets_targets(), "12 revolutions are past 10");
    }
}
