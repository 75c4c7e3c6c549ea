//! `lathe-avc lobes`: per axis the stability lobes, the limiting depth of cut over spindle
//! speed, of the passive tool and of the tool with its P-LQG loop closed, and the configured
//! cut against them.

use crate::chatter::{AxisLobes, LobeOptions, LobeSource, lobes};
use crate::cli_args::{ConfigArg, output_dir};
use crate::commission;
use crate::config::LoadedConfig;
use crate::config_design::Design;
use crate::pipelines::lobes::{AxisFrf, LobesReport, model_curves, report, write_outputs};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// `lathe-avc lobes`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("cuts").args(["time_domain", "detection"]).multiple(true)))]
#[command(group(clap::ArgGroup::new("detector_runs").args(["detection", "false_alarms_s"]).multiple(true)))]
pub struct LobesArgs {
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// Take the tool from the simulated lathe's truth (the `[sim]` mismatch factors, the tool
    /// modes, the actuator's hysteresis and the truth's delay) instead of the design model;
    /// where its spindle's speed wanders (`sim.spindle_speed_wander`), also the depths it can
    /// cut: at each speed the least limit over the speeds it wanders through (`wander`, and two
    /// more curves on the figure).
    #[arg(long, conflicts_with = "frf")]
    pub truth: bool,
    /// Take the compliances from a commissioned machine: `commission`'s report.json (the
    /// probe's FRF as the edge's compliance; the controlled one measured with
    /// `commission --closed-loop`, else the configuration's law on the measured plant).
    #[arg(long, value_name = "REPORT.json")]
    pub frf: Option<PathBuf>,
    /// The overlap factor mu, 0..1 (default: `cutting.overlap_factor`).
    #[arg(long, value_name = "MU", value_parser = overlap)]
    pub overlap: Option<f64>,
    /// The spindle speeds, FIRST:LAST in rev/min.
    #[arg(long, value_name = "FIRST:LAST", default_value = "300:8000", value_parser = speed_range)]
    pub speeds_rpm: (f64, f64),
    /// Speeds in the grid (evenly spaced, at least 2).
    #[arg(long, value_name = "N", default_value_t = 2000, value_parser = clap::value_parser!(u32).range(2..=200_000))]
    pub points: u32,
    /// Also the least chatter-free depths at every point of the design's mismatch screen (the
    /// law on each perturbed truth; not with --frf, whose tool is the measured one).
    #[arg(long, conflicts_with = "frf")]
    pub screen: bool,
    /// With --truth: cut the simulated lathe at 0.9 and 1.1 times the limit at each of
    /// --check-speeds-rpm, passive (20 s) and controlled (5 s), both axes, and report whether
    /// it chattered (marked on the figure): where the simulated lathe starts to chatter against
    /// the lobes.
    #[arg(long, requires = "truth")]
    pub time_domain: bool,
    /// The speeds of --time-domain, rev/min, comma-separated.
    #[arg(
        long,
        value_name = "RPM,...",
        value_delimiter = ',',
        default_value = "600,1500,2200,3500,5000,8000",
        requires = "cuts"
    )]
    pub check_speeds_rpm: Vec<f64>,
    /// With --truth: ramp each axis's depth from 0.5 to 1.5 times its limit (with a wandering
    /// spindle, the least over the speeds it wanders through) at each of
    /// --check-speeds-rpm, passive and controlled (over --ramp-s, after --lead-in-s at the
    /// start depth), the online chatter detector (`[chatter]`) on the probe: where the truth
    /// started to chatter against the lobes, and how late the detector told (marked on the
    /// figure).
    #[arg(long, requires = "truth")]
    pub detection: bool,
    /// How long each ramp of --detection grows, s: the slower the ramp, the slower chatter
    /// grows just past the limit, and the later any detector can see it.
    #[arg(long, value_name = "SECONDS", default_value_t = 20.0, requires = "detection", value_parser = crate::cli_args::positive_seconds)]
    pub ramp_s: f64,
    /// How long each ramp of --detection cuts its start depth first, s: a steady lead-in over
    /// which the detector learns the stable cut (it arms 2.5 s after the start), so that a
    /// short ramp can be cut.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0, requires = "detection", value_parser = crate::cli_args::nonnegative_seconds, allow_negative_numbers = true)]
    pub lead_in_s: f64,
    /// With --truth: cut stably at 0.8 times the cut's limit (the lower axis's; with a wandering
    /// spindle, the least over the speeds it wanders through) for SECONDS at
    /// each of --quiet-speeds-rpm, passive and controlled, and count the detector's episodes
    /// (each a false alarm); each run also reports the speed the detector took the spindle's
    /// harmonics out at by its end, and when and how often it refined it. An hour of one run
    /// takes about a minute.
    #[arg(long, value_name = "SECONDS", requires = "truth", value_parser = crate::cli_args::positive_seconds)]
    pub false_alarms_s: Option<f64>,
    /// The speeds of --false-alarms-s, rev/min, comma-separated.
    #[arg(
        long,
        value_name = "RPM,...",
        value_delimiter = ',',
        default_value = "800,1500,2500,4000,6000",
        requires = "false_alarms_s"
    )]
    pub quiet_speeds_rpm: Vec<f64>,
    /// Seed of the disturbances (microhardness, machine modes, probe noise) in --detection and
    /// --false-alarms-s (needs one of them): another seed is another workpiece.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 1,
        requires = "detector_runs"
    )]
    pub seed: u64,
    /// The detector is told the spindle speed this fraction off in --detection and
    /// --false-alarms-s (needs one of them; 0.05: 5 % fast, as a CNC's word can be), -0.3..0.3.
    #[arg(long, value_name = "FRACTION", default_value_t = 0.0, value_parser = speed_error, allow_negative_numbers = true, requires = "detector_runs")]
    pub detector_speed_error: f64,
    /// Mark the chatter episodes of a run summary (`run --summary FILE`: each episode's speed
    /// and depth) on the lobes, so that a shop sees its measured cuts beside the prediction.
    #[arg(long, value_name = "SUMMARY.json")]
    pub episodes: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write lobes.json, the figures (lobes.png, lobes.svg) and each axis's compliance as a
    /// tab-separated FRF (`frf-<axis>-<state>.tsv`: frequency Hz, real and imaginary m/N) into
    /// DIR (created when missing).
    #[arg(long, value_name = "DIR", value_parser = output_dir)]
    pub out: Option<PathBuf>,
}

fn overlap(text: &str) -> Result<f64, String> {
    let mu: f64 = text
        .trim()
        .parse()
        .map_err(|e| format!("{text:?} is not a number: {e}"))?;
    if (0.0..=1.0).contains(&mu) {
        Ok(mu)
    } else {
        Err(format!(
            "{mu} is outside 0..1 (0: no overlap, 1: each revolution cuts the whole surface)"
        ))
    }
}

fn speed_error(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(e) if (-0.3..=0.3).contains(&e) => Ok(e),
        Ok(e) => Err(format!(
            "{e}: expected a fraction within -0.3..0.3 (0.05: 5 % fast)"
        )),
        Err(e) => Err(format!("{text:?} is not a fraction: {e}")),
    }
}

fn speed_range(text: &str) -> Result<(f64, f64), String> {
    let (a, b) = text
        .split_once(':')
        .ok_or_else(|| format!("{text:?}: expected FIRST:LAST in rev/min, e.g. 300:8000"))?;
    let parse = |s: &str| {
        s.trim()
            .parse::<f64>()
            .map_err(|e| format!("{s:?} is not a speed in rev/min: {e}"))
    };
    let (lo, hi) = (parse(a)?, parse(b)?);
    if lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo {
        Ok((lo, hi))
    } else {
        Err(format!("{text}: expected 0 < FIRST < LAST rev/min"))
    }
}

/// The text summary.
pub fn render(r: &LobesReport, elapsed_s: f64) -> String {
    let mut out = String::new();
    let (first, last, n) = r.axes.first().map_or((0.0, 0.0, 0), |a| {
        let s = &a.passive.spindle_speed_rpm;
        (s[0], s[s.len() - 1], s.len())
    });
    let _ = writeln!(
        out,
        "stability lobes of {} ({}), {n} speeds {first:.0}-{last:.0} rev/min, in {:.1} ms",
        r.config,
        r.source,
        elapsed_s * 1e3
    );
    if let Some(assumption) = r.assumption {
        let _ = writeln!(out, "passive: {assumption}");
    }
    for a in &r.axes {
        axis_lines(&mut out, a);
        time_domain_and_screen_lines(&mut out, r, a);
    }
    for q in &r.false_alarms {
        let _ = writeln!(
            out,
            "stable cut: {:<10} {:>5.0} rev/min (detector told {:.0}), 0.8 x {:.4} mm for {} s: {} false alarms, peak severity {:.2}; harmonics out at {:.1} rev/min ({})",
            q.state,
            q.spindle_speed_rpm,
            q.detector_speed_rpm,
            q.depth_limit_mm,
            q.duration_s,
            q.run.false_alarms,
            q.run.peak_severity,
            q.run.final_detector_speed_rpm,
            match (q.run.speed_refined, q.run.refined_after_s) {
                (_, None) => "never refined".to_string(),
                (now, Some(t)) => format!(
                    "{}, refined first after {t:.1} s, {} changes of source",
                    if now {
                        "refined"
                    } else {
                        "the told speed at the end"
                    },
                    q.run.speed_source_changes
                ),
            }
        );
    }
    out
}

/// One axis's lobes and operating point, for [`render`].
fn axis_lines(out: &mut String, a: &crate::pipelines::lobes::AxisReport) {
    let o = &a.operating_point;
    let _ = writeln!(
        out,
        "{}: mu = {:.2} (regeneration factor {:.2})",
        a.name, a.overlap, a.regeneration_factor
    );
    if let Some(from) = a.controlled_from {
        let _ = writeln!(out, "  controlled: {from}");
    }
    for (label, s) in [("passive", &a.passive), ("controlled", &a.controlled)] {
        let _ = writeln!(
            out,
            "  {label:<10} b_lim min {:.4} mm over the grid, floor {:.4} mm at {:.1} Hz",
            s.min_depth_limit_mm, s.floor_depth_mm, s.floor_frequency_hz
        );
    }
    if a.loop_spectral_radius >= 1.0 {
        let _ = writeln!(
            out,
            "  the controlled loop is unstable out of the cut (spectral radius {:.4}): no depth is chatter-free",
            a.loop_spectral_radius
        );
    } else {
        let _ = writeln!(
            out,
            "  the loop buys {:.1}x the passive tool's least chatter-free depth",
            a.gain_in_min_depth
        );
    }
    let _ = writeln!(
        out,
        "  at {:.0} rev/min and {} mm: passive limit {:.4} mm ({}), controlled {:.4} mm ({}, margin {:.2})",
        o.spindle_speed_rpm,
        o.depth_of_cut_mm,
        o.depth_limit_passive_mm,
        if o.margin_passive < 1.0 {
            "chatters"
        } else {
            "stable"
        },
        o.depth_limit_controlled_mm,
        if o.margin_controlled < 1.0 {
            "chatters"
        } else {
            "stable"
        },
        o.margin_controlled
    );
    if let Some(w) = &a.wander {
        let mm = |v: Option<f64>| v.map_or("any depth".to_string(), |v| format!("{v:.4} mm"));
        let _ = writeln!(
            out,
            "  the spindle wandering +/- {:.2} %: at {:.0} rev/min it can cut passive {}, controlled {} (the least limit over the speeds it wanders through)",
            100.0 * w.band_fraction,
            o.spindle_speed_rpm,
            mm(w.at_configured_speed_mm[0]),
            mm(w.at_configured_speed_mm[1])
        );
    }
}

/// One axis's time-domain runs, detector ramps and screen points, for [`render`].
fn time_domain_and_screen_lines(
    out: &mut String,
    r: &LobesReport,
    a: &crate::pipelines::lobes::AxisReport,
) {
    for t in r.time_domain.iter().filter(|t| t.axis == a.name) {
        let _ = writeln!(
            out,
            "  time domain: {:<10} {:>5.0} rev/min, {:.2} x {:.4} mm: {} (growth {:.2}{})",
            t.state,
            t.spindle_speed_rpm,
            t.factor,
            t.depth_limit_mm,
            if t.chatter.detected {
                "chatters"
            } else {
                "stable"
            },
            t.chatter.growth_ratio,
            t.chatter
                .frequency_hz
                .map_or(String::new(), |f| format!(", {f:.0} Hz"))
        );
    }
    let ramps: Vec<_> = r.detection.iter().filter(|d| d.axis == a.name).collect();
    if let Some(d) = ramps.first() {
        let lead_in_s = d.ramp_mm.lead_in_s;
        let _ = writeln!(
            out,
            "  ramps: {:.1} to {:.1} x the limit over {:.1} s, after {lead_in_s:.1} s at the start depth",
            crate::study::detection::RAMP_FROM,
            crate::study::detection::RAMP_TO,
            d.duration_s - lead_in_s,
        );
    }
    for d in ramps {
        let _ = writeln!(out, "  {}", render_ramp(d));
    }
    episode_lines(out, r, a);
    for f in &a.screen {
        let _ = writeln!(
            out,
            "  screen {:<18} passive {:.4} mm, controlled {:.4} mm ({:.1}x)",
            f.point,
            f.passive_min_depth_mm,
            f.controlled_min_depth_mm,
            f.controlled_min_depth_mm / f.passive_min_depth_mm
        );
    }
}

/// A run's chatter episodes on `a` (`--episodes`), with the limits at their speed.
fn episode_lines(out: &mut String, r: &LobesReport, a: &crate::pipelines::lobes::AxisReport) {
    for e in r.episodes.iter().filter(|e| e.axis == a.name) {
        let limit = |l: &crate::pipelines::lobes::StateReport| {
            at_speed(l, e.spindle_speed_rpm).map_or("-".into(), |v| format!("{v:.4} mm"))
        };
        let _ = writeln!(
            out,
            "  run's chatter episode at {:.3} s: {:.0} rev/min, {:.4} mm, {:.0} Hz (limits there: passive {}, controlled {})",
            e.start_s,
            e.spindle_speed_rpm,
            e.depth_of_cut_mm,
            e.frequency_hz,
            limit(&a.passive),
            limit(&a.controlled)
        );
    }
}

/// The limit of `l` at the grid speed nearest `rpm`, mm.
fn at_speed(l: &crate::pipelines::lobes::StateReport, rpm: f64) -> Option<f64> {
    let k = l
        .spindle_speed_rpm
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - rpm).abs().total_cmp(&(b.1 - rpm).abs()))?
        .0;
    l.depth_limit_mm.get(k).copied().flatten()
}

/// One ramp's line: the truth's onset against the lobes, the detector's latency.
fn render_ramp(d: &crate::study::detection::RampCheck) -> String {
    let mm = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4} mm"));
    let latency = match (d.latency_s, d.latency_revolutions) {
        (Some(s), Some(rev)) => format!("{:+.3} s ({rev:+.1} rev)", s),
        _ => "-".to_string(),
    };
    let range = match d.truth_onset_range_s {
        [Some(a), Some(b)] => format!(", {a:.2} to {b:.2} s"),
        _ => String::new(),
    };
    format!(
        "ramp: {:<10} {:>5.0} rev/min, limit {:.4} mm: truth onset {} ({}{range}), detected at {} {}, {} Hz: {}",
        d.state,
        d.spindle_speed_rpm,
        d.depth_limit_mm,
        mm(d.truth_onset_depth_mm),
        d.onset_error_percent
            .map_or("-".to_string(), |e| format!("{e:+.1} %")),
        mm(d.detected_depth_mm),
        latency,
        d.frequency_hz
            .map_or("-".to_string(), |f| format!("{f:.0}")),
        if d.meets_targets {
            "meets the targets"
        } else {
            "misses"
        }
    )
}

/// Computes and prints the lobes, and writes the files of `--out`.
pub fn run(args: &LobesArgs) -> Result<(), Box<dyn std::error::Error>> {
    let loaded = args.config.load()?;
    let design = crate::config_design::design(&loaded.config)?;
    let source = if args.truth {
        LobeSource::Truth
    } else {
        LobeSource::Model
    };
    let opts = LobeOptions {
        source,
        overlap: args.overlap,
        speeds_rpm: (args.speeds_rpm.0, args.speeds_rpm.1, args.points as usize),
    };
    let written = match &args.frf {
        Some(path) => from_frf(args, &loaded, &design, &opts, path)?,
        None => from_model(args, &loaded, &design, &opts)?,
    };
    for f in written {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}

/// Prints the report of `axes` (computed in `elapsed_s`) as `--json` asks.
fn print(args: &LobesArgs, r: &LobesReport, elapsed_s: f64) -> Result<(), serde_json::Error> {
    if args.json {
        println!("{}", serde_json::to_string_pretty(r)?);
    } else {
        print!("{}", render(r, elapsed_s));
    }
    Ok(())
}

/// The lobes of the model or the truth (`opts.source`); the files of `--out`.
fn from_model(
    args: &LobesArgs,
    loaded: &LoadedConfig,
    design: &Design,
    opts: &LobeOptions,
) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    let started = std::time::Instant::now();
    let axes = lobes(&loaded.config, design, opts)?;
    let elapsed = started.elapsed().as_secs_f64();
    let mut r = report(&loaded.source_name, opts.source.as_str(), None, &axes);
    if args.time_domain {
        eprintln!(
            "cutting the simulated lathe at 0.9 and 1.1 times the limit at {} speeds ...",
            args.check_speeds_rpm.len()
        );
        r.time_domain = crate::study::chatter::time_domain_check(
            loaded,
            design,
            &args.check_speeds_rpm,
            &[0.9, 1.1],
        )?;
    }
    detection_checks(args, loaded, &mut r)?;
    if let Some(path) = &args.episodes {
        r.episodes = crate::pipelines::lobes::read_episodes(path)?;
    }
    if args.screen {
        for (i, a) in r.axes.iter_mut().enumerate() {
            a.screen = crate::chatter::screen_floors(&loaded.config, design, i, opts)
                .map_err(|e| format!("{}: the screen's lobes: {e}", a.name))?;
        }
    }
    print(args, &r, elapsed)?;
    let Some(dir) = &args.out else {
        return Ok(Vec::new());
    };
    let curves = model_curves(&loaded.config, design, opts)?;
    let frfs: Vec<AxisFrf<'_>> = curves
        .iter()
        .map(|(name, c)| AxisFrf {
            name,
            band_hz: c.band_hz,
            passive: Box::new(|f| c.passive_compliance.at(f)),
            controlled: Box::new(|f| c.controlled_compliance.at(f)),
        })
        .collect();
    write_outputs(&r, &axes, &frfs, dir)
}

/// The detector's checks `args` asks for, into `r`.
fn detection_checks(
    args: &LobesArgs,
    loaded: &LoadedConfig,
    r: &mut LobesReport,
) -> Result<(), Box<dyn std::error::Error>> {
    use crate::study::detection::{DetectionOptions, quiet_checks, ramp_checks};
    let opts = DetectionOptions {
        speed_error: args.detector_speed_error,
        ramp_s: args.ramp_s,
        lead_in_s: args.lead_in_s,
        seed: args.seed,
    };
    let mut progress = |what: &str| eprintln!("  {what} ...");
    if args.detection {
        eprintln!(
            "ramping each axis through its limit at {} speeds ...",
            args.check_speeds_rpm.len()
        );
        r.detection = ramp_checks(loaded, &args.check_speeds_rpm, &opts, &mut progress)?;
    }
    if let Some(seconds) = args.false_alarms_s {
        eprintln!(
            "cutting stably at 0.8 x the limit for {seconds} s at {} speeds ...",
            args.quiet_speeds_rpm.len()
        );
        r.false_alarms = quiet_checks(
            loaded,
            &args.quiet_speeds_rpm,
            0.8,
            seconds,
            &opts,
            &mut progress,
        )?;
    }
    Ok(())
}

/// The lobes of the commissioned machine of `path`; the files of `--out`.
fn from_frf(
    args: &LobesArgs,
    loaded: &LoadedConfig,
    design: &Design,
    opts: &LobeOptions,
    path: &Path,
) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    let measured = commission::lobes::read(path)?;
    let started = std::time::Instant::now();
    let computed = commission::lobes::frf_lobes(&loaded.config, design, &measured, path, opts)?;
    let elapsed = started.elapsed().as_secs_f64();
    let axes: Vec<AxisLobes> = computed.iter().map(|(a, _)| a.clone()).collect();
    let mut r = report(
        &loaded.source_name,
        "frf",
        Some(commission::lobes::ASSUMPTION),
        &axes,
    );
    if let Some(path) = &args.episodes {
        r.episodes = crate::pipelines::lobes::read_episodes(path)?;
    }
    print(args, &r, elapsed)?;
    let Some(dir) = &args.out else {
        return Ok(Vec::new());
    };
    let frfs: Vec<AxisFrf<'_>> = computed
        .iter()
        .map(|(a, g)| AxisFrf {
            name: a.name,
            band_hz: g.passive.band_hz(),
            passive: Box::new(|f| g.passive.at(f)),
            controlled: Box::new(|f| g.controlled.at(f)),
        })
        .collect();
    write_outputs(&r, &axes, &frfs, dir)
}
