//! The OPC UA gateway with a real client this project did not write: the Python `asyncua` of
//! examples/opcua-client/requirements.txt (installed from PyPI into a venv under the target
//! directory when missing; the tests fail saying so when they cannot), through
//! examples/opcua-client/lathe_client.py. Each test runs `lathe-avc run` on the simulated lathe
//! (10 kHz) and `lathe-avc gateway` on a service and a port of its own; every session is
//! Basic256Sha256 SignAndEncrypt with the certificate the gateway generated and a client
//! certificate trusted the documented way (moved from pki/rejected/ to pki/trusted/).
//!
//! The tests take one lock: they would run in parallel (own services and ports), but three
//! 10 kHz daemons and the clients' RSA on a two-core host would make the deadline comparison of
//! the resilience test meaningless.

mod common;

use common::python::{self, spawn, wait_for};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant, SystemTime};

const MANIFEST_DIR: &str = env!("CARGO_MANIFEST_DIR");
const OPERATOR: (&str, &str) = ("alice", "alice-pw-1");
const VIEWER: (&str, &str) = ("bob", "bob-pw-2");

fn client_dir() -> PathBuf {
    Path::new(MANIFEST_DIR).join("examples/opcua-client")
}

/// The venv's python with asyncua of the pinned version.
fn python_bin() -> PathBuf {
    static PYTHON: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    PYTHON
        .get_or_init(|| {
            let version = python::pin(&client_dir().join("requirements.txt"), "asyncua");
            python::venv_with(
                &format!("python-asyncua-{version}"),
                "asyncua",
                &version,
                "asyncua",
                "the OPC UA gateway tests",
            )
        })
        .clone()
        .unwrap_or_else(|e| panic!("{e}"))
}

fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// A child that is stopped when the test ends, also on a failure: SIGTERM, then SIGKILL after
/// 3 s.
struct Guard {
    child: Option<Child>,
}

impl Guard {
    fn new(child: Child) -> Self {
        Self { child: Some(child) }
    }

    fn id(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    fn kill9(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Waits for the exit (killed after `timeout`); the exit code.
    fn wait(&mut self, what: &str, timeout: Duration) -> Option<i32> {
        let mut c = self.child.take()?;
        wait_for(&mut c, what, timeout)
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            python::signal_and_reap(&mut c, libc::SIGTERM, Duration::from_secs(3));
        }
    }
}

/// One test's daemon configuration, gateway, PKI and client certificate.
struct Rig {
    dir: PathBuf,
    config: PathBuf,
    url: String,
    gateway: Guard,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or_else(|e| panic!("no free port: {e}"))
}

fn lathe() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lathe-avc"));
    c.env("RUST_LOG", "info");
    c
}

impl Rig {
    fn new(name: &str) -> Self {
        Self::with_config(name, |dir, name| {
            common::sim_config_on_own_service(dir, name).0
        })
    }

    /// The shipped simulated lathe (regeneration, the tool mode: it chatters beyond the
    /// lobes) on a service of its own, without the vibration check (fault 211 would stop the
    /// chatter about 1 s after it grows).
    fn chattering(name: &str) -> Self {
        Self::with_config(name, |dir, name| {
            let service = format!("lathe-avc-test/{}/{name}", std::process::id());
            let text = common::harsh_text_with(&[
                ("missed_deadline_streak", "1000000"),
                ("vibration_limit_m", "0"),
                ("service_name", &format!("\"{service}\"")),
            ]);
            let config = dir.join("sim.toml");
            std::fs::write(&config, text).unwrap_or_else(|e| panic!("{}: {e}", config.display()));
            config
        })
    }

    fn with_config(name: &str, write_config: impl FnOnce(&Path, &str) -> PathBuf) -> Self {
        let dir =
            std::env::temp_dir().join(format!("lathe-avc-gateway-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let config = write_config(&dir, name);
        let users = dir.join("users");
        for ((user, password), role) in [(OPERATOR, "operator"), (VIEWER, "viewer")] {
            let mut add = lathe()
                .args(["gateway-user", "add", user, "--role", role, "--users-file"])
                .arg(&users)
                .stdin(Stdio::piped())
                .stdout(Stdio::null())
                .spawn()
                .unwrap_or_else(|e| panic!("{e}"));
            if let Some(mut stdin) = add.stdin.take() {
                writeln!(stdin, "{password}").unwrap_or_else(|e| panic!("{e}"));
            }
            let status = add.wait().unwrap_or_else(|e| panic!("{e}"));
            assert!(status.success(), "gateway-user add {user} failed");
        }
        let url = format!("opc.tcp://127.0.0.1:{}", free_port());
        let gateway = Self::start_gateway(&dir, &config, &url, "gateway");
        let rig = Self {
            dir,
            config,
            url,
            gateway,
        };
        rig.client(&["cert", "--dir", &rig.client_dir()]);
        rig.trust_client();
        rig
    }

    fn start_gateway(dir: &Path, config: &Path, url: &str, log: &str) -> Guard {
        let mut gw = lathe();
        gw.arg("gateway")
            .arg("--config")
            .arg(config)
            .args(["--endpoint", url])
            .arg("--state-dir")
            .arg(dir.join("state"))
            .arg("--pki-dir")
            .arg(dir.join("pki"))
            .arg("--users-file")
            .arg(dir.join("users"));
        Guard::new(spawn(gw, log, dir))
    }

    /// Stops the gateway (SIGTERM) and starts a new one on the same state, PKI and port.
    fn restart_gateway(&mut self) {
        let old = std::mem::replace(&mut self.gateway, Guard { child: None });
        drop(old);
        self.gateway = Self::start_gateway(&self.dir, &self.config, &self.url, "gateway-again");
    }

    fn client_dir(&self) -> String {
        self.dir.join("client").display().to_string()
    }

    /// Runs lathe_client.py; its JSON output.
    fn client(&self, args: &[&str]) -> serde_json::Value {
        let out = Command::new(python_bin())
            .arg(client_dir().join("lathe_client.py"))
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("cannot run the asyncua client: {e}"));
        let text = String::from_utf8_lossy(&out.stdout);
        serde_json::from_str(text.trim()).unwrap_or_else(|e| {
            panic!(
                "lathe_client.py {args:?}: {e}\n{}\ngateway log:\n{}",
                python::output_text(&out),
                self.log("gateway.err")
            )
        })
    }

    fn session(&self, command: &str, extra: &[&str]) -> serde_json::Value {
        let dir = self.client_dir();
        let mut args = vec![command, "--url", &self.url, "--dir", &dir];
        args.extend_from_slice(extra);
        self.client(&args)
    }

    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }

    /// The commissioning step of the README: a new client is refused and its certificate lands
    /// in pki/rejected/; the operator moves it to pki/trusted/.
    fn trust_client(&self) {
        let until = Instant::now() + Duration::from_secs(20);
        let first = loop {
            let r = self.session("read", &[]);
            let err = r["error"].as_str().unwrap_or_default().to_string();
            // The gateway may not listen yet (connection refused): try again.
            if err.contains("BadCertificateUntrusted")
                || r.get("error").is_none()
                || Instant::now() > until
            {
                break r;
            }
            std::thread::sleep(Duration::from_millis(300));
        };
        assert!(
            first["error"]
                .as_str()
                .is_some_and(|e| e.contains("BadCertificateUntrusted")),
            "an unknown client certificate must be refused: {first}\n{}",
            self.log("gateway.err")
        );
        let rejected = self.dir.join("pki/rejected");
        let trusted = self.dir.join("pki/trusted");
        let mut moved = 0;
        for e in
            std::fs::read_dir(&rejected).unwrap_or_else(|e| panic!("{}: {e}", rejected.display()))
        {
            let p = e.unwrap_or_else(|e| panic!("{e}")).path();
            if let Some(name) = p.file_name() {
                std::fs::rename(&p, trusted.join(name)).unwrap_or_else(|e| panic!("{e}"));
                moved += 1;
            }
        }
        assert_eq!(moved, 1, "one rejected client certificate");
        assert!(
            self.dir.join("pki/own/cert.der").exists(),
            "the generated application certificate"
        );
    }

    fn daemon(&self, name: &str, extra: &[&str]) -> Guard {
        let mut c = lathe();
        c.arg("run").arg("--config").arg(&self.config).args(extra);
        Guard::new(spawn(c, name, &self.dir))
    }

    /// Starts `watch` and waits for its subscription.
    fn watcher(&self, seconds: f64) -> (Guard, PathBuf) {
        self.watcher_of(seconds, &[])
    }

    /// Starts `watch` of Online, State and `nodes` (paths under Machine) and waits for its
    /// subscription.
    fn watcher_of(&self, seconds: f64, nodes: &[&str]) -> (Guard, PathBuf) {
        let dir = self.client_dir();
        let mut c = Command::new(python_bin());
        c.arg(client_dir().join("lathe_client.py")).args([
            "watch",
            "--url",
            &self.url,
            "--dir",
            &dir,
            "--seconds",
            &seconds.to_string(),
        ]);
        for n in nodes {
            c.args(["--node", n]);
        }
        let guard = Guard::new(spawn(c, "watch", &self.dir));
        let path = self.dir.join("watch.out");
        self.wait_line(&path, "the subscription", Duration::from_secs(20), |v| {
            v["subscribed"] == true
        });
        (guard, path)
    }

    /// Waits for a line of a `watch` output that `pred` accepts; that line.
    fn wait_line(
        &self,
        path: &Path,
        what: &str,
        timeout: Duration,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let until = Instant::now() + timeout;
        loop {
            let text = std::fs::read_to_string(path).unwrap_or_default();
            if let Some(v) = text
                .lines()
                .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
                .find(|v| pred(v))
            {
                return v;
            }
            assert!(
                Instant::now() < until,
                "no {what} within {timeout:?}; watch:\n{text}\n{}\ngateway:\n{}",
                self.log("watch.err"),
                self.log("gateway.err")
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}: {text}", path.display()))
}

fn number(v: &serde_json::Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what}: not a number: {v}"))
}

/// UNECE codes as OPC UA UnitIds (the characters packed as bytes).
fn unit_id(code: &str) -> i64 {
    code.bytes().fold(0i64, |acc, b| (acc << 8) | i64::from(b))
}

/// Browse and read the model while the daemon runs; the per-axis figures against the daemon's
/// own summary; then kill -9 the gateway and check the daemon did not care.
///
/// Tolerance: the daemon runs 10 s and the client reads after 8 s, when the gateway's windows
/// hold every running sample since the daemon came online (the 10 s window is not full yet, so
/// the values are Uncertain) except the last ~1.5 s that the summary also has. Over 8.5 s of a
/// stationary process whose narrow-band modes sit at 100-200 Hz (thousands of periods) the
/// RMS of the shared part differs by a few percent at most: 10 % for the displacement and
/// force RMS (measured: -4.9 % and 0.0 % radially; the summary also has the loop's first
/// moments, which the gateway may miss).
#[test]
fn values_match_the_daemons_summary_and_killing_the_gateway_costs_the_loop_nothing() {
    let _serial = serial();
    let started = Instant::now();
    let mut rig = Rig::new("values");
    let summary = rig.dir.join("summary.json");
    let summary_arg = summary.display().to_string();
    let started_utc = now_s();
    let mut daemon = rig.daemon("daemon", &["--duration-s", "10", "--summary", &summary_arg]);
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(8).saturating_sub(t0.elapsed()));
    let read_at = now_s();
    let model = rig.session("read", &[]);
    let read_done = now_s();
    rig.gateway.kill9();
    let killed_after_s = t0.elapsed().as_secs_f64();
    let rc = daemon.wait("daemon", Duration::from_secs(30));
    assert_eq!(rc, Some(0), "the daemon: {}", rig.log("daemon.err"));
    assert!(
        model.get("error").is_none(),
        "read: {model}\n{}",
        rig.log("gateway.err")
    );
    let nodes = &model["nodes"];
    let s = read_json(&summary);
    eprintln!("gateway killed {killed_after_s:.1} s into the run");

    // The model: every node the README lists, with its unit.
    let units = [
        ("Radial.DisplacementRms1s", "MTR"),
        ("Radial.DisplacementRms10s", "MTR"),
        ("Radial.VibrationReduction", "P1"),
        ("Radial.ControlForceRms", "NEW"),
        ("Radial.ControlForcePeak", "NEW"),
        ("Radial.SaturatedFraction", "P1"),
        ("Tangential.DisplacementRms10s", "MTR"),
        ("LoopHealth.WakeLatencyP99", "4H"),
        ("Configuration.LoopRate", "HTZ"),
        ("Configuration.ActuationDelay", "SEC"),
        ("Configuration.Radial.GainMargin", "2N"),
        ("Configuration.Radial.PhaseMargin", "DD"),
        ("Configuration.Tangential.DelayMargin", "SEC"),
        ("Radial.Chatter.Frequency", "HTZ"),
        ("Tangential.Chatter.Severity", "C62"),
        ("SpindleSpeed", "RPM"),
        ("RecommendedSpindleSpeed", "RPM"),
        ("RecommendedSpindleSpeedDepthLimit", "MMT"),
    ];
    for (node, code) in units {
        assert_eq!(
            nodes[node]["unit_id"].as_i64(),
            Some(unit_id(code)),
            "{node}: EngineeringUnits {code}: {}",
            nodes[node]
        );
    }
    for node in [
        "Online",
        "State",
        "StateCode",
        "FaultCode",
        "FaultReason",
        "LoopHealth.Cycles",
        "LoopHealth.MissedDeadlines",
        "Configuration.File",
        "Configuration.Hash",
        "ResetFault",
        "RequestStop",
        "SetSpindleSpeed",
        "Radial.Chatter.Detected",
        "Tangential.Chatter.Detected",
    ] {
        assert!(nodes.get(node).is_some(), "no Machine.{node} in {nodes}");
    }
    // The speed the daemon was told: `cutting.spindle_speed_rpm`, no chatter in this cut.
    assert_eq!(nodes["SpindleSpeed"]["value"], 2200.0);
    for axis in ["Radial", "Tangential"] {
        assert_eq!(
            nodes[format!("{axis}.Chatter.Detected")]["value"],
            false,
            "{axis}"
        );
    }
    assert_eq!(model["event_notifier"], 1, "Machine emits events");
    assert_eq!(nodes["Online"]["value"], true);
    assert_eq!(nodes["State"]["value"], "running");
    let ns = model["namespace_index"].as_i64().unwrap_or(-1);
    assert_eq!(
        nodes["State"]["node_id"],
        format!("ns={ns};s=Machine.State")
    );
    let text = std::fs::read_to_string(&rig.config).unwrap_or_default();
    assert_eq!(
        nodes["Configuration.Hash"]["value"].as_str(),
        Some(lathe_gateway::sha256_hex(text.as_bytes()).as_str())
    );
    assert_eq!(nodes["Configuration.LoopRate"]["value"], 10000.0);
    // The margins are those of `design --json`.
    let design = lathe()
        .args(["design", "--json", "--config"])
        .arg(&rig.config)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let design: serde_json::Value =
        serde_json::from_slice(&design.stdout).unwrap_or_else(|e| panic!("design --json: {e}"));
    for (i, axis) in ["Radial", "Tangential"].iter().enumerate() {
        for (node, key) in [
            ("GainMargin", "gain_margin_db"),
            ("PhaseMargin", "phase_margin_deg"),
            ("DelayMargin", "delay_margin_s"),
        ] {
            assert_eq!(
                nodes[format!("Configuration.{axis}.{node}")]["value"],
                design["axes"][i]["margins"][key],
                "{axis}.{node}"
            );
        }
    }
    // Source timestamps are the samples' times, in UTC: those of the update the Read saw,
    // made while the client ran (its start-up takes seconds on a loaded machine) or at most one
    // update period (100 ms, with slack) before it started.
    let source = number(
        &nodes["Radial.DisplacementRms10s"]["source_timestamp"],
        "source timestamp",
    );
    assert!(
        source > read_at - 0.5 && source < read_done + 0.05,
        "source timestamp {source} outside the read, {read_at} .. {read_done}"
    );
    // One update, one snapshot: every node the telemetry window feeds carries the update's
    // SourceTimestamp, so values read in one request are of one window.
    let mut fed = 0;
    for (name, entry) in nodes.as_object().into_iter().flatten() {
        let windowed = ["Radial.", "Tangential.", "LoopHealth."]
            .iter()
            .any(|p| name.starts_with(p))
            || [
                "State",
                "StateCode",
                "FaultCode",
                "FaultReason",
                "SpindleSpeed",
                "RecommendedSpindleSpeed",
                "RecommendedSpindleSpeedDepthLimit",
            ]
            .contains(&name.as_str());
        if windowed {
            fed += 1;
            assert_eq!(
                number(&entry["source_timestamp"], name),
                source,
                "{name} is of another update than Radial.DisplacementRms10s"
            );
        }
    }
    assert!(fed >= 25, "{fed} windowed nodes read");

    for (i, axis) in ["Radial", "Tangential"].iter().enumerate() {
        let a = &s["axes"][i];
        let get = |n: &str| number(&nodes[format!("{axis}.{n}")]["value"], n);
        let status = |n: &str| nodes[format!("{axis}.{n}")]["status"].clone();
        let rms = get("DisplacementRms10s");
        let rms_summary = number(&a["displacement_rms_m"], "displacement_rms_m");
        let force = get("ControlForceRms");
        let force_summary = number(&a["force_rms_N"], "force_rms_N");
        let peak = get("ControlForcePeak");
        let peak_summary = number(&a["force_peak_N"], "force_peak_N");
        eprintln!(
            "{axis}: displacement RMS gateway {:.3} nm, summary {:.3} nm ({:+.1} %); force RMS {force:.3} / {force_summary:.3} N ({:+.1} %); peak {peak:.2} / {peak_summary:.2} N; 1 s RMS {:.3} nm",
            rms * 1e9,
            rms_summary * 1e9,
            100.0 * (rms / rms_summary - 1.0),
            100.0 * (force / force_summary - 1.0),
            get("DisplacementRms1s") * 1e9
        );
        assert!(
            (rms / rms_summary - 1.0).abs() < 0.10,
            "{axis}: displacement RMS"
        );
        assert!(
            (force / force_summary - 1.0).abs() < 0.10,
            "{axis}: force RMS"
        );
        // The loop's largest force comes as it takes the tool in its first cycles, which the
        // gateway may miss (its subscriber attaches up to 50 ms after the service appears, and
        // the service keeps no history): never above the summary's.
        assert!(
            peak <= peak_summary * (1.0 + 1e-9) && peak > 0.0,
            "{axis}: peak"
        );
        assert_eq!(
            get("SaturatedFraction"),
            100.0 * number(&a["saturated_fraction"], "saturated")
        );
        // The 10 s window is short of full until the update the Read saw is 10 s into the
        // run (the read is meant for 8 s in; on a loaded machine the client may start late).
        let into_run_s = source - started_utc;
        if into_run_s < 9.5 {
            assert_eq!(
                status("DisplacementRms10s"),
                "Uncertain",
                "the 10 s window is not full {into_run_s:.1} s into the run"
            );
        }
        assert_eq!(status("DisplacementRms1s"), "Good");
        assert_eq!(
            status("VibrationReduction"),
            "BadNoData",
            "no passive baseline"
        );
    }

    // Resilience: the daemon ran its 10 s to the end with the gateway killed under it: exit 0
    // (above), no fault, every cycle of the run counted. Its missed deadlines are printed, not
    // asserted: on this shared, non-real-time host they follow the load of the moment (a run
    // without any gateway missed 191 and one with it 1142, beside two busy CPUs), and the
    // loop's timing is measured where the load is controlled, in benches/loop_latency.rs.
    let missed = s["missed_deadlines"].as_u64().unwrap_or(u64::MAX);
    let cycles = s["cycles"].as_u64().unwrap_or(0);
    assert!(cycles > 90_000, "the daemon ran on: {cycles} cycles");
    assert_eq!(s["faults"], serde_json::json!([]), "the daemon's faults");
    eprintln!(
        "missed deadlines: {missed} of {cycles} cycles (the gateway killed at {killed_after_s:.1} s); test wall {:.1} s",
        started.elapsed().as_secs_f64()
    );
}

/// A fault injected with --sim-fault reaches a subscribed client as a State change and an
/// event with its reason; ResetFault is refused to anonymous and to a viewer
/// (BadUserAccessDenied) and succeeds for an operator, after which State leaves faulted. The
/// endpoints offer Basic256Sha256 Sign and SignAndEncrypt with the generated certificate, and
/// no None.
#[test]
fn a_fault_is_seen_and_an_operator_resets_it_over_sign_and_encrypt() {
    let _serial = serial();
    let started = Instant::now();
    let rig = Rig::new("fault");
    let endpoints = rig.client(&["endpoints", "--url", &rig.url]);
    let list = endpoints
        .as_array()
        .unwrap_or_else(|| panic!("endpoints: {endpoints}"));
    for mode in ["Sign", "SignAndEncrypt"] {
        assert!(
            list.iter().any(|e| e["policy"] == "Basic256Sha256"
                && e["mode"] == mode
                && e["has_certificate"] == true),
            "no Basic256Sha256 {mode} endpoint: {endpoints}"
        );
    }
    assert!(
        list.iter()
            .all(|e| e["mode"] != "None_" && e["policy"] != "None"),
        "None offered: {endpoints}"
    );
    let (_watch, watch) = rig.watcher(30.0);
    // The fault at cycle 30000 (3 s), over after 10 cycles: a reset can clear it.
    let _daemon = rig.daemon(
        "daemon",
        &[
            "--duration-s",
            "20",
            "--sim-fault",
            "nan:radial@30000-30010",
        ],
    );
    rig.wait_line(&watch, "State running", Duration::from_secs(20), |v| {
        v["node"] == "Machine.State" && v["value"] == "running"
    });
    let faulted = rig.wait_line(&watch, "State faulted", Duration::from_secs(20), |v| {
        v["node"] == "Machine.State" && v["value"] == "faulted"
    });
    let event = rig.wait_line(&watch, "the fault event", Duration::from_secs(5), |v| {
        v["event"]
            .as_str()
            .is_some_and(|e| e.starts_with("running -> faulted"))
    });
    assert_eq!(
        event["event"],
        format!(
            "running -> faulted: {} (code 100)",
            lathe_control::fault_code_reason(100)
        )
    );
    assert!(number(&event["severity"], "severity") >= 700.0);

    let anonymous = rig.session("call", &["ResetFault"]);
    assert_eq!(anonymous["status"], "BadUserAccessDenied", "{anonymous}");
    let viewer = rig.session(
        "call",
        &["ResetFault", "--user", VIEWER.0, "--password", VIEWER.1],
    );
    assert_eq!(viewer["status"], "BadUserAccessDenied", "{viewer}");
    let wrong = rig.session(
        "call",
        &["ResetFault", "--user", OPERATOR.0, "--password", "nope"],
    );
    assert!(
        wrong.get("error").is_some(),
        "a wrong password must not log in: {wrong}"
    );
    let t_faulted = number(&faulted["t"], "t");
    let operator = rig.session(
        "call",
        &["ResetFault", "--user", OPERATOR.0, "--password", OPERATOR.1],
    );
    assert_eq!(
        operator["status"],
        "Good",
        "{operator}\n{}",
        rig.log("gateway.err")
    );
    let after = rig.wait_line(
        &watch,
        "State leaving faulted",
        Duration::from_secs(5),
        |v| {
            v["node"] == "Machine.State"
                && v["value"] != "faulted"
                && number(&v["t"], "t") > t_faulted
        },
    );
    assert_ne!(after["value"], "offline");
    assert!(
        rig.log("daemon.err")
            .contains(&format!("fault reset requested by \"{}\"", OPERATOR.0)),
        "the daemon logs who reset: {}",
        rig.log("daemon.err")
    );
    eprintln!(
        "state after the reset: {}; test wall {:.1} s",
        after["value"],
        started.elapsed().as_secs_f64()
    );
}

/// kill -9 of the daemon: Online = false within 2 s (the gateway's offline timeout is 1 s);
/// a new daemon on the same service (it removes its dead predecessor's iceoryx2 resources at
/// start): Online = true again, with no gateway restart.
#[test]
fn offline_within_2_s_of_kill_9_and_online_again_when_the_daemon_restarts() {
    let _serial = serial();
    let started = Instant::now();
    let rig = Rig::new("offline");
    let (_watch, watch) = rig.watcher(30.0);
    let mut daemon = rig.daemon("daemon", &[]);
    let online = |after: f64| {
        move |v: &serde_json::Value| {
            v["node"] == "Machine.Online" && v["value"] == true && number(&v["t"], "t") > after
        }
    };
    rig.wait_line(
        &watch,
        "Online = true",
        Duration::from_secs(20),
        online(0.0),
    );
    std::thread::sleep(Duration::from_secs(1));
    let pid = daemon.id();
    let killed_at = now_s();
    daemon.kill9();
    let offline = rig.wait_line(&watch, "Online = false", Duration::from_secs(5), |v| {
        v["node"] == "Machine.Online" && v["value"] == false && number(&v["t"], "t") > killed_at
    });
    let detected_s = number(&offline["t"], "t") - killed_at;
    let restarted_at = now_s();
    let _again = rig.daemon("daemon-again", &["--duration-s", "10"]);
    let back = rig.wait_line(
        &watch,
        "Online = true after the restart",
        Duration::from_secs(20),
        online(restarted_at),
    );
    eprintln!(
        "daemon {pid} killed: offline after {detected_s:.2} s; restarted: online after {:.2} s; test wall {:.1} s",
        number(&back["t"], "t") - restarted_at,
        started.elapsed().as_secs_f64()
    );
    assert!(
        detected_s < 2.0,
        "offline reported {detected_s:.2} s after kill -9"
    );
    rig.wait_line(&watch, "the offline event", Duration::from_secs(1), |v| {
        v["event"]
            .as_str()
            .is_some_and(|e| e.contains("-> offline"))
    });
}

/// The passive baseline end to end: `run --passive` flags its samples, the gateway keeps the
/// 10 s RMS of a full passive window in its state file, a restarted gateway reads it back, and
/// the controlled run that follows reports its reduction against it.
#[test]
fn a_passive_run_sets_the_baseline_that_survives_a_gateway_restart() {
    let _serial = serial();
    let started = Instant::now();
    let mut rig = Rig::new("baseline");
    let mut passive = rig.daemon("passive", &["--passive", "--duration-s", "11.5"]);
    assert_eq!(
        passive.wait("passive daemon", Duration::from_secs(40)),
        Some(0),
        "{}",
        rig.log("passive.err")
    );
    let state = rig.dir.join("state");
    let file = std::fs::read_dir(&state)
        .unwrap_or_else(|e| panic!("{}: {e}\n{}", state.display(), rig.log("gateway.err")))
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "json"))
        .unwrap_or_else(|| panic!("no baseline in {}", state.display()));
    let baseline = read_json(&file);
    let passive_rms = [
        number(&baseline["radial"]["displacement_rms_m"], "radial baseline"),
        number(
            &baseline["tangential"]["displacement_rms_m"],
            "tangential baseline",
        ),
    ];
    rig.restart_gateway();
    let _controlled = rig.daemon("controlled", &["--duration-s", "8"]);
    std::thread::sleep(Duration::from_secs(4));
    let model = rig.session("read", &[]);
    assert!(
        model.get("error").is_none(),
        "read: {model}\n{}",
        rig.log("gateway-again.err")
    );
    for (i, axis) in ["Radial", "Tangential"].iter().enumerate() {
        let r = &model["nodes"][format!("{axis}.VibrationReduction")];
        let rms = number(
            &model["nodes"][format!("{axis}.DisplacementRms10s")]["value"],
            "rms",
        );
        let reduction = number(&r["value"], "reduction");
        // One Read request sees one update: the reduction and the RMS it was computed from
        // carry the same SourceTimestamp (README, Shop-floor integration).
        let rms_time = &model["nodes"][format!("{axis}.DisplacementRms10s")]["source_timestamp"];
        assert!(
            rms_time.is_number() && *rms_time == r["source_timestamp"],
            "{axis}: the reduction ({}) and the RMS ({rms_time}) come from different updates",
            r["source_timestamp"]
        );
        eprintln!(
            "{axis}: passive baseline {:.1} nm, controlled {:.1} nm, reduction {reduction:.1} % ({})",
            passive_rms[i] * 1e9,
            rms * 1e9,
            r["status"]
        );
        assert!((reduction - 100.0 * (1.0 - rms / passive_rms[i])).abs() < 1e-6);
        // The shipped design reaches about 93 % (README, Results).
        assert!(reduction > 80.0, "{axis}: reduction {reduction} %");
        assert_eq!(r["status"], "Uncertain", "less than a full 10 s window");
    }
    eprintln!("test wall {:.1} s", started.elapsed().as_secs_f64());
}

/// The hash the shop's MES watches is the configuration as loaded: a re-commissioned
/// `plant.toml` pulled in by `include` changes `Configuration.Hash`, and it is the identity
/// `check` prints (the run summary carries it too: tests/it/identity.rs).
#[test]
fn the_configuration_hash_changes_with_an_included_file_as_in_check() {
    let _serial = serial();
    let mut rig = Rig::new("hash");
    let text = std::fs::read_to_string(&rig.config).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(&rig.config, format!("include = [\"plant.toml\"]\n{text}"))
        .unwrap_or_else(|e| panic!("{e}"));
    let mut hashes = Vec::new();
    for stiffness in ["1.68e7", "1.69e7"] {
        let plant = format!("[axes.radial.tool]\nstiffness_N_per_m = {stiffness}\n");
        std::fs::write(rig.dir.join("plant.toml"), plant).unwrap_or_else(|e| panic!("{e}"));
        rig.restart_gateway();
        let check = lathe()
            .args(["check", "--config"])
            .arg(&rig.config)
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        let check = String::from_utf8_lossy(&check.stdout).into_owned();
        let from_check = check
            .lines()
            .find_map(|l| l.strip_prefix("identity: sha256 "))
            .and_then(|rest| rest.split(' ').next())
            .unwrap_or_else(|| panic!("no identity in check's output:\n{check}"))
            .to_string();
        let until = Instant::now() + Duration::from_secs(20);
        let model = loop {
            let m = rig.session("read", &[]);
            if m.get("error").is_none() || Instant::now() > until {
                break m;
            }
            std::thread::sleep(Duration::from_millis(300));
        };
        let served = model["nodes"]["Configuration.Hash"]["value"]
            .as_str()
            .unwrap_or_else(|| panic!("no hash: {model}\n{}", rig.log("gateway-again.err")))
            .to_string();
        eprintln!("stiffness {stiffness}: Configuration.Hash {served}");
        assert_eq!(served, from_check, "the gateway and check agree");
        hashes.push(served);
    }
    assert_ne!(hashes[0], hashes[1], "the included file is covered");
    assert_ne!(
        hashes[1],
        lathe_gateway::sha256_hex(format!("include = [\"plant.toml\"]\n{text}").as_bytes()),
        "not the main file's text alone"
    );
}

/// Chatter end to end: the depth grows through the lobes of the shipped simulated lathe
/// (`run --depth-ramp-mm`; the tangential axis' controlled limit, about 0.67 mm at 2200
/// rev/min, is the lower: `lobes --truth`), the daemon's detector declares chatter, and a
/// client sees the episode's start event (naming the axis, the frequency and the severity) and,
/// in one Read, `Chatter.Detected` true on that axis with its frequency near the tool's modes;
/// then an operator sets a new spindle speed, which `SpindleSpeed` shows (anonymous and an
/// out-of-range speed are refused). No timing is asserted: the waits are generous.
#[test]
fn chatter_is_seen_as_an_event_and_on_the_axis_nodes_and_an_operator_sets_the_speed() {
    let _serial = serial();
    let started = Instant::now();
    let rig = Rig::chattering("chatter");
    let (_watch, watch) = rig.watcher_of(
        120.0,
        &["Radial.Chatter.Detected", "Tangential.Chatter.Detected"],
    );
    // The limit is reached about 10 s in, the detector declares it within seconds; the
    // radial axis follows near 19 s. The ramp goes on to the end, so the chatter does too.
    let _daemon = rig.daemon(
        "daemon",
        &["--duration-s", "40", "--depth-ramp-mm", "0.4:1.2"],
    );
    let start = rig.wait_line(
        &watch,
        "a chatter start event",
        Duration::from_secs(90),
        |v| {
            v["event"]
                .as_str()
                .is_some_and(|e| e.starts_with("chatter on the") && !e.contains("ended"))
        },
    );
    let message = start["event"].as_str().unwrap_or_default().to_string();
    eprintln!("event: {message} (severity {})", start["severity"]);
    assert_eq!(number(&start["severity"], "severity"), 700.0);
    assert!(
        message.starts_with("chatter on the tangential axis: "),
        "the tangential axis chatters first: {message}"
    );
    let event_hz: f64 = message
        .split(": ")
        .nth(1)
        .and_then(|rest| rest.split(" Hz").next())
        .and_then(|hz| hz.parse().ok())
        .unwrap_or_else(|| panic!("no frequency in {message:?}"));
    assert!(
        (700.0..950.0).contains(&event_hz),
        "event frequency {event_hz} Hz"
    );
    assert!(message.contains(", severity "), "{message}");

    // One Read: Detected, Frequency and Severity of one update (one SourceTimestamp).
    let until = Instant::now() + Duration::from_secs(40);
    let nodes = loop {
        let model = rig.session("read", &[]);
        let nodes = model["nodes"].clone();
        if nodes["Tangential.Chatter.Detected"]["value"] == true {
            break nodes;
        }
        assert!(
            Instant::now() < until,
            "Tangential.Chatter.Detected never read true after the event: {model}\n{}",
            rig.log("gateway.err")
        );
        std::thread::sleep(Duration::from_millis(500));
    };
    let chatter = |n: &str| &nodes[format!("Tangential.Chatter.{n}")];
    let hz = number(&chatter("Frequency")["value"], "Chatter.Frequency");
    let severity = number(&chatter("Severity")["value"], "Chatter.Severity");
    eprintln!(
        "read: tangential chatter {hz:.0} Hz, severity {severity:.1}; radial detected {}",
        nodes["Radial.Chatter.Detected"]["value"]
    );
    assert!((700.0..950.0).contains(&hz), "Chatter.Frequency {hz} Hz");
    assert!(severity > 1.0, "Chatter.Severity {severity}");
    for n in ["Detected", "Frequency", "Severity"] {
        assert_eq!(chatter(n)["status"], "Good", "Tangential.Chatter.{n}");
        assert_eq!(
            chatter(n)["source_timestamp"],
            nodes["Tangential.DisplacementRms1s"]["source_timestamp"],
            "Tangential.Chatter.{n} is of the read's update"
        );
    }
    rig.wait_line(&watch, "Detected true", Duration::from_secs(5), |v| {
        v["node"] == "Machine.Tangential.Chatter.Detected" && v["value"] == true
    });
    // The recommendation: a speed whose controlled limit is 1.5 x the 0.4 mm cut.
    if nodes["RecommendedSpindleSpeed"]["status"] == "Good" {
        let limit = number(
            &nodes["RecommendedSpindleSpeedDepthLimit"]["value"],
            "RecommendedSpindleSpeedDepthLimit",
        );
        assert!(limit >= 0.6, "recommended depth limit {limit} mm");
        eprintln!(
            "recommended {} rev/min, limit {limit:.3} mm",
            nodes["RecommendedSpindleSpeed"]["value"]
        );
    } else {
        assert_eq!(nodes["RecommendedSpindleSpeed"]["status"], "BadNoData");
    }

    // SetSpindleSpeed: operators only, a finite speed >= 0.
    let anonymous = rig.session("call", &["SetSpindleSpeed", "--double", "2500"]);
    assert_eq!(anonymous["status"], "BadUserAccessDenied", "{anonymous}");
    let login = ["--user", OPERATOR.0, "--password", OPERATOR.1];
    let negative = rig.session(
        "call",
        &[&["SetSpindleSpeed", "--double", "-5"][..], &login[..]].concat(),
    );
    assert_eq!(negative["status"], "BadOutOfRange", "{negative}");
    let set = rig.session(
        "call",
        &[&["SetSpindleSpeed", "--double", "2500"][..], &login[..]].concat(),
    );
    assert_eq!(set["status"], "Good", "{set}\n{}", rig.log("gateway.err"));
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let model = rig.session("read", &[]);
        if model["nodes"]["SpindleSpeed"]["value"] == 2500.0 {
            break;
        }
        assert!(
            Instant::now() < until,
            "SpindleSpeed never read 2500: {}\n{}",
            model["nodes"]["SpindleSpeed"],
            rig.log("daemon.err")
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(
        rig.log("daemon.err").contains(&format!(
            "spindle speed 2500 rev/min from \"{}\"",
            OPERATOR.0
        )),
        "the daemon logs who set the speed: {}",
        rig.log("daemon.err")
    );
    eprintln!("test wall {:.1} s", started.elapsed().as_secs_f64());
}
