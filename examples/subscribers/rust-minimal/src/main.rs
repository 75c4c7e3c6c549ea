//! A minimal third-party subscriber to lathe-avc's live telemetry, on `lathe-telemetry` alone.
//!
//! Prints each sample's sequence number, controller state and per-axis probe displacement,
//! counts the gaps in the sequence numbers, and prints a summary at the end (on stderr; as JSON
//! with `--summary-json FILE`). See README.md beside this file.
//!
//! ```sh
//! cargo run --release -p lathe-telemetry-subscriber -- --duration-s 10 --print-every 1000
//! ```

use lathe_telemetry::TelemetrySample;
use lathe_telemetry::sample::{AXIS_NAMES, state_name};
use lathe_telemetry::{GapTracker, Observation, Received, ReceiverConfig, TelemetryReceiver};
use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

const USAGE: &str = "usage: lathe-telemetry-subscriber [--service NAME] [--duration-s S] [--count N] \
[--timeout-s S] [--print-every N] [--poll-period-ms MS] [--summary-json FILE]";

/// The command line.
struct Args {
    /// iceoryx2 service name.
    service: String,
    /// Stop this long after the first sample.
    duration_s: Option<f64>,
    /// Stop after this many samples.
    count: Option<u64>,
    /// Give up when no sample arrived this long after the start.
    timeout_s: Option<f64>,
    /// Print one sample in N (0: none).
    print_every: u64,
    /// Sleep between two drains of the buffer.
    poll_period: Duration,
    /// Where to write the summary as JSON.
    summary_json: Option<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        service: "lathe-avc/telemetry".into(),
        duration_s: None,
        count: None,
        timeout_s: None,
        print_every: 1,
        poll_period: Duration::from_millis(1),
        summary_json: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--help" || flag == "-h" {
            return Err(USAGE.into());
        }
        let value = it
            .next()
            .ok_or_else(|| format!("{flag} needs a value\n{USAGE}"))?;
        let number = |v: &str| -> Result<f64, String> {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x >= 0.0)
                .ok_or_else(|| format!("{flag}: expected a number >= 0, got {v:?}"))
        };
        match flag.as_str() {
            "--service" => args.service = value,
            "--duration-s" => args.duration_s = Some(number(&value)?),
            "--timeout-s" => args.timeout_s = Some(number(&value)?),
            "--count" => args.count = Some(number(&value)? as u64),
            "--print-every" => args.print_every = number(&value)? as u64,
            "--poll-period-ms" => args.poll_period = Duration::from_secs_f64(number(&value)? / 1e3),
            "--summary-json" => args.summary_json = Some(value),
            _ => return Err(format!("unknown argument {flag:?}\n{USAGE}")),
        }
    }
    Ok(args)
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// What the run saw, for the summary.
#[derive(Default)]
struct Seen {
    /// Most samples found waiting in one drain (the buffer holds 8192).
    max_batch: usize,
    first: Option<(Instant, TelemetrySample)>,
    last: Option<(Instant, TelemetrySample)>,
}

fn run(args: &Args) -> Result<bool, Box<dyn std::error::Error>> {
    // A reconnecting subscriber with the service's whole buffer (8192 samples, 0.82 s at 10 kHz):
    // it waits for the daemon, and follows it across restarts (a new run_id).
    let mut receiver = TelemetryReceiver::new(ReceiverConfig::new(
        &args.service,
        "lathe-telemetry-subscriber",
    ))?;
    let mut gaps = GapTracker::new();
    let mut seen = Seen::default();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let start = Instant::now();
    loop {
        let now = Instant::now();
        match &seen.first {
            None if args
                .timeout_s
                .is_some_and(|t| now - start > Duration::from_secs_f64(t)) =>
            {
                break;
            }
            Some((t0, _))
                if args
                    .duration_s
                    .is_some_and(|d| now - *t0 >= Duration::from_secs_f64(d)) =>
            {
                break;
            }
            _ => {}
        }
        if args.count.is_some_and(|n| gaps.received >= n) {
            break;
        }
        let batch = receiver.poll(&mut |r| match r {
            Received::Attached => eprintln!("attached to {:?}", args.service),
            Received::Event(_) => {}
            Received::Sample(s) => {
                if args.count.is_some_and(|n| gaps.received >= n) {
                    return;
                }
                let now = Instant::now();
                seen.first.get_or_insert((now, s));
                seen.last = Some((now, s));
                match gaps.observe(&s) {
                    Observation::Gap(g) => eprintln!(
                        "gap: sequence {}..={} ({} samples)",
                        g.first,
                        g.last,
                        g.len()
                    ),
                    Observation::Restart { previous_run_id } => {
                        eprintln!(
                            "publisher restarted (run {previous_run_id} -> {})",
                            s.run_id
                        )
                    }
                    _ => {}
                }
                if args.print_every > 0 && gaps.received.is_multiple_of(args.print_every) {
                    let _ = write!(out, "seq={} state={}", s.sequence, state_name(s.state));
                    for (name, axis) in AXIS_NAMES.iter().zip(&s.axes) {
                        let _ = write!(out, " {name}_m={:+.4e}", axis.measured_m);
                    }
                    let _ = writeln!(out);
                }
            }
        })?;
        seen.max_batch = seen.max_batch.max(batch);
        out.flush()?;
        std::thread::sleep(args.poll_period);
    }
    out.flush()?;
    let summary = summary_json(args, &gaps, &seen);
    eprint!("{}", gaps.report());
    if let Some(path) = &args.summary_json {
        std::fs::write(path, summary)?;
    }
    Ok(args.count.is_none_or(|n| gaps.received >= n) && seen.first.is_some())
}

/// The summary as a JSON object (by hand: this crate depends on lathe-telemetry alone).
fn summary_json(args: &Args, gaps: &GapTracker, seen: &Seen) -> String {
    let (wall_s, clock_s, first_seq, last_seq, decimation, rate, ring) =
        match (&seen.first, &seen.last) {
            (Some((t0, s0)), Some((t1, s1))) => (
                (*t1 - *t0).as_secs_f64(),
                s1.timestamp_ns.saturating_sub(s0.timestamp_ns) as f64 / 1e9,
                s0.sequence.to_string(),
                s1.sequence.to_string(),
                s1.decimation.to_string(),
                s1.loop_rate_hz,
                s1.dropped_samples.saturating_sub(s0.dropped_samples),
            ),
            _ => (
                0.0,
                0.0,
                "null".into(),
                "null".into(),
                "null".into(),
                0.0,
                0,
            ),
        };
    let rate_hz = if wall_s > 0.0 {
        gaps.received as f64 / wall_s
    } else {
        0.0
    };
    format!(
        "{{\n  \"subscriber\": \"rust-minimal\",\n  \"service\": {:?},\n  \"received\": {},\n  \"gaps\": {},\n  \"missing\": {},\n  \"restarts\": {},\n  \"duplicates\": {},\n  \"first_sequence\": {},\n  \"last_sequence\": {},\n  \"decimation\": {},\n  \"loop_rate_hz\": {},\n  \"ring_dropped\": {},\n  \"wall_s\": {},\n  \"rate_hz\": {},\n  \"sample_clock_s\": {},\n  \"max_batch\": {}\n}}\n",
        args.service,
        gaps.received,
        gaps.gaps,
        gaps.missing,
        gaps.restarts,
        gaps.duplicates,
        first_seq,
        last_seq,
        decimation,
        rate,
        ring,
        wall_s,
        rate_hz,
        clock_s,
        seen.max_batch
    )
}
