//! The `lathe-avc` binary: parse the command line, run, print errors plainly, exit non-zero on
//! failure.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    init_tracing();
    let cli = lathe_avc::cli::Cli::parse();
    if !matches!(cli.command, lathe_avc::cli::Command::Run(_)) {
        restore_default_sigpipe();
    }
    match lathe_avc::cli::run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprint!("{}", lathe_avc::report::error_report(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

/// Rust ignores SIGPIPE, so `lathe-avc monitor --json | head` would end in a "Broken pipe"
/// panic; like other command-line tools, the reporting commands die quietly instead. The daemon
/// keeps ignoring it (a closed log pipe must not kill the controller).
fn restore_default_sigpipe() {
    // SAFETY: setting a signal's disposition to its default is always sound.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Logs go to stderr; `RUST_LOG` filters them (default: info). Colour only on a terminal and
/// without `NO_COLOR` (the systemd journal and log files get plain text).
fn init_tracing() {
    use std::io::IsTerminal;
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let colour = lathe_avc::report::use_colour(
        std::io::stderr().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
    );
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .with_target(false)
        .try_init();
}
