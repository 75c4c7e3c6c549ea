//! The command line as a user meets it: errors name each cause once, logs carry colour only on
//! a terminal, arguments and output paths are refused before any work, and flags carry their
//! unit in their name (`--duration-s`, with `--duration` still accepted).

use crate::common;
use crate::pty;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lathe-avc"));
    c.env("RUST_LOG", "info")
        .env_remove("NO_COLOR")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn run(args: &[&str]) -> (Output, f64) {
    let start = Instant::now();
    let out = bin()
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("spawn: {e}"));
    (out, start.elapsed().as_secs_f64())
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lathe-avc-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("temp dir: {e}"));
    dir
}

/// sim.toml with its own telemetry service (tests run in parallel) and a deadline streak a
/// loaded test machine does not reach.
fn run_config(dir: &Path, name: &str) -> PathBuf {
    let service = format!("\"lathe-avc-test/{}/cli-{name}\"", std::process::id());
    let text = common::sim_text_with(&[
        ("missed_deadline_streak", "1000000"),
        ("service_name", &service),
    ]);
    let path = dir.join("test.toml");
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    path
}

fn s(p: &Path) -> &str {
    p.to_str()
        .unwrap_or_else(|| panic!("non-UTF-8 path {}", p.display()))
}

#[test]
fn an_io_cause_is_printed_exactly_once() {
    let cause = std::io::Error::from_raw_os_error(libc::ENOENT).to_string();
    for args in [
        ["dare", "--input", "/nonexistent/lathe-avc/case.json"],
        ["identify", "--data", "/nonexistent/lathe-avc/cut.csv"],
        ["check", "--config", "/nonexistent/lathe-avc/x.toml"],
    ] {
        let (out, _) = run(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("/nonexistent/lathe-avc/"),
            "names the file: {err}"
        );
        assert_eq!(
            err.matches(&cause).count(),
            1,
            "{args:?}: the cause `{cause}` must be printed once:\n{err}"
        );
    }
}

#[test]
fn logs_carry_no_colour_codes_off_a_terminal_or_with_no_color() {
    let dir = scratch("colour");
    let config = run_config(&dir, "colour");
    let args = ["run", "--duration-s", "0.2", "--config", s(&config)];
    // stderr piped (a file, the journal): plain text, with or without NO_COLOR.
    for no_color in [None, Some("1")] {
        let mut cmd = bin();
        if let Some(v) = no_color {
            cmd.env("NO_COLOR", v);
        }
        let out = cmd.args(args).output().unwrap_or_else(|e| panic!("{e}"));
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(0), "{err}");
        assert!(err.contains("INFO"), "no log lines to look at: {err}");
        assert!(
            !err.contains('\u{1b}'),
            "ANSI codes with NO_COLOR={no_color:?}:\n{err:?}"
        );
    }
    // stderr on a terminal: colour, unless NO_COLOR is set.
    for (no_color, coloured) in [(None, true), (Some("1"), false), (Some(""), true)] {
        let mut term = pty::Pty::open(120, 40);
        let mut cmd = bin();
        cmd.stderr(term.slave_stdio());
        if let Some(v) = no_color {
            cmd.env("NO_COLOR", v);
        }
        let mut child = cmd.args(args).spawn().unwrap_or_else(|e| panic!("{e}"));
        term.close_slave();
        let ended = pty::wait_with_cpu(&mut child, Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(100));
        let text = term.output();
        assert_eq!(ended.code, Some(0), "{text}");
        assert!(
            text.contains("INFO"),
            "no log lines on the terminal: {text:?}"
        );
        assert_eq!(
            text.contains('\u{1b}'),
            coloured,
            "NO_COLOR={no_color:?} on a terminal:\n{text:?}"
        );
    }
}

#[test]
fn a_bad_duration_is_refused_with_a_clear_message() {
    for args in [
        &["run", "--duration", "-1"][..],
        &["run", "--duration-s", "0"],
        &["simulate", "--duration", "0"],
        &["simulate", "--duration-s", "nan"],
        &["monitor", "--timeout-s", "-3"],
        &["experiment", "--out", "x.csv", "--duration-s", "-1"],
    ] {
        let (out, elapsed) = run(args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("must be finite and > 0 s") && !err.contains("unexpected argument"),
            "{args:?}: {err}"
        );
        assert!(elapsed < 5.0, "{args:?} took {elapsed:.1} s to refuse");
    }
}

#[test]
fn a_lead_in_that_leaves_the_ramp_no_time_is_refused() {
    let ramp = ["--depth-ramp-mm", "0.3:0.9", "--duration-s", "2"];
    for (command, lead_in) in [("simulate", "3"), ("run", "2")] {
        let mut args = vec![command, "--lead-in-s", lead_in];
        args.extend(ramp);
        let (out, _) = run(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains(&format!("--lead-in-s {lead_in}")) && err.contains("the run's 2 s"),
            "{args:?}: {err}"
        );
    }
    let (out, _) = run(&["simulate", "--lead-in-s", "1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--depth-ramp-mm"), "{}", stderr(&out));
    let (out, _) = run(&[
        "simulate",
        "--depth-ramp-mm",
        "0.3:0.9",
        "--lead-in-s",
        "-1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("must be finite and >= 0 s"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn lobes_refuses_the_options_of_a_run_it_was_not_asked_for() {
    // Each option names what it needs; none is silently ignored.
    for (args, needs) in [
        (&["--seed", "2"][..], "--detection|--false-alarms-s"),
        (
            &["--truth", "--detector-speed-error", "0.05"],
            "--detection|--false-alarms-s",
        ),
        (
            &["--truth", "--quiet-speeds-rpm", "800"],
            "--false-alarms-s",
        ),
        (
            &["--truth", "--check-speeds-rpm", "800"],
            "--time-domain|--detection",
        ),
    ] {
        let mut line = vec!["lobes"];
        line.extend(args);
        let (out, _) = run(&line);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{line:?}: {err}");
        assert!(err.contains(needs), "{line:?}: {err}");
    }
}

#[test]
fn output_paths_are_refused_before_any_work() {
    let dir = scratch("outputs");
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap_or_else(|e| panic!("{e}"));
    let missing = dir.join("missing/dir");
    let config = run_config(&dir, "outputs");
    let in_missing = |name: &str| s(&missing.join(name)).to_string();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["simulate".into(), "--out".into(), s(&file).into()],
            "is not a directory",
        ),
        (
            // /proc takes no new files, not even from root.
            vec![
                "simulate".into(),
                "--out".into(),
                "/proc/lathe-avc-out".into(),
            ],
            "cannot create files in /proc",
        ),
        (
            vec![
                "run".into(),
                "--duration-s".into(),
                "30".into(),
                "--config".into(),
                s(&config).into(),
                "--summary".into(),
                in_missing("s.json"),
            ],
            "does not exist",
        ),
        (
            vec!["experiment".into(), "--out".into(), in_missing("cut.csv")],
            "does not exist",
        ),
        (
            vec![
                "identify".into(),
                "--data".into(),
                "unused.csv".into(),
                "--out".into(),
                in_missing("model.toml"),
            ],
            "does not exist",
        ),
        (
            vec![
                "identify".into(),
                "--data".into(),
                "unused.csv".into(),
                "--plot".into(),
                s(&file.join("stem")).into(),
            ],
            "is not a directory",
        ),
        (
            vec![
                "monitor".into(),
                "--service".into(),
                "lathe-avc-test/unused".into(),
                "--csv".into(),
                in_missing("samples.csv"),
            ],
            "does not exist",
        ),
        (
            vec!["monitor".into(), "--csv".into(), s(&dir).into()],
            "is a directory",
        ),
    ];
    for (args, expected) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (out, elapsed) = run(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(expected),
            "{args:?}: expected `{expected}`:\n{err}"
        );
        assert!(elapsed < 5.0, "{args:?} took {elapsed:.1} s to refuse");
    }
    assert!(!missing.exists(), "a check created the missing directory");
    let left: Vec<_> = std::fs::read_dir(&dir)
        .map(|d| d.filter_map(Result::ok).map(|e| e.file_name()).collect())
        .unwrap_or_default();
    assert_eq!(left.len(), 2, "the checks left files behind: {left:?}");
}

#[test]
fn simulate_writes_the_displacement_densities() {
    let dir = scratch("simulate-psd");
    let out = dir.join("study");
    let (result, _) = run(&["simulate", "--duration-s", "0.5", "--out", s(&out)]);
    assert_eq!(result.status.code(), Some(0), "{}", stderr(&result));
    let stdout = String::from_utf8_lossy(&result.stdout);
    for axis in ["radial", "tangential"] {
        for ext in ["png", "svg"] {
            let file = out.join(format!("psd-{axis}.{ext}"));
            let len = std::fs::metadata(&file).map_or(0, |m| m.len());
            assert!(len > 1000, "{} missing or empty", file.display());
            assert!(stdout.contains(&format!("psd-{axis}.{ext}")), "{stdout}");
        }
    }
    let svg = std::fs::read_to_string(out.join("psd-radial.svg")).unwrap_or_default();
    assert!(svg.contains("tool mode") && svg.contains("machine mode"));
    assert!(svg.contains("passive (without control), RMS"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn flags_carry_their_unit_and_the_old_spelling_still_works() {
    let dir = scratch("spelling");
    let config = run_config(&dir, "spelling");
    for flag in ["--duration-s", "--duration"] {
        let summary = dir.join(format!("{flag}.json"));
        let (out, _) = run(&[
            "run",
            flag,
            "0.3",
            "--config",
            s(&config),
            "--summary",
            s(&summary),
        ]);
        assert_eq!(out.status.code(), Some(0), "{flag}: {}", stderr(&out));
        assert!(summary.exists(), "{flag}: no summary");
    }
    for command in ["run", "simulate", "experiment", "can-device"] {
        let (out, _) = run(&[command, "--help"]);
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(
            help.contains("--duration-s <SECONDS>") && help.contains("--duration"),
            "{command} --help:\n{help}"
        );
    }
    let commands = include_str!("../../docs/src/commands.md");
    assert!(
        commands.contains("--duration-s S"),
        "docs/src/commands.md's command table"
    );
    assert!(
        !commands.contains("[--duration S]"),
        "the command table of docs/src/commands.md still spells --duration"
    );
}
