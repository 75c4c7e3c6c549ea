//! The monitor session of `lathe-avc monitor`: subscribe to the daemon's live telemetry.
//!
//! A receive thread owns the iceoryx2 ports (they are not `Send`), drains the subscriber every
//! millisecond into an unbounded channel, and so keeps the subscriber's shared-memory buffer
//! empty whatever the output side does (slow terminal, CSV disk). The main thread accounts for
//! sequence gaps and writes the outputs:
//! * `--json`: one JSON object per sample on stdout;
//! * on a terminal (and not `--json`): the live scope;
//! * otherwise: a one-line status per second on stdout;
//! * `--csv FILE`: every sample also goes to FILE, in any mode.
//!
//! Live notices (attach, gaps, restarts, events) go to stderr (or the scope's event log), and
//! the gap report is printed to stderr at the end.

mod rate;
mod receiver;
mod scope;
mod session;
mod terminal;

use crate::cli_args::{output_file, positive_seconds};
use crate::config::TelemetryConfig;
use lathe_telemetry::{Received, TelemetryError};
use receiver::spawn_receiver;
use session::Session;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use terminal::{Keyboard, strip_ansi};

/// Arguments of `monitor`.
#[derive(Debug, Clone, clap::Args)]
pub struct MonitorArgs {
    /// iceoryx2 service name (default: `telemetry.service_name` of --config, else
    /// "lathe-avc/telemetry").
    #[arg(long, value_name = "NAME")]
    pub service: Option<String>,
    /// Take the service name (`telemetry.service_name`) from this configuration file (without
    /// it and without --service: "lathe-avc/telemetry", the default the daemon uses).
    #[arg(long, short = 'c', value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Record every sample to FILE (CSV, one row per sample, units in the header). Its
    /// directory must exist.
    #[arg(long, value_name = "FILE", value_parser = output_file)]
    pub csv: Option<PathBuf>,
    /// Print one JSON object per sample on stdout.
    #[arg(long)]
    pub json: bool,
    /// Stop after N samples.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// Stop after S seconds, in every mode (an error if `--count` was not reached by then).
    #[arg(long = "timeout-s", value_name = "S", value_parser = positive_seconds,
          allow_negative_numbers = true)]
    pub timeout_s: Option<f64>,
}

/// What the receive thread sends (samples by value: no allocation per sample).
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub(super) enum Message {
    Received(Received),
    Link {
        attached: bool,
        publishers: usize,
    },
    /// A log line while the scope owns the terminal.
    Log(String),
}

/// Output mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Mode {
    Json,
    Scope,
    Status,
}

/// Runs the monitor until `--count`, `--timeout-s`, SIGINT, SIGTERM or SIGHUP (exit 0), or in
/// the scope `q`, Esc, Ctrl-C, or the end of its terminal (end-of-file or hangup: exit 0).
pub fn run(args: &MonitorArgs) -> Result<(), Box<dyn std::error::Error>> {
    let service = service_name(args)?;
    lathe_telemetry::service::service_names(&service)?;
    let stop = Arc::new(AtomicBool::new(false));
    install_ctrlc(&stop);
    // The scope needs a terminal to draw on (stdout) and one to read keys from: stdin when it
    // is a terminal, else the controlling terminal, as crossterm's raw mode takes them.
    let keyboard = if !args.json && std::io::stdout().is_terminal() {
        Keyboard::open()
    } else {
        None
    };
    let mode = if args.json {
        Mode::Json
    } else if keyboard.is_some() {
        Mode::Scope
    } else {
        Mode::Status
    };
    let mut session = Session::new(args, service.clone(), mode)?;
    session.keyboard = keyboard;
    let (tx, rx) = mpsc::channel();
    // Log lines on stderr would scribble over the scope: while it runs, the log writer gives
    // them to the scope's event log instead (set before any thread logs; the guard puts them
    // back on stderr when dropped, also on an early return).
    let capture = match mode {
        Mode::Scope => {
            let tx = tx.clone();
            Some(crate::logging::redirect(Box::new(move |line| {
                tx.send(Message::Log(strip_ansi(&line))).is_ok()
            })))
        }
        _ => None,
    };
    let receiver = spawn_receiver(service, tx, Arc::clone(&stop))?;
    let outcome = match mode {
        Mode::Scope => session.run_scope(&rx, &stop),
        _ => session.run_lines(&rx, &stop),
    };
    drop(capture);
    stop.store(true, Ordering::Release);
    let receiver_result = receiver.join();
    session.finish()?;
    outcome?;
    receiver_result.map_err(|_| TelemetryError::ThreadPanicked("the monitor receive"))??;
    session.check_count()
}

fn service_name(args: &MonitorArgs) -> Result<String, Box<dyn std::error::Error>> {
    if let Some(s) = &args.service {
        return Ok(s.clone());
    }
    if let Some(path) = &args.config {
        return Ok(crate::config::load_file(path)?
            .config
            .telemetry
            .service_name);
    }
    Ok(TelemetryConfig::default().service_name)
}

fn install_ctrlc(stop: &Arc<AtomicBool>) {
    let stop = Arc::clone(stop);
    if let Err(e) = ctrlc::set_handler(move || stop.store(true, Ordering::Release)) {
        tracing::debug!("no Ctrl-C handler for the monitor: {e}");
    }
}
