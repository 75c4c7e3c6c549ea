//! The SocketCAN backend on a real Linux CAN stack. This machine's kernel has no AF_CAN, so the
//! test boots Debian's kernel under qemu (software emulation), shares the host's filesystem
//! read-only over 9p, and runs the built `lathe-avc` in the guest: the device emulator
//! (`can-device`) and the daemon (`run`) on vcan0, for a clean closed-loop run and for each
//! fault (a vxcan pair for ENOBUFS), in both cycles, and a depth ramp through the chatter limit
//! that an OPC UA client sees through the gateway (tests/can_vm/chatter.rs). Scripts: tests/vm/ (prepare.sh installs
//! qemu, busybox and kmod when missing, and caches the kernel and the initramfs under
//! target/can-vm/).
//!
//! Timing inside the emulated machine is slow (a cycle takes about 2 ms of wall time instead of
//! 357 or 259 us), so:
//! - the SYNC cycle (configs/lathe-can-sync.toml) lets the loop overrun its deadlines and waits
//!   long for frames (see `sync_variant`); the SYNC/TPDO lockstep keeps the control
//!   deterministic: the closed loop over the kernel's CAN stack must give the in-memory bus's,
//!   tick for tick, and the simulated study's RMS;
//! - the probe-timed cycle (configs/lathe-can.toml) cannot be lockstep: the probe samples on its
//!   own clock. Its CAN clocks, in the daemon and the emulator alike, run
//!   [`PROBE_TIME_DILATION`] times slower than the wall clock (`can.time_dilation`), with every
//!   production timeout and window; the emulator adds the frames' wire time the virtual bus does
//!   not take. The delay from sample to actuation is then what the guest really did, in the
//!   slowed time, and the reduction is measured against the simulated study's passive tool.
//!
//! `LATHE_CAN_VM_ONLY=probe cargo test --release --test can_vm` runs only the scenarios whose
//! name starts with `probe` (a developer's shortcut).

#[path = "can_vm/chatter.rs"]
mod chatter;
mod common;
#[path = "can_vm/units.rs"]
mod units;

use lathe_avc::study::{StudyOptions, dynamic_rms, run_study};
use lathe_hal::AXES;
use lathe_hal::can::DeviceFaults;
use serde_json::Value;
use std::f64::consts::PI;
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
/// The whole VM run may take this long, s (about 1 000 s here on a quiet machine).
const VM_TIMEOUT_S: u32 = 2400;
/// The probe-timed cycle's clocks run this many times slower than the guest's wall clock
/// (`can.time_dilation`): a 259 us period takes 66 ms of wall time there, against the ~2 ms a
/// software-emulated machine needs for a cycle and its stalls of tens to a hundred ms (three
/// missed periods, the production `probe_lost_cycles`, are 200 ms of wall time), so its
/// timing (late, early, drift, the delay from sample to actuation) is real in the slowed time,
/// with the production timeouts and windows.
const PROBE_TIME_DILATION: i64 = 256;
/// The probe's clock in the clean probe-timed run is this far off the loop period, ppm (a
/// crystal's tolerance plus ageing, well inside `can.probe_drift_tolerance_ppm`).
const PROBE_NORMAL_DRIFT_PPM: f64 = 200.0;
/// Probe-timed: how many probe samples the mapping from a daemon cycle to the probe's sample may
/// be short by (the first sample's index, the fault's own cycle).
const PROBE_SAMPLE_SLACK: u64 = 2;
/// B's config file without the listen before talk ([`unguarded_variant`]), in the results.
const UNGUARDED_CONFIG: &str = "vcan-unguarded.toml";
/// Set to a prefix (e.g. `probe`) to run only the scenarios whose name starts with it (a
/// developer's shortcut; CI runs them all).
const ONLY_ENV: &str = "LATHE_CAN_VM_ONLY";
/// A results directory of an earlier run: its checks again, without staging or booting (to
/// work on a check without a 10-minute VM run).
const RECHECK_ENV: &str = "LATHE_CAN_VM_RECHECK";

/// What a scenario runs in the guest (tests/vm/guest.sh).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// The emulator and one daemon.
    Run,
    /// The emulator, daemon A, and two more daemons on the same bus (`second_daemon`); B
    /// listens before talking unless `listen` is false (`can.listen_before_talk`, the old
    /// behaviour, which the checks of the listening scenario must catch).
    SecondDaemon { listen: bool },
    /// The emulator and the conformance kit (`conformance`).
    Conformance,
    /// The emulator with the spindle stopped and `commission` (`commission_run`).
    Commission,
    /// The gateway, an OPC UA client, the emulator cutting a depth ramp through the chatter
    /// limit and the daemon (`chatter_gateway`; tests/can_vm/chatter.rs).
    ChatterGateway,
}

/// When a scenario's fault must latch, in the daemon's cycles.
#[derive(Debug, Clone, Copy)]
enum Latch {
    /// Exactly this many cycles after SYNC FAULT_AFTER (the SYNC cycle's lockstep).
    Exactly(u64),
    /// At or after cycle FAULT_AFTER (a timeout: some time later).
    After,
    /// Probe-timed: at the probe's sample FAULT_AFTER, or at most `after` samples later. The
    /// daemon's cycle `c` answers the probe's sample `c + tpdos_before_start` plus the samples
    /// superseded by then (the backlog queued from NMT start to the first cycle, and those of a
    /// stall: the read answers only the newest queued), from the summary's `can_session`; the
    /// run's total of superseded samples bounds those before the fault.
    Around { after: u64 },
    /// By this cycle (a fault from the start, e.g. a drifting probe clock).
    By(u64),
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
    /// When the daemon's fault must latch.
    latch: Latch,
    /// The nodes still take RPDOs after the fault, or time their RPDO out (so the amplifier
    /// must end at zero).
    listening: bool,
}

fn scenarios(results: &Path) -> Vec<Scenario> {
    let n = FAULT_AFTER;
    let fault = |name, bus, seconds, args: String, text, latch, listening| Scenario {
        name,
        kind: Kind::Run,
        bus,
        seconds,
        device_args: args,
        fault: Some(text),
        latch,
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
            latch: Latch::After,
            listening: true,
        },
        chatter::scenario(results),
        Scenario {
            name: "normal",
            kind: Kind::Run,
            bus: "vcan",
            seconds: 20,
            device_args: format!("--trace {}", results.join("normal.trace.csv").display()),
            fault: None,
            latch: Latch::After,
            listening: true,
        },
        fault(
            "silent",
            "vcan",
            5,
            format!("--silent-after {n}"),
            "no probe reading within",
            Latch::Exactly(0),
            false,
        ),
        fault(
            "stale",
            "vcan",
            4,
            format!("--stale-counter-after {n}"),
            "probe counter",
            Latch::Exactly(0),
            true,
        ),
        fault(
            "heartbeat",
            "vcan",
            10,
            format!("--heartbeat-loss-after {n}"),
            "heartbeat of node 0x20 lost",
            Latch::After,
            true,
        ),
        fault(
            "emcy",
            "vcan",
            4,
            format!("--emcy-after {n}"),
            "EMCY from node 0x20: error code 0x2310",
            Latch::Exactly(0),
            true,
        ),
        fault(
            "busoff",
            "vcan",
            4,
            format!("--bus-off-after {n}"),
            "CAN bus error: bus off",
            Latch::Exactly(0),
            false,
        ),
        // The daemon's frames stop; the amplifier's RPDO timeout brings it to zero.
        fault(
            "enobufs",
            "vxcan",
            7,
            format!("--enobufs-after {n} --enobufs-iface vxcan0"),
            "transmit queue full (ENOBUFS)",
            Latch::After,
            true,
        ),
        // A second producer: the forgery came first, the real answer is outside any window.
        fault(
            "spoofed-tpdo",
            "vcan",
            4,
            format!("--spoof-tpdo-after {n}"),
            "outside its window",
            Latch::Exactly(1),
            true,
        ),
        fault(
            "foreign-sync",
            "vcan",
            4,
            format!("--foreign-sync-after {n}"),
            another_master,
            Latch::Exactly(1),
            true,
        ),
        fault(
            "nmt-reset",
            "vcan",
            4,
            format!("--nmt-reset-amplifier-after {n}"),
            another_master,
            Latch::Exactly(1),
            true,
        ),
        // B hears A before its first frame: A runs on, untouched.
        Scenario {
            name: "second-daemon",
            kind: Kind::SecondDaemon { listen: true },
            bus: "vcan",
            seconds: 2,
            device_args: format!(
                "--trace {}",
                results.join("second-daemon.trace.csv").display()
            ),
            fault: None,
            latch: Latch::After,
            listening: true,
        },
        // Without the listen (the old behaviour): B's first frames make A latch.
        Scenario {
            name: "second-daemon-unguarded",
            kind: Kind::SecondDaemon { listen: false },
            bus: "vcan",
            seconds: 2,
            device_args: String::new(),
            fault: Some(another_master),
            latch: Latch::After,
            listening: true,
        },
        Scenario {
            name: "conformance",
            kind: Kind::Conformance,
            bus: "vcan",
            seconds: 0,
            device_args: String::new(),
            fault: None,
            latch: Latch::After,
            listening: true,
        },
        // The shipped probe-timed cycle (configs/lathe-can.toml), its clocks slowed down.
        Scenario {
            name: "probe-normal",
            kind: Kind::Run,
            bus: "vcan-probe",
            seconds: probe_seconds(4_700),
            device_args: format!(
                "--probe-drift-ppm {PROBE_NORMAL_DRIFT_PPM} --trace {}",
                results.join("probe-normal.trace.csv").display()
            ),
            fault: None,
            latch: Latch::After,
            listening: true,
        },
        fault(
            "probe-lost",
            "vcan-probe",
            probe_seconds(500),
            format!("--probe-clock-stop-after {n}"),
            "probe clock lost",
            Latch::Around { after: 5 },
            true,
        ),
        fault(
            "probe-drift",
            "vcan-probe",
            probe_seconds(1_200),
            "--probe-drift-ppm 3000".into(),
            "probe clock drift",
            Latch::By(1100),
            true,
        ),
        fault(
            "probe-duplicate",
            "vcan-probe",
            probe_seconds(500),
            format!("--duplicate-tpdo-after {n}"),
            "came twice",
            Latch::Around { after: 2 },
            true,
        ),
        fault(
            "probe-early",
            "vcan-probe",
            probe_seconds(500),
            format!("--early-tpdo-after {n}"),
            "before it was due",
            Latch::Around { after: 2 },
            true,
        ),
    ]
    .into_iter()
    .filter(|s| std::env::var(ONLY_ENV).map_or(true, |only| s.name.starts_with(&only)))
    .collect()
}

/// The guest's wall time for `samples` of the probe's slowed clock, s: a probe-timed
/// scenario's length. The start-up before the loop's first read takes up to about 10 s of
/// wall time on a loaded host (150 samples), so the probe misbehaves from its sample
/// [`FAULT_AFTER`], after the lock's acquisition.
fn probe_seconds(samples: u32) -> u32 {
    let controller = table(&shipped_table("lathe-can.toml"), "controller");
    let rate_hz = controller
        .get("loop_rate_hz")
        .and_then(toml::Value::as_float)
        .unwrap_or_else(|| panic!("configs/lathe-can.toml: no controller.loop_rate_hz"));
    (f64::from(samples) * PROBE_TIME_DILATION as f64 / rate_hz).ceil() as u32
}

/// The production SYNC-cycle config (configs/lathe-can-sync.toml) with what the emulated machine
/// needs: the virtual interface, no real-time requirement (nor CPU pinning), `emulated_bus` so
/// that the TPDO may take longer than a loop period, generous TPDO and heartbeat timeouts (a
/// TCG guest stalls for tens of ms now and then), and no missed-deadline fault (every cycle
/// overruns its 357 us there). Telemetry is off: it is not under test here.
fn sync_variant(interface: &str) -> String {
    let mut config = shipped_table("lathe-can-sync.toml");
    let mut can = table(&config, "can");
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
    let mut supervisor = table(&config, "supervisor");
    supervisor.insert("missed_deadline_streak".into(), i64::from(u32::MAX).into());
    config.insert("supervisor".into(), supervisor.into());
    off_the_real_machine(config)
}

/// B's config in `second-daemon-unguarded`: [`sync_variant`] without the listen before talk
/// (`can.listen_before_talk = false`, which `emulated_bus` permits).
fn unguarded_variant(interface: &str) -> String {
    let mut config: toml::Table = sync_variant(interface)
        .parse()
        .unwrap_or_else(|e| panic!("the SYNC variant: {e}"));
    let mut can = table(&config, "can");
    can.insert("listen_before_talk".into(), false.into());
    config.insert("can".into(), can.into());
    toml::to_string(&config).unwrap_or_else(|e| panic!("serializing the test config: {e}"))
}

/// The shipped probe-timed config (configs/lathe-can.toml) on vcan0 with its CAN clocks slowed
/// down [`PROBE_TIME_DILATION`] times (`emulated_bus` + `time_dilation`): every timeout and
/// window stays the production one, in the slowed time.
fn probe_variant(interface: &str) -> String {
    let mut config = shipped_table("lathe-can.toml");
    let mut can = table(&config, "can");
    can.insert("interface".into(), interface.into());
    can.insert("emulated_bus".into(), true.into());
    can.insert("time_dilation".into(), PROBE_TIME_DILATION.into());
    config.insert("can".into(), can.into());
    off_the_real_machine(config)
}

fn shipped_table(name: &str) -> toml::Table {
    let path = repo().join("configs").join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn table(config: &toml::Table, name: &str) -> toml::Table {
    config
        .get(name)
        .and_then(|v| v.as_table())
        .cloned()
        .unwrap_or_default()
}

/// No real-time requirement nor CPU pinning (a guest has neither), telemetry off, and a cut that
/// does not regenerate (overlap 0: the forced vibration the reduction measures; at the shipped
/// mu = 1 the passive reference would chatter).
fn off_the_real_machine(mut config: toml::Table) -> String {
    let mut cutting = table(&config, "cutting");
    cutting.insert("overlap_factor".into(), 0.0.into());
    config.insert("cutting".into(), cutting.into());
    let mut realtime = table(&config, "realtime");
    realtime.insert("require_realtime".into(), false.into());
    realtime.remove("cpu");
    config.insert("realtime".into(), realtime.into());
    let mut telemetry = table(&config, "telemetry");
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
    let probe = results.join("probe.toml");
    write(&vcan, &sync_variant("vcan0"));
    write(&results.join(UNGUARDED_CONFIG), &unguarded_variant("vcan0"));
    write(&vxcan, &sync_variant("vxcan0"));
    write(&probe, &probe_variant("vcan0"));
    let mut script = format!(
        "BIN={}\nVCAN_CONFIG={}\nVXCAN_CONFIG={}\nPROBE_CONFIG={}\n",
        env!("CARGO_BIN_EXE_lathe-avc"),
        vcan.display(),
        vxcan.display(),
        probe.display()
    );
    for s in list {
        script += &match s.kind {
            Kind::Run => format!(
                "scenario {} {} {} {}\n",
                s.name, s.bus, s.seconds, s.device_args
            ),
            Kind::SecondDaemon { listen } => {
                let second = if listen {
                    "vcan.toml"
                } else {
                    UNGUARDED_CONFIG
                };
                format!(
                    "second_daemon {} {} {} {} {}\n",
                    s.name,
                    s.bus,
                    s.seconds,
                    results.join(second).display(),
                    s.device_args
                )
            }
            Kind::Conformance => format!("conformance {} {}\n", s.name, s.bus),
            Kind::Commission => format!("commission_run {} {}\n", s.name, s.bus),
            Kind::ChatterGateway => format!(
                "{}chatter_gateway {} {} {} {}\n",
                chatter::stage(results),
                s.name,
                s.bus,
                s.seconds,
                s.device_args
            ),
        };
    }
    write(&results.join("scenarios.sh"), &script);
}

/// One guest at a time: the tests of this file each boot one, and two software-emulated guests
/// on this machine's two cores would each take twice as long.
fn one_vm_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static VM: std::sync::Mutex<()> = std::sync::Mutex::new(());
    VM.lock().unwrap_or_else(|e| e.into_inner())
}

/// Boots the VM over the staged results folder, the guest running `guest` (tests/vm/guest.sh or
/// tests/vm/units-guest.sh) with `kernel_args` more on the kernel's command line; panics with
/// the logs when it fails.
fn boot(results: &Path, guest: &Path, kernel_args: &str, timeout_s: u32) -> f64 {
    let started = std::time::Instant::now();
    let status = Command::new("sh")
        .arg(repo().join("tests/vm/run-vm.sh"))
        .arg(cache_dir())
        .arg(results)
        .arg(timeout_s.to_string())
        .arg(guest)
        .arg(kernel_args)
        .status()
        .unwrap_or_else(|e| panic!("running tests/vm/run-vm.sh: {e}"));
    let wall_s = started.elapsed().as_secs_f64();
    let guest = read_text(&results.join("guest.log"));
    assert!(
        status.success() && read_text(&results.join("guest.rc")).trim() == "0",
        "the VM run failed ({status}) after {wall_s:.0} s (the can-vm: lines above say why when the set-up failed); results in {}\nguest log:\n{guest}\nconsole (tail):\n{}\nprepare.log (the systemd guest's set-up):\n{}",
        results.display(),
        tail(&read_text(&results.join("console.log")), 40),
        tail(&read_text(&results.join("prepare.log")), 20)
    );
    eprintln!("VM run: {wall_s:.1} s");
    wall_s
}

fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// Probe-timed: the probe samples the daemon's `cycle` may answer, counted from NMT start.
/// Before the loop's first sample the probe took `tpdos_before_start` samples that reached
/// the daemon and `receive_queue_drops` the kernel dropped; after it, each cycle answers one
/// slot of the probe's clock, and a read that was late took more: the samples it superseded
/// and the missed cycles it caught up with (both counted over the whole run, so this bounds).
fn probe_samples_answered(daemon: &Value, cycle: u64) -> (u64, u64) {
    let session = &daemon["can_session"];
    let count = |key: &str| session[key].as_u64().unwrap_or(0);
    let earliest = cycle + count("tpdos_before_start") + count("receive_queue_drops");
    (
        earliest,
        earliest + count("samples_superseded") + count("probe_missed_cycles"),
    )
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
    // The unguarded second master's zero-force RPDO carries its own counter.
    if s.kind != (Kind::SecondDaemon { listen: false }) {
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
            let late = device["ticks_without_new_rpdo"]
                .as_u64()
                .unwrap_or(u64::MAX);
            if s.bus == "vcan-probe" {
                // Real timing: a command that the guest made late misses its tick, rarely.
                let samples = device["probe_samples"].as_u64().unwrap_or(0);
                expect(
                    samples >= cycles,
                    format!("{samples} probe samples for {cycles} cycles"),
                );
                // 3 % in the runs of 2026-12-16 on a loaded host: the guest's stalls of tens of
                // ms of wall time are over a third of a (slowed) period.
                expect(
                    late.saturating_mul(20) <= cycles,
                    format!("{late} of {cycles} ticks without a new RPDO (more than 5 %)"),
                );
            } else {
                expect(
                    device["syncs"].as_u64() == Some(cycles),
                    format!("{} SYNCs for {cycles} cycles", device["syncs"]),
                );
                expect(late == 0, format!("{late} ticks without a new RPDO"));
            }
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
            match (s.kind, s.latch) {
                (Kind::SecondDaemon { .. }, _) => {}
                (_, Latch::Exactly(offset)) => expect(
                    cycle == FAULT_AFTER + offset,
                    format!(
                        "fault latched at cycle {cycle}, the device misbehaved from SYNC {FAULT_AFTER} (expected {})",
                        FAULT_AFTER + offset
                    ),
                ),
                (_, Latch::After) => expect(
                    cycle >= FAULT_AFTER,
                    format!("fault latched at cycle {cycle}, before the device misbehaved"),
                ),
                (_, Latch::Around { after }) => {
                    let (earliest, latest) = probe_samples_answered(&daemon, cycle);
                    expect(
                        earliest <= FAULT_AFTER + after
                            && latest + PROBE_SAMPLE_SLACK >= FAULT_AFTER,
                        format!(
                            "fault latched at cycle {cycle}, which answers the probe's sample {earliest} to {latest} (can_session {}); the probe misbehaved from its sample {FAULT_AFTER} (expected within -{PROBE_SAMPLE_SLACK}/+{after})",
                            daemon["can_session"]
                        ),
                    );
                    eprintln!(
                        "{}: latched at cycle {cycle} = probe sample {earliest}..{latest} (fault from sample {FAULT_AFTER})",
                        s.name
                    );
                }
                (_, Latch::By(last)) => expect(
                    cycle <= last,
                    format!("fault latched at cycle {cycle}, later than cycle {last}"),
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
    if let Kind::SecondDaemon { listen } = s.kind {
        problems.extend(check_second_daemon(results, s, listen));
    }
    if s.kind == Kind::ChatterGateway {
        problems.extend(chatter::check(results));
    }
    problems
}

/// Commissioning over the bus recovers the emulator's plant (the configuration's tool: the
/// VM config has no mismatch) as the command sees it, through the actuator's small-signal gain
/// g = 1 - `hysteresis_fraction` (m / g, k / g, b / g, as `tests/it/commission.rs` has it),
/// within k, m 2 %, b 10 % (the simulated test's tolerances), per axis the delay plus the lag's
/// time constant within 5 us of the emulator's (the delay it measured in plant time plus the
/// configured lag's), and ends with the amplifiers at zero and disabled.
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
    for axis in ["radial", "tangential"] {
        let float = |table: &str, k: &str| {
            config["axes"][axis][table]
                .get(k)
                .and_then(toml::Value::as_float)
        };
        let gain = 1.0 - float("actuator", "hysteresis_fraction").unwrap_or(0.0);
        let truth = |k: &str| float("tool", k).unwrap_or(f64::NAN) / gain;
        let entry = report["axes"]
            .as_array()
            .and_then(|a| a.iter().find(|e| e["axis"] == axis))
            .cloned()
            .unwrap_or(Value::Null);
        let fit = &entry["fit"];
        // The amplifier's corner (2.5 kHz) lies above this loop's Nyquist frequency (1.4 kHz):
        // in the band the lag is a delay of its time constant, and the fit can split the
        // two only loosely. Their sum, the low-frequency group delay, is what it measures.
        let lag_s = float("actuator", "bandwidth_hz").map_or(0.0, |b| 1.0 / (2.0 * PI * b));
        let group_us =
            (f(&fit["delay_s"]["value"]) + f(&fit["lag_time_constant_s"]["value"]).max(0.0)) * 1e6;
        let truth_us = device_delay_us + lag_s * 1e6;
        eprintln!("  {axis} delay + lag: commissioned {group_us:.3} us, emulator {truth_us:.3} us");
        expect(
            (group_us - truth_us).abs() < 5.0,
            format!("{axis}: delay + lag {group_us:.3} us against the emulator's {truth_us:.3} us"),
        );
        for (key, json, tolerance) in [
            ("mass_kg", "mass_kg", 0.02),
            ("stiffness_N_per_m", "stiffness_N_per_m", 0.02),
            ("damping_N_s_per_m", "damping_N_s_per_m", 0.10),
        ] {
            let (value, t) = (f(&fit[json]["value"]), truth(key));
            eprintln!(
                "  {axis} {key}: commissioned {value:.6e}, emulator {t:.6e} (through the gain {gain})"
            );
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
/// guard; B as if on another machine, which hears A on the bus and refuses. With the listen
/// (`listen`), B refuses before its first frame and A runs on untouched
/// ([`newcomer_problems`]); without it, B refuses after its first frames (which made A latch,
/// see [`check`]), and [`newcomer_problems`] must see that.
fn check_second_daemon(results: &Path, s: &Scenario, listen: bool) -> Vec<String> {
    let file = |suffix: &str| results.join(format!("{}.{suffix}", s.name));
    let pid = read_text(&file("daemon.pid")).trim().to_owned();
    let mut problems = Vec::new();
    let b_says = if listen {
        "refused before its first frame, having sent nothing"
    } else {
        "on the bus that this daemon did not send: another master"
    };
    for (who, suffix, wanted) in [
        (
            "C (same machine)",
            "third",
            format!("another lathe-avc daemon (pid {pid}) already runs on CAN interface \"vcan0\""),
        ),
        ("B (another machine)", "second", b_says.to_owned()),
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
    let newcomer = newcomer_problems(results, s.name);
    if listen {
        problems.extend(newcomer);
    } else if newcomer.is_empty() {
        problems.push(format!(
            "{}: without the listen before talk, B's frames should have reached the bus and stopped A, but the checks of a listening newcomer pass",
            s.name
        ));
    } else {
        eprintln!(
            "{}: without the listen, as expected:\n  {}",
            s.name,
            newcomer.join("\n  ")
        );
    }
    problems
}

/// What a newcomer B that listened before talking leaves behind: the nodes received A's frames
/// alone (the emulator's count of the masters' frames is A's SYNCs, RPDOs and NMT commands
/// sent), A ended without a fault, and, when the emulator traced, A's closed loop was tick for
/// tick the undisturbed loop over the in-memory bus.
fn newcomer_problems(results: &Path, name: &str) -> Vec<String> {
    let daemon = read_json(&results.join(format!("{name}.daemon.json")));
    let device = read_json(&results.join(format!("{name}.device.json")));
    let mut problems = Vec::new();
    let a = &daemon["can_session"];
    let count = |v: &Value| v.as_u64().unwrap_or(0);
    let a_sent = count(&a["syncs_sent"]) + count(&a["rpdos_sent"]) + count(&a["nmt_sent"]);
    let on_bus = count(&device["frames_received"]);
    eprintln!(
        "{name}: on the bus, the nodes received {on_bus} master frames; A sent {a_sent} (SYNC {}, RPDO {}, NMT {}): B sent {}",
        a["syncs_sent"],
        a["rpdos_sent"],
        a["nmt_sent"],
        on_bus as i64 - a_sent as i64
    );
    if a_sent == 0 || on_bus != a_sent {
        problems.push(format!(
            "{name}: the nodes received {on_bus} master frames, A sent {a_sent}: B was on the bus"
        ));
    }
    let faults = daemon["faults"].as_array().cloned().unwrap_or_default();
    if !faults.is_empty() {
        problems.push(format!("{name}: A latched {faults:?}"));
    }
    let trace_path = results.join(format!("{name}.trace.csv"));
    if trace_path.exists() {
        problems.extend(unchanged_figures(results, name, &read_trace(&trace_path)));
    }
    problems
}

/// A's trace beside a newcomer against the undisturbed loop: the same as the in-memory bus's
/// tick for tick, and (when the clean run ran) the clean run's; prints the figures of both.
fn unchanged_figures(results: &Path, name: &str, trace: &[[f64; AXES]]) -> Vec<String> {
    let config = guest_config(results, "vcan.toml");
    let mut problems = Vec::new();
    let same = match trace.len() {
        0..1_000 => Err("fewer than 1000 ticks".to_string()),
        n => same_loop(&in_memory_trace(&config, n), trace),
    };
    if let Err(e) = same {
        problems.push(format!(
            "{name}: A's closed loop ({} ticks) beside the newcomer is not the undisturbed loop over the in-memory bus: {e}",
            trace.len()
        ));
    }
    let rate = config.config.controller.loop_rate_hz;
    let rms = |t: &[[f64; AXES]], axis: usize| {
        let x: Vec<f64> = t.iter().map(|x| x[axis]).collect();
        dynamic_rms(&x) * 1e9
    };
    let clean = read_trace(&results.join("normal.trace.csv"));
    let ticks = trace.len();
    for (axis, label) in ["radial", "tangential"].into_iter().enumerate() {
        let clean_rms = clean.get(..ticks).map_or("no clean run".to_owned(), |c| {
            format!("{:.3} nm", rms(c, axis))
        });
        eprintln!(
            "{name}: A's {label} dynamic RMS over its {ticks} ticks ({:.2} s of plant time): {:.3} nm beside the newcomer, {clean_rms} in the clean run",
            ticks as f64 / rate,
            rms(trace, axis)
        );
    }
    if clean.len() >= ticks && clean[..ticks] != *trace {
        problems.push(format!(
            "{name}: A's trace differs from the clean run's over their common {ticks} ticks"
        ));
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
fn compare_delays(results: &Path, name: &str, config: &str) -> Vec<String> {
    let device = read_json(&results.join(format!("{name}.device.json")));
    let daemon = read_json(&results.join(format!("{name}.daemon.json")));
    let out = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["design", "--json", "--config"])
        .arg(results.join(config))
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
        "{name}: sample-to-actuation delay ({} mode): modelled {modelled_us:.3} us ({}); measured in plant time over {} commands: min {:.3} / mean {:.3} / max {:.3} us; on the CAN clock: min {:.0} / mean {:.0} / max {:.0} us (the guest's wall clock, slowed down by can.time_dilation in the probe cycle)",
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
            "{name}: delay measured for {count} commands of {cycles} cycles"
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
fn check_sample_to_command(results: &Path, name: &str) -> Vec<String> {
    let summary = read_json(&results.join(format!("{name}.daemon.json")));
    let s = &summary["sample_to_command_us"];
    eprintln!(
        "{name}: sample_to_command_us (the CAN clock): p50 {} / p99 {} / max {} us over {} cycles",
        s["p50"], s["p99"], s["max"], s["count"]
    );
    let cycles = summary["cycles"].as_u64().unwrap_or(0);
    let count = s["count"].as_u64().unwrap_or(0);
    let p50 = s["p50"].as_f64().unwrap_or(0.0);
    let mut problems = Vec::new();
    // A probe-timed cycle missed (its TPDO out of its window) has no sample to measure from:
    // allow 1 % of them there (the SYNC cycle has one figure per cycle but the first).
    let allowed_missing = if name.starts_with("probe") {
        cycles / 100
    } else {
        1
    };
    if cycles == 0 || count + allowed_missing < cycles || p50 <= 0.0 {
        problems.push(format!(
            "{name}: sample_to_command_us in the clean run: {s} over {cycles} cycles (expected one positive figure per cycle, {allowed_missing} missing at most)"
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

/// Whether two traces are one computation tick for tick: as long, and apart by at most 1e-12 of
/// their peak. Not bit for bit: the guest's emulated CPU has no FMA, so glibc's libm takes
/// other variants of exp, sin and pow there, which differ in the last bit (4e-15 of the peak
/// over a 20 s run here); another loop timing or another computation moves the trace by
/// percent.
fn same_loop(host: &[[f64; AXES]], guest: &[[f64; AXES]]) -> Result<(), String> {
    if host.len() != guest.len() {
        return Err(format!(
            "{} ticks on the host, {} in the guest",
            host.len(),
            guest.len()
        ));
    }
    let peak = |t: &[[f64; AXES]]| t.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    let apart = host
        .iter()
        .zip(guest)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
        .fold(0.0f64, f64::max);
    let bound = 1e-12 * peak(host);
    eprintln!(
        "the loop over the kernel's CAN stack against the in-memory bus: {} ticks, at most {apart:e} m apart (bound {bound:e} m)",
        host.len()
    );
    if apart <= bound && bound > 0.0 {
        Ok(())
    } else {
        Err(format!("{apart:e} m apart (bound {bound:e} m)"))
    }
}

/// The configuration `file` of the results, as the guest ran it.
fn guest_config(results: &Path, file: &str) -> lathe_avc::config::LoadedConfig {
    let path = results.join(file);
    lathe_avc::config::load_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The SYNC-cycle loop of `config` over the in-memory bus at its seed, `ticks` ticks of the
/// emulator's trace: what the trace over the kernel's CAN stack must be, tick for tick.
fn in_memory_trace(config: &lathe_avc::config::LoadedConfig, ticks: usize) -> Vec<[f64; AXES]> {
    let seed = config.config.sim.seed;
    let (mut control, emulator) = common::can_loop(config, seed, DeviceFaults::default(), true);
    for k in 0..=ticks as u64 {
        control.cycle(k, 0);
    }
    emulator
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .trace()
        .unwrap_or(&[])
        .to_vec()
}

/// The closed loop over the guest's CAN stack against (a) the same loop over the in-memory
/// bus on the host, which must be the same computation tick for tick, and (b) the simulated
/// study at the same rate and seed: closed-loop RMS within 0.1 %, the passive reference from
/// the study.
fn compare_with_simulation(results: &Path) -> Vec<String> {
    let trace = read_trace(&results.join("normal.trace.csv"));
    let config = guest_config(results, "vcan.toml");
    let ticks = trace.len();
    let mut problems = Vec::new();

    if let Err(e) = same_loop(&in_memory_trace(&config, ticks), &trace) {
        problems.push(format!(
            "the trace over the kernel's CAN stack ({ticks} ticks) is not the same loop over the in-memory bus: {e}"
        ));
    }

    for axis in over_the_bus(&trace, &config, "SYNC cycle") {
        // Same law, plant and seed, one tick per SYNC: only the wire format's quantization
        // differs (see tests/it/can_loop.rs), which moves the RMS by well under 0.1 %.
        if axis.reduction_percent < 60.0 {
            problems.push(format!(
                "{}: {:.2} % reduction over the bus, the target is 60 %",
                axis.name, axis.reduction_percent
            ));
        }
        if (axis.rms_m - axis.simulated_rms_m).abs() > 1e-3 * axis.simulated_rms_m {
            problems.push(format!(
                "{}: closed-loop RMS {:e} m over CAN vs {:e} m simulated",
                axis.name, axis.rms_m, axis.simulated_rms_m
            ));
        }
    }
    problems
}

/// The probe-timed loop over the guest's CAN stack (real timing, slowed down) against the
/// simulated study of the shipped configs/lathe-can.toml at the same seed and length: at least
/// 72 % per axis (the chatter issue's target on the harsher truth: the tool mode, the lag and
/// the hysteresis cost 1-2 points of the 75 % it had), and within 3 points (the planner's
/// tolerance) of the simulation,
/// whose delay is the modelled one (the guest's is what it really took, and a few per cent of its
/// commands miss their tick).
fn compare_probe_with_simulation(results: &Path) -> Vec<String> {
    let trace = read_trace(&results.join("probe-normal.trace.csv"));
    let config = common::shipped("lathe-can.toml");
    let mut problems = Vec::new();
    for axis in over_the_bus(&trace, &config, "probe-timed cycle") {
        if axis.reduction_percent < 72.0 {
            problems.push(format!(
                "probe-normal: {}: {:.2} % reduction over the bus, the target is 72 %",
                axis.name, axis.reduction_percent
            ));
        }
        if (axis.reduction_percent - axis.simulated_reduction_percent).abs() > 3.0 {
            problems.push(format!(
                "probe-normal: {}: {:.2} % over the bus vs {:.2} % simulated (more than 3 points apart)",
                axis.name, axis.reduction_percent, axis.simulated_reduction_percent
            ));
        }
    }
    problems
}

/// One axis of a run over the bus beside the simulated study.
struct OverTheBus {
    name: &'static str,
    /// Dynamic RMS of the emulator's true displacement after the study's settling time, m.
    rms_m: f64,
    simulated_rms_m: f64,
    /// Against the study's passive tool (same seed, same disturbance), %.
    reduction_percent: f64,
    simulated_reduction_percent: f64,
}

/// The emulator's trace against the simulated study of `config` over as many ticks, at its seed.
fn over_the_bus(
    trace: &[[f64; AXES]],
    config: &lathe_avc::config::LoadedConfig,
    what: &str,
) -> Vec<OverTheBus> {
    let seed = config.config.sim.seed;
    let rate = config.config.controller.loop_rate_hz;
    let ticks = trace.len();
    let study = run_study(
        config,
        StudyOptions {
            duration_s: ticks as f64 / rate,
            seed,
            cut: common::without_regeneration(&config.config),
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("study: {e}"));
    let skip = (study.summary.settle_s * rate) as usize;
    (0..AXES)
        .map(|axis| {
            let over_can: Vec<f64> = trace.iter().map(|x| x[axis]).collect();
            let rms_m = dynamic_rms(over_can.get(skip..).unwrap_or(&[]));
            let s = &study.summary.axes[axis];
            let rms_open = s.dynamic_displacement_rms_open_m;
            let r = OverTheBus {
                name: s.name,
                rms_m,
                simulated_rms_m: s.dynamic_displacement_rms_closed_m,
                reduction_percent: 100.0 * (1.0 - rms_m / rms_open),
                simulated_reduction_percent: s.reduction_percent,
            };
            eprintln!(
                "{what}, {}: {ticks} ticks at {rate} Hz: dynamic RMS over CAN {:.3} nm, simulated {:.3} nm, passive {:.1} nm: reduction {:.2} % over CAN, {:.2} % simulated",
                r.name,
                r.rms_m * 1e9,
                r.simulated_rms_m * 1e9,
                rms_open * 1e9,
                r.reduction_percent,
                r.simulated_reduction_percent
            );
            r
        })
        .collect()
}

#[test]
fn socketcan_backend_on_a_kernel_can_stack() {
    let results = cache_dir()
        .join("runs")
        .join(format!("{}", std::process::id()));
    let list;
    let results = match std::env::var_os(RECHECK_ENV) {
        Some(earlier) => {
            let results = PathBuf::from(earlier);
            list = scenarios(&results);
            results
        }
        None => {
            let _ = std::fs::remove_dir_all(&results);
            std::fs::create_dir_all(&results)
                .unwrap_or_else(|e| panic!("{}: {e}", results.display()));
            let _vm = one_vm_at_a_time();
            list = scenarios(&results);
            stage(&results, &list);
            boot(
                &results,
                &repo().join("tests/vm/guest.sh"),
                "",
                VM_TIMEOUT_S,
            );
            results
        }
    };
    let mut problems: Vec<String> = list.iter().flat_map(|s| check(&results, s)).collect();
    let ran = |name: &str| list.iter().any(|s| s.name == name);
    if ran("normal") {
        problems.extend(compare_with_simulation(&results));
        problems.extend(compare_delays(&results, "normal", "vcan.toml"));
        problems.extend(check_sample_to_command(&results, "normal"));
    }
    if ran("probe-normal") {
        problems.extend(compare_probe_with_simulation(&results));
        problems.extend(compare_delays(&results, "probe-normal", "probe.toml"));
        problems.extend(check_sample_to_command(&results, "probe-normal"));
    }
    // Before the guest's log as well as in the panic: a CI log shortened in the middle keeps
    // both ends.
    for problem in &problems {
        eprintln!("PROBLEM {problem}");
    }
    eprintln!("{}", read_text(&results.join("guest.log")));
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
    keep_summaries(&results);
    let _ = std::fs::remove_dir_all(&results);
}

/// A passing run's summaries (the JSON files and the guest's log) stay in
/// target/can-vm/last-pass/ for reports; the rest of its folder goes.
fn keep_summaries(results: &Path) {
    let keep = cache_dir().join("last-pass");
    let _ = std::fs::remove_dir_all(&keep);
    if std::fs::create_dir_all(&keep).is_err() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(results) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let wanted = path.extension().is_some_and(|e| e == "json") || name == "guest.log";
        if wanted && path.is_file() {
            let _ = std::fs::copy(&path, keep.join(&name));
        }
    }
}
