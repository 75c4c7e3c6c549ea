//! The systemd units: they pass `systemd-analyze verify`; the daemon's keeps what the daemon
//! needs (notify + watchdog, real-time limits, iceoryx2's shared memory, CAN sockets); the
//! gateway's is ordered after the daemon without binding to it, has no CAN and no real time,
//! and runs as the daemon's user. Their system-call filters allow each what it needs and no
//! more, and `systemd-analyze security` rates each within its limit (tests/can_vm.rs runs both
//! under them, in a guest booted with systemd).

use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

const UNIT: &str = include_str!("../../systemd/lathe-avc.service");
const GATEWAY_UNIT: &str = include_str!("../../systemd/lathe-avc-gateway.service");

fn settings() -> Vec<(String, String)> {
    settings_of(UNIT)
}

fn settings_of(unit: &str) -> Vec<(String, String)> {
    unit.lines()
        .map(str::trim)
        .filter(|l| !l.starts_with('#') && l.contains('='))
        .filter_map(|l| {
            l.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        })
        .collect()
}

fn value(key: &str) -> Option<String> {
    settings()
        .into_iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v)
}

#[test]
fn the_unit_keeps_what_the_daemon_needs() {
    assert_eq!(value("Type").as_deref(), Some("notify"));
    assert!(value("WatchdogSec").is_some());
    assert_eq!(value("Restart").as_deref(), Some("on-failure"));
    assert_eq!(
        value("RemoveIPC").as_deref(),
        Some("no"),
        "iceoryx2 needs its shared memory"
    );
    assert_eq!(value("LimitMEMLOCK").as_deref(), Some("infinity"));
    assert!(
        value("LimitRTPRIO")
            .and_then(|v| v.parse::<u32>().ok())
            .is_some_and(|p| p >= 80),
        "FIFO priority 80 must be allowed"
    );
    assert_ne!(
        value("RestrictRealtime").as_deref(),
        Some("yes"),
        "RestrictRealtime forbids SCHED_FIFO"
    );
    assert_ne!(
        value("PrivateNetwork").as_deref(),
        Some("yes"),
        "PrivateNetwork hides can0"
    );
    assert_ne!(
        value("PrivateTmp").as_deref(),
        Some("yes"),
        "monitors must see /tmp/iceoryx2"
    );
    assert!(
        value("RestrictAddressFamilies")
            .is_some_and(|v| v.contains("AF_CAN") && v.contains("AF_UNIX"))
    );
    assert!(value("ExecStart").is_some_and(|v| v.contains(" run ")));
}

#[test]
fn the_gateway_unit_is_independent_of_the_daemon_and_has_no_can() {
    let all = settings_of(GATEWAY_UNIT);
    let get = |key: &str| -> Vec<String> {
        all.iter()
            .filter(|(k, _)| k == key)
            .map(|(_, v)| v.clone())
            .collect()
    };
    let one = |key: &str| get(key).join(" ");
    assert!(
        one("After").contains("lathe-avc.service"),
        "ordered after the daemon"
    );
    assert!(
        one("Wants").contains("lathe-avc.service"),
        "wants the daemon"
    );
    for binding in ["BindsTo", "Requires", "Requisite", "PartOf"] {
        assert!(
            !one(binding).contains("lathe-avc.service"),
            "{binding}= would stop the gateway with the daemon (or the reverse)"
        );
    }
    assert!(
        !UNIT.contains("lathe-avc-gateway"),
        "the daemon's unit must not depend on the gateway"
    );
    assert_eq!(one("Restart"), "on-failure");
    assert_eq!(
        one("User"),
        value("User").unwrap_or_default(),
        "the daemon's user (iceoryx2 shm is 0600)"
    );
    assert_eq!(one("UMask"), "0077");
    let families = one("RestrictAddressFamilies");
    assert!(
        families.contains("AF_INET")
            && families.contains("AF_INET6")
            && families.contains("AF_UNIX")
    );
    assert!(!families.contains("AF_CAN"), "the gateway never opens CAN");
    assert!(
        one("LimitRTPRIO").is_empty(),
        "no real time for the gateway"
    );
    assert_eq!(one("RemoveIPC"), "no", "iceoryx2 needs its shared memory");
    // A private /tmp, with iceoryx2's root (/tmp/iceoryx2) bound in, made first when missing.
    assert_eq!(one("PrivateTmp"), "yes");
    assert_eq!(one("BindPaths"), "/tmp/iceoryx2");
    assert!(
        one("ExecStartPre").starts_with('+') && one("ExecStartPre").contains("/tmp/iceoryx2"),
        "the folder is made outside the sandbox when the daemon has not made it"
    );
    assert!(one("ReadWritePaths").contains("/dev/shm"));
    for (key, wanted) in [
        ("ProtectProc", "invisible"),
        ("ProcSubset", "pid"),
        ("PrivateUsers", "yes"),
        ("PrivateMounts", "yes"),
        ("SystemCallArchitectures", "native"),
        ("IPAddressDeny", "any"),
    ] {
        assert_eq!(one(key), wanted, "{key}");
    }
    assert!(
        one("IPAddressAllow").contains("localhost"),
        "clients on this host"
    );
    for hardening in [
        "NoNewPrivileges",
        "ProtectSystem",
        "ProtectHome",
        "PrivateDevices",
    ] {
        assert_eq!(
            one(hardening),
            value(hardening).unwrap_or_default(),
            "{hardening} as the daemon's"
        );
    }
    assert!(one("ExecStart").contains(" gateway "));
}

/// The system calls a unit's `SystemCallFilter=` lines allow: the allow-list's sets expanded by
/// `systemd-analyze syscall-filter`, less the `~` lines' sets.
fn allowed_syscalls(unit: &str) -> std::collections::BTreeSet<String> {
    let lines: Vec<String> = settings_of(unit)
        .into_iter()
        .filter(|(k, _)| k == "SystemCallFilter")
        .map(|(_, v)| v)
        .collect();
    assert!(!lines.is_empty(), "no SystemCallFilter=");
    let mut allowed = std::collections::BTreeSet::new();
    for line in &lines {
        let (deny, items) = match line.strip_prefix('~') {
            Some(rest) => (true, rest),
            None => (false, line.as_str()),
        };
        for item in items.split_whitespace() {
            for call in expand_syscall_set(item) {
                if deny {
                    allowed.remove(&call);
                } else {
                    allowed.insert(call);
                }
            }
        }
    }
    allowed
}

/// The system calls of `item`: a call's name, or a `@set` with its nested sets expanded.
fn expand_syscall_set(item: &str) -> Vec<String> {
    if !item.starts_with('@') {
        return vec![item.to_owned()];
    }
    let out = systemd_analyze()
        .args(["syscall-filter", "--no-pager", item])
        .output()
        .unwrap_or_else(|e| panic!("systemd-analyze syscall-filter {item}: {e}"));
    assert!(
        out.status.success(),
        "systemd-analyze syscall-filter {item} failed"
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .skip(1)
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .flat_map(expand_syscall_set)
        .collect()
}

#[test]
fn the_daemon_may_make_what_it_needs_and_the_gateway_may_not() {
    let daemon = allowed_syscalls(UNIT);
    let gateway = allowed_syscalls(GATEWAY_UNIT);
    // SCHED_FIFO and CPU pinning of the control thread, locked memory, the CAN socket and its
    // bounded wait, the absolute-deadline sleep, sd_notify.
    for call in [
        "sched_setscheduler",
        "sched_setaffinity",
        "mlockall",
        "socket",
        "bind",
        "setsockopt",
        "ppoll",
        "clock_nanosleep",
        "sendmsg",
    ] {
        assert!(daemon.contains(call), "the daemon's unit forbids {call}");
    }
    for call in [
        "sched_setscheduler",
        "sched_setaffinity",
        "mlockall",
        "mlock",
    ] {
        assert!(!gateway.contains(call), "the gateway's unit allows {call}");
    }
    for call in ["accept4", "listen", "epoll_wait", "getrandom", "futex"] {
        assert!(gateway.contains(call), "the gateway's unit forbids {call}");
    }
    for call in ["setuid", "chroot", "mount", "reboot", "init_module"] {
        assert!(
            !daemon.contains(call) && !gateway.contains(call),
            "{call} is allowed"
        );
    }
}

#[test]
fn the_unit_passes_systemd_analyze_verify() {
    verify(UNIT, "lathe-avc.service");
}

#[test]
fn the_gateway_unit_passes_systemd_analyze_verify() {
    verify(GATEWAY_UNIT, "lathe-avc-gateway.service");
}

/// The highest exposure `systemd-analyze security --offline=true` may rate each unit at (its
/// 0-10 scale): the network-facing gateway 1.5, the daemon, which needs SCHED_FIFO, locked
/// memory and CAN sockets, 2.5.
const EXPOSURE_LIMITS: [(&str, &str, f64); 2] = [
    (UNIT, "lathe-avc.service", 2.5),
    (GATEWAY_UNIT, "lathe-avc-gateway.service", 1.5),
];

#[test]
fn each_units_exposure_is_within_its_limit() {
    for (text, name, limit) in EXPOSURE_LIMITS {
        let (rated, out) = exposure(text, name, limit);
        eprintln!("{name}: exposure {rated:.1} (limit {limit:.1})");
        assert!(
            out.status.success() && rated <= limit,
            "{name}: systemd-analyze security rates it {rated:.1}, above {limit:.1}:\n{}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
}

#[test]
fn the_exposure_gate_fails_a_unit_above_its_limit() {
    // The shipped daemon unit against a limit just below its rating: the gate must refuse it.
    let (rated, _) = exposure(UNIT, "lathe-avc.service", 10.0);
    let (_, out) = exposure(UNIT, "lathe-avc.service", rated - 0.1);
    assert!(
        !out.status.success(),
        "a --threshold below the rating {rated:.1} passed"
    );
}

/// `systemd-analyze security --offline=true --threshold=` for `limit` on the unit `text` as
/// file `name`: the overall exposure it printed, and its output (the status says whether it was
/// within the threshold).
fn exposure(text: &str, name: &str, limit: f64) -> (f64, std::process::Output) {
    let dir = unit_dir(name);
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    // The threshold is on a 0-100 scale, the exposure shown on 0-10.
    let threshold = (limit * 10.0).round() as i64;
    let out = systemd_analyze()
        .args(["security", "--offline=true", "--no-pager"])
        .arg(format!("--threshold={threshold}"))
        .arg(&path)
        .output()
        .unwrap_or_else(|e| panic!("systemd-analyze security: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let rated = stdout
        .lines()
        .find_map(|l| l.split_once("Overall exposure level for ")?.1.split_once(": "))
        .and_then(|(_, rest)| rest.split_whitespace().next()?.parse::<f64>().ok())
        .unwrap_or_else(|| {
            panic!(
                "systemd-analyze security printed no overall exposure for {name} (systemd 250 or later is needed for --offline):\n{stdout}\n{}",
                String::from_utf8_lossy(&out.stderr)
            )
        });
    let _ = std::fs::remove_dir_all(&dir);
    (rated, out)
}

/// A fresh folder for a copy of unit `name`.
fn unit_dir(name: &str) -> std::path::PathBuf {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir =
        std::env::temp_dir().join(format!("lathe-avc-unit-{}-{n}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    dir
}

/// `systemd-analyze`, installed with apt-get (Debian package systemd) when it is missing and
/// this is root; a test that cannot get it fails saying why, never skips.
fn systemd_analyze() -> Command {
    static READY: OnceLock<Result<(), String>> = OnceLock::new();
    let ready = READY.get_or_init(|| {
        let runs = || {
            Command::new("systemd-analyze")
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        };
        if runs() {
            return Ok(());
        }
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err(
                "systemd-analyze is missing and this is not root: apt-get install systemd".into(),
            );
        }
        let apt = |args: &[&str]| {
            Command::new("apt-get")
                .args(args)
                .env("DEBIAN_FRONTEND", "noninteractive")
                .status()
                .map_err(|e| format!("apt-get: {e}"))
                .and_then(|s| {
                    s.success()
                        .then_some(())
                        .ok_or(format!("apt-get {args:?}: {s}"))
                })
        };
        apt(&["update", "-qq"])?;
        apt(&["install", "-y", "-qq", "--no-install-recommends", "systemd"])?;
        runs()
            .then_some(())
            .ok_or_else(|| "systemd-analyze still does not run after installing systemd".into())
    });
    if let Err(e) = ready {
        panic!("{e}");
    }
    Command::new("systemd-analyze")
}

fn verify(text: &str, name: &str) {
    // verify checks that ExecStart's binary exists: point it at the binary under test.
    let unit = text.replace("/usr/local/bin/lathe-avc", env!("CARGO_BIN_EXE_lathe-avc"));
    let dir = unit_dir(name);
    let path = dir.join(name);
    std::fs::write(&path, unit).unwrap_or_else(|e| panic!("{e}"));
    let out = systemd_analyze()
        .arg("verify")
        .arg(&path)
        .output()
        .unwrap_or_else(|e| panic!("systemd-analyze verify: {e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "systemd-analyze verify failed:\n{stderr}"
    );
    let ours = stderr
        .lines()
        .filter(|l| {
            l.contains(
                path.file_name()
                    .and_then(|n| n.to_str())
                    .unwrap_or("lathe-avc.service"),
            )
        })
        .collect::<Vec<_>>();
    assert!(
        ours.is_empty(),
        "warnings about the unit:\n{}",
        ours.join("\n")
    );
    let _ = std::fs::remove_dir_all(Path::new(&dir));
}

/// The Debian package's units (debian/, installed by `cargo deb`) are the shipped ones with the
/// binary where the package puts it: only `ExecStart=` differs, and only in that path.
#[test]
fn the_packaged_units_are_the_shipped_ones_with_the_binary_in_usr_bin() {
    for (name, shipped, packaged) in [
        (
            "lathe-avc.service",
            UNIT,
            include_str!("../../debian/lathe-avc.service"),
        ),
        (
            "lathe-avc-gateway.service",
            GATEWAY_UNIT,
            include_str!("../../debian/lathe-avc-gateway.service"),
        ),
    ] {
        let expected: String = shipped
            .lines()
            .map(|l| match l.strip_prefix("ExecStart=") {
                Some(rest) => format!(
                    "ExecStart={}\n",
                    rest.replacen("/usr/local/bin/lathe-avc ", "/usr/bin/lathe-avc ", 1)
                ),
                None => format!("{l}\n"),
            })
            .collect();
        assert!(
            expected.contains("ExecStart=/usr/bin/lathe-avc "),
            "systemd/{name}'s ExecStart= does not start /usr/local/bin/lathe-avc"
        );
        assert!(
            packaged == expected,
            "debian/{name} is not systemd/{name} with the binary in /usr/bin; regenerate it:\n  sed '/^ExecStart=/s,/usr/local/bin/lathe-avc ,/usr/bin/lathe-avc ,' systemd/{name} > debian/{name}"
        );
    }
}
