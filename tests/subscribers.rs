//! The third-party telemetry subscribers of examples/subscribers/: the minimal Rust one depends
//! on lathe-telemetry alone; the Python one's ctypes structure is the Rust sample's layout, field
//! by field, with the type name, size and alignment iceoryx2 matches services by; and both, run
//! beside `lathe-avc run` (simulated lathe, 10 kHz) for 10 s, receive every sample.
//!
//! The Python tests install iceoryx2 from PyPI (the version of examples/subscribers/python/
//! requirements.txt, which must be the Rust iceoryx2's of Cargo.lock) into a venv under the target
//! directory when it is not there yet, and fail saying so when they cannot.

mod common;

use common::python::{self, output_text, spawn, target_and_profile, wait_for};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

const MANIFEST_DIR: &str = env!("CARGO_MANIFEST_DIR");
/// The Rust subscriber's package and binary.
const RUST_SUBSCRIBER: &str = "lathe-telemetry-subscriber";
/// How long each subscriber counts samples, s.
const LISTEN_S: f64 = 10.0;

fn python_dir() -> PathBuf {
    Path::new(MANIFEST_DIR).join("examples/subscribers/python")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "lathe-avc-subscribers-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("temp dir: {e}"));
    dir
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}: {text}", path.display()))
}

/// The iceoryx2 version of Cargo.lock.
fn rust_iceoryx2_version() -> String {
    let lock = std::fs::read_to_string(Path::new(MANIFEST_DIR).join("Cargo.lock"))
        .unwrap_or_else(|e| panic!("Cargo.lock: {e}"));
    let mut lines = lock.lines();
    while let Some(line) = lines.next() {
        if line.trim() == "name = \"iceoryx2\"" {
            let version = lines.next().unwrap_or_default();
            return version
                .trim()
                .trim_start_matches("version = ")
                .trim_matches('"')
                .to_string();
        }
    }
    panic!("no iceoryx2 package in Cargo.lock")
}

/// The iceoryx2 pin of requirements.txt (`iceoryx2==X`).
fn python_iceoryx2_pin() -> String {
    python::pin(&python_dir().join("requirements.txt"), "iceoryx2")
}

/// A Python with iceoryx2 of the pinned version: the venv `<target>/python-iceoryx2-X`, made and
/// filled from PyPI on first use (once per test process). Panics with what failed.
fn python() -> PathBuf {
    static PYTHON: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    PYTHON
        .get_or_init(install_python)
        .clone()
        .unwrap_or_else(|e| panic!("{e}"))
}

fn install_python() -> Result<PathBuf, String> {
    let version = python_iceoryx2_pin();
    let rust = rust_iceoryx2_version();
    if version != rust {
        return Err(format!(
            "examples/subscribers/python/requirements.txt pins iceoryx2=={version} but the Rust side (Cargo.lock) has iceoryx2 {rust}: the Python binding must be the same iceoryx2 release (the shared-memory protocol is not stable across releases)"
        ));
    }
    python::venv_with(
        &format!("python-iceoryx2-{version}"),
        "iceoryx2",
        &version,
        "iceoryx2",
        "the Python subscriber tests",
    )
}

/// The Rust subscriber's binary, built by cargo for this test's profile (a no-op when it is up to
/// date; a `cargo test` releases its build lock before it runs the tests).
fn rust_subscriber() -> PathBuf {
    static BIN: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    BIN.get_or_init(|| {
        let (target, profile) = target_and_profile();
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut c = Command::new(cargo);
        c.args([
            "build",
            "--quiet",
            "-p",
            RUST_SUBSCRIBER,
            "--bin",
            RUST_SUBSCRIBER,
        ])
        .arg("--manifest-path")
        .arg(Path::new(MANIFEST_DIR).join("Cargo.toml"))
        .arg("--target-dir")
        .arg(&target);
        match profile.as_str() {
            "debug" => {}
            "release" => {
                c.arg("--release");
            }
            other => {
                c.args(["--profile", other]);
            }
        }
        let out = c.output().map_err(|e| format!("cannot run cargo: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "building {RUST_SUBSCRIBER} failed:\n{}",
                output_text(&out)
            ));
        }
        Ok(target.join(&profile).join(RUST_SUBSCRIBER))
    })
    .clone()
    .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_rust_subscriber_depends_on_lathe_telemetry_alone() {
    let graph = common::cargo_graph::workspace_graph();
    let direct = graph
        .get(RUST_SUBSCRIBER)
        .unwrap_or_else(|| panic!("{RUST_SUBSCRIBER} is not in the workspace"));
    assert_eq!(
        direct.iter().map(String::as_str).collect::<Vec<_>>(),
        ["lathe-telemetry"],
        "{RUST_SUBSCRIBER}'s direct dependencies"
    );
    // Everything it reaches is lathe-telemetry's: never the app or the design.
    let reach = common::cargo_graph::reachable(&graph, RUST_SUBSCRIBER);
    for never in ["lathe-avc", "lathe-design", "clap", "ratatui", "plotters"] {
        assert!(
            !reach.contains_key(never),
            "{RUST_SUBSCRIBER} reaches {never}"
        );
    }
    assert!(
        reach.contains_key("iceoryx2"),
        "iceoryx2 comes through lathe-telemetry"
    );
}

#[test]
fn the_python_iceoryx2_is_the_rust_release() {
    assert_eq!(
        python_iceoryx2_pin(),
        rust_iceoryx2_version(),
        "requirements.txt against Cargo.lock"
    );
}

/// The Rust layout (offset_of! per field) plus what iceoryx2 recorded for the payload and the
/// user header in a service the Rust side created, against the ctypes structure; the Python side
/// also opens that service with its ctypes type.
#[test]
fn the_ctypes_structure_is_the_rust_layout() {
    use iceoryx2::service::port_factory::PortFactory as _;
    use lathe_telemetry::service;
    let py = python();
    let dir = scratch("layout");
    let name = format!("lathe-avc-test/{}/layout", std::process::id());
    let (data_name, _) = service::service_names(&name).unwrap_or_else(|e| panic!("{e}"));
    let node = service::create_node("layout-test").unwrap_or_else(|e| panic!("{e}"));
    let svc =
        service::open_or_create_telemetry(&node, &data_name).unwrap_or_else(|e| panic!("{e}"));
    let details = svc.static_config().message_type_details();
    let detail = |d: &iceoryx2::service::static_config::message_type_details::TypeDetail| {
        serde_json::json!({
            "type_name": d.type_name().to_string(),
            "size": d.size(),
            "alignment": d.alignment(),
        })
    };
    let mut layout = serde_json::to_value(lathe_telemetry::layout::sample_layout())
        .unwrap_or_else(|e| panic!("{e}"));
    layout["iceoryx2_recorded"] = serde_json::json!({
        "payload": detail(&details.payload),
        "user_header": detail(&details.user_header),
    });
    assert_eq!(
        layout["iceoryx2_recorded"]["payload"]["type_name"],
        lathe_telemetry::TELEMETRY_TYPE_NAME
    );
    let path = dir.join("layout.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&layout).unwrap_or_default(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let out = Command::new(&py)
        .arg(python_dir().join("check_layout.py"))
        .arg("--layout")
        .arg(&path)
        .args(["--open-service", &name])
        .current_dir(python_dir())
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", py.display()));
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
    assert!(
        out.status.success(),
        "check_layout.py: {}",
        output_text(&out)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("layout OK"));

    // The check sees a difference: a layout with one offset moved fails, naming the field.
    let mut wrong = layout.clone();
    wrong["axis"]["fields"][3]["offset"] = serde_json::json!(999);
    let bad = dir.join("wrong.json");
    std::fs::write(&bad, wrong.to_string()).unwrap_or_else(|e| panic!("{e}"));
    let out = Command::new(&py)
        .arg(python_dir().join("check_layout.py"))
        .arg("--layout")
        .arg(&bad)
        .current_dir(python_dir())
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        !out.status.success(),
        "a wrong offset passed: {}",
        output_text(&out)
    );
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("AxisTelemetry.flags: offset"),
        "{}",
        output_text(&out)
    );
}

/// Both subscribers beside a real daemon (the embedded default configuration: the simulated
/// lathe at 10 kHz, every cycle published) on a service of its own, for 10 s each: samples
/// received = 10 s x rate / decimation (less the cycles the loaded machine skipped), and no gap.
#[test]
fn both_subscribers_receive_every_sample_beside_a_running_daemon() {
    let py = python();
    let rust = rust_subscriber();
    let dir = scratch("daemon");
    let (config, service) = common::sim_config_on_own_service(&dir, "subscribers");
    let listen = LISTEN_S.to_string();
    let common_args = [
        "--service",
        service.as_str(),
        "--duration-s",
        listen.as_str(),
        "--timeout-s",
        "60",
        "--print-every",
        "1000",
    ];
    // The subscribers first: they wait for the service, then count 10 s from their first sample.
    let mut rust_cmd = Command::new(&rust);
    rust_cmd
        .args(common_args)
        .arg("--summary-json")
        .arg(dir.join("rust.json"));
    let mut rust_child = spawn(rust_cmd, "rust subscriber", &dir);
    let mut py_cmd = Command::new(&py);
    py_cmd
        .arg(python_dir().join("subscriber.py"))
        .args(common_args)
        .arg("--summary-json")
        .arg(dir.join("python.json"))
        .current_dir(python_dir());
    let mut py_child = spawn(py_cmd, "python subscriber", &dir);
    std::thread::sleep(Duration::from_millis(500));
    let mut daemon_cmd = Command::new(env!("CARGO_BIN_EXE_lathe-avc"));
    daemon_cmd
        .args([
            "run",
            "--duration-s",
            &(LISTEN_S + 4.0).to_string(),
            "--summary",
        ])
        .arg(dir.join("daemon.json"))
        .arg("--config")
        .arg(&config)
        .env("RUST_LOG", "warn");
    let mut daemon = spawn(daemon_cmd, "daemon", &dir);
    let daemon_rc = wait_for(&mut daemon, "daemon", Duration::from_secs(90));
    let rust_rc = wait_for(&mut rust_child, "rust subscriber", Duration::from_secs(30));
    let py_rc = wait_for(&mut py_child, "python subscriber", Duration::from_secs(30));
    let log = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap_or_default();
    assert_eq!(daemon_rc, Some(0), "daemon: {}", log("daemon.err"));
    assert_eq!(
        rust_rc,
        Some(0),
        "rust subscriber: {}",
        log("rust-subscriber.err")
    );
    assert_eq!(
        py_rc,
        Some(0),
        "python subscriber: {}",
        log("python-subscriber.err")
    );

    let d = read_json(&dir.join("daemon.json"));
    let rate = d["loop_rate_hz"]
        .as_f64()
        .unwrap_or_else(|| panic!("no loop_rate_hz in the daemon's summary: {d}"));
    eprintln!(
        "daemon: cycles {}, missed deadlines {}, telemetry {}",
        d["cycles"], d["missed_deadlines"], d["telemetry"]
    );
    for who in ["rust", "python"] {
        let s = read_json(&dir.join(format!("{who}.json")));
        let received = s["received"].as_u64().unwrap_or(0);
        let decimation = s["decimation"].as_u64().unwrap_or(0).max(1);
        let expected = LISTEN_S * rate / decimation as f64;
        let first = s["first_sequence"].as_u64().unwrap_or(0);
        let last = s["last_sequence"].as_u64().unwrap_or(0);
        eprintln!(
            "{who}: received {received} (expected {expected:.0}), sequence {first}..={last}, gaps {}, missing {}, wall {:.3} s, {:.1} samples/s, sample clock {:.3} s, at most {} samples waiting in one drain (buffer 8192)",
            s["gaps"],
            s["missing"],
            s["wall_s"].as_f64().unwrap_or(0.0),
            s["rate_hz"].as_f64().unwrap_or(0.0),
            s["sample_clock_s"].as_f64().unwrap_or(0.0),
            s["max_batch"],
        );
        assert_eq!(s["gaps"], 0, "{who}: sequence gaps: {s}");
        assert_eq!(s["missing"], 0, "{who}: {s}");
        assert_eq!(s["restarts"], 0, "{who}: {s}");
        assert_eq!(
            last + 1 - first,
            received,
            "{who}: every sample in between: {s}"
        );
        // A loaded, non-real-time machine skips some cycles (no sample for those); 10 % is far
        // more than this machine's measured misses, and more samples than cycles is impossible.
        let ratio = received as f64 / expected;
        assert!(
            (0.90..=1.02).contains(&ratio),
            "{who}: received {received} samples in {LISTEN_S} s, expected {expected:.0} ({:.1} %): {s}",
            100.0 * ratio
        );
    }
}
