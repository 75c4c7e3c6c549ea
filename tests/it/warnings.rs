//! Configuration warnings (issue 25, item 4): values that load but lie outside the machine's
//! physical range, and keys the configured CAN cycle ignores, each with its reason; shown by
//! `check`, `design` and `run` at start. Every warning has a test here that fails without it.

use crate::common;

use lathe_avc::config::{LoadedConfig, Warning, WarningKind, load_str};
use std::path::Path;
use std::process::{Command, Stdio};

fn load(text: &str) -> LoadedConfig {
    load_str(text, "variant.toml", Path::new("configs")).unwrap_or_else(|e| panic!("{e}"))
}

/// The warnings of `loaded` at `key`.
fn at<'a>(loaded: &'a LoadedConfig, key: &str) -> Vec<&'a Warning> {
    loaded.warnings.iter().filter(|w| w.key == key).collect()
}

/// The one warning of `kind` at `key` whose message contains `needle`.
fn warning<'a>(
    loaded: &'a LoadedConfig,
    key: &str,
    kind: WarningKind,
    needle: &str,
) -> &'a Warning {
    at(loaded, key)
        .into_iter()
        .find(|w| w.kind == kind && w.message.contains(needle))
        .unwrap_or_else(|| {
            panic!(
                "no {kind:?} warning at {key} with {needle:?}: {:#?}",
                loaded.warnings
            )
        })
}

#[test]
fn the_shipped_configurations_have_no_implausible_values() {
    for name in [
        "sim.toml",
        "el-sinawi-2011.toml",
        "lathe-can.toml",
        "lathe-can-sync.toml",
    ] {
        let loaded = common::shipped(name);
        let implausible: Vec<_> = loaded
            .warnings
            .iter()
            .filter(|w| w.kind == WarningKind::Implausible)
            .collect();
        assert!(implausible.is_empty(), "{name}: {implausible:#?}");
    }
}

#[test]
fn a_tool_of_a_million_kilograms_is_questioned_twice() {
    let loaded = common::sim_with(&[("mass_kg", "1.0e6")]);
    for axis in ["radial", "tangential"] {
        let key = format!("axes.{axis}.tool.mass_kg");
        let mass = warning(&loaded, &key, WarningKind::Implausible, "1e6 kg");
        assert_eq!(mass.axis, Some(axis));
        assert!(mass.reason.contains("moving mass"), "{mass}");
        // 14.6e6 N/m on 1e6 kg: 0.608 Hz, 16 000 periods of the 10 kHz loop.
        let mode = warning(
            &loaded,
            &key,
            WarningKind::Implausible,
            "0.608 Hz tool mode",
        );
        assert!(mode.reason.contains("samples per period"), "{mode}");
        assert!(
            mode.location
                .as_deref()
                .is_some_and(|l| l.starts_with("variant.toml:")),
            "{mode}"
        );
    }
}

#[test]
fn a_tool_mode_far_below_the_loop_rate_is_questioned_even_with_a_plausible_mass() {
    // 0.53 kg on 523 N/m: a 5 Hz mode, 2000 periods of the loop.
    let loaded = common::sim_with(&[("stiffness_N_per_m", "523.0")]);
    let w = warning(
        &loaded,
        "axes.radial.tool.mass_kg",
        WarningKind::Implausible,
        "tool mode",
    );
    assert!(w.message.contains("2000 loop periods"), "{w}");
    assert!(
        !at(&loaded, "axes.radial.tool.mass_kg")
            .iter()
            .any(|w| w.message.contains(" kg")),
        "the mass itself is plausible"
    );
}

#[test]
fn a_hardness_time_constant_of_a_nanosecond_is_questioned() {
    let loaded = common::sim_with(&[("hardness_time_constant_s", "1e-9")]);
    let key = "axes.radial.disturbance_model.hardness_time_constant_s";
    let w = warning(&loaded, key, WarningKind::Implausible, "1.00e-5 ticks");
    assert!(w.reason.contains("decorrelates within the tick"), "{w}");
    // A fifth of a tick is a real (fast) hardness process: no warning.
    let loaded = common::sim_with(&[("hardness_time_constant_s", "2e-5")]);
    assert!(at(&loaded, key).is_empty(), "{:#?}", loaded.warnings);
}

#[test]
fn forces_beyond_the_actuators_blocked_force_are_questioned() {
    let loaded = common::sim_with(&[
        ("force_limit_N", "1000.0"),
        ("static_force_N", "400.0"),
        ("hardness_force_rms_N", "500.0"),
    ]);
    for (key, needle) in [
        ("axes.radial.actuator.force_limit_N", "force limit 1000 N"),
        (
            "axes.tangential.force_model.static_force_N",
            "static cutting force 400 N",
        ),
        (
            "axes.radial.disturbance_model.hardness_force_rms_N",
            "hardness force RMS 500 N",
        ),
    ] {
        let w = warning(&loaded, key, WarningKind::Implausible, needle);
        // 14.6e6 N/m x 25 um.
        assert!(
            w.reason.contains("blocked force") && w.reason.contains("365.0000 N"),
            "{w}"
        );
    }
    let loaded = common::sim_with(&[("force_rms_N", "400.0")]);
    for key in [
        "axes.radial.disturbance_model.resonator.0.force_rms_N",
        "axes.tangential.machine_mode.2.force_rms_N",
    ] {
        warning(&loaded, key, WarningKind::Implausible, "400 N");
    }
}

fn lathe_can_text() -> String {
    include_str!("../../configs/lathe-can.toml").to_string()
}

#[test]
fn a_sync_cycle_key_in_the_probe_timed_cycle_is_reported_as_ignored() {
    let loaded = common::shipped("lathe-can.toml");
    let w = warning(
        &loaded,
        "can.tpdo_timeout_us",
        WarningKind::Ignored,
        "can.cycle = \"probe\"",
    );
    assert!(
        w.reason.contains("can.cycle = \"sync\" would use it"),
        "{w}"
    );
    assert!(
        w.location
            .as_deref()
            .is_some_and(|l| l.contains("lathe-can.toml:")),
        "{w}"
    );
    // 0 or longer than the period: the same (the key does not apply, so it is not refused).
    for value in ["0", "100000"] {
        let text = lathe_can_text().replace(
            "tpdo_timeout_us = 250",
            &format!("tpdo_timeout_us = {value}"),
        );
        let loaded = load(&text);
        warning(
            &loaded,
            "can.tpdo_timeout_us",
            WarningKind::Ignored,
            "not used",
        );
    }
    // Left out, or at its default (as the template writes every key): nothing to report.
    for line in ["", "tpdo_timeout_us = 500"] {
        let text = lathe_can_text().replace("\ntpdo_timeout_us = 250", &format!("\n{line}"));
        assert!(
            at(&load(&text), "can.tpdo_timeout_us").is_empty(),
            "{line:?}"
        );
    }
}

#[test]
fn a_probe_cycle_key_in_the_sync_cycle_is_reported_as_ignored() {
    let text = common::with_line(
        include_str!("../../configs/lathe-can-sync.toml"),
        "[can]",
        "probe_late_fraction = 0.3",
    );
    let loaded = load(&text);
    let w = warning(
        &loaded,
        "can.probe_late_fraction",
        WarningKind::Ignored,
        "can.cycle = \"sync\"",
    );
    assert!(
        w.reason.contains("can.cycle = \"probe\" would use it"),
        "{w}"
    );
    assert!(common::shipped("lathe-can-sync.toml").warnings.is_empty());
}

#[test]
fn the_template_with_every_key_at_its_default_has_no_warnings() {
    let text = lathe_avc::config::template::template().unwrap_or_else(|e| panic!("{e}"));
    assert!(
        load(&text).warnings.is_empty(),
        "{:#?}",
        load(&text).warnings
    );
}

#[test]
fn check_and_design_show_the_warnings() {
    let loaded = common::sim_with(&[("hardness_time_constant_s", "1e-9")]);
    let summary = lathe_avc::commands::check::run(&loaded).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        summary.contains("2 warnings")
            && summary.contains("warning: variant.toml:")
            && summary
                .contains("`axes.radial.disturbance_model.hardness_time_constant_s` (radial)"),
        "{summary}"
    );
    let json = lathe_avc::commands::design::run(&loaded, true, false, None)
        .unwrap_or_else(|e| panic!("{e}"));
    let json: serde_json::Value = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}"));
    let warnings = json["warnings"]
        .as_array()
        .unwrap_or_else(|| panic!("warnings"));
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert_eq!(warnings[0]["kind"], "implausible");
    assert_eq!(warnings[0]["axis"], "radial");
}

/// Runs `lathe-avc ARGS --config FILE` on `text` (written as FILE); its exit status and stderr.
fn lathe_on(name: &str, text: &str, args: &[&str]) -> (std::process::ExitStatus, String) {
    let dir =
        std::env::temp_dir().join(format!("lathe-avc-warnings-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join("warned.toml");
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    let out = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(args)
        .arg("--config")
        .arg(&path)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("spawn: {e}"));
    let _ = std::fs::remove_dir_all(&dir);
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn run_shows_the_warnings_at_start() {
    let service = format!("\"lathe-avc-test/{}/warnings-run\"", std::process::id());
    let text = common::sim_text_with(&[
        ("hardness_time_constant_s", "1e-9"),
        ("missed_deadline_streak", "1000000"),
        ("service_name", &service),
    ]);
    let (status, stderr) = lathe_on("run", &text, &["run", "--duration-s", "0.1"]);
    assert!(status.success(), "{stderr}");
    let warned = stderr
        .lines()
        .position(|l| l.contains("WARN") && l.contains("hardness_time_constant_s"));
    let started = stderr
        .lines()
        .position(|l| l.contains("controller state: Running"));
    assert!(
        matches!((warned, started), (Some(w), Some(s)) if w < s),
        "the warning before the loop starts: {stderr}"
    );
}

#[test]
fn a_failing_check_still_shows_the_warnings() {
    // A CPU this machine does not have fails the check; the warning may be the real problem.
    let text = common::with_line(
        &common::sim_text_with(&[("hardness_time_constant_s", "1e-9")]),
        "[realtime]",
        "cpu = 4095",
    );
    let (status, stderr) = lathe_on("check", &text, &["check"]);
    assert!(!status.success(), "{stderr}");
    assert!(
        stderr.contains("WARN")
            && stderr.contains("hardness_time_constant_s")
            && stderr.contains("realtime.cpu"),
        "{stderr}"
    );
}

#[test]
fn a_cut_beyond_the_controlled_chatter_free_depth_is_questioned() {
    // configs/sim.toml cut 2 mm deep (its force models identified at 0.4 mm): the controlled
    // tangential tool's limit at 2200 rev/min is 1.58 mm, the radial's 2.13 mm.
    let text = include_str!("../../configs/sim.toml")
        .replacen("depth_of_cut_mm = 0.4 ", "depth_of_cut_mm = 2.0 ", 1)
        .replace(
            "static_force_N = 8.0 ",
            "identified_depth_of_cut_mm = 0.4\nstatic_force_N = 8.0 ",
        )
        .replace(
            "static_force_N = 16.0 ",
            "identified_depth_of_cut_mm = 0.4\nstatic_force_N = 16.0 ",
        );
    let loaded = load(&text);
    let a = lathe_avc::commands::design::assess(&loaded).unwrap_or_else(|e| panic!("{e}"));
    let chatter: Vec<_> = a
        .warnings
        .iter()
        .filter(|w| w.kind == WarningKind::Chatter)
        .collect();
    assert_eq!(chatter.len(), 1, "{chatter:#?}");
    assert_eq!(chatter[0].axis, Some("tangential"));
    assert!(
        chatter[0].message.contains("2 mm at 2200 rev/min"),
        "{}",
        chatter[0]
    );
    // The shipped cut, 0.4 mm, is well inside both limits.
    let shipped = lathe_avc::commands::design::assess(&common::default_config())
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        shipped
            .warnings
            .iter()
            .all(|w| w.kind != WarningKind::Chatter)
    );
}
