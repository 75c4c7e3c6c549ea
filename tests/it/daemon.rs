//! The daemon as a process: signals, duration, summaries, bad configurations, faults.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lathe-avc"));
    c.env("RUST_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

pub(crate) fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lathe-avc-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("temp dir: {e}"));
    dir
}

/// sim.toml for a test run: its own telemetry service (tests run in parallel), and a
/// missed-deadline streak no loaded, non-RT test machine reaches by accident (here the clock is
/// real; the supervisor's deadline check is tested with a fake schedule in the unit tests).
fn test_config(dir: &Path, name: &str) -> PathBuf {
    let service = format!("\"lathe-avc-test/{}/{name}\"", std::process::id());
    let text = common::sim_text_with(&[
        ("missed_deadline_streak", "1000000"),
        ("service_name", &service),
    ]);
    let path = dir.join("test.toml");
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    path
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Waits for the child to have run some cycles (its summary appears only at the end, so wait on
/// the log line that says the loop is running), then sends `signal`.
fn signal_after_start(child: &mut Child, signal: i32) -> Output {
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill with a valid pid and signal number.
    let rc = unsafe { libc::kill(child.id() as i32, signal) };
    assert_eq!(rc, 0, "kill failed");
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let mut out = Output {
        status: child.wait().unwrap_or_else(|e| panic!("wait: {e}")),
        stdout: Vec::new(),
        stderr: Vec::new(),
    };
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_end(&mut e, &mut out.stderr);
    }
    out
}

fn graceful_stop_on(signal: i32, name: &str) {
    let dir = scratch(name);
    let summary = dir.join("summary.json");
    // Its own telemetry service: the SIGINT and SIGTERM runs go in parallel, and a second
    // daemon on one service is refused.
    let config = test_config(&dir, name);
    let mut child = bin()
        .args(["run", "--summary"])
        .arg(&summary)
        .arg("--config")
        .arg(&config)
        .spawn()
        .unwrap_or_else(|e| panic!("spawn: {e}"));
    let out = signal_after_start(&mut child, signal);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(0),
        "exit status after signal {signal}; stderr:\n{stderr}"
    );
    let s = read_json(&summary);
    assert_eq!(
        s["final_command_N"],
        serde_json::json!([0.0, 0.0]),
        "last command must be zero force"
    );
    assert_eq!(s["final_command_enabled"], false);
    assert!(
        s["cycles"].as_u64().unwrap_or(0) > 1_000,
        "the loop ran: {s}"
    );
    assert_eq!(s["faults"], serde_json::json!([]));
    assert_eq!(s["state_at_stop"], "running");
}

#[test]
fn sigterm_stops_gracefully_with_zero_force() {
    graceful_stop_on(libc::SIGTERM, "sigterm");
}

#[test]
fn sigint_stops_gracefully_with_zero_force() {
    graceful_stop_on(libc::SIGINT, "sigint");
}

#[test]
fn duration_stops_by_itself_and_reports_timing() {
    let dir = scratch("duration");
    let summary = dir.join("s.json");
    let config = test_config(&dir, "duration");
    let out = bin()
        .args(["run", "--duration", "1", "--summary"])
        .arg(&summary)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = read_json(&summary);
    let cycles = s["cycles"].as_u64().unwrap_or(0);
    // 1 s at 10 kHz: the cycles run plus the deadlines skipped account for the whole second.
    let missed = s["missed_deadlines"].as_u64().unwrap_or(0);
    assert!(
        cycles + missed >= 9_000 && cycles <= 11_000,
        "cycles {cycles}, missed {missed}"
    );
    for key in ["p50", "p99", "p999", "max"] {
        assert!(
            s["wake_latency_us"][key].is_number(),
            "wake_latency_us.{key} in {s}"
        );
    }
    for key in ["p99", "max"] {
        assert!(
            s["compute_time_us"][key].is_number(),
            "compute_time_us.{key}"
        );
    }
    assert!(s["realtime"]["fifo"].is_boolean());
    assert!(s["realtime_granted"].is_boolean());
    // Telemetry ran beside the loop and published every cycle (decimation 1) without drops.
    assert_eq!(s["telemetry"]["published"].as_u64(), Some(cycles), "{s}");
    assert_eq!(s["telemetry"]["ring_dropped"], 0);
}

#[test]
fn an_injected_fault_latches_zero_force_and_exit_code_2() {
    let dir = scratch("fault");
    let summary = dir.join("s.json");
    let config = test_config(&dir, "fault");
    let out = bin()
        .args([
            "run",
            "--duration",
            "1",
            "--sim-fault",
            "nan:radial@2000",
            "--summary",
        ])
        .arg(&summary)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("FAULT latched"),
        "the fault is logged: {stderr}"
    );
    let s = read_json(&summary);
    assert_eq!(s["faults"][0]["code"], 100);
    assert_eq!(s["faults"][0]["cycle"], 2000);
    assert_eq!(s["state_at_stop"], "faulted");
    assert_eq!(s["final_command_N"], serde_json::json!([0.0, 0.0]));
}

#[test]
fn a_bad_config_is_refused_with_file_line_and_key_and_nothing_starts() {
    let dir = scratch("badcfg");
    let good =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sim.toml"))
            .unwrap_or_else(|e| panic!("{e}"));
    let bad = good.replacen("mass_kg = 0.53", "mass_kg = -0.53", 1);
    assert_ne!(good, bad);
    let path = dir.join("bad.toml");
    std::fs::write(&path, bad).unwrap_or_else(|e| panic!("{e}"));
    let summary = dir.join("s.json");
    let out = bin()
        .args(["run", "--duration", "1", "--config"])
        .arg(&path)
        .arg("--summary")
        .arg(&summary)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let line = good
        .lines()
        .position(|l| l.starts_with("mass_kg = 0.53"))
        .map(|i| i + 1)
        .unwrap_or(0);
    assert!(
        stderr.contains(&format!("bad.toml:{line}:1")),
        "names file, line and column: {stderr}"
    );
    assert!(
        stderr.contains("axes.radial.tool.mass_kg"),
        "names the key: {stderr}"
    );
    assert!(stderr.contains("kg"), "says the unit: {stderr}");
    assert!(
        !stderr.contains("controller state"),
        "nothing started: {stderr}"
    );
    assert!(!summary.exists(), "no summary for a run that never started");
}

#[test]
fn a_missing_config_file_is_a_clear_error() {
    let out = bin()
        .args(["run", "--config", "/nonexistent/lathe.toml"])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr.contains("/nonexistent/lathe.toml") && stderr.contains("cannot read"),
        "{stderr}"
    );
}

/// sim.toml for a run with `realtime.cpu = 1000` (no such CPU here) and `require_realtime`.
fn config_with_absent_cpu(dir: &Path, require: bool) -> PathBuf {
    let service = format!("\"lathe-avc-test/{}/cpu-{require}\"", std::process::id());
    let text = common::sim_text_with(&[
        ("missed_deadline_streak", "1000000"),
        ("service_name", &service),
        ("require_realtime", if require { "true" } else { "false" }),
    ])
    .replacen("[realtime]\n", "[realtime]\ncpu = 1000\n", 1);
    let path = dir.join("cpu.toml");
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    path
}

#[test]
fn a_cpu_that_does_not_exist_is_refused_when_real_time_is_required() {
    let dir = scratch("absent-cpu");
    let summary = dir.join("s.json");
    let out = bin()
        .args(["run", "--duration-s", "0.5", "--config"])
        .arg(config_with_absent_cpu(&dir, true))
        .arg("--summary")
        .arg(&summary)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("require_realtime = true")
            && stderr.contains("not pinned to CPU 1000")
            && stderr.contains("may run only on CPU(s)"),
        "{stderr}"
    );
    assert!(!summary.exists(), "no summary for a run that never started");
    // Without require_realtime it runs, and says it was not real time.
    let out = bin()
        .args(["run", "--duration-s", "0.5", "--config"])
        .arg(config_with_absent_cpu(&dir, false))
        .arg("--summary")
        .arg(&summary)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = read_json(&summary);
    assert_eq!(s["realtime_granted"], false, "{s}");
    assert_eq!(s["realtime"]["cpu_requested"], 1000, "{s}");
    assert_eq!(s["realtime"]["cpu"], serde_json::Value::Null, "{s}");
}

/// Waits until `path` holds `pid` (the daemon took its single-instance guard), up to 20 s.
fn wait_for_lock(path: &Path, pid: u32) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if std::fs::read_to_string(path).is_ok_and(|t| t.trim() == pid.to_string()) {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("{} never held pid {pid}", path.display());
}

#[test]
fn a_second_daemon_on_the_same_telemetry_service_is_refused_at_start() {
    let dir = scratch("second-daemon");
    let config = test_config(&dir, "second-daemon");
    let locks = dir.join("locks");
    let mut first = bin()
        .args(["run", "--duration-s", "30", "--config"])
        .arg(&config)
        .env("LATHE_AVC_LOCK_DIR", &locks)
        .spawn()
        .unwrap_or_else(|e| panic!("spawn: {e}"));
    let service = format!("lathe-avc-test/{}/second-daemon", std::process::id());
    let lock = locks.join(format!("telemetry-{}.lock", service.replace('/', "_")));
    wait_for_lock(&lock, first.id());
    // The guard comes first, the publisher right after it: give it a moment.
    std::thread::sleep(Duration::from_millis(1000));
    let second = |lock_dir: &Path| {
        let started = Instant::now();
        let out = bin()
            .args(["run", "--duration-s", "5", "--config"])
            .arg(&config)
            .env("LATHE_AVC_LOCK_DIR", lock_dir)
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        (out, started.elapsed())
    };
    // The same machine: the guard refuses it, naming the first one.
    let (out, took) = second(&locks);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("pid {}", first.id()))
            && stderr.contains(&format!("telemetry service {service:?}")),
        "{stderr}"
    );
    assert!(took < Duration::from_secs(4), "refused at start: {took:?}");
    // Past the guard (another lock folder), iceoryx2 refuses the second publisher, at start.
    let (out, took) = second(&dir.join("other-locks"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("already has a publisher"), "{stderr}");
    assert!(took < Duration::from_secs(4), "refused at start: {took:?}");
    // SAFETY: kill with a valid pid and signal number.
    unsafe { libc::kill(first.id() as i32, libc::SIGTERM) };
    let status = first.wait().unwrap_or_else(|e| panic!("wait: {e}"));
    assert_eq!(status.code(), Some(0), "the first one ran on undisturbed");
}
