//! The systemd unit: it passes `systemd-analyze verify`, and it keeps what the daemon needs
//! (notify + watchdog, real-time limits, iceoryx2's shared memory, CAN sockets).

use std::path::Path;
use std::process::Command;

const UNIT: &str = include_str!("../../systemd/lathe-avc.service");

fn settings() -> Vec<(String, String)> {
    UNIT.lines()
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
fn the_unit_passes_systemd_analyze_verify() {
    // verify checks that ExecStart's binary exists: point it at the binary under test.
    let unit = UNIT.replace("/usr/local/bin/lathe-avc", env!("CARGO_BIN_EXE_lathe-avc"));
    let dir = std::env::temp_dir().join(format!("lathe-avc-unit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join("lathe-avc.service");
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
