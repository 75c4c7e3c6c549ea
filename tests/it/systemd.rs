//! The systemd units: they pass `systemd-analyze verify`; the daemon's keeps what the daemon
//! needs (notify + watchdog, real-time limits, iceoryx2's shared memory, CAN sockets); the
//! gateway's is ordered after the daemon without binding to it, has no CAN and no real time,
//! and runs as the daemon's user.

use std::path::Path;
use std::process::Command;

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
    assert_ne!(one("PrivateTmp"), "yes", "iceoryx2 lives in /tmp/iceoryx2");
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

#[test]
fn the_unit_passes_systemd_analyze_verify() {
    verify(UNIT, "lathe-avc.service");
}

#[test]
fn the_gateway_unit_passes_systemd_analyze_verify() {
    verify(GATEWAY_UNIT, "lathe-avc-gateway.service");
}

fn verify(text: &str, name: &str) {
    // verify checks that ExecStart's binary exists: point it at the binary under test.
    let unit = text.replace("/usr/local/bin/lathe-avc", env!("CARGO_BIN_EXE_lathe-avc"));
    let dir = std::env::temp_dir().join(format!("lathe-avc-unit-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join(name);
    std::fs::write(&path, unit).unwrap_or_else(|e| panic!("{e}"));
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output();
    let out = out.unwrap_or_else(|e| {
        panic!("systemd-analyze is needed for this test (Debian package systemd): {e}")
    });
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
