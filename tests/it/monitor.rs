//! `lathe-avc monitor` and its terminal: the scope ends when its terminal goes away (end of
//! file, hangup) instead of spinning, SIGHUP ends it with exit 0, and `--timeout-s` holds in
//! every mode. No daemon is needed: the monitor waits for a service that never comes.

use crate::pty;

use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// CPU a monitor may use in these tests, s: it draws about 30 frames per second and polls the
/// service every millisecond, a few percent of a core; the bug it guards against took a whole
/// core.
const CPU_BUDGET_S: f64 = 1.0;

fn service(tag: &str) -> String {
    format!("lathe-avc-test/monitor-{tag}-{}", std::process::id())
}

/// The monitor's scope on a pseudo-terminal (stdin and stdout), stderr piped.
fn scope_on(term: &mut pty::Pty, tag: &str, extra: &[&str]) -> Child {
    let child = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["monitor", "--service", &service(tag)])
        .args(extra)
        .env("RUST_LOG", "info")
        .env("TERM", "xterm")
        .stdin(term.slave_stdio())
        .stdout(term.slave_stdio())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn lathe-avc monitor: {e}"));
    term.close_slave();
    child
}

fn stderr_of(child: &mut Child) -> String {
    let mut s = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut s);
    }
    s
}

/// Waits until the scope has drawn (it switches to the alternate screen).
fn wait_for_scope(term: &pty::Pty) {
    for _ in 0..200 {
        if term.output().contains("\u{1b}[?1049h") {
            std::thread::sleep(Duration::from_millis(300));
            return;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    panic!("the scope did not start:\n{:?}", term.output());
}

#[test]
fn the_scope_ends_when_its_terminal_hangs_up_and_does_not_spin() {
    let mut term = pty::Pty::open(100, 30);
    let mut child = scope_on(&mut term, "hangup", &[]);
    wait_for_scope(&term);
    // From here on the terminal reads end-of-file (read(2) returns 0) and writes fail.
    term.hang_up();
    let ended = pty::wait_with_cpu(&mut child, Duration::from_secs(10));
    let err = stderr_of(&mut child);
    assert!(
        ended.in_time,
        "the monitor did not stop within 10 s of the hangup (it used {:.1} s of CPU):\n{err}",
        ended.cpu_s
    );
    assert_eq!(ended.code, Some(0), "{err}");
    assert!(
        ended.cpu_s < CPU_BUDGET_S,
        "the monitor used {:.2} s of CPU",
        ended.cpu_s
    );
    assert!(err.contains("the terminal closed"), "{err}");
}

#[test]
fn sighup_ends_the_scope_with_exit_0() {
    let mut term = pty::Pty::open(100, 30);
    let mut child = scope_on(&mut term, "sighup", &[]);
    wait_for_scope(&term);
    // SAFETY: kill(2) on our own child.
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGHUP) };
    assert_eq!(rc, 0);
    let ended = pty::wait_with_cpu(&mut child, Duration::from_secs(10));
    let err = stderr_of(&mut child);
    assert!(ended.in_time, "SIGHUP did not stop the scope:\n{err}");
    assert_eq!(ended.code, Some(0), "{err}");
    // The terminal was put back: the scope left the alternate screen.
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        term.output().contains("\u{1b}[?1049l"),
        "terminal not restored"
    );
}

#[test]
fn the_timeout_holds_in_the_scope_and_without_a_terminal() {
    // The scope on a terminal that stays open.
    let mut term = pty::Pty::open(100, 30);
    let mut child = scope_on(&mut term, "timeout-scope", &["--timeout-s", "2"]);
    let ended = pty::wait_with_cpu(&mut child, Duration::from_secs(15));
    let err = stderr_of(&mut child);
    assert!(ended.in_time && ended.code == Some(0), "{ended:?}\n{err}");
    assert!(ended.wall_s >= 1.5, "stopped after {:.2} s", ended.wall_s);
    assert!(ended.cpu_s < CPU_BUDGET_S, "{ended:?}");
    // No terminal at all: stdin at end of file, stdout a pipe (status lines).
    let mut child = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["monitor", "--service", &service("timeout-lines")])
        .args(["--timeout-s", "2"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn lathe-avc monitor: {e}"));
    let ended = pty::wait_with_cpu(&mut child, Duration::from_secs(15));
    let err = stderr_of(&mut child);
    let mut out = String::new();
    if let Some(mut o) = child.stdout.take() {
        let _ = o.read_to_string(&mut out);
    }
    assert!(ended.in_time && ended.code == Some(0), "{ended:?}\n{err}");
    assert!(ended.cpu_s < CPU_BUDGET_S, "{ended:?}");
    assert!(out.contains("no samples yet"), "status lines: {out}");
}

#[test]
fn the_config_flag_says_what_the_monitor_takes_from_it() {
    let out = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["monitor", "--help"])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let help = String::from_utf8_lossy(&out.stdout);
    let config = help
        .split("--config <FILE>")
        .nth(1)
        .and_then(|t| t.split("\n  -").next())
        .unwrap_or_default();
    assert!(
        config.contains("service name") && !config.contains("embedded default"),
        "--config help: {config}"
    );
}
