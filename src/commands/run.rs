//! `lathe-avc run`: the controller daemon.

use crate::cli_args::ConfigArg;
use crate::cli_args::{output_file, positive_seconds};
use crate::realtime::EXIT_FAULTED;
use crate::realtime::daemon::{self, RunOptions};
use lathe_control::ControllerState;
use lathe_hal::Axis;
use lathe_hal::sim::{ScheduledFault, SimFault};
use std::path::PathBuf;

/// Arguments of `run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// Stop by itself after this many seconds, finite and > 0 (default: run until
    /// SIGINT/SIGTERM). `--duration` is the old spelling.
    #[arg(long = "duration-s", visible_alias = "duration", value_name = "SECONDS",
          value_parser = positive_seconds, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Write a JSON summary (cycles, deadlines, latencies, faults, final command) at the end
    /// (its directory must exist; checked before the run starts).
    #[arg(long, value_name = "FILE", value_parser = output_file)]
    pub summary: Option<PathBuf>,
    /// Simulated backend only, for testing the safety supervisor: make a simulated device
    /// misbehave from a given cycle. KIND:AXIS@FROM[-TO] with KIND one of dropout, nan, stuck,
    /// over-range (AXIS radial or tangential), or read-error@FROM[-TO]; the fault shows in
    /// cycles FROM..TO (TO excluded; without it, for ever). Repeatable.
    #[arg(long = "sim-fault", value_name = "SPEC", value_parser = parse_sim_fault)]
    pub sim_faults: Vec<ScheduledFault>,
    /// Observe only: the loop, the estimator, the supervisor and telemetry run with the
    /// command held at zero; record a cut so with `monitor --csv FILE` for
    /// `commission --passive-record FILE`.
    #[arg(long)]
    pub passive: bool,
    /// Simulated backend only: grow the depth of cut linearly from A to B mm over
    /// --duration-s (required), the spindle at `cutting.spindle_speed_rpm`: the depth-ramp
    /// experiment, where the simulated lathe starts to chatter and the detector says so
    /// (the summary's `chatter.episodes`; `lathe-avc lobes` gives the limit).
    #[arg(long, value_name = "A:B", value_parser = crate::plant::DepthRampMm::parse,
          requires = "duration")]
    pub depth_ramp_mm: Option<crate::plant::DepthRampMm>,
    /// With --depth-ramp-mm: cut A mm steadily for this long first, s, then grow the depth to
    /// B mm by the end of --duration-s (the detector arms 2.5 s after the start and learns the
    /// stable cut meanwhile).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0, requires = "depth_ramp_mm",
          value_parser = crate::cli_args::nonnegative_seconds, allow_negative_numbers = true)]
    pub lead_in_s: f64,
}

/// Parses `KIND:AXIS@FROM[-TO]` or `read-error@FROM[-TO]`.
pub fn parse_sim_fault(spec: &str) -> Result<ScheduledFault, String> {
    let (what, cycles) = spec
        .split_once('@')
        .ok_or_else(|| format!("`{spec}`: expected KIND:AXIS@CYCLE, e.g. nan:radial@5000"))?;
    let number = |s: &str| {
        s.parse::<u64>()
            .map_err(|_| format!("`{spec}`: `{s}` is not a cycle number"))
    };
    let (from_cycle, until_cycle) = match cycles.split_once('-') {
        Some((a, b)) => (number(a)?, Some(number(b)?)),
        None => (number(cycles)?, None),
    };
    if until_cycle.is_some_and(|end| end <= from_cycle) {
        return Err(format!("`{spec}`: the end cycle must come after the start"));
    }
    if what == "read-error" {
        return Ok(ScheduledFault {
            from_cycle,
            until_cycle,
            fault: SimFault::ReadError,
        });
    }
    let (kind, axis) = what
        .split_once(':')
        .ok_or_else(|| format!("`{spec}`: expected KIND:AXIS before @"))?;
    let axis = match axis {
        "radial" => Axis::Radial,
        "tangential" => Axis::Tangential,
        other => {
            return Err(format!(
                "`{spec}`: unknown axis `{other}` (radial or tangential)"
            ));
        }
    };
    let fault = match kind {
        "dropout" => SimFault::Dropout(axis),
        "nan" => SimFault::NotANumber(axis),
        "stuck" => SimFault::Stuck(axis),
        "over-range" => SimFault::OverRange(axis),
        other => {
            return Err(format!(
                "`{spec}`: unknown fault `{other}` (dropout, nan, stuck, over-range, read-error)"
            ));
        }
    };
    Ok(ScheduledFault {
        from_cycle,
        until_cycle,
        fault,
    })
}

/// Runs the daemon; returns the process exit code (0 clean, 2 ended with a latched fault).
pub fn run(args: &RunArgs) -> Result<u8, Box<dyn std::error::Error>> {
    let loaded = args.config.load()?;
    tracing::info!(
        "lathe-avc {} starting with {}",
        env!("CARGO_PKG_VERSION"),
        loaded.source_name
    );
    crate::config::show_warnings(&loaded.warnings);
    let options = RunOptions {
        duration_s: args.duration,
        summary: args.summary.clone(),
        sim_faults: args.sim_faults.clone(),
        passive: args.passive,
        depth_ramp: args
            .depth_ramp_mm
            .map(|r| r.with_lead_in(args.lead_in_s, args.duration.unwrap_or(0.0)))
            .transpose()?,
    };
    let summary = daemon::run(&loaded, &options)?;
    let w = &summary.wake_latency_us;
    tracing::info!(
        "stopped after {} cycles in {:.2} s: {} deadlines missed, wake latency p50 {:.1} us p99 {:.1} us max {:.1} us, final command {:?} N",
        summary.cycles,
        summary.duration_s,
        summary.missed_deadlines,
        w.p50,
        w.p99,
        w.max,
        summary.final_command_N
    );
    for a in &summary.axes {
        tracing::info!(
            "{}: probe {:.1} nm RMS about {:.1} nm, force {:.2} N RMS, peak {:.2} N, saturated {:.3} % of commands",
            a.name,
            a.displacement_rms_m * 1e9,
            a.displacement_mean_m * 1e9,
            a.force_rms_N,
            a.force_peak_N,
            100.0 * a.saturated_fraction
        );
    }
    for f in &summary.faults {
        tracing::error!("fault at cycle {} (code {}): {}", f.cycle, f.code, f.reason);
    }
    Ok(if summary.state_at_stop == ControllerState::Faulted {
        EXIT_FAULTED
    } else {
        0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs_parse() {
        assert_eq!(
            parse_sim_fault("nan:radial@5"),
            Ok(ScheduledFault::from(5, SimFault::NotANumber(Axis::Radial)))
        );
        assert_eq!(
            parse_sim_fault("dropout:tangential@5-9"),
            Ok(ScheduledFault {
                from_cycle: 5,
                until_cycle: Some(9),
                fault: SimFault::Dropout(Axis::Tangential)
            })
        );
        assert_eq!(
            parse_sim_fault("read-error@7"),
            Ok(ScheduledFault::from(7, SimFault::ReadError))
        );
        for bad in [
            "nan:radial",
            "nan@5",
            "nan:axial@5",
            "melt:radial@5",
            "nan:radial@x",
            "nan:radial@9-3",
        ] {
            assert!(parse_sim_fault(bad).is_err(), "{bad} should not parse");
        }
    }
}
