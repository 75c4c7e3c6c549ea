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

/// Logs go to stderr ([`lathe_avc::logging`]); `RUST_LOG` filters them (default: info). Colour
/// only on a terminal and without `NO_COLOR` (the systemd journal and log files get plain text).
fn init_tracing() {
    use std::io::IsTerminal;
    let colour = lathe_avc::report::use_colour(
        std::io::stderr().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
    );
    lathe_avc::logging::init(colour);
}
