//! `lathe-avc commission`: measures the machine through the HAL and writes the controller's
//! model (see [`crate::commission`]).

use crate::cli_args::ConfigArg;
use crate::cli_args::{check_output_dir, output_dir, positive_seconds};
use crate::commission::{
    CommissionError, CommissionOptions, Commissioning, DEFAULT_QUIET_S, Passive, Record,
    commission, output,
};
use crate::config::LoadedConfig;
use indicatif::{ProgressBar, ProgressStyle};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `commission`.
#[derive(Debug, Clone, clap::Args)]
pub struct CommissionArgs {
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// Directory for plant.toml, report.json and the figures (created when missing; checked
    /// before anything moves).
    #[arg(long, value_name = "DIR", default_value = "out/commission", value_parser = output_dir)]
    pub out: PathBuf,
    /// Which axes to excite and fit.
    #[arg(long, value_enum, default_value = "both")]
    pub axis: AxisSelection,
    /// Peak excitation force per axis, N (default a quarter of the force limit; never above
    /// it). The stroke bound may lower it: the plan keeps the predicted displacement within
    /// half the stroke guard.
    #[arg(long, value_name = "N")]
    pub amplitude_n: Option<f64>,
    /// Measured excitation time, s (rounded to whole periods of the multisine; default 8
    /// periods). `--duration` is the same.
    #[arg(long = "duration-s", visible_alias = "duration", value_name = "SECONDS",
          value_parser = positive_seconds, allow_negative_numbers = true)]
    pub duration_s: Option<f64>,
    /// Confirm that the spindle is stopped and the tool out of the cut. Required on the
    /// SocketCAN backend: commissioning excites the tool.
    #[arg(long)]
    pub spindle_stopped: bool,
    /// A passive record for the disturbance model: SECONDS of cutting with the controller off
    /// (the simulated backend), or a FILE recorded earlier on the machine (`monitor --csv` of
    /// a cut under `run --passive`, or a `simulate` traces-radial.csv).
    #[arg(long, value_name = "SECONDS|FILE")]
    pub passive_record: Option<String>,
    /// Inject a fault into the simulated backend (as `run --sim-fault`), e.g.
    /// `dropout:radial@30000`: rehearses the abort (zero force, the partial record kept). The
    /// cycles count over the whole commissioning: with `--closed-loop`, the closed-loop run's
    /// follow the open-loop run's.
    #[arg(long = "sim-fault", value_name = "SPEC", value_parser = crate::commands::run::parse_sim_fault)]
    pub sim_faults: Vec<lathe_hal::sim::ScheduledFault>,
    /// After the open-loop run, run the configuration's P-LQG law (a design `run` accepts)
    /// with the multisine added to its command and measure the controlled tool's compliance
    /// (report.json's `closed_loop`, `closed-loop-<axis>` figures); the same safety rules.
    #[arg(long)]
    pub closed_loop: bool,
    /// Print report.json to stdout instead of the text summary.
    #[arg(long)]
    pub json: bool,
}

/// The axes on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AxisSelection {
    /// x, depth of cut, only.
    Radial,
    /// y, cutting direction, only.
    Tangential,
    /// Both at once (interleaved lines: one run measures both).
    Both,
}

impl AxisSelection {
    fn axes(self) -> [bool; 2] {
        match self {
            AxisSelection::Radial => [true, false],
            AxisSelection::Tangential => [false, true],
            AxisSelection::Both => [true, true],
        }
    }
}

/// `--passive-record`: a number of seconds, or a file.
fn passive_of(text: &str) -> Result<Passive, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 => Ok(Passive::Seconds(s)),
        Ok(s) => Err(format!(
            "--passive-record {s}: expected seconds (finite, > 0) or a file"
        )),
        Err(_) => {
            let path = PathBuf::from(text);
            if path.is_file() {
                Ok(Passive::File(path))
            } else {
                Err(format!(
                    "--passive-record {text}: neither a number of seconds nor a file that exists"
                ))
            }
        }
    }
}

/// Runs the command; returns the exit code (0, or 2 when the supervisor aborted the run).
pub fn run(args: &CommissionArgs) -> Result<u8, Box<dyn std::error::Error>> {
    check_output_dir(&args.out).map_err(|e| format!("--out: {e}"))?;
    let loaded = args.config.load()?;
    let options = CommissionOptions {
        axes: args.axis.axes(),
        amplitude_n: args.amplitude_n,
        duration_s: args.duration_s,
        spindle_stopped: args.spindle_stopped,
        passive: args.passive_record.as_deref().map(passive_of).transpose()?,
        quiet_s: DEFAULT_QUIET_S,
        sim_faults: args.sim_faults.clone(),
        closed_loop: args.closed_loop,
    };
    let bar = progress_bar();
    let result = commission(&loaded, &options, &mut |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    });
    bar.finish_and_clear();
    let date = crate::identify::output::today_utc();
    match result {
        Ok(c) => {
            let written = output::write_all(&args.out, &loaded, &c, &date)?;
            if args.json {
                let report = output::report(&loaded, &c, &date);
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", summary(&c, &written.files));
            }
            Ok(0)
        }
        Err(CommissionError::Aborted {
            run,
            cycle,
            reason,
            partial,
        }) => {
            let path = args.out.join("partial-record.csv");
            write_partial(&path, &loaded, &partial)?;
            eprintln!(
                "error: the supervisor latched a fault at cycle {cycle} of the {run} run ({reason}): the excitation stopped with zero force; the record up to then is in {}",
                path.display()
            );
            Ok(crate::realtime::EXIT_FAULTED)
        }
        Err(e) => Err(e.into()),
    }
}

fn progress_bar() -> ProgressBar {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("commissioning [{bar:40}] {percent:>3}% ({eta} left)")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// The text summary: per axis the configured and the measured values with their intervals.
fn summary(c: &Commissioning, files: &[PathBuf]) -> String {
    let mut s = String::new();
    let (delay, ci) = c.delay_s();
    let _ = writeln!(
        s,
        "commissioned on the {} backend: {:.1} s of machine time ({} lines per axis, {} periods of {} samples){}",
        c.backend,
        c.machine_time_s,
        c.excitation.lines.iter().map(Vec::len).max().unwrap_or(0),
        c.excitation.measured_periods,
        c.excitation.period,
        if c.passive_s > 0.0 {
            format!(", passive record {:.1} s", c.passive_s)
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        s,
        "  actuation delay      {:>12.3} us  +/- {:.3} us (95 %)",
        delay * 1e6,
        ci * 1e6
    );
    if let Some((excitation, limited)) = &c.closed_loop {
        let _ = writeln!(
            s,
            "  closed loop: the law ran with the excitation added (peak {:.1} / {:.1} N, at most {:.0} / {:.0} nm RMS), the limits cut {limited} cycles",
            excitation.peak_force_n[0],
            excitation.peak_force_n[1],
            1e9 * excitation.worst_displacement_m[0]
                / crate::commission::excitation::DISPLACEMENT_CREST,
            1e9 * excitation.worst_displacement_m[1]
                / crate::commission::excitation::DISPLACEMENT_CREST,
        );
    }
    for a in &c.axes {
        axis_summary(&mut s, a);
    }
    let _ = writeln!(s, "wrote {} files:", files.len());
    for f in files {
        let _ = writeln!(s, "  {}", f.display());
    }
    let plant = files
        .first()
        .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()));
    let _ = writeln!(
        s,
        "use it: add include = [{:?}] to the configuration (or a path relative to it), then `lathe-avc check` and `lathe-avc design`",
        plant.map_or("plant.toml".into(), |p| p.display().to_string())
    );
    s
}

/// One axis's lines of the summary: the fitted values against the configured ones.
fn axis_summary(s: &mut String, a: &crate::commission::AxisCommissioning) {
    let f = &a.fit;
    let _ = writeln!(
        s,
        "{} (fit: {} lines, reduced chi-square {:.2}):",
        a.axis.name(),
        f.lines,
        f.reduced_chi_square
    );
    let row =
        |s: &mut String, what: &str, unit: &str, e: crate::commission::fit::Estimate, was: f64| {
            let _ = writeln!(
                s,
                "  {what:<20} {:>12.6e} {unit:<6} +/- {:.2} %   configured {was:.6e} ({:+.1} %)",
                e.value,
                100.0 * e.ci95 / e.value.abs().max(f64::MIN_POSITIVE),
                100.0 * (e.value / was - 1.0)
            );
        };
    row(s, "mass", "kg", f.mass_kg, a.configured.tool.mass_kg);
    row(
        s,
        "stiffness",
        "N/m",
        f.stiffness_N_per_m,
        a.configured.tool.stiffness_n_per_m,
    );
    row(
        s,
        "damping",
        "N s/m",
        f.damping_N_s_per_m,
        a.configured.tool.damping_n_s_per_m,
    );
    let _ = writeln!(
        s,
        "  delay (this axis)    {:>12.3} us  +/- {:.3} us",
        f.delay_s.value * 1e6,
        f.delay_s.ci95 * 1e6
    );
    lag_and_residual(s, a);
    let _ = writeln!(
        s,
        "  probe noise floor    {:>12.3} nm  +/- {:.3} nm",
        a.noise.floor_m * 1e9,
        a.noise.floor_ci95_m * 1e9
    );
    if let Some(d) = &a.disturbance {
        for m in &d.modes {
            let _ = writeln!(
                s,
                "  disturbance mode     {:>12.3} Hz  {:.3} N RMS, damping {:.4}",
                m.frequency_hz, m.force_rms_N, m.damping_ratio
            );
        }
    }
}

/// The amplifier's lag, the tool mode and what the design model leaves unexplained.
fn lag_and_residual(s: &mut String, a: &crate::commission::AxisCommissioning) {
    let f = &a.fit;
    let configured = a
        .configured
        .actuator_bandwidth_hz
        .map_or("none".to_string(), |b| format!("{b:.1} Hz"));
    match (f.bandwidth_hz(), f.lag_time_constant_s) {
        (Some(b), Some(lag)) => {
            let _ = writeln!(
                s,
                "  amplifier bandwidth  {:>12.1} Hz  +/- {:.1} Hz (lag {:.2} us)   configured {configured}",
                b.value,
                b.ci95,
                lag.value * 1e6
            );
        }
        _ => {
            let _ = writeln!(
                s,
                "  amplifier bandwidth  no lag resolved (none fits as well)   configured {configured}"
            );
        }
    }
    let r = &f.residual;
    let _ = writeln!(
        s,
        "  residual             {:>12.1} Hz  {:+.2} dB ({:.0} sigma) against a single mode (eq. 25, lag, delay; reduced chi-square {:.2}){}",
        r.peak_frequency_hz,
        r.peak_db,
        r.peak_sigma,
        r.reduced_chi_square,
        if r.significant {
            ""
        } else {
            ": no sustained departure (the largest single line)"
        }
    );
    if let Some(c) = &a.closed_loop {
        let g = c.agreement(&c.predicted);
        let _ = writeln!(
            s,
            "  closed loop          {} lines; against the model's prediction on the {} with coherence >= {}: median {:.1} %, largest {:.1} % at {:.1} Hz",
            c.frf.frequency_hz.len(),
            g.lines,
            crate::commission::closed_loop::COHERENT,
            100.0 * g.median_error,
            100.0 * g.max_error,
            g.max_error_hz
        );
    }
    if let Some(m) = &f.tool_mode {
        let _ = writeln!(
            s,
            "  tool mode            {:>12.1} Hz  +/- {:.1} Hz, damping {:.4} +/- {:.4}, mass {:.4} +/- {:.4} kg (fit with it: reduced chi-square {:.2})",
            m.frequency_hz.value,
            m.frequency_hz.ci95,
            m.damping_ratio.value,
            m.damping_ratio.ci95,
            m.mass_kg.value,
            m.mass_kg.ci95,
            f.reduced_chi_square
        );
    }
}

/// The partial record of an aborted run: cycle, force commanded and probe reading per axis.
fn write_partial(path: &Path, loaded: &LoadedConfig, r: &Record) -> Result<(), std::io::Error> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let rate = loaded.config.controller.loop_rate_hz;
    let mut s = String::from(
        "cycle,time_s,radial_force_N,radial_measured_m,tangential_force_N,tangential_measured_m\n",
    );
    for k in 0..r.y[0].len() {
        let _ = writeln!(
            s,
            "{k},{:e},{:e},{:e},{:e},{:e}",
            k as f64 / rate,
            r.u[0][k],
            r.y[0][k],
            r.u[1][k],
            r.y[1][k]
        );
    }
    std::fs::write(path, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_passive_record_is_seconds_or_an_existing_file() {
        assert_eq!(passive_of("40"), Ok(Passive::Seconds(40.0)));
        assert!(passive_of("-1").is_err());
        assert!(passive_of("inf").is_err());
        let e = passive_of("/nonexistent/record.csv")
            .err()
            .unwrap_or_default();
        assert!(e.contains("neither"), "{e}");
        assert_eq!(
            passive_of("Cargo.toml"),
            Ok(Passive::File(PathBuf::from("Cargo.toml")))
        );
    }
}
