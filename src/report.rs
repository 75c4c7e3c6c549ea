//! How the binary reports: the error chain (each cause once) and whether log lines are coloured.
//!
//! Errors are values with context: an error's message says what was being done (the file, the
//! key, the axis), and its cause is its [`std::error::Error::source`]. The binary prints the
//! message, then each cause on a `caused by:` line. Some messages also embed their cause's text
//! (`axis radial: the regulator Riccati equation: <the solver's error>`); a cause whose text is
//! already in a line printed before it is skipped, so every cause appears exactly once.

use std::error::Error;

/// The chain's lines and their one-line form are lathe-telemetry's, whose log lines print
/// them too: one definition for the daemon's, the monitor's and the transport's messages.
pub use lathe_telemetry::{error_chain, error_lines};

/// What the binary prints on stderr for a failed command: `error: ...` and `  caused by: ...`.
pub fn error_report(e: &(dyn Error + 'static)) -> String {
    let mut out = String::new();
    for (i, line) in error_lines(e).iter().enumerate() {
        out.push_str(if i == 0 { "error: " } else { "  caused by: " });
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// Whether log lines may carry ANSI colour codes: only on a terminal, and only when `NO_COLOR`
/// is unset or empty (<https://no-color.org>). The systemd journal and files get plain text.
pub fn use_colour(stderr_is_terminal: bool, no_color: Option<&std::ffi::OsStr>) -> bool {
    stderr_is_terminal && no_color.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("writing the summary out/s.json: {source}")]
    struct Embeds {
        source: std::io::Error,
    }

    #[derive(Debug, thiserror::Error)]
    #[error("writing the summary out/s.json")]
    struct ContextOnly {
        source: std::io::Error,
    }

    fn not_found() -> std::io::Error {
        std::io::Error::from(std::io::ErrorKind::NotFound)
    }

    #[test]
    fn a_cause_is_printed_once_whether_or_not_the_message_embeds_it() {
        let cause = not_found().to_string();
        for e in [
            &Embeds {
                source: not_found(),
            } as &(dyn Error + 'static),
            &ContextOnly {
                source: not_found(),
            },
        ] {
            let report = error_report(e);
            assert_eq!(report.matches(&cause).count(), 1, "{report}");
        }
        let report = error_report(&ContextOnly {
            source: not_found(),
        });
        assert!(report.contains("  caused by: "), "{report}");
    }

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        use std::ffi::OsStr;
        assert!(use_colour(true, None));
        assert!(use_colour(true, Some(OsStr::new(""))));
        assert!(!use_colour(true, Some(OsStr::new("1"))));
        assert!(!use_colour(false, None));
    }
}
