//! A synthetic telemetry publisher for demos and tests, without the daemon: a fake 10 kHz
//! control loop (absolute clock_nanosleep deadlines) pushing samples through the real
//! producer -> ring -> telemetry thread -> iceoryx2 path.
//!
//! ```sh
//! cargo run --release --example telemetry_publisher -- --duration-s 30 &
//! cargo run --release -- monitor
//! ```
//! Prints the run's report as JSON on stdout at the end; Ctrl-C stops it cleanly.

use clap::Parser;
use lathe_telemetry::{SyntheticConfig, run_synthetic};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Synthetic lathe-avc telemetry publisher.
#[derive(Debug, Parser)]
struct Args {
    /// iceoryx2 service name.
    #[arg(long, default_value = "lathe-avc/telemetry")]
    service: String,
    /// Loop rate, Hz.
    #[arg(long, default_value_t = 10_000.0)]
    rate_hz: f64,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Raise a latched fault after this many seconds.
    #[arg(long)]
    fault_after_s: Option<f64>,
    /// Publish one cycle in N.
    #[arg(long, default_value_t = 1)]
    decimation: u32,
}

fn main() -> ExitCode {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let shutdown = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&shutdown);
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Release)) {
        eprintln!("error: cannot install the Ctrl-C handler: {e}");
        return ExitCode::FAILURE;
    }
    let mut config = SyntheticConfig::new(&args.service);
    config.loop_rate_hz = args.rate_hz;
    config.duration_s = args.duration_s;
    config.fault_after_s = args.fault_after_s;
    config.ring.decimation = args.decimation;
    match run_synthetic(&config, &shutdown) {
        Ok(report) => {
            println!(
                "{}",
                serde_json::to_string_pretty(&report).unwrap_or_default()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {}", lathe_avc::report::error_chain(&e));
            ExitCode::FAILURE
        }
    }
}
