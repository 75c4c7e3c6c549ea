//! The study of section 6: the passive tool and the controlled tool on the same disturbance
//! realization, both axes, with the figures of the paper (8-12) and a summary.

pub mod chatter;
pub mod detection;
mod metrics;
mod output;
pub mod ramp;
mod run;

pub use lathe_plot::PanelSpec;
pub use metrics::{Roughness, dynamic_rms, mean, peak_abs, peak_to_peak, roughness};
pub use output::{FigureSpec, StudyFiles, figure_specs, write_outputs};
pub use run::{AxisTrace, RunError, RunTrace, run, run_observed};

use crate::config::{Config, LoadedConfig};
use crate::config_design::{Design, DesignError, Margins, Robustness, design};
use crate::plant::{Cut, PlantError, sim_plant_spec_cutting};
use lathe_control::ControlError;
use lathe_hal::AXES;
use serde::Serialize;

/// Why a study could not run.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The duration is not usable.
    #[error("--duration {0} s: expected a duration in s, finite and > 0, of at most 3600 s")]
    Duration(f64),
    /// The design failed.
    #[error(transparent)]
    Design(#[from] DesignError),
    /// The controller could not be built.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The plant could not be built.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// A closed-loop run could not be made.
    #[error(transparent)]
    Run(#[from] RunError),
    /// Writing results failed.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A plot could not be drawn.
    #[error("plot: {0}")]
    Plot(String),
    /// The chatter detector's settings were refused.
    #[error(transparent)]
    Detector(#[from] lathe_control::chatter_detector::ChatterSettingsError),
    /// The truth configuration runs at another loop rate than the controller's.
    #[error(
        "--truth {truth}: its loop rate {truth_hz} Hz differs from the controller's {controller_hz} Hz (the truth plant is stepped at the controller's tick)"
    )]
    TruthRate {
        /// The truth configuration.
        truth: String,
        /// Its loop rate, Hz.
        truth_hz: f64,
        /// The controller's, Hz.
        controller_hz: f64,
    },
}

/// What to run.
#[derive(Debug, Clone, Copy)]
pub struct StudyOptions {
    /// Simulated time per run, s.
    pub duration_s: f64,
    /// Seed of the disturbance realization.
    pub seed: u64,
    /// The operation cut (None: the truth configuration's `[cutting]`).
    pub cut: Option<Cut>,
}

/// The three runs and their summary.
#[derive(Debug, Clone)]
pub struct Study {
    /// Control tick, s.
    pub tick_s: f64,
    /// The passive tool, all disturbances.
    pub open: RunTrace,
    /// The controlled tool, the same disturbances.
    pub closed: RunTrace,
    /// The passive tool under the random microhardness force alone (figure 9).
    pub random_only: RunTrace,
    /// The design used.
    pub design: Design,
    /// Per axis, the frequencies the displacement spectra are marked at.
    pub marks: Vec<SpectralMarks>,
    /// Figures.
    pub summary: Summary,
}

/// The modes marked on an axis's displacement spectrum.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpectralMarks {
    /// The simulated tool's natural frequency (the truth's mass and stiffness, the cutting
    /// force's stiffness included when it feeds back), Hz.
    pub tool_hz: f64,
    /// The simulated machine modes (`[[axes.<axis>.machine_mode]]`), Hz.
    pub machine_modes_hz: Vec<f64>,
    /// The resonators of the controller's disturbance model, Hz.
    pub model_resonators_hz: Vec<f64>,
}

/// The first tick the metrics (and the figures) use: the start-up transient of `settle_s`
/// at `tick_s` per tick is left out.
pub fn metrics_start(settle_s: f64, tick_s: f64) -> usize {
    (settle_s / tick_s) as usize
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The configuration file.
    pub config: String,
    /// The configuration the simulated lathe was built from, when not `config` (`--truth`).
    pub truth_config: Option<String>,
    /// Simulated time per run, s.
    pub duration_s: f64,
    /// Start-up transient left out of the statistics, s.
    pub settle_s: f64,
    /// Seed.
    pub seed: u64,
    /// The operation the simulated lathe cut: depth, spindle speed, overlap (on a ramp: the
    /// ramp's middle depth).
    pub cut: Cut,
    /// The depth ramp cut (`simulate --depth-ramp-mm`), when one was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub depth_ramp_mm: Option<ramp::DepthRampMm>,
    /// Loop rate, Hz.
    pub loop_rate_hz: f64,
    /// The sample-to-actuation delay the controller is designed for, s.
    pub actuation_delay_s: f64,
    /// Where it came from.
    pub actuation_delay_source: String,
    /// The delay the simulated lathe applies, s.
    pub truth_actuation_delay_s: f64,
    /// "coupled" or "literal".
    pub augmentation: String,
    /// Whether an axis has a disturbance model.
    pub disturbance_model: bool,
    /// The unstable points of the design's mismatch screen (empty for a robust design).
    pub fragile_points: Vec<String>,
    /// The microhardness process: sigma_s (HV) and hold time (s).
    pub microhardness_sigma_s_hv: f64,
    /// Time one microhardness sample is under the tool, s.
    pub microhardness_hold_s: f64,
    /// Per axis.
    pub axes: Vec<AxisSummary>,
    /// How fast it ran.
    pub timing: Timing,
}

/// Per-axis figures of `summary.json`.
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct AxisSummary {
    /// "radial" or "tangential".
    pub name: &'static str,
    /// RMS of the displacement at the probe about its mean, passive tool, m.
    pub dynamic_displacement_rms_open_m: f64,
    /// Same, controlled tool, m.
    pub dynamic_displacement_rms_closed_m: f64,
    /// Peak-to-peak displacement, passive, m.
    pub dynamic_displacement_pp_open_m: f64,
    /// Peak-to-peak displacement, controlled, m.
    pub dynamic_displacement_pp_closed_m: f64,
    /// Reduction of the dynamic RMS, percent.
    pub reduction_percent: f64,
    /// Mean displacement, passive (the static deflection), m.
    pub mean_displacement_open_m: f64,
    /// Mean displacement, controlled, m.
    pub mean_displacement_closed_m: f64,
    /// Largest control force magnitude, N.
    pub control_force_peak_N: f64,
    /// RMS control force, N.
    pub control_force_rms_N: f64,
    /// The actuator's force limit, N.
    pub control_force_limit_N: f64,
    /// Fraction of ticks at the force limit or the stroke guard.
    pub saturated_fraction: f64,
    /// Dynamic cutting force RMS, passive, N.
    pub cutting_force_dynamic_rms_open_N: f64,
    /// Dynamic cutting force RMS, controlled, N.
    pub cutting_force_dynamic_rms_closed_N: f64,
    /// Dynamic RMS of the displacement caused by the microhardness force alone (figure 9), m.
    pub random_displacement_rms_m: f64,
    /// Surface profile of the passive tool (radial axis only).
    pub surface_open: Option<Roughness>,
    /// Surface profile of the controlled tool (radial axis only).
    pub surface_closed: Option<Roughness>,
    /// RMS of the displacement about its mean over every truth step (between the samples
    /// too), passive, m.
    pub intersample_rms_open_m: f64,
    /// Same, controlled, m.
    pub intersample_rms_closed_m: f64,
    /// Reduction of the intersample RMS, percent.
    pub intersample_reduction_percent: f64,
    /// The design's margins at the plant input.
    pub margins: Margins,
    /// The reduction the design's covariance predicts against its disturbance model, percent.
    pub predicted_reduction_percent: Option<f64>,
    /// The worst point of the mismatch screen: label, predicted reduction (None: unstable, or
    /// no disturbance model to predict with), spectral radius.
    pub screen_worst: Option<(String, Option<f64>, f64)>,
    /// The worst corner of the screen (k, m and delay at their extremes together), as
    /// `screen_worst`: reported, not gated on.
    pub corner_worst: Option<(String, Option<f64>, f64)>,
    /// Faults the supervisor latched in the controlled run: (cycle, code, reason).
    pub faults: Vec<(u64, u32, String)>,
    /// RMS of the cutting edge's displacement about its mean (what the surface sees),
    /// passive, m.
    pub edge_rms_open_m: f64,
    /// Same, controlled, m.
    pub edge_rms_closed_m: f64,
    /// Reduction of the edge's RMS, percent.
    pub edge_reduction_percent: f64,
    /// Whether the passive tool chattered, from the truth's edge trace
    /// ([`chatter`]'s criterion).
    pub chatter_open: Option<chatter::Chatter>,
    /// Whether the controlled tool did.
    pub chatter_closed: Option<chatter::Chatter>,
    /// What the online detector saw on the passive run's probe.
    pub detector_open: Option<ramp::Detection>,
    /// On the controlled run's.
    pub detector_closed: Option<ramp::Detection>,
}

/// Simulation speed.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// Closed-loop ticks simulated (both axes per tick).
    pub closed_loop_ticks: u64,
    /// Wall time of the closed-loop run, s.
    pub closed_loop_wall_s: f64,
    /// Closed-loop ticks per wall second.
    pub closed_loop_ticks_per_s: f64,
}

/// Runs the study on `loaded`. `progress(done, total)` counts ticks over all three runs.
pub fn run_study(
    loaded: &LoadedConfig,
    options: StudyOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Study, StudyError> {
    run_study_on(loaded, None, options, progress)
}

/// [`run_study`] with the controller designed from `loaded` and the simulated lathe built from
/// `truth` (its tool, force models, machine modes, probe noise, delay and `[sim]`), when given:
/// how a design from one set of model values does on a machine that has others (e.g. the
/// nominal against the commissioned configuration on the same machine).
pub fn run_study_on(
    loaded: &LoadedConfig,
    truth: Option<&LoadedConfig>,
    options: StudyOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Study, StudyError> {
    run_study_ramped(loaded, truth, options, None, progress)
}

/// [`run_study_on`] with the depth growing over the run along `ramp` when given (the truth's
/// force models built at its middle; `options.cut`'s depth is not used): each axis's verdicts
/// then also say where the truth started to chatter ([`chatter::onset`]).
pub fn run_study_ramped(
    loaded: &LoadedConfig,
    truth: Option<&LoadedConfig>,
    options: StudyOptions,
    ramp: Option<ramp::DepthRampMm>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Study, StudyError> {
    let config = &loaded.config;
    let truth_config = truth.map_or(config, |t| &t.config);
    check_study(loaded, truth, &options)?;
    let (design, robustness, fragile_points) = designed(config)?;
    let tick_s = 1.0 / config.controller.loop_rate_hz;
    let ticks = (options.duration_s / tick_s).round().max(1.0) as u64;
    let (cut, spec) = cut_and_plant(truth_config, &options, ramp)?;
    let ([open, closed, random_only], timing) =
        three_runs(&spec, &design, config, ticks, progress)?;
    let settle_s = (0.1 * options.duration_s).min(0.1);
    let skip = metrics_start(settle_s, tick_s);
    let ticks_per_rev = (cut.spindle_period_s() / tick_s).round() as usize;
    let mut axes = axis_summaries(
        &design,
        &robustness,
        [&open, &closed, &random_only],
        skip,
        ticks_per_rev,
    );
    for (i, a) in axes.iter_mut().enumerate() {
        let period_s = cut.spindle_period_s();
        a.chatter_open = Some(verdict(&open.axes[i], skip, tick_s, period_s));
        a.chatter_closed = Some(verdict(&closed.axes[i], skip, tick_s, period_s));
    }
    let depth = ramp::DepthOf {
        cut,
        ramp,
        duration_s: options.duration_s,
    };
    ramp::annotate(&mut axes, [&open, &closed], config, &depth, skip, tick_s)?;
    let summary = Summary {
        config: loaded.source_name.clone(),
        truth_config: truth.map(|t| t.source_name.clone()),
        duration_s: options.duration_s,
        settle_s,
        seed: options.seed,
        cut,
        depth_ramp_mm: ramp,
        loop_rate_hz: config.controller.loop_rate_hz,
        actuation_delay_s: design.delay.delay_s,
        actuation_delay_source: design.delay.source.clone(),
        truth_actuation_delay_s: spec.actuation_delay_s,
        fragile_points,
        augmentation: format!("{:?}", config.controller.augmentation).to_lowercase(),
        disturbance_model: config
            .axes
            .iter()
            .iter()
            .any(|(_, a)| a.disturbance_model.is_some()),
        microhardness_sigma_s_hv: spec.microhardness.sigma_s_hv,
        microhardness_hold_s: spec.microhardness.hold_s,
        axes,
        timing,
    };
    let marks = spectral_marks(&spec, truth_config, &design);
    Ok(Study {
        tick_s,
        open,
        closed,
        random_only,
        design,
        marks,
        summary,
    })
}

/// The cut of `options` on `truth_config` (the configured one by default; on a `ramp`, at its
/// reference depth) and the simulated lathe cutting it.
fn cut_and_plant(
    truth_config: &Config,
    options: &StudyOptions,
    ramp: Option<ramp::DepthRampMm>,
) -> Result<(Cut, lathe_hal::sim::SimPlantSpec), StudyError> {
    let cut = options.cut.unwrap_or_else(|| Cut::configured(truth_config));
    let seed = options.seed;
    Ok(match ramp {
        Some(r) => (
            Cut {
                depth_of_cut_mm: r.reference_mm(),
                ..cut
            },
            crate::plant::sim_plant_spec_ramped(truth_config, seed, &cut, &r, options.duration_s)?,
        ),
        None => (cut, sim_plant_spec_cutting(truth_config, seed, &cut)?),
    })
}

/// The design of `config`, its robustness, and the screen points it is unstable at (warned:
/// `run` would refuse it, the study shows it).
fn designed(config: &Config) -> Result<(Design, Robustness, Vec<String>), StudyError> {
    let design = design(config)?;
    let robustness = Robustness::assess(&design, config)?;
    let fragile_points = robustness.unstable_points();
    if !fragile_points.is_empty() {
        tracing::warn!(
            "the design is fragile (run would refuse it): unstable at screen points {}",
            fragile_points.join("; ")
        );
    }
    Ok((design, robustness, fragile_points))
}

/// The study's three runs of `ticks` on `spec`: the passive tool, the controlled one (timed),
/// and the passive tool without the machine's modes (the random part alone).
fn three_runs(
    spec: &lathe_hal::sim::SimPlantSpec,
    design: &Design,
    config: &Config,
    ticks: u64,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<([RunTrace; 3], Timing), StudyError> {
    let controller = design.controller()?;
    let mut random_spec = spec.clone();
    random_spec.axes.iter_mut().for_each(|a| a.modes.clear());
    let total = 3 * ticks;
    let open = run(
        spec.clone(),
        controller.clone(),
        config,
        false,
        ticks,
        &mut |k| progress(k, total),
    )?;
    let started = std::time::Instant::now();
    let closed = run(
        spec.clone(),
        controller.clone(),
        config,
        true,
        ticks,
        &mut |k| progress(ticks + k, total),
    )?;
    let wall_s = started.elapsed().as_secs_f64();
    let random_only = run(random_spec, controller, config, false, ticks, &mut |k| {
        progress(2 * ticks + k, total)
    })?;
    let timing = Timing {
        closed_loop_ticks: ticks,
        closed_loop_wall_s: wall_s,
        closed_loop_ticks_per_s: ticks as f64 / wall_s.max(1e-12),
    };
    Ok(([open, closed, random_only], timing))
}

/// Whether the run of `t` chattered after its first `skip` ticks ([`chatter`]'s criterion).
fn verdict(t: &AxisTrace, skip: usize, tick_s: f64, period_s: f64) -> chatter::Chatter {
    chatter::detect(
        &chatter::EdgeTrace {
            edge_m: t.edge_m.get(skip..).unwrap_or(&[]),
            out_of_cut: t.out_of_cut.get(skip..).unwrap_or(&[]),
            end_stop: t.end_stop.get(skip..).unwrap_or(&[]),
        },
        tick_s,
        period_s,
    )
}

/// One run of the simulated lathe of `loaded` cutting `cut` for `duration_s` (the passive
/// tool, or with the loop closed), seeded with `seed`: per axis whether it chattered, after
/// the first tenth of the run (at most 0.1 s).
pub fn chatter_of_cut(
    loaded: &LoadedConfig,
    cut: &Cut,
    controlled: bool,
    duration_s: f64,
    seed: u64,
) -> Result<[chatter::Chatter; AXES], StudyError> {
    let config = &loaded.config;
    let design = design(config)?;
    let tick_s = 1.0 / config.controller.loop_rate_hz;
    let ticks = (duration_s / tick_s).round().max(1.0) as u64;
    let spec = sim_plant_spec_cutting(config, seed, cut)?;
    let trace = run(
        spec,
        design.controller()?,
        config,
        controlled,
        ticks,
        &mut |_| {},
    )?;
    let skip = metrics_start((0.1 * duration_s).min(0.1), tick_s);
    Ok(std::array::from_fn(|i| {
        verdict(&trace.axes[i], skip, tick_s, cut.spindle_period_s())
    }))
}

/// The study's inputs that `run_study_on` refuses: a truth at another loop rate, a duration
/// outside (0, 3600] s.
fn check_study(
    loaded: &LoadedConfig,
    truth: Option<&LoadedConfig>,
    options: &StudyOptions,
) -> Result<(), StudyError> {
    let controller_hz = loaded.config.controller.loop_rate_hz;
    let truth_hz = truth.map_or(controller_hz, |t| t.config.controller.loop_rate_hz);
    if truth_hz != controller_hz {
        return Err(StudyError::TruthRate {
            truth: truth.map_or_else(String::new, |t| t.source_name.clone()),
            truth_hz,
            controller_hz,
        });
    }
    if !(options.duration_s.is_finite() && options.duration_s > 0.0 && options.duration_s <= 3600.0)
    {
        return Err(StudyError::Duration(options.duration_s));
    }
    Ok(())
}

/// Each axis's summary of the three runs (`runs`: open, closed, random-only), with its design's
/// margins, prediction and mismatch screen, and the closed run's faults.
fn axis_summaries(
    design: &Design,
    robustness: &Robustness,
    runs: [&RunTrace; 3],
    skip: usize,
    ticks_per_rev: usize,
) -> Vec<AxisSummary> {
    let [open, closed, random_only] = runs;
    (0..AXES)
        .map(|i| {
            let mut a = axis_summary(
                &design.axes[i],
                &open.axes[i],
                &closed.axes[i],
                &random_only.axes[i],
                skip,
                (i == 0).then_some(ticks_per_rev),
            );
            let r = &robustness.axes[i];
            a.margins = r.margins;
            a.predicted_reduction_percent = r.screen.nominal().map(|p| p.reduction_percent);
            let summary = |w: &crate::config_design::ScreenResult| {
                (
                    w.point.label.to_string(),
                    w.prediction.map(|p| p.reduction_percent),
                    w.spectral_radius,
                )
            };
            a.screen_worst = r.screen.worst().map(summary);
            a.corner_worst = r.screen.worst_corner().map(summary);
            a.faults = closed
                .faults
                .iter()
                .map(|(cycle, f)| (*cycle, f.code(), f.to_string()))
                .collect();
            a
        })
        .collect()
}

/// The frequencies the spectra mark: the truth's tool and machine modes, the model's resonators.
fn spectral_marks(
    spec: &lathe_hal::sim::SimPlantSpec,
    truth_config: &Config,
    design: &Design,
) -> Vec<SpectralMarks> {
    (0..AXES)
        .map(|i| SpectralMarks {
            // Eq. 25's mode in the truth, with the cut's stiffness.
            tool_hz: {
                let tool =
                    crate::plant::truth_structure(truth_config, truth_config.axes.iter()[i].1).tool;
                ((tool.stiffness_n_per_m + spec.axes[i].edge_stiffness_n_per_m) / tool.mass_kg)
                    .sqrt()
                    / (2.0 * std::f64::consts::PI)
            },
            machine_modes_hz: truth_config.axes.iter()[i]
                .1
                .machine_modes
                .iter()
                .map(|m| m.frequency_hz)
                .collect(),
            model_resonators_hz: design.axes[i]
                .disturbance
                .resonators
                .iter()
                .map(|r| r.frequency_hz)
                .collect(),
        })
        .collect()
}

fn axis_summary(
    design: &crate::config_design::AxisDesign,
    open: &AxisTrace,
    closed: &AxisTrace,
    random_only: &AxisTrace,
    skip: usize,
    ticks_per_rev: Option<usize>,
) -> AxisSummary {
    let tail = |v: &[f64]| -> Vec<f64> { v.get(skip..).unwrap_or(&[]).to_vec() };
    let (x_open, x_closed) = (tail(&open.displacement_m), tail(&closed.displacement_m));
    let u = tail(&closed.force_applied_n);
    let rms_open = dynamic_rms(&x_open);
    let rms_closed = dynamic_rms(&x_closed);
    let ticks = closed.displacement_m.len().max(1) as f64;
    let intersample = |t: &AxisTrace| {
        intersample_rms(
            t.substep_mean_m.get(skip..).unwrap_or(&[]),
            t.substep_mean_square_m2.get(skip..).unwrap_or(&[]),
        )
    };
    let (is_open, is_closed) = (intersample(open), intersample(closed));
    AxisSummary {
        name: design.name,
        dynamic_displacement_rms_open_m: rms_open,
        dynamic_displacement_rms_closed_m: rms_closed,
        dynamic_displacement_pp_open_m: peak_to_peak(&x_open),
        dynamic_displacement_pp_closed_m: peak_to_peak(&x_closed),
        reduction_percent: reduction(rms_open, rms_closed),
        mean_displacement_open_m: mean(&x_open),
        mean_displacement_closed_m: mean(&x_closed),
        control_force_peak_N: peak_abs(&closed.force_applied_n),
        control_force_rms_N: (u.iter().map(|f| f * f).sum::<f64>() / u.len().max(1) as f64).sqrt(),
        control_force_limit_N: design.force_limit_n,
        saturated_fraction: closed.saturated_ticks as f64 / ticks,
        cutting_force_dynamic_rms_open_N: dynamic_rms(&tail(&open.cutting_force_n)),
        cutting_force_dynamic_rms_closed_N: dynamic_rms(&tail(&closed.cutting_force_n)),
        random_displacement_rms_m: dynamic_rms(&tail(&random_only.displacement_m)),
        surface_open: ticks_per_rev.and_then(|n| roughness(&x_open, n)),
        surface_closed: ticks_per_rev.and_then(|n| roughness(&x_closed, n)),
        intersample_rms_open_m: is_open,
        intersample_rms_closed_m: is_closed,
        intersample_reduction_percent: reduction(is_open, is_closed),
        margins: crate::config_design::margins(design),
        predicted_reduction_percent: None,
        screen_worst: None,
        corner_worst: None,
        faults: Vec::new(),
        edge_rms_open_m: dynamic_rms(&tail(&open.edge_m)),
        edge_rms_closed_m: dynamic_rms(&tail(&closed.edge_m)),
        edge_reduction_percent: reduction(
            dynamic_rms(&tail(&open.edge_m)),
            dynamic_rms(&tail(&closed.edge_m)),
        ),
        chatter_open: None,
        chatter_closed: None,
        detector_open: None,
        detector_closed: None,
    }
}

/// 100 (1 - closed / open), 0 when open is 0.
fn reduction(open: f64, closed: f64) -> f64 {
    if open > 0.0 {
        100.0 * (1.0 - closed / open)
    } else {
        0.0
    }
}

/// The RMS about the mean over every truth step, from each tick's mean and mean square of
/// its steps (all ticks have the same number of steps).
fn intersample_rms(means: &[f64], mean_squares: &[f64]) -> f64 {
    let n = means.len().min(mean_squares.len());
    if n == 0 {
        return 0.0;
    }
    let mean = means[..n].iter().sum::<f64>() / n as f64;
    let mean_square = mean_squares[..n].iter().sum::<f64>() / n as f64;
    (mean_square - mean * mean).max(0.0).sqrt()
}
