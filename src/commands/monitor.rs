//! `lathe-avc monitor`: runs the monitor session ([`crate::monitor`]) until it ends.

pub use crate::monitor::MonitorArgs;

/// Runs `lathe-avc monitor`: the live telemetry on stdout (and the CSV file) until
/// `--count`, `--timeout-s`, a signal, or the scope's quit key.
pub fn run(args: &MonitorArgs) -> Result<(), Box<dyn std::error::Error>> {
    crate::monitor::run(args)
}
