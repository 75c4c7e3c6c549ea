//! `lathe-avc simulate`: the study of section 6 on the simulated lathe.

use crate::cli_args::ConfigArg;
use crate::cli_args::{check_output_dir, output_dir, positive_seconds};
use crate::study::{AxisSummary, StudyOptions, Summary, run_study_ramped, write_outputs};
use indicatif::{ProgressBar, ProgressStyle};
use std::fmt::Write;
use std::path::PathBuf;

/// Arguments of `simulate`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimulateArgs {
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// Simulated cutting time per run, s (finite and > 0). `--duration` is the old spelling.
    #[arg(long = "duration-s", visible_alias = "duration", value_name = "SECONDS",
          default_value_t = 2.0, value_parser = positive_seconds, allow_negative_numbers = true)]
    pub duration: f64,
    /// Seed of the disturbance realization (default: the config's `sim.seed`).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Directory for traces, summary.json and figures (created when missing; checked before
    /// the simulation starts).
    #[arg(long, value_name = "DIR", default_value = "out/simulate", value_parser = output_dir)]
    pub out: PathBuf,
    /// Build the simulated lathe from this configuration instead of `--config` (the
    /// controller is still designed from `--config`; the loop rates must agree): e.g. the
    /// nominal design run on a machine described by its commissioned configuration.
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// Print summary.json to stdout instead of the text report.
    #[arg(long)]
    pub json: bool,
    /// Cut at this spindle speed, rev/min (default: `cutting.spindle_speed_rpm`).
    #[arg(long, value_name = "RPM")]
    pub spindle_speed_rpm: Option<f64>,
    /// Cut this deep, mm (default: `cutting.depth_of_cut_mm`, the depth the force model was
    /// identified at; the cutting force scales with the depth).
    #[arg(long, value_name = "MM")]
    pub depth_of_cut_mm: Option<f64>,
    /// Grow the depth linearly from A to B mm over the run (the truth only; not with
    /// `--depth-of-cut-mm`): the summary's verdicts then say at which depth the truth started
    /// to chatter (`onset_depth_mm`) and the detector's at which it saw it.
    #[arg(long, value_name = "A:B", value_parser = crate::study::ramp::DepthRampMm::parse,
          conflicts_with = "depth_of_cut_mm")]
    pub depth_ramp_mm: Option<crate::study::ramp::DepthRampMm>,
    /// With --depth-ramp-mm: cut A mm steadily for this long first, s, then grow the depth to
    /// B mm by the end of --duration-s.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0, requires = "depth_ramp_mm",
          value_parser = crate::cli_args::nonnegative_seconds, allow_negative_numbers = true)]
    pub lead_in_s: f64,
    /// The overlap factor mu, 0..1 (default: `cutting.overlap_factor`; 0 turns the
    /// regeneration off).
    #[arg(long, value_name = "MU")]
    pub overlap: Option<f64>,
}

impl SimulateArgs {
    /// The operation to cut: the configuration's, with the flags given.
    fn cut(&self, config: &crate::config::Config) -> crate::plant::Cut {
        let c = crate::plant::Cut::configured(config);
        crate::plant::Cut {
            depth_of_cut_mm: self.depth_of_cut_mm.unwrap_or(c.depth_of_cut_mm),
            spindle_speed_rpm: self.spindle_speed_rpm.unwrap_or(c.spindle_speed_rpm),
            overlap_factor: self.overlap.unwrap_or(c.overlap_factor),
        }
    }
}

/// Runs the study and writes its files. The output directory is checked before the
/// simulation (the command line's parser checks it too; this covers other callers).
pub fn run(args: &SimulateArgs) -> Result<(), Box<dyn std::error::Error>> {
    check_output_dir(&args.out).map_err(|e| format!("--out: {e}"))?;
    let loaded = args.config.load()?;
    let truth = args
        .truth
        .as_deref()
        .map(crate::config::load_file)
        .transpose()
        .map_err(|e| format!("--truth: {e}"))?;
    let seed = args.seed.unwrap_or(loaded.config.sim.seed);
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% ({eta} left)")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message("simulating");
    let study = run_study_ramped(
        &loaded,
        truth.as_ref(),
        StudyOptions {
            duration_s: args.duration,
            seed,
            cut: Some(args.cut(&truth.as_ref().unwrap_or(&loaded).config)),
        },
        args.depth_ramp_mm
            .map(|r| r.with_lead_in(args.lead_in_s, args.duration))
            .transpose()?,
        &mut |done, total| {
            bar.set_length(total);
            bar.set_position(done);
        },
    )?;
    bar.set_message("writing");
    let files = write_outputs(&study, &args.out)?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&study.summary)?);
    } else {
        print!("{}", render(&study.summary));
        println!(
            "wrote {} files to {}:",
            files.files.len(),
            args.out.display()
        );
        for f in &files.files {
            println!("  {}", f.display());
        }
    }
    Ok(())
}

fn render(s: &Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "study of {}: {} s per run at {} Hz, seed {}, {} augmentation{}",
        s.config,
        s.duration_s,
        s.loop_rate_hz,
        s.seed,
        s.augmentation,
        if s.disturbance_model {
            " + disturbance model"
        } else {
            ""
        }
    );
    if let Some(truth) = &s.truth_config {
        let _ = writeln!(out, "simulated lathe built from {truth}");
    }
    let _ = writeln!(
        out,
        "actuation delay: designed for {:.1} µs ({}), the simulated lathe applies {:.1} µs",
        s.actuation_delay_s * 1e6,
        s.actuation_delay_source,
        s.truth_actuation_delay_s * 1e6
    );
    if !s.fragile_points.is_empty() {
        let _ = writeln!(
            out,
            "FRAGILE design (run refuses it): unstable at {}",
            s.fragile_points.join("; ")
        );
    }
    let _ = writeln!(
        out,
        "microhardness: sigma_s = {:.3} HV, each sample under the tool for {:.1} µs",
        s.microhardness_sigma_s_hv,
        s.microhardness_hold_s * 1e6
    );
    for a in &s.axes {
        render_axis(&mut out, a);
    }
    let t = &s.timing;
    let _ = writeln!(
        out,
        "closed loop simulated at {:.2e} ticks/s ({:.3} s for {} ticks)",
        t.closed_loop_ticks_per_s, t.closed_loop_wall_s, t.closed_loop_ticks
    );
    out
}

/// One axis's block of the study's text summary.
fn render_axis(out: &mut String, a: &AxisSummary) {
    let _ = writeln!(out, "{}:", a.name);
    let _ = writeln!(
        out,
        "  dynamic displacement RMS  {:>10.3} nm open  {:>10.3} nm closed   reduction {:.1} %",
        a.dynamic_displacement_rms_open_m * 1e9,
        a.dynamic_displacement_rms_closed_m * 1e9,
        a.reduction_percent
    );
    let _ = writeln!(
        out,
        "  between samples (RMS)     {:>10.3} nm open  {:>10.3} nm closed   reduction {:.1} %",
        a.intersample_rms_open_m * 1e9,
        a.intersample_rms_closed_m * 1e9,
        a.intersample_reduction_percent
    );
    render_design(out, a);
    for (cycle, code, reason) in &a.faults {
        let _ = writeln!(out, "  FAULT at cycle {cycle} (code {code}): {reason}");
    }
    let _ = writeln!(
        out,
        "  peak-to-peak              {:>10.3} nm open  {:>10.3} nm closed",
        a.dynamic_displacement_pp_open_m * 1e9,
        a.dynamic_displacement_pp_closed_m * 1e9
    );
    let _ = writeln!(
        out,
        "  mean displacement         {:>10.3} nm open  {:>10.3} nm closed",
        a.mean_displacement_open_m * 1e9,
        a.mean_displacement_closed_m * 1e9
    );
    render_forces_and_surface(out, a);
    render_chatter(out, a);
}

/// Whether each run chattered (`study::chatter`'s criterion on the truth's edge).
fn render_chatter(out: &mut String, a: &AxisSummary) {
    let verdict = |c: &Option<crate::study::chatter::Chatter>| match c {
        None => "n/a".to_string(),
        Some(c) if c.detected => format!(
            "CHATTER at {} (growth x{:.2}, out of the cut {:.1} %, on an end stop {:.1} %)",
            c.frequency_hz
                .map_or("an unknown frequency".into(), |f| format!("{f:.0} Hz")),
            c.growth_ratio,
            100.0 * c.out_of_cut_fraction,
            100.0 * c.end_stop_fraction
        ),
        Some(c) => format!("stable (growth x{:.2})", c.growth_ratio),
    };
    let _ = writeln!(
        out,
        "  chatter: open {}, closed {}",
        verdict(&a.chatter_open),
        verdict(&a.chatter_closed)
    );
    let onset = |c: &Option<crate::study::chatter::Chatter>| {
        c.and_then(|c| c.onset_depth_mm.zip(c.onset_s))
            .map(|(d, t)| format!(", the truth's onset at {d:.4} mm ({t:.3} s)"))
            .unwrap_or_default()
    };
    let seen = |d: &Option<crate::study::ramp::Detection>| match d {
        Some(d) if d.detected => format!(
            "CHATTER at {:.3} s{}{}",
            d.time_s.unwrap_or(0.0),
            d.depth_mm.map_or(String::new(), |m| format!(", {m:.4} mm")),
            d.frequency_hz
                .map_or(String::new(), |f| format!(", {f:.0} Hz"))
        ),
        Some(_) => "quiet".to_string(),
        None => "n/a".to_string(),
    };
    let _ = writeln!(
        out,
        "  detector: open {}{}, closed {}{}",
        seen(&a.detector_open),
        onset(&a.chatter_open),
        seen(&a.detector_closed),
        onset(&a.chatter_closed)
    );
}

/// The axis's design figures: margins, predicted reduction, the mismatch screen's worst.
fn render_design(out: &mut String, a: &AxisSummary) {
    let _ = writeln!(
        out,
        "  design: {}",
        crate::commands::design::margins_line(&a.margins)
    );
    if let Some((label, worst, radius)) = &a.screen_worst {
        let worst = match worst {
            Some(w) => format!("{w:.1} %"),
            None if *radius >= 1.0 => format!("UNSTABLE (spectral radius {radius:.5})"),
            None => format!(
                "stable (spectral radius {radius:.5}; no disturbance model to predict with)"
            ),
        };
        let _ = writeln!(
            out,
            "  design: predicted {}, mismatch screen worst {worst} at {label}",
            a.predicted_reduction_percent
                .map_or("n/a".into(), |p| format!("{p:.1} %")),
        );
    }
}

/// The axis's control force, cutting force and surface profile.
fn render_forces_and_surface(out: &mut String, a: &AxisSummary) {
    let _ = writeln!(
        out,
        "  control force peak {:.2} N (limit {:.0} N), RMS {:.2} N, saturated {:.3} % of ticks",
        a.control_force_peak_N,
        a.control_force_limit_N,
        a.control_force_rms_N,
        100.0 * a.saturated_fraction
    );
    let _ = writeln!(
        out,
        "  dynamic cutting force RMS {:.4} N open, {:.4} N closed",
        a.cutting_force_dynamic_rms_open_N, a.cutting_force_dynamic_rms_closed_N
    );
    if let (Some(o), Some(c)) = (a.surface_open, a.surface_closed) {
        let _ = writeln!(
            out,
            "  surface profile Ra {:.2} nm -> {:.2} nm, Rz {:.2} nm -> {:.2} nm ({} revolutions)",
            o.ra_m * 1e9,
            c.ra_m * 1e9,
            o.rz_m * 1e9,
            c.rz_m * 1e9,
            c.revolutions
        );
    }
}
