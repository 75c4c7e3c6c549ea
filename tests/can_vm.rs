//! The SocketCAN backend on a real Linux CAN stack. This machine's kernel has no AF_CAN, so the
//! test boots Debian's kernel under qemu (software emulation), shares the host's filesystem
//! read-only over 9p, and runs the built `lathe-avc` in the guest: the device emulator
//! (`can-device`) and the daemon (`run`) on vcan0, for a clean closed-loop run and for each
//! fault (a vxcan pair for ENOBUFS). Scripts: tests/vm/ (prepare.sh installs qemu, busybox and
//! kmod when missing, and caches the kernel and the initramfs under target/can-vm/).
//!
//! Timing inside the emulated machine means nothing (a cycle takes about 2 ms of wall time
//! instead of 357 us), so the test config lets the loop overrun its deadlines and waits long
//! for frames (see `test_variant`); the SYNC/TPDO lockstep keeps the control deterministic:
//! the closed loop over the kernel's CAN stack must give the host's simulated study, tick for
//! tick.

mod common;

use lathe_avc::study::{StudyOptions, dynamic_rms, run_study};
use lathe_hal::AXES;
use lathe_hal::can::DeviceFaults;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// SYNCs answered before a fault starts.
const FAULT_AFTER: u64 = 300;
/// The daemon's TPDO timeout inside the VM, us.
const VM_TPDO_TIMEOUT_US: i64 = 2_000_000;
/// The daemon's heartbeat timeout inside the VM, ms.
const VM_HEARTBEAT_TIMEOUT_MS: i64 = 5_000;
/// The amplifier's RPDO timeout inside the VM, us (stalls of the guest as for the TPDO).
const VM_RPDO_TIMEOUT_US: i64 = 2_000_000;
/// The whole VM run may take this long, s.
const VM_TIMEOUT_S: u32 = 900;

/// What a scenario runs in the guest (tests/vm/guest.sh).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// The emulator and one daemon.
    Run,
    /// The emulator, daemon A, and two more daemons on the same bus (`second_daemon`).
    SecondDaemon,
    /// The emulator and the conformance kit (`conformance`).
    Conformance,
    /// The emulator with the spindle stopped and `commission` (`commission_run`).
    Commission,
}

/// One run of the emulator and the daemon in the guest.
struct Scenario {
    name: &'static str,
    kind: Kind,
    /// "vcan" or "vxcan" (see tests/vm/guest.sh).
    bus: &'static str,
    /// Daemon run time, s.
    seconds: u32,
    /// can-device options.
    device_args: String,
    /// What the daemon's first fault must say (None: no fault).
    fault: Option<&'static str>,
    /// The fault latches exactly this many cycles after SYNC FAULT_AFTER (lockstep), rather than
    /// some time later (None).
    cycle_offset: Option<u64>,
    /// The nodes still take RPDOs after the fault, or time their RPDO out (so the amplifier
    /// must end at zero).
    listening: bool,
}

fn scenarios(results: &Path) -> Vec<Scenario> {
    let n = FAULT_AFTER;
    let fault = |name, bus, seconds, args: String, text, cycle_offset, listening| Scenario {
        name,
        kind: Kind::Run,
        bus,
        seconds,
        device_args: args,
        fault: Some(text),
        cycle_offset,
        listening,
    };
    let another_master = "on the bus that this daemon did not send: another master";
    vec![
        Scenario {
            name: "commission",
            kind: Kind::Commission,
            bus: "vcan",
            seconds: 0,
            device_args: String::new(),
            fault: None,
            cycle_offset: None,
            listening: true,
        },
        Scenario {
            name: "normal",
            kind: Kind::Run,
            bus: "vcan",
            seconds: 20,
            device_args: format!("--trace {}", results.join("normal.trace.csv").display()),
            fault: None,
            cycle_offset: None,
            listening: true,
        },
        fault(
            "silent",
            "vcan",
            5,
            format!("--silent-after {n}"),
            "no probe reading within",
            Some(0),
            false,
        ),
        fault(
            "stale",
            "vcan",
            4,
            format!("--stale-counter-after {n}"),
            "probe counter",
            Some(0),
            true,
        ),
        fault(
            "heartbeat",
            "vcan",
            10,
            format!("--heartbeat-loss-after {n}"),
            "heartbeat of node 0x20 lost",
            None,
            true,
        ),
        fault(
            "emcy",
            "vcan",
            4,
            format!("--emcy-after {n}"),
            "EMCY from node 0x20: error code 0x2310",
            Some(0),
            true,
        ),
        fault(
            "busoff",
            "vcan",
            4,
            format!("--bus-off-after {n}"),
            "CAN bus error: bus off",
            Some(0),
            false,
        ),
        // The daemon's frames stop; the amplifier's RPDO timeout brings it to zero.
        fault(
            "enobufs",
            "vxcan",
            7,
            format!("--enobufs-after {n} --enobufs-iface vxcan0"),
            "transmit queue full (ENOBUFS)",
            None,
            true,
        ),
        // A second producer: the forgery came first, the real answer is outside any window.
        fault(
            "spoofed-tpdo",
            "vcan",
            4,
            format!("--spoof-tpdo-after {n}"),
            "outside its window",
            Some(1),
            true,
        ),
        fault(
            "foreign-sync",
            "vcan",
            4,
            format!("--foreign-sync-after {n}"),
            another_master,
            Some(1),
            true,
        ),
        fault(
            "nmt-reset",
            "vcan",
            4,
            format!("--nmt-reset-amplifier-after {n}"),
            another_master,
            Some(1),
            true,
        ),
        Scenario {
            name: "second-daemon",
            kind: Kind::SecondDaemon,
            bus: "vcan",
            seconds: 2,
            device_args: String::new(),
            fault: Some(another_master),
            cycle_offset: None,
            listening: true,
        },
        Scenario {
            name: "conformance",
            kind: Kind::Conformance,
            bus: "vcan",
            seconds: 0,
            device_args: String::new(),
            fault: None,
            cycle_offset: None,
            listening: true,
        },
    ]
}

/// The production config with what the emulated machine needs: the virtual interface, no
/// real-time requirement (nor CPU pinning), `emulated_bus` so that the TPDO may take longer
/// than a loop period, generous TPDO and heartbeat timeouts (a TCG guest stalls for tens of
/// ms now and then), and no missed-deadline fault (every cycle overruns its 357 us there).
/// Telemetry is off: it is not under test here.
fn test_variant(interface: &str) -> String {
    let text = std::fs::read_to_string(repo().join("configs/lathe-can.toml"))
        .unwrap_or_else(|e| panic!("configs/lathe-can.toml: {e}"));
    let mut config: toml::Table = text
        .parse()
        .unwrap_or_else(|e| panic!("configs/lathe-can.toml: {e}"));
    let table = |config: &mut toml::Table, name: &str| -> toml::Table {
        config
            .get(name)
            .and_then(|v| v.as_table())
            .cloned()
            .unwrap_or_default()
    };
    let mut can = table(&mut config, "can");
    can.insert("interface".into(), interface.into());
    can.insert("emulated_bus".into(), true.into());
    can.insert("tpdo_timeout_us".into(), VM_TPDO_TIMEOUT_US.into());
    can.insert(
        "heartbeat_timeout_ms".into(),
        VM_HEARTBEAT_TIMEOUT_MS.into(),
    );
    can.insert(
        "amplifier_rpdo_timeout_us".into(),
        VM_RPDO_TIMEOUT_US.into(),
    );
    config.insert("can".into(), can.into());
    let mut realtime = table(&mut config, "realtime");
    realtime.insert("require_realtime".into(), false.into());
    realtime.remove("cpu");
    config.insert("realtime".into(), realtime.into());
    let mut supervisor = table(&mut config, "supervisor");
    supervisor.insert("missed_deadline_streak".into(), i64::from(u32::MAX).into());
    config.insert("supervisor".into(), supervisor.into());
    let mut telemetry = table(&mut config, "telemetry");
    telemetry.insert("enabled".into(), false.into());
    config.insert("telemetry".into(), telemetry.into());
    toml::to_string(&config).unwrap_or_else(|e| panic!("serializing the test config: {e}"))
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// target/can-vm: the kernel and initramfs cache, and the runs.
fn cache_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .map_or_else(|| repo().join("target"), Path::to_path_buf)
        .join("can-vm")
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e} (see the logs next to it)", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn read_text(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// Writes the configs and the scenario list the guest script sources.
fn stage(results: &Path, list: &[Scenario]) {
    let vcan = results.join("vcan.toml");
    let vxcan = results.join("vxcan.toml");
    write(&vcan, &test_variant("vcan0"));
    write(&vxcan, &test_variant("vxcan0"));
    let mut script = format!(
        "BIN={}\nVCAN_CONFIG={}\nVXCAN_CONFIG={}\n",
        env!("CARGO_BIN_EXE_lathe-avc"),
        vcan.display(),
        vxcan.display()
    );
    for s in list {
        script += &match s.kind {
            Kind::Run => format!(
                "scenario {} {} {} {}\n",
                s.name, s.bus, s.seconds, s.device_args
            ),
            Kind::SecondDaemon => format!("second_daemon {} {} {}\n", s.name, s.bus, s.seconds),
            Kind::Conformance => format!("conformance {} {}\n", s.name, s.bus),
            Kind::Commission => format!("commission_run {} {}\n", s.name, s.bus),
        };
    }
    write(&results.join("scenarios.sh"), &script);
}

/// Boots the VM over the staged results folder; panics with the logs when it fails.
fn boot(results: &Path) -> f64 {
    let started = std::time::Instant::now();
    let status = Command::new("sh")
        .arg(repo().join("tests/vm/run-vm.sh"))
        .arg(cache_dir())
        .arg(results)
        .arg(VM_TIMEOUT_S.to_string())
        .status()
        .unwrap_or_else(|e| panic!("running tests/vm/run-vm.sh: {e}"));
    let wall_s = started.elapsed().as_secs_f64();
    let guest = read_text(&results.join("guest.log"));
    assert!(
        status.success() && read_text(&results.join("guest.rc")).trim() == "0",
        "the VM run failed ({status}) after {wall_s:.0} s (the can-vm: lines above say why when the set-up failed); results in {}\nguest log:\n{guest}\nconsole (tail):\n{}",
        results.display(),
        tail(&read_text(&results.join("console.log")), 40)
    );
    eprintln!("VM run: {wall_s:.1} s\n{guest}");
    wall_s
}

fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// Checks one scenario's daemon and emulator summaries; returns its problems.
fn check(results: &Path, s: &Scenario) -> Vec<String> {
    if s.kind == Kind::Conformance {
        return check_conformance(results, s);
    }
    if s.kind == Kind::Commission {
        return check_commission(results, s);
    }
    let daemon = read_json(&results.join(format!("{}.daemon.json", s.name)));
    let device = read_json(&results.join(format!("{}.device.json", s.name)));
    let rc = read_text(&results.join(format!("{}.daemon.rc", s.name)));
    let mut problems = Vec::new();
    let mut expect = |ok: bool, what: String| {
        if !ok {
            problems.push(format!("{}: {what}", s.name));
        }
    };
    let faults = daemon["faults"].as_array().cloned().unwrap_or_default();
    expect(
        daemon["final_command_N"] == serde_json::json!([0.0, 0.0]),
        format!("final command {}", daemon["final_command_N"]),
    );
    expect(
        daemon["final_command_enabled"] == false,
        "the last command had the amplifiers enabled".into(),
    );
    // The second master's one zero-force RPDO carries its own counter.
    if s.kind != Kind::SecondDaemon {
        expect(
            device["rpdo_counter_errors"] == 0,
            format!("{} RPDO counter errors", device["rpdo_counter_errors"]),
        );
    }
    match s.fault {
        None => {
            expect(rc.trim() == "0", format!("daemon exit {rc}"));
            expect(faults.is_empty(), format!("faults {faults:?}"));
            expect(
                daemon["state_at_stop"] == "running",
                format!("state at stop {}", daemon["state_at_stop"]),
            );
            let cycles = daemon["cycles"].as_u64().unwrap_or(0);
            expect(cycles > 1_000, format!("only {cycles} cycles"));
            expect(
                device["syncs"].as_u64() == Some(cycles),
                format!("{} SYNCs for {cycles} cycles", device["syncs"]),
            );
            expect(
                device["ticks_without_new_rpdo"] == 0,
                format!(
                    "{} ticks without a new RPDO",
                    device["ticks_without_new_rpdo"]
                ),
            );
        }
        Some(text) => {
            expect(
                rc.trim() == "2",
                format!("daemon exit {} (2 = ended faulted)", rc.trim()),
            );
            expect(
                daemon["state_at_stop"] == "faulted",
                format!("state at stop {}", daemon["state_at_stop"]),
            );
            let first = faults.first().cloned().unwrap_or(Value::Null);
            let reason = first["reason"].as_str().unwrap_or("");
            expect(
                reason.contains(text),
                format!("first fault {first} should say {text:?}"),
            );
            let cycle = first["cycle"].as_u64().unwrap_or(0);
            match (s.kind, s.cycle_offset) {
                (Kind::SecondDaemon, _) => {}
                (_, Some(offset)) => expect(
                    cycle == FAULT_AFTER + offset,
                    format!(
                        "fault latched at cycle {cycle}, the device misbehaved from SYNC {FAULT_AFTER} (expected {})",
                        FAULT_AFTER + offset
                    ),
                ),
                (_, None) => expect(
                    cycle >= FAULT_AFTER,
                    format!("fault latched at cycle {cycle}, before the device misbehaved"),
                ),
            }
            if s.listening {
                for problem in amplifier_not_at_zero(&device) {
                    expect(false, problem);
                }
                expect(
                    device["last_command_force_N"] == serde_json::json!([0.0, 0.0]),
                    format!(
                        "the amplifier's last command {}",
                        device["last_command_force_N"]
                    ),
                );
            }
        }
    }
    if s.kind == Kind::SecondDaemon {
        problems.extend(check_second_daemon(results, s));
    }
    problems
}

/// Commissioning over the bus recovers the emulator's plant (the configuration's tool: the
/// VM config has no mismatch) within the tolerances of the simulated test (k, m 2 %, b 10 %,
/// the delay 5 us of the one the emulator measured in plant time), and ends with the
/// amplifiers at zero and disabled.
fn check_commission(results: &Path, s: &Scenario) -> Vec<String> {
    let file = |suffix: &str| results.join(format!("{}.{suffix}", s.name));
    let rc = read_text(&file("daemon.rc"));
    let mut problems = Vec::new();
    if rc.trim() != "0" {
        problems.push(format!(
            "{}: commission exit {} (0 = done): {}",
            s.name,
            rc.trim(),
            tail(&read_text(&file("daemon.log")), 15)
        ));
        return problems;
    }
    let report = read_json(&file("report.json"));
    let device = read_json(&file("device.json"));
    let config: toml::Table = read_text(&results.join(format!("{}.toml", s.bus)))
        .parse()
        .unwrap_or_else(|e| panic!("{}.toml: {e}", s.bus));
    let mut expect = |ok: bool, what: String| {
        if !ok {
            problems.push(format!("{}: {what}", s.name));
        }
    };
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let delay_us = f(&report["actuation_delay_s"]["value"]) * 1e6;
    let device_delay_us = f(&device["actuation_delay_us"]["mean"]);
    eprintln!(
        "commission over the bus: delay {delay_us:.3} us (the emulator measured {device_delay_us:.3} us in plant time), {} s of machine time",
        report["machine_time_s"]
    );
    expect(
        (delay_us - device_delay_us).abs() < 5.0,
        format!("delay {delay_us:.3} us against the emulator's {device_delay_us:.3} us"),
    );
    for axis in ["radial", "tangential"] {
        let tool = &config["axes"][axis]["tool"];
        let truth = |k: &str| {
            tool.get(k)
                .and_then(toml::Value::as_float)
                .unwrap_or(f64::NAN)
        };
        let entry = report["axes"]
            .as_array()
            .and_then(|a| a.iter().find(|e| e["axis"] == axis))
            .cloned()
            .unwrap_or(Value::Null);
        let fit = &entry["fit"];
        for (key, json, tolerance) in [
            ("mass_kg", "mass_kg", 0.02),
            ("stiffness_N_per_m", "stiffness_N_per_m", 0.02),
            ("damping_N_s_per_m", "damping_N_s_per_m", 0.10),
        ] {
            let (value, t) = (f(&fit[json]["value"]), truth(key));
            eprintln!("  {axis} {key}: commissioned {value:.6e}, emulator {t:.6e}");
            expect(
                ((value - t) / t).abs() < tolerance,
                format!("{axis} {key} {value:.6e} against the emulator's {t:.6e}"),
            );
        }
    }
    for problem in amplifier_not_at_zero(&device) {
        expect(false, problem);
    }
    problems
}

/// What is wrong with the amplifier's state at the end (the emulator's summary): its output
/// not zero, its last command enabled.
fn amplifier_not_at_zero(device: &Value) -> Vec<String> {
    let mut problems = Vec::new();
    if device["output_force_N"] != serde_json::json!([0.0, 0.0]) {
        problems.push(format!(
            "the amplifier's output at the end {}",
            device["output_force_N"]
        ));
    }
    if device["last_command_enabled"] != false {
        problems.push("the amplifier's last command is enabled".into());
    }
    problems
}

/// The two daemons started beside A: C on the same machine, refused by the single-instance
/// guard; B as if on another machine, which sees A on the bus and refuses.
fn check_second_daemon(results: &Path, s: &Scenario) -> Vec<String> {
    let file = |suffix: &str| results.join(format!("{}.{suffix}", s.name));
    let pid = read_text(&file("daemon.pid")).trim().to_owned();
    let mut problems = Vec::new();
    for (who, suffix, wanted) in [
        (
            "C (same machine)",
            "third",
            format!("another lathe-avc daemon (pid {pid}) already runs on CAN interface \"vcan0\""),
        ),
        (
            "B (another machine)",
            "second",
            "on the bus that this daemon did not send: another master".to_owned(),
        ),
    ] {
        let rc = read_text(&file(&format!("{suffix}.rc")));
        let log = read_text(&file(&format!("{suffix}.log")));
        eprintln!(
            "{}: daemon {who}: exit {}, {}",
            s.name,
            rc.trim(),
            log.lines()
                .filter(|l| l.contains("error"))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        if rc.trim() != "1" || !log.contains(&wanted) {
            problems.push(format!(
                "{}: daemon {who} exited {} and should have been refused saying {wanted:?}:\n{log}",
                s.name,
                rc.trim()
            ));
        }
    }
    problems
}

/// The conformance kit's verdict on the emulator: every check passes.
fn check_conformance(results: &Path, s: &Scenario) -> Vec<String> {
    let file = |suffix: &str| results.join(format!("{}.{suffix}", s.name));
    let rc = read_text(&file("conformance.rc"));
    let report = read_json(&file("conformance.json"));
    let checks = report["checks"].as_array().cloned().unwrap_or_default();
    for c in &checks {
        eprintln!(
            "{}: {} {} {}: {}",
            s.name,
            if c["pass"] == true { "pass" } else { "FAIL" },
            c["level"].as_str().unwrap_or(""),
            c["id"].as_str().unwrap_or(""),
            c["detail"].as_str().unwrap_or("")
        );
    }
    let failed: Vec<&str> = checks
        .iter()
        .filter(|c| c["pass"] != true)
        .filter_map(|c| c["id"].as_str())
        .collect();
    let mut problems = Vec::new();
    if rc.trim() != "0" || report["pass"] != true || !failed.is_empty() || checks.len() < 20 {
        problems.push(format!(
            "{}: can-conformance exit {}, {} checks, failed {failed:?}; log:\n{}",
            s.name,
            rc.trim(),
            checks.len(),
            read_text(&file("conformance.log"))
        ));
    }
    problems
}

/// The daemon's actual sample-to-actuation delay in the clean run, as the emulator measured it
/// per applied command, beside the delay the controller is designed for (`design --json`).
/// In sync mode the plant-time delay must be the modelled one to 1 us for every command.
fn compare_delays(results: &Path) -> Vec<String> {
    let device = read_json(&results.join("normal.device.json"));
    let daemon = read_json(&results.join("normal.daemon.json"));
    let out = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["design", "--json", "--config"])
        .arg(results.join("vcan.toml"))
        .output()
        .unwrap_or_else(|e| panic!("lathe-avc design: {e}"));
    assert!(
        out.status.success(),
        "lathe-avc design --json: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let design: Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("design --json output: {e}"));
    let modelled_us = design["actuation_delay_s"].as_f64().unwrap_or(f64::NAN) * 1e6;
    let plant = &device["actuation_delay_us"];
    let clock = &device["actuation_delay_clock_us"];
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "sample-to-actuation delay ({} mode): modelled {modelled_us:.3} us ({}); measured in plant time over {} commands: min {:.3} / mean {:.3} / max {:.3} us; on the guest's wall clock: min {:.0} / mean {:.0} / max {:.0} us (software emulation: the wall clock means nothing)",
        device["amplifier_apply"].as_str().unwrap_or("?"),
        design["actuation_delay_source"].as_str().unwrap_or(""),
        plant["count"],
        f(plant, "min"),
        f(plant, "mean"),
        f(plant, "max"),
        f(clock, "min"),
        f(clock, "mean"),
        f(clock, "max"),
    );
    let mut problems = Vec::new();
    let cycles = daemon["cycles"].as_u64().unwrap_or(0);
    let count = plant["count"].as_u64().unwrap_or(0);
    if count + 2 < cycles {
        problems.push(format!(
            "delay measured for {count} commands of {cycles} cycles"
        ));
    }
    if device["amplifier_apply"] == "sync"
        && !((f(plant, "min") - modelled_us).abs() <= 1.0
            && (f(plant, "max") - modelled_us).abs() <= 1.0)
    {
        problems.push(format!(
            "sync mode: the plant-time delay {:.3}..{:.3} us is not the modelled {modelled_us:.3} us to 1 us",
            f(plant, "min"),
            f(plant, "max")
        ));
    }
    problems
}

/// The emulator's trace: true displacement per tick, per axis.
/// The daemon measured, every cycle of the clean run, the time from the sampling instant to
/// the RPDO (the kernel's receive timestamps on the guest's CAN stack): one figure per cycle,
/// positive, in its summary. The guest's wall clock means nothing, so no bound on the values.
fn check_sample_to_command(results: &Path) -> Vec<String> {
    let summary = read_json(&results.join("normal.daemon.json"));
    let s = &summary["sample_to_command_us"];
    eprintln!(
        "sample_to_command_us (normal run, guest wall clock): p50 {} / p99 {} / max {} us over {} cycles",
        s["p50"], s["p99"], s["max"], s["count"]
    );
    let cycles = summary["cycles"].as_u64().unwrap_or(0);
    let count = s["count"].as_u64().unwrap_or(0);
    let p50 = s["p50"].as_f64().unwrap_or(0.0);
    let mut problems = Vec::new();
    if cycles == 0 || count + 1 < cycles || p50 <= 0.0 {
        problems.push(format!(
            "sample_to_command_us in the clean run: {s} over {cycles} cycles (expected one positive figure per cycle)"
        ));
    }
    problems
}

fn read_trace(path: &Path) -> Vec<[f64; AXES]> {
    read_text(path)
        .lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line
                .split(',')
                .skip(1)
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect();
            [
                v.first().copied().unwrap_or(f64::NAN),
                v.get(1).copied().unwrap_or(f64::NAN),
            ]
        })
        .collect()
}

/// The closed loop over the guest's CAN stack against (a) the same loop over the in-memory
/// bus on the host, which must be the same computation tick for tick, and (b) the simulated
/// study at the same rate and seed: closed-loop RMS within 0.1 %, the passive reference from
/// the study.
fn compare_with_simulation(results: &Path) -> Vec<String> {
    let trace = read_trace(&results.join("normal.trace.csv"));
    let config = common::shipped("lathe-can.toml");
    let seed = config.config.sim.seed;
    let rate = config.config.controller.loop_rate_hz;
    let ticks = trace.len();
    let mut problems = Vec::new();

    let (mut control, emulator) = common::can_loop(&config, seed, DeviceFaults::default(), true);
    for k in 0..=ticks as u64 {
        control.cycle(k, 0);
    }
    let host = emulator
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .trace()
        .unwrap_or(&[])
        .to_vec();
    let identical = host.len() == ticks && host.iter().zip(&trace).all(|(a, b)| a == b);
    if !identical {
        problems.push(format!("the trace over the kernel's CAN stack ({ticks} ticks) differs from the same loop over the in-memory bus"));
    }

    let study = run_study(
        &config,
        StudyOptions {
            duration_s: ticks as f64 / rate,
            seed,
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("study: {e}"));
    let skip = (study.summary.settle_s * rate) as usize;
    for axis in 0..AXES {
        let over_can: Vec<f64> = trace.iter().map(|x| x[axis]).collect();
        let rms_can = dynamic_rms(over_can.get(skip..).unwrap_or(&[]));
        let s = &study.summary.axes[axis];
        let (rms_sim, rms_open) = (
            s.dynamic_displacement_rms_closed_m,
            s.dynamic_displacement_rms_open_m,
        );
        let reduction_can = 100.0 * (1.0 - rms_can / rms_open);
        eprintln!(
            "{}: {ticks} ticks at {rate} Hz: dynamic RMS over CAN {:.3} nm, simulated {:.3} nm, passive {:.1} nm: reduction {reduction_can:.2} % over CAN, {:.2} % simulated",
            s.name,
            rms_can * 1e9,
            rms_sim * 1e9,
            rms_open * 1e9,
            s.reduction_percent
        );
        // Same law, plant and seed, one tick per SYNC: only the wire format's quantization
        // differs (see tests/can_loop.rs), which moves the RMS by well under 0.1 %.
        if reduction_can < 60.0 {
            problems.push(format!(
                "{}: {reduction_can:.2} % reduction over the bus, the target is 60 %",
                s.name
            ));
        }
        if (rms_can - rms_sim).abs() > 1e-3 * rms_sim {
            problems.push(format!(
                "{}: closed-loop RMS {rms_can:e} m over CAN vs {rms_sim:e} m simulated",
                s.name
            ));
        }
    }
    problems
}

#[test]
fn socketcan_backend_on_a_kernel_can_stack() {
    let results = cache_dir()
        .join("runs")
        .join(format!("{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&results);
    std::fs::create_dir_all(&results).unwrap_or_else(|e| panic!("{}: {e}", results.display()));
    let list = scenarios(&results);
    stage(&results, &list);
    boot(&results);
    let mut problems: Vec<String> = list.iter().flat_map(|s| check(&results, s)).collect();
    problems.extend(compare_with_simulation(&results));
    problems.extend(compare_delays(&results));
    problems.extend(check_sample_to_command(&results));
    for s in list
        .iter()
        .filter(|s| !matches!(s.kind, Kind::Conformance | Kind::Commission))
    {
        let d = read_json(&results.join(format!("{}.device.json", s.name)));
        eprintln!(
            "{}: fault {} | daemon: {} | SYNC interval p50 {} us, TPDO answer p50 {} us{}",
            s.name,
            d["fault"],
            read_json(&results.join(format!("{}.daemon.json", s.name)))["faults"],
            d["sync_interval_us"]["p50"],
            d["answer_latency_us"]["p50"],
            d["transmit_queue_block"]
                .as_str()
                .map(|t| format!(" | {t}"))
                .unwrap_or_default()
        );
    }
    assert!(
        problems.is_empty(),
        "results in {}:\n{}",
        results.display(),
        problems.join("\n")
    );
    let _ = std::fs::remove_dir_all(&results);
}
