//! `lathe-avc lobes --out DIR`: the report as lobes.json, the lobes of both tool states per
//! axis as a figure (log depth over speed, the configured cut marked), and each compliance as a
//! tab-separated FRF (frequency Hz, real m/N, imaginary m/N: the columns CutPro and the MAL
//! tools read).

use crate::chatter::{AxisCurves, AxisLobes, LobeOptions, OperatingPoint, axis_curves, finite};
use crate::config::Config;
use crate::config_design::Design;
use lathe_design::chatter::Lobes;
use lathe_design::model::ModelError;
use lathe_plot::{Marker, PanelSpec, write_figure};
use nalgebra::Complex;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The JSON document of `lobes --json` (and `lobes.json`).
#[derive(Debug, Serialize)]
pub struct LobesReport {
    /// The configuration file.
    pub config: String,
    /// "model", "truth" or "frf".
    pub source: &'static str,
    /// How the lobes were computed, in words.
    pub method: &'static str,
    /// What the compliances assume, where that is not the method's (`--frf`: the probe's
    /// FRF as the edge's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub assumption: Option<&'static str>,
    /// Per axis.
    pub axes: Vec<AxisReport>,
    /// With `--time-domain`: the simulated lathe cut at multiples of the limit.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub time_domain: Vec<crate::study::chatter::TimeDomainRun>,
    /// With `--detection`: the online detector on depth ramps through the limit.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub detection: Vec<crate::study::detection::RampCheck>,
    /// With `--false-alarms-s`: the online detector on stable cuts.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub false_alarms: Vec<crate::study::detection::QuietCheck>,
    /// With `--episodes`: the chatter episodes a run reported, where they were cut.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub episodes: Vec<MeasuredEpisode>,
}

/// One chatter episode of a run summary (`run --summary`), placed on the lobes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeasuredEpisode {
    /// "radial" or "tangential".
    pub axis: &'static str,
    /// The spindle speed, rev/min.
    pub spindle_speed_rpm: f64,
    /// The depth of cut, mm.
    pub depth_of_cut_mm: f64,
    /// The chatter frequency, Hz.
    pub frequency_hz: f64,
    /// When it began, s into the run.
    pub start_s: f64,
}

/// One axis of [`LobesReport`].
#[derive(Debug, Serialize)]
pub struct AxisReport {
    /// "radial" or "tangential".
    pub name: &'static str,
    /// mu of the chip thickness: the overlap factor times the regeneration factor.
    pub overlap: f64,
    /// The axis's regeneration (directional) factor.
    pub regeneration_factor: f64,
    /// The passive tool.
    pub passive: StateReport,
    /// The tool with its loop closed.
    pub controlled: StateReport,
    /// Where the controlled compliance comes from, where the source has a choice (`--frf`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controlled_from: Option<&'static str>,
    /// controlled min_depth_limit_mm / passive min_depth_limit_mm.
    pub gain_in_min_depth: f64,
    /// The largest pole modulus of the controlled loop out of the cut: the controlled lobes
    /// hold below 1 (at or above it every controlled limit is 0).
    pub loop_spectral_radius: f64,
    /// The configured cut.
    pub operating_point: OperatingPoint,
    /// With `--screen`: the least depths at every point of the mismatch screen.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub screen: Vec<crate::chatter::ScreenFloor>,
    /// From the truth of a simulated lathe whose spindle's speed wanders: the depths it can
    /// cut at each speed (the least limit over the band it wanders through).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wander: Option<crate::chatter::WanderLobes>,
}

/// One tool state's lobes.
#[derive(Debug, Serialize)]
pub struct StateReport {
    /// The speeds, rev/min.
    pub spindle_speed_rpm: Vec<f64>,
    /// The limiting depth at each, mm (null: stable at any depth).
    pub depth_limit_mm: Vec<Option<f64>>,
    /// The chatter frequency at each, Hz.
    pub chatter_frequency_hz: Vec<Option<f64>>,
    /// The least limit over the grid, mm.
    pub min_depth_limit_mm: f64,
    /// The floor over every speed (the lobes' asymptote at low speed), mm.
    pub floor_depth_mm: f64,
    /// The chatter frequency at the floor, Hz.
    pub floor_frequency_hz: f64,
}

/// The method, as `--json` reports it.
pub const METHOD: &str = "the characteristic equation 1 + b K(jw) G(jw) (1 - mu e^(-jwT)) = 0 swept over the chatter frequency, for each lobe; G the edge's compliance, passive or with the sampled-data P-LQG loop closed (the law K(z), the delayed hold, the exact pulse transfer of the plant; the fundamental of the response), K the force model's stiffness per mm (its feed-through and its sampled states)";

fn state_report(l: &Lobes) -> StateReport {
    StateReport {
        spindle_speed_rpm: l.spindle_speed_rpm.clone(),
        depth_limit_mm: l.depth_limit_mm.iter().map(|v| finite(*v)).collect(),
        chatter_frequency_hz: l.chatter_frequency_hz.iter().map(|v| finite(*v)).collect(),
        min_depth_limit_mm: l.min_depth_limit_mm,
        floor_depth_mm: l.floor_depth_mm,
        floor_frequency_hz: l.floor_frequency_hz,
    }
}

/// The report of computed lobes from `source` ("model", "truth", "frf") with `assumption`.
pub fn report(
    config: &str,
    source: &'static str,
    assumption: Option<&'static str>,
    axes: &[AxisLobes],
) -> LobesReport {
    LobesReport {
        config: config.to_string(),
        source,
        method: METHOD,
        assumption,
        time_domain: Vec::new(),
        detection: Vec::new(),
        false_alarms: Vec::new(),
        episodes: Vec::new(),
        axes: axes
            .iter()
            .map(|a| AxisReport {
                name: a.name,
                overlap: a.overlap,
                regeneration_factor: a.regeneration_factor,
                passive: state_report(&a.passive),
                controlled: state_report(&a.controlled),
                controlled_from: a.controlled_from,
                gain_in_min_depth: a.controlled.min_depth_limit_mm / a.passive.min_depth_limit_mm,
                loop_spectral_radius: a.loop_spectral_radius,
                operating_point: a.operating_point,
                screen: Vec::new(),
                wander: a.wander.clone(),
            })
            .collect(),
    }
}

/// Points of the written FRFs (log-spaced over the chatter band).
const FRF_POINTS: usize = 2000;

/// One axis's compliances for the FRF files, over the band the lobes searched.
pub struct AxisFrf<'a> {
    /// "radial" or "tangential".
    pub name: &'static str,
    /// The chatter frequencies searched, Hz.
    pub band_hz: (f64, f64),
    /// The passive tool's compliance, m/N at a frequency in Hz.
    pub passive: Box<dyn Fn(f64) -> Complex<f64> + 'a>,
    /// The controlled tool's.
    pub controlled: Box<dyn Fn(f64) -> Complex<f64> + 'a>,
}

/// The model's or the truth's compliance curves of both axes (`opts.source`).
pub fn model_curves(
    config: &Config,
    design: &Design,
    opts: &LobeOptions,
) -> Result<Vec<(&'static str, AxisCurves)>, ModelError> {
    config
        .axes
        .iter()
        .into_iter()
        .zip(&design.axes)
        .map(|((name, axis), d)| Ok((name, axis_curves(config, design, axis, d, opts)?)))
        .collect()
}

/// Writes lobes.json, lobes.png/svg and the FRFs of `frfs` into `dir`; returns the files
/// written.
pub fn write_outputs(
    report: &LobesReport,
    axes: &[AxisLobes],
    frfs: &[AxisFrf<'_>],
    dir: &Path,
) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut written = Vec::new();
    let json = dir.join("lobes.json");
    std::fs::write(&json, serde_json::to_string_pretty(report)?)
        .map_err(|e| format!("{}: {e}", json.display()))?;
    written.push(json);
    let specs: Vec<PanelSpec> = axes
        .iter()
        .map(|a| {
            let spec = with_time_domain(panel(a), a.name, &report.time_domain);
            let spec = with_detection(spec, a.name, &report.detection);
            with_episodes(spec, a.name, &report.episodes)
        })
        .collect();
    let panels: Vec<_> = specs.iter().map(PanelSpec::panel).collect();
    let title = format!(
        "Stability lobes ({}): chatter-free depth of cut, passive and controlled",
        report.source
    );
    let (png, svg) = write_figure(&dir.join("lobes"), &title, &panels)?;
    written.extend([png, svg]);
    for a in frfs {
        for (state, g) in [("passive", &a.passive), ("controlled", &a.controlled)] {
            let path = dir.join(format!("frf-{}-{state}.tsv", a.name));
            std::fs::write(&path, frf_tsv(g, a.band_hz))
                .map_err(|e| format!("{}: {e}", path.display()))?;
            written.push(path);
        }
    }
    Ok(written)
}

/// One axis's panel: both states' limits on a log depth axis, the configured cut marked.
fn panel(a: &AxisLobes) -> PanelSpec {
    let o = &a.operating_point;
    let mut series = vec![
        ("passive tool".into(), a.passive.depth_limit_mm.clone()),
        (
            "with the P-LQG loop".into(),
            a.controlled.depth_limit_mm.clone(),
        ),
    ];
    if let Some(w) = &a.wander {
        let curve = |v: &[Option<f64>]| v.iter().map(|b| b.unwrap_or(f64::INFINITY)).collect();
        let band = 100.0 * w.band_fraction;
        series.push((
            format!("passive, the speed wandering +/- {band:.1} %"),
            curve(&w.passive_depth_limit_mm),
        ));
        series.push((
            format!("with the loop, wandering +/- {band:.1} %"),
            curve(&w.controlled_depth_limit_mm),
        ));
    }
    PanelSpec {
        title: format!(
            "{}: mu = {:.2}; passive floor {:.3} mm, controlled {:.3} mm",
            a.name, a.overlap, a.passive.floor_depth_mm, a.controlled.floor_depth_mm
        ),
        x_label: "spindle speed [rev/min]".into(),
        y_label: "limiting depth of cut b_lim [mm]".into(),
        x: a.passive.spindle_speed_rpm.clone(),
        series,
        limits: vec![(
            o.depth_of_cut_mm,
            format!("configured depth {} mm", o.depth_of_cut_mm),
        )],
        vlines: vec![(
            o.spindle_speed_rpm,
            format!("configured speed {:.0} rev/min", o.spindle_speed_rpm),
        )],
        log_y: true,
        // Room above the controlled limit for the legend.
        y_fixed: depth_range(a),
        ..PanelSpec::default()
    }
}

/// The depths drawn: from half the passive floor to 30 times the highest limit (the legend's
/// room; None when a state has no finite limit).
fn depth_range(a: &AxisLobes) -> Option<(f64, f64)> {
    let finite = |v: &[f64]| {
        v.iter()
            .copied()
            .filter(|d| d.is_finite() && *d > 0.0)
            .collect::<Vec<_>>()
    };
    let lo = finite(&a.passive.depth_limit_mm)
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let hi = finite(&a.controlled.depth_limit_mm)
        .into_iter()
        .chain(finite(&a.passive.depth_limit_mm))
        .fold(0.0, f64::max);
    (lo.is_finite() && hi > lo).then_some((0.5 * lo, 30.0 * hi))
}

/// `spec` with the time-domain runs of `axis` marked: circles where the cut was stable,
/// crosses where it chattered.
fn with_time_domain(
    mut spec: PanelSpec,
    axis: &str,
    runs: &[crate::study::chatter::TimeDomainRun],
) -> PanelSpec {
    for t in runs.iter().filter(|t| t.axis == axis) {
        let (label, marker) = if t.chatter.detected {
            ("simulated lathe chatters", Marker::Cross)
        } else {
            ("simulated lathe stable", Marker::Circle)
        };
        spec.points.push((
            t.spindle_speed_rpm,
            t.depth_of_cut_mm,
            label.to_string(),
            marker,
        ));
    }
    spec
}

/// `spec` with the detection ramps of `axis` marked: a cross at the depth where the detector
/// declared chatter (on a ramp through the limit, the depth the cut reached before anyone was
/// told).
fn with_detection(
    mut spec: PanelSpec,
    axis: &str,
    runs: &[crate::study::detection::RampCheck],
) -> PanelSpec {
    for r in runs.iter().filter(|r| r.axis == axis) {
        if let Some(depth) = r.detected_depth_mm {
            let label = format!("detector declared chatter ({}, depth ramp)", r.state);
            spec.points
                .push((r.spindle_speed_rpm, depth, label, Marker::Cross));
        }
    }
    spec
}

/// `spec` with a run's chatter episodes on `axis` marked (where the machine chattered).
fn with_episodes(mut spec: PanelSpec, axis: &str, episodes: &[MeasuredEpisode]) -> PanelSpec {
    for e in episodes.iter().filter(|e| e.axis == axis) {
        spec.points.push((
            e.spindle_speed_rpm,
            e.depth_of_cut_mm,
            "chatter episode of the run".to_string(),
            Marker::Cross,
        ));
    }
    spec
}

/// The chatter episodes of the run summary `path` (`run --summary`), per axis.
pub fn read_episodes(path: &Path) -> Result<Vec<MeasuredEpisode>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let per_axis = json["chatter"]["episodes"].as_array().ok_or_else(|| {
        format!(
            "{}: no chatter.episodes (not a run summary of this version, or the detector was off)",
            path.display()
        )
    })?;
    let mut out = Vec::new();
    for (axis, episodes) in lathe_hal::Axis::ALL.iter().zip(per_axis) {
        for (k, e) in episodes.as_array().into_iter().flatten().enumerate() {
            let field = |name: &str| {
                e[name].as_f64().ok_or_else(|| {
                    format!(
                        "{}: chatter.episodes[{}][{k}].{name}: expected a number",
                        path.display(),
                        axis.index()
                    )
                })
            };
            out.push(MeasuredEpisode {
                axis: axis.name(),
                spindle_speed_rpm: field("spindle_speed_rpm")?,
                depth_of_cut_mm: field("depth_of_cut_mm")?,
                frequency_hz: field("frequency_hz")?,
                start_s: field("start_s")?,
            });
        }
    }
    Ok(out)
}

/// The compliance as tab-separated frequency \[Hz\], real \[m/N\], imaginary \[m/N\].
pub fn frf_tsv(g: &dyn Fn(f64) -> Complex<f64>, (lo, hi): (f64, f64)) -> String {
    let mut out = String::from("# frequency_Hz\treal_m_per_N\timaginary_m_per_N\n");
    for i in 0..FRF_POINTS {
        let f = lo * (hi / lo).powf(i as f64 / (FRF_POINTS - 1) as f64);
        let v = g(f);
        let _ = writeln!(out, "{f:.6}\t{:.9e}\t{:.9e}", v.re, v.im);
    }
    out
}
