//! Both systemd units for real, under their hardening (system-call filters, namespaces, the
//! gateway's IP filter): a guest booted with the host's systemd as PID 1 (tests/vm/init with
//! `lathe_systemd=1`, tests/vm/units-guest.sh) starts the daemon's unit on vcan0 beside the
//! device emulator, with telemetry, SCHED_FIFO and CPU pinning, resets it (`systemctl reload`),
//! starts the gateway's unit, reads the machine with the OPC UA client over Basic256Sha256
//! SignAndEncrypt, tries the gateway from an address outside its `IPAddressAllow=`, and stops
//! both. The units are the shipped ones but for what this guest lacks: the configuration's
//! path (its /etc is the host's, read-only) and the daemon's wait for udev's can0 device (no
//! udev here; vcan0 is up before the unit starts). Any system call a filter forbids kills its
//! process with SIGSYS, which the checks would see.

use super::common::python;
use super::{boot, cache_dir, read_text, repo, sync_variant, table, tail, write};
use serde_json::Value;
use std::path::{Path, PathBuf};

const UNIT: &str = include_str!("../../systemd/lathe-avc.service");
const GATEWAY_UNIT: &str = include_str!("../../systemd/lathe-avc-gateway.service");
/// The configuration path the shipped units name.
const SHIPPED_CONFIG: &str = "/etc/lathe-avc/lathe-avc.toml";
/// The target the guest boots into and the service that runs the scenario.
const TARGET: &str = "lathe-units.target";
/// The units' guest may take this long, s (about 3 minutes here on a loaded machine).
const UNITS_VM_TIMEOUT_S: u32 = 900;
/// The control thread's FIFO priority and CPU in this run.
const RT_PRIORITY: i64 = 80;
const RT_CPU: i64 = 1;

/// The venv's python with asyncua of the pinned version (as tests/gateway.rs), and the client.
fn client() -> (PathBuf, PathBuf) {
    let dir = repo().join("examples/opcua-client");
    let version = python::pin(&dir.join("requirements.txt"), "asyncua");
    let py = python::venv_with(
        &format!("python-asyncua-{version}"),
        "asyncua",
        &version,
        "asyncua",
        "the units' guest (an OPC UA client of the gateway)",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    (py, dir.join("lathe_client.py"))
}

/// The OPC UA client (python, lathe_client.py) and its certificate in `results`/client/, made
/// on the host: a 2048-bit key takes long in a software-emulated guest.
pub(super) fn client_with_certificate(results: &Path) -> (PathBuf, PathBuf) {
    let (python, client) = client();
    let cert_dir = results.join("client");
    std::fs::create_dir_all(&cert_dir).unwrap_or_else(|e| panic!("{}: {e}", cert_dir.display()));
    let cert = std::process::Command::new(&python)
        .arg(&client)
        .args(["cert", "--dir"])
        .arg(&cert_dir)
        .output()
        .unwrap_or_else(|e| panic!("lathe_client.py cert: {e}"));
    assert!(
        cert.status.success(),
        "lathe_client.py cert: {}",
        python::output_text(&cert)
    );
    (python, client)
}

/// The VM's SYNC cycle with telemetry on (a gateway reads it) and a gateway listening at
/// `endpoint` that trusts the test client's certificate and has no operators (the client only
/// reads; the shipped file's users_file is not in the guest).
pub(super) fn with_gateway(endpoint: &str) -> toml::Table {
    let mut config: toml::Table = sync_variant("vcan0")
        .parse()
        .unwrap_or_else(|e| panic!("the SYNC variant: {e}"));
    let mut telemetry = table(&config, "telemetry");
    telemetry.insert("enabled".into(), true.into());
    config.insert("telemetry".into(), telemetry.into());
    let mut gateway = table(&config, "gateway");
    gateway.insert("endpoint".into(), endpoint.into());
    gateway.insert("trust_all_client_certificates".into(), true.into());
    gateway.remove("users_file");
    config.insert("gateway".into(), gateway.into());
    config
}

/// The daemon's and the gateway's configuration: [`with_gateway`] on all interfaces, the
/// control thread at FIFO 80 on CPU 1.
fn units_config() -> String {
    let mut config = with_gateway("opc.tcp://0.0.0.0:4840");
    let mut realtime = table(&config, "realtime");
    realtime.insert("priority".into(), RT_PRIORITY.into());
    realtime.insert("cpu".into(), RT_CPU.into());
    config.insert("realtime".into(), realtime.into());
    toml::to_string(&config).unwrap_or_else(|e| panic!("serializing the units' config: {e}"))
}

/// udev's device unit for can0, which the daemon's unit waits for (no udev in the guest).
const CAN0_DEVICE: &str = "sys-subsystem-net-devices-can0.device";

/// A shipped unit as this guest runs it: the configuration at `config`, and no wait for
/// [`CAN0_DEVICE`] (a `Wants=` left empty goes). Panics when more than that would differ.
fn as_in_the_guest(unit: &str, config: &Path) -> String {
    let mut changed = 0;
    let mut out = String::new();
    for line in unit.lines() {
        if line.trim_start().starts_with('#') {
            out += line;
            out.push('\n');
            continue;
        }
        let adjusted = line
            .replace(SHIPPED_CONFIG, &config.display().to_string())
            .split(' ')
            .filter(|word| *word != CAN0_DEVICE)
            .collect::<Vec<_>>()
            .join(" ")
            .replace(&format!("={CAN0_DEVICE}"), "=");
        changed += usize::from(adjusted != line);
        if !adjusted.ends_with('=') {
            out += &adjusted;
            out.push('\n');
        }
    }
    assert!(
        changed <= 3,
        "the guest changes {changed} settings of a unit"
    );
    out
}

/// The host's passwd and group with the units' user (a free id).
fn with_service_user() -> (String, String) {
    let passwd =
        std::fs::read_to_string("/etc/passwd").unwrap_or_else(|e| panic!("/etc/passwd: {e}"));
    let group = std::fs::read_to_string("/etc/group").unwrap_or_else(|e| panic!("/etc/group: {e}"));
    let taken = |text: &str, id: u32| {
        text.lines()
            .any(|l| l.split(':').nth(2) == Some(id.to_string().as_str()))
    };
    let id = (900..999)
        .find(|&id| !taken(&passwd, id) && !taken(&group, id))
        .unwrap_or_else(|| panic!("no free system id in 900..999 for the lathe-avc user"));
    (
        format!(
            "{}lathe-avc:x:{id}:{id}:lathe-avc:/nonexistent:/usr/sbin/nologin\n",
            passwd
        ),
        format!("{}lathe-avc:x:{id}:\n", group),
    )
}

/// Writes what tests/vm/units-guest.sh reads into `results`, with the OPC UA client's
/// certificate.
fn stage(results: &Path) {
    let (python, client) = client_with_certificate(results);
    let config = results.join("units.toml");
    write(&config, &units_config());
    let units = results.join("units");
    std::fs::create_dir_all(&units).unwrap_or_else(|e| panic!("{}: {e}", units.display()));
    write(
        &units.join("lathe-avc.service"),
        &as_in_the_guest(UNIT, &config),
    );
    write(
        &units.join("lathe-avc-gateway.service"),
        &as_in_the_guest(GATEWAY_UNIT, &config),
    );
    let script = repo().join("tests/vm/units-guest.sh");
    write(
        &units.join("lathe-units-run.service"),
        &format!(
            "[Unit]\nDescription=lathe-avc: both units under their filters\nAfter=basic.target\n\n[Service]\nType=oneshot\nTimeoutStartSec=infinity\nExecStart=/bin/sh -c '/bin/sh {script} run {r} > {r}/guest.log 2>&1; echo $? > {r}/guest.rc; sync; echo o > /proc/sysrq-trigger'\n",
            script = script.display(),
            r = results.display()
        ),
    );
    write(
        &units.join(TARGET),
        "[Unit]\nDescription=lathe-avc: the units' guest\nRequires=lathe-units-run.service\nAfter=lathe-units-run.service\n",
    );
    let (passwd, group) = with_service_user();
    write(&results.join("passwd"), &passwd);
    write(&results.join("group"), &group);
    write(
        &results.join("units.env"),
        &format!(
            "BIN={}\nCONFIG={}\nPYTHON={}\nCLIENT={}\n",
            env!("CARGO_BIN_EXE_lathe-avc"),
            config.display(),
            python.display(),
            client.display()
        ),
    );
}

/// `systemctl show`'s KEY=VALUE lines of `results/units.NAME`.
fn shown(results: &Path, name: &str) -> std::collections::BTreeMap<String, String> {
    read_text(&results.join(format!("units.{name}")))
        .lines()
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect()
}

/// The value of `key:` in a /proc status file.
fn status_field(status: &str, key: &str) -> String {
    status
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{key}:")))
        .map(|v| v.trim().to_owned())
        .unwrap_or_default()
}

/// Unit `unit` (files `units.WHO.*`) came up, ran under a seccomp filter, was never restarted
/// and stopped with success (a process killed by a filter ends with Result=signal).
fn unit_problems(results: &Path, who: &str, unit: &str) -> Vec<String> {
    let mut problems = Vec::new();
    let mut expect = |ok: bool, what: String| {
        if !ok {
            problems.push(format!("{unit}: {what}"));
        }
    };
    let start_rc = read_text(&results.join(format!("units.{who}.start-rc")));
    expect(
        start_rc.trim() == "0",
        format!("systemctl start exited {}", start_rc.trim()),
    );
    let started = shown(results, &format!("{who}.started"));
    expect(
        started.get("SubState").map(String::as_str) == Some("running"),
        format!("after start: {started:?}"),
    );
    let status = read_text(&results.join(format!("units.{who}.status")));
    let seccomp = status_field(&status, "Seccomp");
    eprintln!(
        "units: {unit}: Seccomp {seccomp}, {} filter(s), NoNewPrivs {}, VmLck {}",
        status_field(&status, "Seccomp_filters"),
        status_field(&status, "NoNewPrivs"),
        status_field(&status, "VmLck")
    );
    expect(
        seccomp == "2",
        format!("Seccomp: {seccomp:?} (2 = a filter)"),
    );
    let before = shown(results, &format!("{who}.before-stop"));
    expect(
        before.get("SubState").map(String::as_str) == Some("running")
            && before.get("NRestarts").map(String::as_str) == Some("0"),
        format!("before the stop: {before:?}"),
    );
    let stopped = shown(results, &format!("{who}.stopped"));
    eprintln!("units: {unit}: after the stop: {stopped:?}");
    expect(
        stopped.get("Result").map(String::as_str) == Some("success"),
        format!("after the stop: {stopped:?}"),
    );
    problems
}

/// The daemon's unit: the control thread under SCHED_FIFO at its priority on its CPU, memory
/// locked, the loop ran without a fault.
fn daemon_problems(results: &Path) -> Vec<String> {
    let mut problems = unit_problems(results, "daemon", "lathe-avc.service");
    // Absent when the daemon did not run to its stop (the other checks say why).
    let summary: Value =
        serde_json::from_str(&read_text(&results.join("units.daemon.json"))).unwrap_or(Value::Null);
    let rt = &summary["realtime"];
    let threads = read_text(&results.join("units.daemon.threads"));
    eprintln!(
        "units: lathe-avc.service: {} cycles, faults {}, realtime {rt}, threads (name, policy, priority): {}",
        summary["cycles"],
        summary["faults"],
        threads.lines().collect::<Vec<_>>().join(" | ")
    );
    let fifo_thread = threads
        .lines()
        .any(|l| l.ends_with(&format!(" 1 {RT_PRIORITY}")));
    let granted = summary["realtime_granted"] == true
        && rt["fifo"] == true
        && rt["memory_locked"] == true
        && rt["priority"] == RT_PRIORITY
        && rt["cpu"] == RT_CPU;
    if !(granted && fifo_thread) {
        problems.push(format!(
            "lathe-avc.service: real time not granted under the unit: {rt}; threads:\n{threads}"
        ));
    }
    let faults = summary["faults"].as_array().map_or(0, Vec::len);
    if faults != 0 || summary["cycles"].as_u64().unwrap_or(0) < 1_000 {
        problems.push(format!(
            "lathe-avc.service: {} cycles, faults {}",
            summary["cycles"], summary["faults"]
        ));
    }
    problems
}

/// The gateway's unit: the client read the running machine through it; an address outside
/// `IPAddressAllow=` was not let in, this host was.
fn gateway_problems(results: &Path) -> Vec<String> {
    let mut problems = unit_problems(results, "gateway", "lathe-avc-gateway.service");
    let rc = read_text(&results.join("units.read-rc"));
    let read: Value =
        serde_json::from_str(&read_text(&results.join("units.read.json"))).unwrap_or(Value::Null);
    let nodes = &read["nodes"];
    eprintln!(
        "units: lathe-avc-gateway.service: the client read Online {} State {} Configuration.Hash {}",
        nodes["Online"]["value"], nodes["State"]["value"], nodes["Configuration.Hash"]["value"]
    );
    if rc.trim() != "0" || nodes["Online"]["value"] != true || nodes["State"]["value"] != "running"
    {
        problems.push(format!(
            "lathe-avc-gateway.service: the client read (exit {}): {}\n{}",
            rc.trim(),
            tail(&read_text(&results.join("units.read.json")), 5),
            tail(&read_text(&results.join("units.client.log")), 20)
        ));
    }
    let connect = read_text(&results.join("units.connect"));
    eprintln!(
        "units: who may connect: {}",
        connect.lines().collect::<Vec<_>>().join(" | ")
    );
    let line = |host: &str| connect.lines().find(|l| l.starts_with(host)).unwrap_or("");
    if !line("127.0.0.1 ").ends_with("accepted") || !line("198.51.100.1 ").contains("refused") {
        problems.push(format!(
            "lathe-avc-gateway.service: IPAddressAllow= should let 127.0.0.1 in and keep 198.51.100.1 out:\n{connect}"
        ));
    }
    problems
}

#[test]
fn both_units_run_under_their_filters_in_a_systemd_guest() {
    // The guest mounts private tmpfs on these (systemd needs them writable, and the gateway's
    // PrivateTmp would hide a checkout in /tmp from it anyway): a checkout there is not seen.
    for dir in ["/tmp", "/var", "/run"] {
        assert!(
            !repo().starts_with(dir),
            "the checkout {} lies under {dir}, on which the systemd guest mounts a tmpfs: clone the repository elsewhere (e.g. under $HOME) to run this test",
            repo().display()
        );
    }
    let _vm = super::one_vm_at_a_time();
    let results = cache_dir()
        .join("runs")
        .join(format!("units-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&results);
    std::fs::create_dir_all(&results).unwrap_or_else(|e| panic!("{}: {e}", results.display()));
    stage(&results);
    boot(
        &results,
        &repo().join("tests/vm/units-guest.sh"),
        &format!("lathe_systemd=1 systemd.unit={TARGET}"),
        UNITS_VM_TIMEOUT_S,
    );
    eprintln!("{}", read_text(&results.join("guest.log")));
    let journal = read_text(&results.join("units.journal"));
    let mut problems = daemon_problems(&results);
    problems.extend(gateway_problems(&results));
    let killed: Vec<&str> = journal
        .lines()
        .filter(|l| l.contains("status=31/SYS"))
        .collect();
    if !killed.is_empty() {
        problems.insert(
            0,
            format!("killed by a system-call filter:\n{}", killed.join("\n")),
        );
    }
    assert!(
        problems.is_empty(),
        "results in {}:\n{}\njournal (tail):\n{}",
        results.display(),
        problems.join("\n"),
        tail(&journal, 40)
    );
    let _ = std::fs::remove_dir_all(&results);
}
