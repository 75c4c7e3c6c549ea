//! Configuration: the shipped files load, and bad files are refused with the file, the line and
//! column, the key and what was expected.

use crate::common;

use lathe_avc::config::{ConfigError, load_str};
use std::path::Path;

const SIM: &str = include_str!("../../configs/sim.toml");

fn load(text: &str) -> Result<lathe_avc::config::LoadedConfig, ConfigError> {
    load_str(
        text,
        "test.toml",
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .as_path(),
    )
}

fn problems(text: &str) -> String {
    match load(text) {
        Ok(_) => panic!("expected the configuration to be refused"),
        Err(e) => e.to_string(),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .map(|i| i + 1)
        .unwrap_or_else(|| panic!("{needle} not in text"))
}

#[test]
fn shipped_configs_load() {
    let sim = common::shipped("sim.toml");
    let paper = common::shipped("el-sinawi-2011.toml");
    assert_eq!(sim.config.controller.loop_rate_hz, 10_000.0);
    // The paper's file keeps eq. 28 as published, the default drops the factor 1500.
    let scale = |c: &lathe_avc::config::LoadedConfig| {
        c.config.axes.radial.force_model().map(|f| f.output_scale)
    };
    assert_eq!(scale(&paper), Some(1500.0));
    assert_eq!(scale(&sim), Some(1.0));
    assert_eq!(
        common::default_config().text,
        SIM,
        "the embedded default is configs/sim.toml"
    );
}

#[test]
fn unknown_key_names_line_and_key() {
    let bad = SIM.replacen("force_limit_N = 365.0", "force_limt_N = 365.0", 1);
    let msg = problems(&bad);
    let line = line_of(&bad, "force_limt_N");
    assert!(msg.contains(&format!("test.toml:{line}:1")), "{msg}");
    assert!(
        msg.contains("axes.radial.actuator.force_limt_N") && msg.contains("unknown field"),
        "{msg}"
    );
}

#[test]
fn wrong_type_names_the_key() {
    let bad = SIM.replacen("loop_rate_hz = 10000.0", "loop_rate_hz = \"fast\"", 1);
    let msg = problems(&bad);
    assert!(msg.contains("controller.loop_rate_hz"), "{msg}");
    assert!(
        msg.contains(&format!("test.toml:{}:", line_of(&bad, "\"fast\""))),
        "{msg}"
    );
}

#[test]
fn every_physical_problem_is_reported_at_once() {
    let bad = SIM
        .replacen("mass_kg = 0.53", "mass_kg = -0.53", 1)
        .replacen(
            "control_force_weight_per_N2 = 7.5e-6",
            "control_force_weight_per_N2 = 0.0",
            1,
        )
        .replacen("relative_noise = 0.10", "relative_noise = 2.0", 1);
    let msg = problems(&bad);
    assert!(msg.contains("3 problems"), "{msg}");
    assert!(
        msg.contains(&format!(
            "test.toml:{}:1: `axes.radial.tool.mass_kg`",
            line_of(&bad, "mass_kg = -0.53")
        )),
        "{msg}"
    );
    assert!(msg.contains("mass in kg"), "{msg}");
    assert!(
        msg.contains("axes.radial.lqg.control_force_weight_per_N2")
            && msg.contains("positive definite"),
        "{msg}"
    );
    assert!(msg.contains("axes.radial.probe.relative_noise"), "{msg}");
}

#[test]
fn an_unstable_force_model_is_refused() {
    // Read as a discrete model the published A is stable (pole moduli 0.98762, 0.67431);
    // changing its last coefficient to -2 moves a pole to modulus 1.27.
    let bad = SIM.replacen(
        "a = [[1.145, -0.7, 0.5651, -0.4435]",
        "a = [[1.145, -0.7, 0.5651, -2.0]",
        1,
    );
    let msg = problems(&bad);
    assert!(
        msg.contains("axes.radial.force_model.a")
            && msg.contains("not stable as a discrete-time model"),
        "{msg}"
    );
}

#[test]
fn a_badly_shaped_matrix_is_refused() {
    let bad = SIM.replacen(
        "b = [[1024.0], [0.0], [0.0], [0.0]]",
        "b = [[1024.0], [0.0], [0.0]]",
        1,
    );
    let msg = problems(&bad);
    assert!(
        msg.contains("axes.radial.force_model.b") && msg.contains("4 x 1"),
        "{msg}"
    );
}

#[test]
fn a_loop_too_slow_for_the_tool_mode_is_refused() {
    let bad = SIM.replacen("loop_rate_hz = 10000.0", "loop_rate_hz = 2400.0", 1);
    let msg = problems(&bad);
    assert!(
        msg.contains("controller.loop_rate_hz") && msg.contains("835"),
        "{msg}"
    );
}

#[test]
fn a_force_model_file_is_read_relative_to_the_config() {
    let dir = std::env::temp_dir().join(format!("lathe-avc-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let model = "sample_rate_hz = 10000.0\na = [[0.5]]\nb = [[100.0]]\nc = [[2.0]]\nd = [[0.0]]\nstatic_force_N = 8.0\n";
    std::fs::write(dir.join("radial-force.toml"), model).unwrap_or_else(|e| panic!("{e}"));
    // Replace the inline [axes.radial.force_model] table by a reference to the file.
    let without_table = common::without_table(SIM, "[axes.radial.force_model]");
    let text = without_table.replacen(
        "[axes.radial.tool]",
        "force_model_file = \"radial-force.toml\"\n\n[axes.radial.tool]",
        1,
    );
    let loaded = load_str(&text, "x.toml", &dir).unwrap_or_else(|e| panic!("{e}"));
    let fm = loaded
        .config
        .axes
        .radial
        .force_model()
        .unwrap_or_else(|| panic!("resolved"));
    assert_eq!(fm.a, vec![vec![0.5]]);
    assert_eq!(fm.static_force_n, 8.0);
    // Both an inline table and a file: refused.
    let both = SIM.replacen(
        "[axes.radial.tool]",
        "force_model_file = \"radial-force.toml\"\n\n[axes.radial.tool]",
        1,
    );
    let msg = load_str(&both, "x.toml", &dir)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        msg.contains("axes.radial.force_model_file") && msg.contains("not both"),
        "{msg}"
    );
}

#[test]
fn a_force_model_at_another_rate_is_resampled() {
    let text = SIM.replace("sample_rate_hz = 10000.0            # Hz [assumption] the paper gives none; taken equal to the loop rate", "sample_rate_hz = 20000.0");
    let loaded = load(&text).unwrap_or_else(|e| panic!("{e}"));
    let d = lathe_avc::config_design::design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.axes[0].force.resampled_from_hz, Some(20_000.0));
    // Resampling to half the rate squares the poles: moduli 0.98762^2 and 0.67431^2.
    let moduli = common::force_pole_moduli(&d.axes[0]);
    assert!(
        (moduli[0] - 0.67431_f64.powi(2)).abs() < 1e-4
            && (moduli[3] - 0.98762_f64.powi(2)).abs() < 1e-4,
        "{moduli:?}"
    );
}

#[test]
fn a_force_model_without_a_zoh_equivalent_is_refused_clearly() {
    // A pole on the negative real axis has no real logarithm: it cannot be brought to another rate.
    let text = SIM.replace("sample_rate_hz = 10000.0            # Hz [assumption] the paper gives none; taken equal to the loop rate", "sample_rate_hz = 20000.0")
        .replacen("a = [[1.145, -0.7, 0.5651, -0.4435]", "a = [[-0.5, 0.0, 0.0, 0.0]", 1);
    let loaded = load(&text).unwrap_or_else(|e| panic!("{e}"));
    let err = lathe_avc::config_design::design(&loaded.config)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("20000 Hz") && err.contains("10000 Hz") && err.contains("resampling"),
        "{err}"
    );
}

#[test]
fn a_loop_rate_the_can_bus_cannot_carry_is_refused_with_the_highest_it_can() {
    let bad = SIM.replacen("backend = \"sim\"", "backend = \"socketcan\"", 1);
    let msg = problems(&bad);
    assert!(
        msg.contains("controller.loop_rate_hz")
            && msg.contains("carries at most")
            && msg.contains("Hz"),
        "{msg}"
    );
}

const CAN: &str = include_str!("../../configs/lathe-can-sync.toml");

#[test]
fn the_can_production_config_loads_and_fits_its_bus() {
    let can = common::shipped("lathe-can-sync.toml");
    let c = &can.config;
    assert_eq!(c.hal.backend.as_str(), "socketcan");
    assert!(c.realtime.require_realtime);
    let bus = c.can_config();
    assert!(bus.fd && !bus.emulated_bus);
    let load = lathe_hal::can::bus_load::check_loop_rate(&bus, c.controller.loop_rate_hz)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(load <= 0.5, "bus load {load}");
}

#[test]
fn an_emulated_bus_may_wait_longer_than_a_period_but_never_with_real_time_required() {
    let slow = CAN.replacen("tpdo_timeout_us = 250 ", "tpdo_timeout_us = 1000000 ", 1);
    let msg = problems(&slow);
    assert!(msg.contains("does not fit in the loop period"), "{msg}");
    let emulated = slow.replacen("\n[can]\n", "\n[can]\nemulated_bus = true\n", 1);
    let msg = problems(&emulated);
    assert!(
        msg.contains("can.emulated_bus") && msg.contains("require_realtime"),
        "{msg}"
    );
    let test_variant =
        emulated.replacen("require_realtime = true ", "require_realtime = false ", 1);
    assert!(
        load(&test_variant).is_ok(),
        "an emulated bus without real time required loads"
    );
}

/// `SIM` with the inline `[axes.radial.force_model]` table replaced by `force_model_file = path`.
fn with_force_model_file(path: &str) -> String {
    let start = SIM
        .find("[axes.radial.force_model]")
        .unwrap_or_else(|| panic!("table"));
    let end = start
        + SIM[start..]
            .find("[axes.radial.probe]")
            .unwrap_or_else(|| panic!("next table"));
    format!("{}{}", &SIM[..start], &SIM[end..]).replacen(
        "[axes.radial.tool]",
        &format!("force_model_file = \"{path}\"\n\n[axes.radial.tool]"),
        1,
    )
}

/// `lathe-avc check --config FILE` with at most 1 GiB of address space (a loader that read a
/// device without limit fails here instead of taking the machine's memory) and a 20 s bound.
fn check_bounded(config: &Path) -> (Option<i32>, String) {
    use std::os::unix::process::CommandExt;
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"));
    cmd.args(["check", "--config"])
        .arg(config)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: 1 << 30,
                rlim_max: 1 << 30,
            };
            libc::setrlimit(libc::RLIMIT_AS, &limit);
            Ok(())
        });
    }
    let mut child = cmd.spawn().unwrap_or_else(|e| panic!("spawn: {e}"));
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while std::time::Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_force_model_file_that_is_no_regular_file_is_refused_at_the_config_line() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let fifo = dir.path().join("model.fifo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap_or_default()).unwrap_or_default();
    // SAFETY: mkfifo with a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let big = dir.path().join("big.toml");
    let mut text = String::from(
        "sample_rate_hz = 10000.0\na = [[0.5]]\nb = [[1.0]]\nc = [[1.0]]\nd = [[0.0]]\n",
    );
    while text.len() <= lathe_avc::config::MAX_CONFIG_FILE_BYTES as usize {
        text.push_str("# a comment line that makes the file larger than the limit\n");
    }
    std::fs::write(&big, text).unwrap_or_else(|e| panic!("{e}"));
    let cases = [
        ("/dev/zero".to_string(), "a character device"),
        (fifo.display().to_string(), "a FIFO"),
        (dir.path().display().to_string(), "a directory"),
        (big.display().to_string(), "larger than the 1024 KiB limit"),
    ];
    for (target, expected) in cases {
        let config_text = with_force_model_file(&target);
        let config = dir.path().join("c.toml");
        std::fs::write(&config, &config_text).unwrap_or_else(|e| panic!("{e}"));
        let (code, err) = check_bounded(&config);
        assert_eq!(code, Some(1), "{target}: {err}");
        let line = line_of(&config_text, "force_model_file");
        assert!(
            err.contains(&format!("c.toml:{line}:1: `axes.radial.force_model_file`"))
                && err.contains(expected)
                && err.contains(&target),
            "{target}: expected the config line and `{expected}`:\n{err}"
        );
    }
}

#[test]
fn an_error_in_a_force_model_file_names_that_file_and_the_line_pointing_at_it() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(
        dir.path().join("m.toml"),
        "sample_rate_hz = 10000.0\na = [[0.5]]\nb = [[1.0]]\nc = [[1.0]]\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let text = with_force_model_file("m.toml");
    let msg = load_str(&text, "x.toml", dir.path())
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    let line = line_of(&text, "force_model_file");
    assert!(
        msg.contains("m.toml")
            && msg.contains("`d`")
            && msg.contains("missing field")
            && msg.contains(&format!("x.toml:{line}:1")),
        "{msg}"
    );
}

#[test]
fn a_missing_table_is_reported_under_its_own_key() {
    let cut = |from: &str, to: &str| {
        let a = SIM.find(from).unwrap_or_else(|| panic!("{from}"));
        let b = a + SIM[a..].find(to).unwrap_or_else(|| panic!("{to}"));
        format!("{}{}", &SIM[..a], &SIM[b..])
    };
    let no_tool = cut("[axes.radial.tool]", "[axes.radial.actuator]");
    let msg = problems(&no_tool);
    assert!(
        msg.contains("`axes.radial.tool`: missing field `tool`"),
        "{msg}"
    );
    assert!(!msg.contains("`microhardness`"), "{msg}");
    assert!(msg.contains("test.toml:"), "located: {msg}");
    let no_radial = cut(
        "[axes.radial]",
        "# ---------------------------------------------------------------- tangential",
    );
    let msg = problems(&no_radial);
    assert!(
        msg.contains("`axes.radial`: missing field `radial`"),
        "{msg}"
    );
    let half_rpdo = SIM.replacen(
        "[hal]",
        "[can.rpdo_fd]\nlen_byte = 12\nforce_offset_byte = [0, 4]\nforce_width_byte = 4\nforce_lsb_n = 0.001\n\n[hal]",
        1,
    );
    let msg = problems(&half_rpdo);
    assert!(
        msg.contains(&format!(
            "test.toml:{}:1: `can.rpdo_fd.control_offset_byte`: missing field",
            line_of(&half_rpdo, "[can.rpdo_fd]")
        )),
        "{msg}"
    );
}

#[test]
fn a_force_limit_beyond_any_actuator_is_refused_with_the_bound() {
    let bad = SIM.replacen("force_limit_N = 365.0", "force_limit_N = 1e12", 1);
    let msg = problems(&bad);
    assert!(
        msg.contains("axes.radial.actuator.force_limit_N")
            && msg.contains("at most 1e5 N")
            && msg.contains("1000000000000"),
        "{msg}"
    );
    assert!(load(&SIM.replacen("force_limit_N = 365.0", "force_limit_N = 1e5", 1)).is_ok());
}

#[test]
fn a_spindle_order_the_loop_cannot_resolve_or_a_wild_exponent_is_refused_at_its_key() {
    // sim-spindle.toml: sim.toml and the spindle's orders. Order 23 at 2200 rev/min is 843 Hz;
    // order 140 is 5133 Hz, past the 5 kHz Nyquist.
    const SPINDLE: &str = include_str!("../../configs/sim-spindle.toml");
    let shipped = load(SPINDLE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(shipped.config.axes.radial.spindle_orders.len(), 3);
    assert_eq!(shipped.config.axes.tangential.spindle_orders.len(), 3);
    let high = SPINDLE.replacen("order = 23.0", "order = 140.0", 1);
    let msg = problems(&high);
    assert!(
        msg.contains("axes.radial.spindle_order.2.order")
            && msg.contains("5133.3 Hz")
            && msg.contains("5000 Hz"),
        "{msg}"
    );
    let wild = SPINDLE.replacen("speed_exponent = 2.0", "speed_exponent = 4.0", 1);
    let msg = problems(&wild);
    assert!(
        msg.contains("axes.radial.spindle_order.0.speed_exponent") && msg.contains("[0, 3]"),
        "{msg}"
    );
    let negative = SPINDLE.replacen("force_N = 0.5", "force_N = -0.5", 1);
    assert!(problems(&negative).contains("axes.radial.spindle_order.0.force_N"));
    assert!(load(&SPINDLE.replacen("order = 23.0", "order = 136.0", 1)).is_ok());
}

#[test]
fn on_can_a_force_limit_above_the_rpdo_full_scale_is_refused_with_the_bound() {
    // An i16 at 0.02 N: +/- 655.34 N, enough for the required 365 N but not for 700 N.
    let narrow = CAN
        .replacen("force_width_byte = 4 ", "force_width_byte = 2 ", 1)
        .replacen("force_lsb_n = 0.001 ", "force_lsb_n = 0.02 ", 1);
    assert!(load(&narrow).is_ok(), "the narrow RPDO itself is valid");
    let bad = narrow.replacen("force_limit_N = 365.0", "force_limit_N = 700.0", 1);
    let msg = problems(&bad);
    assert!(
        msg.contains("axes.radial.actuator.force_limit_N")
            && msg.contains("700 N is above the RPDO's full scale of +/- 655.34 N")
            && msg.contains("can.rpdo_fd"),
        "{msg}"
    );
    // The simulated backend has no RPDO: the same limit is fine there.
    let sim = bad.replacen("\nbackend = \"socketcan\"", "\nbackend = \"sim\"", 1);
    let msg = load(&sim).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(!msg.contains("full scale"), "{msg}");
}

/// The template as `lathe-avc config-template` prints it.
fn printed_template() -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .arg("config-template")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap_or_else(|e| panic!("{e}"))
}

/// Leaf keys of a TOML tree as dotted paths (array-of-tables elements share their table's path),
/// with the axis names replaced by `<axis>`.
fn leaf_paths(table: &toml::Table, prefix: &str, out: &mut std::collections::BTreeSet<String>) {
    for (k, v) in table {
        let path = match prefix {
            "axes" => format!("axes.{}", template::AXIS),
            "" => k.clone(),
            p => format!("{p}.{k}"),
        };
        match v {
            toml::Value::Table(t) => leaf_paths(t, &path, out),
            toml::Value::Array(a) if !a.is_empty() && a.iter().all(toml::Value::is_table) => {
                for t in a.iter().filter_map(toml::Value::as_table) {
                    leaf_paths(t, &path, out);
                }
            }
            _ => {
                out.insert(path);
            }
        }
    }
}

use lathe_avc::config::template;

#[test]
fn the_config_template_loads_and_holds_the_embedded_defaults() {
    let text = printed_template();
    let loaded = load(&text).unwrap_or_else(|e| panic!("the template does not load: {e}\n{text}"));
    let as_table =
        |c: &lathe_avc::config::Config| toml::Table::try_from(c).unwrap_or_else(|e| panic!("{e}"));
    let mut printed = as_table(&loaded.config);
    printed.remove("can");
    assert_eq!(
        printed,
        as_table(&common::default_config().config),
        "the template's values are the embedded default's"
    );
    assert_eq!(
        loaded.config.can_config(),
        lathe_hal::can::CanConfig::default()
    );
    // Every documented key is in it, as a line `key = ...` (commented out when absent by default).
    for k in template::KEYS {
        let leaf = template::leaf_of(k.key);
        assert!(
            text.lines().any(|l| l
                .trim_start_matches("# ")
                .starts_with(&format!("{leaf} = "))),
            "{} is not in the template",
            k.key
        );
    }
}

#[test]
fn the_config_template_documents_exactly_the_keys_of_the_schema() {
    // A configuration with every optional key present.
    let mut config = common::default_config().config;
    config.realtime.cpu = Some(0);
    config.controller.actuation_delay_s = Some(lathe_avc::config::DelaySetting::Seconds(30e-6));
    config.controller.calibration_summary_file = Some("calibration/summary.json".into());
    config.include = vec!["plant.toml".into()];
    config.sim.actuation_delay_s = Some(30e-6);
    config.axes.radial.force_model_file = Some("x.toml".into());
    config.gateway.users_file = Some("/etc/lathe-avc/gateway-users".into());
    config.gateway.lobes_report = Some("/var/lib/lathe-avc/commission/report.json".into());
    config.axes.radial.lqg.control_rolloff_hz = Some(4000.0);
    config.chatter.band_high_hz = Some(4000.0);
    if let Some(f) = config.axes.radial.force_model.as_mut() {
        f.identified_depth_of_cut_mm = Some(0.4);
    }
    if let Some(d) = config.axes.radial.disturbance_model.as_mut() {
        d.probe_resonators
            .push(lathe_avc::config::ProbeResonatorConfig {
                frequency_hz: 3500.0,
                damping_ratio: 0.3,
                rms_m: 1e-8,
            });
    }
    config
        .axes
        .radial
        .spindle_orders
        .push(lathe_avc::config::SpindleOrderConfig {
            order: 1.0,
            force_n: 0.5,
            speed_exponent: 2.0,
        });
    config.can = Some(lathe_hal::can::CanConfig {
        tpdo_cob_id: Some(0x190),
        rpdo_cob_id: Some(0x220),
        ..lathe_hal::can::CanConfig::default()
    });
    let tree = toml::Table::try_from(&config).unwrap_or_else(|e| panic!("{e}"));
    let mut schema = std::collections::BTreeSet::new();
    leaf_paths(&tree, "", &mut schema);
    let documented: std::collections::BTreeSet<String> =
        template::KEYS.iter().map(|k| k.key.to_string()).collect();
    let undocumented: Vec<_> = schema.difference(&documented).collect();
    assert!(
        undocumented.is_empty(),
        "keys of the schema without an entry in config::template::KEYS: {undocumented:?}"
    );
    let stale: Vec<_> = documented.difference(&schema).collect();
    assert!(
        stale.is_empty(),
        "entries that are not keys of the schema: {stale:?}"
    );
}

#[test]
fn the_documented_defaults_are_the_code_defaults() {
    // The template without every key that has a default (and without the all-or-nothing
    // tables) must load, and take the documented values.
    let mut tree: toml::Table =
        toml::from_str(&printed_template()).unwrap_or_else(|e| panic!("{e}"));
    let expand = |path: &str| -> Vec<String> {
        if path.contains(template::AXIS) {
            template::AXIS_NAMES
                .iter()
                .map(|a| path.replace(template::AXIS, a))
                .collect()
        } else {
            vec![path.to_string()]
        }
    };
    fn table_at<'a>(tree: &'a mut toml::Table, path: &str) -> Option<&'a mut toml::Table> {
        path.split('.').try_fold(tree, |t, p| {
            t.get_mut(p).and_then(toml::Value::as_table_mut)
        })
    }
    // The tables at `path`, into every element of an array of tables on the way.
    fn tables_at<'a>(tree: &'a mut toml::Table, path: &str) -> Vec<&'a mut toml::Table> {
        let mut found = vec![tree];
        for p in path.split('.').filter(|p| !p.is_empty()) {
            found = found
                .into_iter()
                .filter_map(|t| t.get_mut(p))
                .flat_map(|v| match v {
                    toml::Value::Table(t) => vec![t],
                    toml::Value::Array(a) => {
                        a.iter_mut().filter_map(toml::Value::as_table_mut).collect()
                    }
                    _ => Vec::new(),
                })
                .collect();
        }
        found
    }
    for t in template::TABLES.iter().filter(|t| t.complete && !t.array) {
        for name in expand(t.table) {
            let (parent, leaf) = name.rsplit_once('.').unwrap_or(("", &name));
            if let Some(p) = table_at(&mut tree, parent) {
                p.remove(leaf);
            }
        }
    }
    let with_default: Vec<_> = template::KEYS
        .iter()
        .filter(|k| k.default != template::REQUIRED && k.default != template::NONE)
        .collect();
    for k in &with_default {
        for name in expand(template::table_of(k.key)) {
            for t in tables_at(&mut tree, &name) {
                t.remove(template::leaf_of(k.key));
            }
        }
    }
    // The embedded default has no spindle order: one on each axis with its required keys
    // alone, so that the defaults of the others are checked too.
    for axis in template::AXIS_NAMES {
        let order: toml::Table =
            toml::from_str("order = 1.0\nforce_N = 0.1").unwrap_or_else(|e| panic!("{e}"));
        table_at(&mut tree, &format!("axes.{axis}"))
            .unwrap_or_else(|| panic!("no axes.{axis}"))
            .insert(
                "spindle_order".into(),
                vec![toml::Value::Table(order)].into(),
            );
    }
    let text = toml::to_string(&tree).unwrap_or_else(|e| panic!("{e}"));
    let loaded = load(&text).unwrap_or_else(|e| panic!("without its defaults: {e}\n{text}"));
    let mut values = toml::Table::try_from(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
    values.insert(
        "can".into(),
        toml::Value::try_from(loaded.config.can_config()).unwrap_or_else(|e| panic!("{e}")),
    );
    for k in &with_default {
        let literal: toml::Table = toml::from_str(&format!("v = {}", k.default))
            .unwrap_or_else(|e| panic!("{}: default {} is not TOML: {e}", k.key, k.default));
        for name in expand(k.key) {
            let (parent, leaf) = name.rsplit_once('.').unwrap_or(("", &name));
            let parents = tables_at(&mut values, parent);
            assert!(
                !parents.is_empty(),
                "{name}: no table {parent} in the loaded configuration"
            );
            for t in parents {
                assert_eq!(
                    t.get(leaf),
                    Some(&literal["v"]),
                    "{name}: documented default {} is not the code's",
                    k.default
                );
            }
        }
    }
}

#[test]
fn every_key_of_the_guides_configuration_reference_is_in_the_template() {
    // The chapter docs/src/configuration.md (all of it) and the CAN chapter's "Config keys".
    let can = include_str!("../../docs/src/can.md");
    let section = |text: &'static str, start: &str, end: &str| -> &'static str {
        let a = text
            .find(start)
            .unwrap_or_else(|| panic!("docs/src/can.md lacks {start}"));
        let rest = &text[a + start.len()..];
        &rest[..rest.find(end).unwrap_or(rest.len())]
    };
    let configuration = include_str!("../../docs/src/configuration.md");
    assert!(
        configuration.starts_with("# Configuration reference"),
        "docs/src/configuration.md is not the configuration reference"
    );
    let reference = format!(
        "{}{}",
        configuration,
        section(can, "### Config keys", "\n### ")
    );
    let documented: Vec<String> = template::KEYS
        .iter()
        .map(|k| k.key.to_string())
        .chain(template::TABLES.iter().map(|t| t.table.to_string()))
        .collect();
    let mut checked = 0;
    for token in reference.split('`').skip(1).step_by(2) {
        let token = token
            .trim_matches(|c| c == '[' || c == ']')
            .trim_start_matches('.')
            .replace("axes.radial", "axes.<axis>")
            .replace("axes.tangential", "axes.<axis>");
        let token = token.as_str();
        let is_key = !token.is_empty()
            && token
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.' || c == '<' || c == '>')
            && token
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic() || c == '<');
        // Values, commands and types written in backticks in the prose, not keys.
        let not_keys = [
            "true",
            "false",
            "socketcan",
            "identify",
            "simulate",
            "check",
            "commission",
            "design",
            "sim",
            "disturbance",
            "CanConfig",
            "required",
        ];
        if !is_key || not_keys.contains(&token) {
            continue;
        }
        let found = documented
            .iter()
            .any(|d| d == token || d.ends_with(&format!(".{token}")));
        assert!(
            found,
            "the guide's configuration reference key `{token}` is not in the template"
        );
        checked += 1;
    }
    assert!(checked > 80, "only {checked} keys found in the guide");
}

#[test]
fn an_included_file_replaces_values_and_says_where_they_came_from() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let main = dir.path().join("machine.toml");
    let text = format!("include = [\"plant.toml\"]\n{SIM}");
    std::fs::write(&main, text).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(
        dir.path().join("plant.toml"),
        "[commissioned]\ndate = \"2026-12-16\"\n[commissioned.values]\n\"axes.radial.tool.stiffness_N_per_m\" = \"commissioned 2026-12-16, +/- 0.3 %\"\n\n[axes.radial.tool]\nstiffness_N_per_m = 1.68e7\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let loaded = lathe_avc::config::load_file(&main).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loaded.config.axes.radial.tool.stiffness_n_per_m, 1.68e7);
    assert_eq!(
        loaded.config.axes.tangential.tool.stiffness_n_per_m, 14.6e6,
        "only what the include sets"
    );
    assert_eq!(loaded.config.axes.radial.tool.mass_kg, 0.53);
    let (key, origin) = &loaded.sources[0];
    assert_eq!(key, "axes.radial.tool.stiffness_N_per_m");
    assert!(
        origin.contains("plant.toml") && origin.contains("commissioned 2026-12-16"),
        "{origin}"
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["check", "--config"])
        .arg(&main)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("axes.radial.tool.stiffness_N_per_m: ")
            && stdout.contains("commissioned 2026-12-16"),
        "{stdout}"
    );
    // A bad value in the include is reported with the include's place.
    std::fs::write(
        dir.path().join("plant.toml"),
        "[axes.radial.tool]\n\nmass_kg = -1.0\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let e = lathe_avc::config::load_file(&main)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        e.contains("axes.radial.tool.mass_kg") && e.contains("plant.toml:3:1"),
        "{e}"
    );
    std::fs::remove_file(dir.path().join("plant.toml")).unwrap_or_else(|e| panic!("{e}"));
    let e = lathe_avc::config::load_file(&main)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("include") && e.contains("plant.toml"), "{e}");
}

#[test]
fn the_cut_and_the_harsher_truth_keys_are_checked_by_name() {
    // Each bad value of what the chatter analysis and the harsher truth add is refused with its
    // key; the shipped value of the same line loads.
    let cases = [
        (
            "overlap_factor = 1.0 ",
            "overlap_factor = 1.5 ",
            "cutting.overlap_factor",
        ),
        (
            "regeneration_factor = 1.0 ",
            "regeneration_factor = -0.1 ",
            "axes.radial.regeneration_factor",
        ),
        (
            "bandwidth_hz = 2500.0 ",
            "bandwidth_hz = 0.0 ",
            "axes.radial.actuator.bandwidth_hz",
        ),
        (
            "hysteresis_fraction = 0.1 ",
            "hysteresis_fraction = 0.9 ",
            "axes.radial.actuator.hysteresis_fraction",
        ),
        ("mass_kg = 0.12 ", "mass_kg = 0.6 ", "axes.radial.tool_mode"),
        (
            "mass_kg = 0.12 ",
            "mass_kg = -0.1 ",
            "axes.radial.tool_mode.0.mass_kg",
        ),
        (
            "probe_fraction = 0.0 ",
            "probe_fraction = 2.0 ",
            "axes.radial.tool_mode.0.probe_fraction",
        ),
        (
            "control_rolloff_hz = 2000.0 ",
            "control_rolloff_hz = 6000.0 ",
            "axes.radial.lqg.control_rolloff_hz",
        ),
        (
            "control_rolloff_weight_per_N2 = 1.2e-2 ",
            "control_rolloff_weight_per_N2 = -1.0 ",
            "axes.radial.lqg.control_rolloff_weight_per_N2",
        ),
    ];
    for (good, bad, key) in cases {
        assert!(SIM.contains(good), "{good:?} is not in configs/sim.toml");
        let msg = problems(&SIM.replacen(good, bad, 1));
        assert!(msg.contains(key), "{bad:?}: {msg}");
    }
    // A roll-off weight needs its corner.
    let text = SIM.replacen(
        "control_rolloff_hz = 2000.0 ",
        "# control_rolloff_hz = 2000.0 ",
        1,
    );
    let msg = problems(&text);
    assert!(msg.contains("without control_rolloff_hz"), "{msg}");
}
