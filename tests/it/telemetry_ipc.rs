//! Telemetry over real iceoryx2 shared memory: completeness at 10 kHz with two subscribers,
//! SIGKILL of a subscriber process, SIGKILL and restart of the publisher process.
//!
//! Publishers in child processes are this test binary run again in "child" mode (the ignored
//! test `child_publisher`, driven by environment variables); subscribers in child processes are
//! the real `lathe-avc monitor`. Service names include the pid and a time stamp, so runs never
//! share a service. The shared-memory tests take a lock so they do not compete for the two
//! cores with each other. No assertion depends on timing: waits are bounded and generous, and
//! what is asserted is counts (every sample, no gap, no send failure, exit status).

use lathe_control::clock::{monotonic_ns, realtime_ns};
use lathe_telemetry::service::{self, EventService, Ipc, TelemetryService};
use lathe_telemetry::*;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

static SHARED_MEMORY_TESTS: Mutex<()> = Mutex::new(());

fn serialize() -> MutexGuard<'static, ()> {
    SHARED_MEMORY_TESTS
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn unique_service(tag: &str) -> String {
    format!(
        "lathe-avc-test/{tag}-{}-{}",
        std::process::id(),
        realtime_ns() % 1_000_000_000
    )
}

fn init_tracing() {
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_env_filter(tracing_subscriber::EnvFilter::new("info"))
        .try_init();
}

/// Polls `cond` every 10 ms until it holds or `timeout_s` passed; returns whether it held.
fn wait_for(timeout_s: f64, mut cond: impl FnMut() -> bool) -> bool {
    let deadline = monotonic_ns() + (timeout_s * 1e9) as u64;
    while monotonic_ns() < deadline {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    cond()
}

/// Keeps the services alive (and so the settings fixed) before any publisher exists, so that
/// subscribers can attach first and see the very first sample.
struct ServiceHolder {
    _events: EventService,
    _service: TelemetryService,
    _node: iceoryx2::prelude::Node<Ipc>,
}

fn hold_service(name: &str) -> ServiceHolder {
    let (data, events) = service::service_names(name).expect("names");
    let node = service::create_node("lathe-avc-test-holder").expect("node");
    let svc = service::open_or_create_telemetry(&node, &data).expect("service");
    let ev = service::open_or_create_events(&node, &events).expect("events");
    ServiceHolder {
        _events: ev,
        _service: svc,
        _node: node,
    }
}

/// What an in-process subscriber saw.
#[derive(Debug)]
struct Seen {
    gaps: GapTracker,
    first_sequence: Option<u64>,
    events: Vec<usize>,
}

/// An in-process subscriber on its own thread (ports are not Send); counts `attached` once
/// attached; stops when `stop` is set, after a last drain.
fn subscriber_thread(
    name: &str,
    attached: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
) -> JoinHandle<Result<Seen, TelemetryError>> {
    let name = name.to_string();
    std::thread::spawn(move || {
        let mut config = ReceiverConfig::new(&name, "lathe-avc-test-subscriber");
        config.retry_period_ns = 10_000_000;
        let mut rx = TelemetryReceiver::new(config)?;
        let mut seen = Seen {
            gaps: GapTracker::new(),
            first_sequence: None,
            events: Vec::new(),
        };
        let mut sink = |r: Received| match r {
            Received::Attached => {
                attached.fetch_add(1, Ordering::AcqRel);
            }
            Received::Sample(s) => {
                seen.first_sequence.get_or_insert(s.sequence);
                seen.gaps.observe(&s);
            }
            Received::Event(id) => seen.events.push(id),
        };
        while !stop.load(Ordering::Acquire) {
            rx.poll(&mut sink)?;
            std::thread::sleep(Duration::from_millis(1));
        }
        std::thread::sleep(Duration::from_millis(20));
        rx.poll(&mut sink)?;
        Ok(seen)
    })
}

fn assert_complete(who: &str, seen: &Seen, report: &SyntheticReport) {
    assert_eq!(
        seen.first_sequence,
        Some(0),
        "{who}: first sample missed: {}",
        seen.gaps.report()
    );
    assert_eq!(
        seen.gaps.missing,
        0,
        "{who}: sequence gaps: {}",
        seen.gaps.report()
    );
    assert_eq!(
        seen.gaps.received, report.queued,
        "{who}: received {} of {} samples",
        seen.gaps.received, report.queued
    );
}

#[test]
fn ten_seconds_at_10khz_two_subscribers_see_every_sample() {
    let _lock = serialize();
    init_tracing();
    let name = unique_service("complete");
    let _holder = hold_service(&name);
    let attached = Arc::new(AtomicUsize::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let subscribers: Vec<_> = (0..2)
        .map(|_| subscriber_thread(&name, Arc::clone(&attached), Arc::clone(&stop)))
        .collect();
    assert!(
        wait_for(20.0, || attached.load(Ordering::Acquire) == 2),
        "subscribers did not attach"
    );
    let mut config = SyntheticConfig::new(&name);
    config.duration_s = Some(10.0);
    config.fault_after_s = Some(9.0);
    let report = run_synthetic(&config, &AtomicBool::new(false)).expect("synthetic run");
    stop.store(true, Ordering::Release);
    eprintln!(
        "10 s at 10 kHz: {}",
        serde_json::to_string(&report).unwrap_or_default()
    );
    assert_eq!(report.ring_dropped, 0, "the ring overflowed");
    assert_eq!(report.publisher.send_failures, 0);
    assert_eq!(report.publisher.published, report.queued);
    // Enough samples to mean something: a tenth of 10 s at 10 kHz (a loaded host paces the
    // synthetic producer slower; what the test holds is that every queued sample arrived).
    assert!(
        report.queued > 10_000,
        "too few samples queued: {}",
        report.queued
    );
    for (i, handle) in subscribers.into_iter().enumerate() {
        let seen = handle
            .join()
            .expect("subscriber thread")
            .expect("subscriber");
        assert_complete(&format!("subscriber {i}"), &seen, &report);
        assert!(
            seen.events.contains(&service::event_id::FAULT),
            "subscriber {i} got no fault event: {:?}",
            seen.events
        );
    }
}

/// A child process that is killed when dropped (so a failed assertion leaves nothing behind).
struct ChildGuard(Option<Child>);

impl ChildGuard {
    fn child(&mut self) -> &mut Child {
        self.0.as_mut().expect("child present")
    }

    fn sigkill(&mut self) {
        let child = self.child();
        child.kill().expect("SIGKILL");
        let _ = child.wait();
    }

    fn sigterm(&mut self) {
        let pid = self.child().id() as libc::pid_t;
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe { libc::kill(pid, libc::SIGTERM) };
    }

    /// Waits for exit (bounded) while draining its pipes; returns (success, stdout, stderr).
    fn finish(mut self, timeout_s: f64) -> (bool, String, String) {
        let mut child = self.0.take().expect("child present");
        let out = drain_pipe(child.stdout.take());
        let err = drain_pipe(child.stderr.take());
        let exited = wait_for(timeout_s, || matches!(child.try_wait(), Ok(Some(_))));
        if !exited {
            let _ = child.kill();
        }
        let status = child.wait().expect("wait");
        let text = |h: JoinHandle<String>| h.join().unwrap_or_default();
        (exited && status.success(), text(out), text(err))
    }
}

/// Reads a pipe to its end on a thread (a child blocked on a full pipe never exits).
fn drain_pipe(pipe: Option<impl Read + Send + 'static>) -> JoinHandle<String> {
    std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(mut p) = pipe {
            let _ = p.read_to_string(&mut s);
        }
        s
    })
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// This test binary again, as a synthetic publisher on `service` for `duration_s`.
fn spawn_publisher_process(service: &str, duration_s: f64) -> ChildGuard {
    let exe = std::env::current_exe().expect("test binary path");
    let child = Command::new(exe)
        .args([
            "--ignored",
            "--exact",
            "telemetry_ipc::child_publisher",
            "--nocapture",
        ])
        .env("LATHE_TEST_CHILD_SERVICE", service)
        .env("LATHE_TEST_CHILD_DURATION_S", duration_s.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn the child publisher");
    ChildGuard(Some(child))
}

/// `lathe-avc monitor --service NAME --json` plus `extra`, stdout and stderr piped.
fn spawn_monitor(service: &str, extra: &[&str]) -> ChildGuard {
    let child = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["monitor", "--service", service, "--json"])
        .args(extra)
        .env("RUST_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn lathe-avc monitor");
    ChildGuard(Some(child))
}

/// Per run id: (samples, last sequence) from a monitor's JSON lines.
type RunCounts = Arc<Mutex<BTreeMap<u64, (u64, u64)>>>;

/// Reads a monitor's JSON lines on a thread, counting samples per run.
fn count_json_lines(guard: &mut ChildGuard) -> (RunCounts, JoinHandle<()>) {
    let stdout = guard.child().stdout.take().expect("piped stdout");
    let counts: RunCounts = Arc::default();
    let c = Arc::clone(&counts);
    let handle = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else {
                continue;
            };
            let (Some(run), Some(seq)) = (v["run_id"].as_u64(), v["sequence"].as_u64()) else {
                continue;
            };
            let mut map = c.lock().unwrap_or_else(|p| p.into_inner());
            let e = map.entry(run).or_insert((0, 0));
            *e = (e.0 + 1, seq);
        }
    });
    (counts, handle)
}

fn snapshot(counts: &RunCounts) -> BTreeMap<u64, (u64, u64)> {
    counts.lock().unwrap_or_else(|p| p.into_inner()).clone()
}

/// The child publisher's report (the line `REPORT {json}` on its stdout).
fn child_report(stdout: &str) -> SyntheticReportLite {
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("REPORT "))
        .unwrap_or_else(|| panic!("no REPORT line in the child's stdout:\n{stdout}"));
    let v: serde_json::Value = serde_json::from_str(line).expect("report JSON");
    SyntheticReportLite {
        queued: v["queued"].as_u64().unwrap_or(0),
        send_failures: v["publisher"]["send_failures"].as_u64().unwrap_or(u64::MAX),
    }
}

#[derive(Debug)]
struct SyntheticReportLite {
    queued: u64,
    send_failures: u64,
}

#[test]
fn sigkill_of_a_subscriber_process_does_not_disturb_the_publisher() {
    let _lock = serialize();
    init_tracing();
    let name = unique_service("subkill");
    let _holder = hold_service(&name);
    let attached = Arc::new(AtomicUsize::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let witness = subscriber_thread(&name, Arc::clone(&attached), Arc::clone(&stop));
    assert!(wait_for(20.0, || attached.load(Ordering::Acquire) == 1));
    let mut victim = spawn_monitor(&name, &[]);
    let (victim_counts, _reader) = count_json_lines(&mut victim);
    let config = {
        let mut c = SyntheticConfig::new(&name);
        c.duration_s = Some(5.0);
        c
    };
    let publisher = std::thread::spawn(move || run_synthetic(&config, &AtomicBool::new(false)));
    let victim_received = wait_for(20.0, || {
        snapshot(&victim_counts).values().map(|c| c.0).sum::<u64>() >= 1000
    });
    victim.sigkill();
    assert!(victim_received, "the monitor to be killed received nothing");
    let (ok, _, err) = spawn_monitor(&name, &["--count", "2000", "--timeout-s", "20"]).finish(30.0);
    assert!(ok, "a monitor started after the SIGKILL failed:\n{err}");
    let report = publisher
        .join()
        .expect("publisher thread")
        .expect("synthetic run");
    stop.store(true, Ordering::Release);
    let seen = witness.join().expect("witness thread").expect("witness");
    assert_eq!(report.publisher.send_failures, 0, "{report:?}");
    assert_eq!(report.ring_dropped, 0, "{report:?}");
    assert_complete("witness", &seen, &report);
}

#[test]
fn sigkill_of_the_publisher_then_restart_cleans_up_and_the_monitor_reattaches() {
    let _lock = serialize();
    let name = unique_service("pubkill");
    let mut monitor = spawn_monitor(&name, &["--timeout-s", "60"]);
    let (counts, reader) = count_json_lines(&mut monitor);
    let mut first = spawn_publisher_process(&name, 60.0);
    assert!(
        wait_for(30.0, || snapshot(&counts).values().any(|c| c.0 >= 5000)),
        "the monitor did not receive the first publisher's samples"
    );
    first.sigkill();
    let second = spawn_publisher_process(&name, 2.0);
    let (ok, out, err) = second.finish(30.0);
    assert!(ok, "the restarted publisher failed:\n{err}");
    assert!(
        err.contains("removed the stale iceoryx2 resources of dead node"),
        "no cleanup message from the restarted publisher:\n{err}"
    );
    let second_report = child_report(&out);
    assert_eq!(second_report.send_failures, 0);
    // Run ids are CLOCK_REALTIME at the producer's creation: the second run has the larger one.
    let second_run_count = || {
        let runs = snapshot(&counts);
        (runs.len() == 2).then(|| runs.values().next_back().map_or(0, |c| c.0))
    };
    let complete = wait_for(10.0, || second_run_count() == Some(second_report.queued));
    monitor.sigterm();
    let (ok, _, monitor_err) = monitor.finish(20.0);
    let _ = reader.join();
    let runs = snapshot(&counts);
    assert!(ok, "the monitor did not stop cleanly:\n{monitor_err}");
    assert_eq!(runs.len(), 2, "expected two runs: {runs:?}\n{monitor_err}");
    assert!(
        complete,
        "the monitor did not get all {} samples of the second run: {runs:?}\n{monitor_err}",
        second_report.queued
    );
    assert!(
        monitor_err.contains("1 publisher restarts") && monitor_err.contains("0 missing in 0 gaps"),
        "{monitor_err}"
    );
}

#[test]
fn sigkill_of_a_lone_publisher_then_restart_needs_no_manual_cleanup() {
    let _lock = serialize();
    let name = unique_service("lonekill");
    let mut first = spawn_publisher_process(&name, 60.0);
    std::thread::sleep(Duration::from_millis(1500));
    first.sigkill();
    let (ok, out, err) = spawn_publisher_process(&name, 1.0).finish(30.0);
    assert!(ok, "the restarted publisher failed:\n{err}");
    assert!(
        err.contains("removed the stale iceoryx2 resources of dead node"),
        "{err}"
    );
    assert!(child_report(&out).queued > 0);
}

/// Child mode: a synthetic publisher driven by the environment (run by the tests above).
#[test]
#[ignore = "run by the other tests as a child process"]
fn child_publisher() {
    let Ok(service) = std::env::var("LATHE_TEST_CHILD_SERVICE") else {
        return;
    };
    init_tracing();
    let duration_s = std::env::var("LATHE_TEST_CHILD_DURATION_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5.0);
    let mut config = SyntheticConfig::new(&service);
    config.duration_s = Some(duration_s);
    let report = run_synthetic(&config, &AtomicBool::new(false)).expect("synthetic run");
    println!(
        "REPORT {}",
        serde_json::to_string(&report).expect("report JSON")
    );
}

#[test]
fn monitor_records_every_sample_to_csv_and_prints_status_lines_without_a_terminal() {
    let _lock = serialize();
    init_tracing();
    let name = unique_service("csv");
    let _holder = hold_service(&name);
    let dir = tempfile::tempdir().expect("temp dir");
    let csv = dir.path().join("samples.csv");
    let csv_arg = csv.to_str().expect("utf-8 path").to_string();
    let monitor = {
        let child = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
            .args(["monitor", "--service", &name, "--csv", &csv_arg])
            .args(["--count", "15000", "--timeout-s", "30"])
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn lathe-avc monitor");
        ChildGuard(Some(child))
    };
    // Give the monitor time to attach to the held service before the first sample.
    std::thread::sleep(Duration::from_millis(1500));
    let mut config = SyntheticConfig::new(&name);
    config.duration_s = Some(3.0);
    let publisher = std::thread::spawn(move || run_synthetic(&config, &AtomicBool::new(false)));
    let (ok, out, err) = monitor.finish(40.0);
    let report = publisher.join().expect("publisher").expect("synthetic run");
    assert!(ok, "monitor failed:\n{err}");
    assert!(report.queued >= 15000, "{report:?}");
    let text = std::fs::read_to_string(&csv).expect("CSV file");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(lathe_telemetry::record::csv_header().as_str())
    );
    let sequences: Vec<u64> = lines
        .map(|l| {
            l.split(',')
                .next()
                .and_then(|s| s.parse().ok())
                .expect("sequence")
        })
        .collect();
    assert_eq!(sequences.len(), 15000);
    assert!(
        sequences.windows(2).all(|w| w[1] == w[0] + 1),
        "CSV rows are not consecutive"
    );
    assert!(out.contains("samples/s"), "no status line:\n{out}");
    // While samples arrive, the rate is never reported as 0 (not even before a whole second).
    let with_samples: Vec<&str> = out.lines().filter(|l| l.contains(" seq ")).collect();
    assert!(
        !with_samples.is_empty(),
        "no status line with samples:\n{out}"
    );
    for line in &with_samples {
        assert!(
            !line.contains("| 0 samples/s"),
            "rate 0 while samples arrive: {line}"
        );
    }
    assert!(err.contains("0 missing in 0 gaps"), "{err}");
    assert_eq!(
        err.matches("attached to telemetry service").count(),
        1,
        "the attach is reported once:\n{err}"
    );
}
