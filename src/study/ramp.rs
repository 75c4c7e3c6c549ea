//! The depth-ramp experiment and the online detector on the simulated lathe: the depth grows
//! linearly through the run, the truth's edge says where the cut starts to chatter
//! ([`chatter::onset`]), and the daemon's detector (`lathe_control::chatter_detector`), run on
//! the probe trace, says when it saw it.

use super::chatter;
use super::run::AxisTrace;
use crate::config::Config;
use lathe_control::ChatterDetector;
use serde::Serialize;

pub use crate::plant::DepthRampMm;

/// What the online detector saw in one run of one axis (the probe trace through
/// `lathe_control::ChatterDetector` at the loop rate).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Detection {
    /// Whether it declared chatter at all.
    pub detected: bool,
    /// When it first did, s from the run's start.
    pub time_s: Option<f64>,
    /// The depth cut then, mm.
    pub depth_mm: Option<f64>,
    /// The frequency it gave at its first episode's peak severity, Hz.
    pub frequency_hz: Option<f64>,
    /// The first episode's peak severity (RMS over the baseline's).
    pub peak_severity: Option<f64>,
    /// Episodes over the run.
    pub episodes: u32,
    /// The speed the detector was told, rev/min.
    pub set_speed_rpm: f64,
    /// The speed it took the periodic part out at by the end, rev/min.
    pub used_speed_rpm: f64,
    /// Whether that came from the probe's harmonics.
    pub speed_refined: bool,
}

/// Runs the detector of `config` over both axes' probe traces at `tick_s`, told the spindle
/// turns at `set_speed_rpm`; `depth_mm(t)` the depth cut at `t`.
pub fn detect_on(
    config: &Config,
    axes: [&AxisTrace; 2],
    tick_s: f64,
    set_speed_rpm: f64,
    depth_mm: &dyn Fn(f64) -> f64,
) -> Result<[Detection; 2], lathe_control::chatter_detector::ChatterSettingsError> {
    let settings = config.chatter.settings(1.0 / tick_s);
    let mut d = ChatterDetector::new(settings, set_speed_rpm)?;
    let blank = Detection {
        detected: false,
        time_s: None,
        depth_mm: None,
        frequency_hz: None,
        peak_severity: None,
        episodes: 0,
        set_speed_rpm,
        used_speed_rpm: set_speed_rpm,
        speed_refined: false,
    };
    let mut out = [blank; 2];
    let mut was = [false; 2];
    let mut first_done = [false; 2];
    let n = axes[0].measured_m.len().min(axes[1].measured_m.len());
    for k in 0..n {
        let status = d.update([axes[0].measured_m[k], axes[1].measured_m[k]]);
        let t = k as f64 * tick_s;
        for (i, s) in status.iter().enumerate() {
            let o = &mut out[i];
            if s.detected && !was[i] {
                o.episodes += 1;
                if !o.detected {
                    o.detected = true;
                    o.time_s = Some(t);
                    o.depth_mm = Some(depth_mm(t));
                }
            }
            if s.detected && !first_done[i] && s.severity > o.peak_severity.unwrap_or(0.0) {
                o.peak_severity = Some(s.severity);
                o.frequency_hz = Some(s.frequency_hz);
            }
            if was[i] && !s.detected {
                first_done[i] = true;
            }
            was[i] = s.detected;
        }
    }
    for o in &mut out {
        o.used_speed_rpm = d.spindle_speed_rpm();
        o.speed_refined = d.speed_refined();
    }
    Ok(out)
}

/// The truth's onset on a ramp ([`chatter::onset_at_ratio`], a revolution chattering above
/// `ratio` times the first fifth's RMS) after the first `skip` ticks, as a time and a depth.
pub fn truth_onset(
    t: &AxisTrace,
    skip: usize,
    tick_s: f64,
    period_s: f64,
    ratio: f64,
    depth_mm: &dyn Fn(f64) -> f64,
) -> Option<(f64, f64)> {
    let trace = chatter::EdgeTrace {
        edge_m: t.edge_m.get(skip..).unwrap_or(&[]),
        out_of_cut: t.out_of_cut.get(skip..).unwrap_or(&[]),
        end_stop: t.end_stop.get(skip..).unwrap_or(&[]),
    };
    let k = chatter::onset_at_ratio(&trace, tick_s, period_s, ratio)?;
    let time_s = (k + skip) as f64 * tick_s;
    Some((time_s, depth_mm(time_s)))
}

/// The depth cut over a run: the cut's, or a ramp's.
#[derive(Debug, Clone, Copy)]
pub struct DepthOf {
    /// The cut (its speed; its depth when there is no ramp).
    pub cut: crate::plant::Cut,
    /// The ramp, when the depth grows.
    pub ramp: Option<DepthRampMm>,
    /// The run's length, s.
    pub duration_s: f64,
}

impl DepthOf {
    /// The depth at `t_s`, mm.
    pub fn at_mm(&self, t_s: f64) -> f64 {
        self.ramp.map_or(self.cut.depth_of_cut_mm, |r| {
            r.depth_at_mm(t_s, self.duration_s)
        })
    }
}

/// Adds to each axis's summary the detector's view of the passive and the controlled run
/// (`runs`), told the cut's speed, and on a ramp the truth's onset.
pub(super) fn annotate(
    axes: &mut [super::AxisSummary],
    runs: [&super::RunTrace; 2],
    config: &Config,
    depth: &DepthOf,
    skip: usize,
    tick_s: f64,
) -> Result<(), lathe_control::chatter_detector::ChatterSettingsError> {
    let at = |t: f64| depth.at_mm(t);
    let rpm = depth.cut.spindle_speed_rpm;
    let period_s = depth.cut.spindle_period_s();
    let [open, closed] = runs;
    let d_open = detect_on(config, [&open.axes[0], &open.axes[1]], tick_s, rpm, &at)?;
    let d_closed = detect_on(config, [&closed.axes[0], &closed.axes[1]], tick_s, rpm, &at)?;
    for (i, a) in axes.iter_mut().enumerate() {
        a.detector_open = Some(d_open[i]);
        a.detector_closed = Some(d_closed[i]);
        if depth.ramp.is_none() {
            continue;
        }
        for (verdict, run) in [(&mut a.chatter_open, open), (&mut a.chatter_closed, closed)] {
            if let Some(v) = verdict.as_mut() {
                let ratio = chatter::GROWTH_RATIO;
                let onset = truth_onset(&run.axes[i], skip, tick_s, period_s, ratio, &at);
                v.onset_s = onset.map(|o| o.0);
                v.onset_depth_mm = onset.map(|o| o.1);
            }
        }
    }
    Ok(())
}

/// How far (a fraction) the truth's onset criterion's ratio is moved either way to show how
/// sharp the onset is: on a slow ramp chatter grows slowly past the limit, and an onset read
/// at 1.8 or 2.2 times the first fifth's RMS is as fair as one read at 2.
pub const ONSET_RATIO_SPREAD: f64 = 0.1;

/// One run of the ramp experiment (or of a steady cut: `start_mm == end_mm`), one state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RampRun {
    /// Per axis: the truth's onset (s, mm), if it chattered by the end.
    pub onset: [Option<(f64, f64)>; 2],
    /// Per axis: the truth's onset with its criterion's ratio [`ONSET_RATIO_SPREAD`] lower and
    /// higher, s: how far the onset moves with an equally fair threshold.
    pub onset_range_s: [[Option<f64>; 2]; 2],
    /// Per axis: what the detector saw.
    pub detection: [Detection; 2],
}

/// What one ramp run does.
#[derive(Debug, Clone, Copy)]
pub struct RampSpec {
    /// The spindle speed, rev/min.
    pub spindle_speed_rpm: f64,
    /// The depth, mm.
    pub ramp: DepthRampMm,
    /// With the loop closed, or the passive tool.
    pub controlled: bool,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Seed of the disturbances.
    pub seed: u64,
    /// The speed the detector is told, rev/min (the CNC's word, maybe off).
    pub detector_speed_rpm: f64,
}

/// What a ramp run of `spec` cuts with: the configuration with the supervisor's vibration
/// check off, its design, the cut, the simulated lathe on the ramp, the tick and the run's
/// ticks.
struct RampSetup {
    config: Config,
    design: crate::config_design::Design,
    cut: crate::plant::Cut,
    plant: lathe_hal::sim::SimPlantSpec,
    tick_s: f64,
    ticks: u64,
}

impl RampSetup {
    fn of(
        loaded: &crate::config::LoadedConfig,
        spec: &RampSpec,
    ) -> Result<Self, super::StudyError> {
        let mut config = loaded.config.clone();
        config.supervisor.vibration_limit_m = 0.0;
        let design = crate::config_design::design(&config)?;
        let tick_s = 1.0 / config.controller.loop_rate_hz;
        let ticks = (spec.duration_s / tick_s).round().max(1.0) as u64;
        let cut = crate::plant::Cut {
            depth_of_cut_mm: spec.ramp.reference_mm(),
            spindle_speed_rpm: spec.spindle_speed_rpm,
            overlap_factor: config.cutting.overlap_factor,
        };
        let plant = crate::plant::sim_plant_spec_ramped(
            &config,
            spec.seed,
            &cut,
            &spec.ramp,
            spec.duration_s,
        )?;
        Ok(Self {
            config,
            design,
            cut,
            plant,
            tick_s,
            ticks,
        })
    }
}

/// Runs `spec` on the simulated lathe of `loaded` under the daemon's loop, the supervisor's
/// vibration check looking away (a passive tool near its limit would trip it and be left to
/// chatter), and reads the truth's onset and the detector's detection.
pub fn ramp_run(
    loaded: &crate::config::LoadedConfig,
    spec: &RampSpec,
) -> Result<RampRun, super::StudyError> {
    let RampSetup {
        config,
        design,
        cut,
        plant,
        tick_s,
        ticks,
    } = RampSetup::of(loaded, spec)?;
    let trace = super::run(
        plant,
        design.controller()?,
        &config,
        spec.controlled,
        ticks,
        &mut |_| {},
    )?;
    let depth = DepthOf {
        cut,
        ramp: Some(spec.ramp),
        duration_s: spec.duration_s,
    };
    let at = |t: f64| depth.at_mm(t);
    let skip = super::metrics_start((0.1 * spec.duration_s).min(0.1), tick_s);
    let detection = detect_on(
        &config,
        [&trace.axes[0], &trace.axes[1]],
        tick_s,
        spec.detector_speed_rpm,
        &at,
    )?;
    let onset_with = |i: usize, ratio: f64| {
        truth_onset(
            &trace.axes[i],
            skip,
            tick_s,
            cut.spindle_period_s(),
            ratio,
            &at,
        )
    };
    let ratio = chatter::GROWTH_RATIO;
    let spread = [1.0 - ONSET_RATIO_SPREAD, 1.0 + ONSET_RATIO_SPREAD];
    Ok(RampRun {
        onset: std::array::from_fn(|i| onset_with(i, ratio)),
        onset_range_s: std::array::from_fn(|i| {
            spread.map(|f| onset_with(i, f * ratio).map(|o| o.0))
        }),
        detection,
    })
}

/// The truth's lobes at `speed_rpm`, per axis: (passive, controlled) limits, as
/// `lobes --truth` has them; where the simulated spindle's speed wanders, the least over the
/// speeds it can wander through ([`crate::chatter::wander_band`]), the depth it can cut without chatter.
pub fn truth_limits(
    loaded: &crate::config::LoadedConfig,
    speed_rpm: f64,
) -> Result<[[lathe_design::chatter::DepthLimit; 2]; 2], Box<dyn std::error::Error>> {
    let config = &loaded.config;
    let design = crate::config_design::design(config)?;
    let opts = crate::chatter::LobeOptions {
        source: crate::chatter::LobeSource::Truth,
        ..crate::chatter::LobeOptions::DEFAULT
    };
    let band = crate::chatter::wander_band(config);
    let mut out = Vec::with_capacity(2);
    for ((_, axis), d) in config.axes.iter().into_iter().zip(&design.axes) {
        let curves = crate::chatter::axis_curves(config, &design, axis, d, &opts)?;
        out.push([
            curves.passive.least_within(speed_rpm, band),
            curves.controlled.least_within(speed_rpm, band),
        ]);
    }
    let [r, t]: [[lathe_design::chatter::DepthLimit; 2]; 2] =
        out.try_into().map_err(|_| "a configuration has two axes")?;
    Ok([r, t])
}

/// What the detector made of a steady cut.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SteadyRun {
    /// Episodes it declared (on a stable cut, each a false alarm).
    pub false_alarms: u32,
    /// The highest severity it saw (the entry threshold is `chatter.enter_ratio`).
    pub peak_severity: f64,
    /// The speed its comb took the spindle's harmonics out at by the end, rev/min (the told
    /// one, or refined from the harmonics).
    pub final_detector_speed_rpm: f64,
    /// Whether that speed came from the signal's harmonics.
    pub speed_refined: bool,
    /// When the speed was first refined, s from the start (`null`: never).
    pub refined_after_s: Option<f64>,
    /// How often the speed's source changed between the harmonics and the told speed (each
    /// change a relearning of the comb).
    pub speed_source_changes: u32,
}

/// A steady cut at `depth_mm` for `duration_s`, streamed through the detector told
/// `detector_speed_rpm`: the episodes it declared, the highest severity it saw, and the speed
/// it took the spindle's harmonics out at.
pub fn steady_alarms(
    loaded: &crate::config::LoadedConfig,
    spec: &RampSpec,
) -> Result<SteadyRun, super::StudyError> {
    let RampSetup {
        config,
        design,
        cut: _,
        plant,
        tick_s,
        ticks,
    } = RampSetup::of(loaded, spec)?;
    let settings = config.chatter.settings(1.0 / tick_s);
    let mut d = ChatterDetector::new(settings, spec.detector_speed_rpm)?;
    let (mut episodes, mut worst, mut was) = (0u32, 0.0f64, [false; 2]);
    let (mut samples, mut refined_after_s) = (0u64, None);
    let (mut refined, mut source_changes) = (false, 0u32);
    super::run_observed(
        plant,
        design.controller()?,
        &config,
        spec.controlled,
        ticks,
        &mut |x| {
            for (i, s) in d.update(x).iter().enumerate() {
                if s.detected && !was[i] {
                    episodes += 1;
                }
                was[i] = s.detected;
                worst = worst.max(s.severity);
            }
            samples += 1;
            if d.speed_refined() != refined {
                refined = d.speed_refined();
                source_changes += 1;
                refined_after_s = refined_after_s.or(Some(samples as f64 * tick_s));
            }
        },
    )?;
    Ok(SteadyRun {
        false_alarms: episodes,
        peak_severity: worst,
        final_detector_speed_rpm: d.spindle_speed_rpm(),
        speed_refined: d.speed_refined(),
        refined_after_s,
        speed_source_changes: source_changes,
    })
}
