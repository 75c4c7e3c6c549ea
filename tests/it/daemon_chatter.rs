//! The daemon's online chatter detector as a process, on the simulated lathe cutting a depth
//! ramp through the tangential axis's controlled limit: the episode is reported (summary,
//! log), and with `supervisor.chatter_action = "fault"` the loop latches fault 221 with zero
//! command. The ramp runs on the simulated lathe's clock (its ticks), so where the episode
//! starts does not depend on the host's load; nothing here asserts a time.

use crate::common;
use crate::daemon::scratch;
use std::path::Path;
use std::process::Command;

/// The ramp: 0.4 to 1.2 mm over 12 s at 2200 rev/min (the tangential controlled limit there is
/// about 0.67 mm, the radial 0.91 mm).
const RAMP: &str = "0.4:1.2";
const DURATION_S: &str = "12";

/// The shipped sim.toml (regeneration, the tool's second mode, the amplifier's lag) with its
/// own telemetry service, no vibration check (the chatter must be the detector's to report)
/// and `chatter_action`.
fn config_text(name: &str, action: &str) -> String {
    let service = format!("\"lathe-avc-test/{}/{name}\"", std::process::id());
    common::harsh_text_with(&[
        ("missed_deadline_streak", "1000000"),
        ("service_name", &service),
        ("vibration_limit_m", "0.0"),
        ("chatter_action", &format!("\"{action}\"")),
    ])
}

/// [`config_text`] with the spindle of configs/sim-spindle.toml (its tables after its
/// `include`): the orders (imbalance, the jaws, a gear mesh 8 Hz from the tool's mode, a ball
/// pass) and its `[sim]` keys (the speed's wander).
fn with_spindle_orders(text: String) -> String {
    let spindle = include_str!("../../configs/sim-spindle.toml");
    let (_, rest) = spindle
        .split_once("include = ")
        .and_then(|(_, rest)| rest.split_once('\n'))
        .unwrap_or_else(|| panic!("sim-spindle.toml includes sim.toml"));
    let (orders, sim) = rest
        .split_once("\n[sim]")
        .unwrap_or_else(|| panic!("sim-spindle.toml sets the speed's wander"));
    assert!(orders.contains("[[axes.radial.spindle_order]]"), "{orders}");
    // sim.toml leaves the wander's keys at their defaults: sim-spindle.toml's lines go in.
    let keys: Vec<&str> = sim.lines().filter(|l| l.contains('=')).collect();
    assert!(
        keys.iter().any(|l| l.starts_with("spindle_speed_wander ")),
        "{sim}"
    );
    let text = keys
        .iter()
        .fold(text, |t, line| common::with_line(&t, "[sim]", line));
    format!("{text}\n{orders}")
}

/// Runs the daemon with `args` on the configuration `text` in `dir`; its exit code, stderr
/// and summary.
fn run_daemon(dir: &Path, text: &str, args: &[&str]) -> (Option<i32>, String, serde_json::Value) {
    let config = dir.join("test.toml");
    std::fs::write(&config, text).unwrap_or_else(|e| panic!("{e}"));
    let summary = dir.join("s.json");
    let out = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .env("RUST_LOG", "info")
        .args(args)
        .arg("--summary")
        .arg(&summary)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let json = std::fs::read_to_string(&summary).unwrap_or_else(|e| panic!("{e}: {stderr}"));
    let json = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}"));
    (out.status.code(), stderr, json)
}

/// Runs the daemon on the ramp over the lathe of `text`; its exit code, stderr, summary and
/// the truth's controlled limits at the cut's speed, radial and tangential, mm.
fn ramp_run(name: &str, text: String) -> (Option<i32>, String, serde_json::Value, [f64; 2]) {
    let dir = scratch(name);
    let args = ["run", "--duration-s", DURATION_S, "--depth-ramp-mm", RAMP];
    let (code, stderr, json) = run_daemon(&dir, &text, &args);
    let loaded =
        lathe_avc::config::load_str(&text, "test.toml", &dir).unwrap_or_else(|e| panic!("{e}"));
    let limits =
        lathe_avc::study::ramp::truth_limits(&loaded, 2200.0).unwrap_or_else(|e| panic!("{e}"));
    let _ = std::fs::remove_dir_all(&dir);
    (
        code,
        stderr,
        json,
        [0, 1].map(|axis| limits[axis][1].depth_limit_mm),
    )
}

#[test]
fn a_cut_ramped_through_the_limit_is_reported_as_a_tangential_chatter_episode() {
    let name = "chatter-alarm";
    let (code, stderr, s, limits_mm) = ramp_run(name, config_text(name, "alarm"));
    assert_tangential_episode_past_the_limit(code, &stderr, &s, limits_mm[1]);
}

#[test]
fn the_spindle_orders_neither_hide_the_chatter_nor_are_taken_for_it() {
    // The comb notches the orders at the told speed; the mesh order (843 Hz), 8 Hz from the
    // tool's mode, is periodic and must not be declared, the chatter beside it must.
    let name = "chatter-spindle";
    let text = with_spindle_orders(config_text(name, "alarm"));
    let (code, stderr, s, limits_mm) = ramp_run(name, text);
    assert_tangential_episode_past_the_limit(code, &stderr, &s, limits_mm[1]);
    // The radial axis reaches its limit 7.6 s in: if it is declared, then past that.
    if let Some(radial) = s["chatter"]["episodes"][0].get(0) {
        let depth = radial["depth_of_cut_mm"].as_f64().unwrap_or(f64::NAN);
        assert!(
            depth >= limits_mm[0],
            "radial declared at {depth} mm: {radial}"
        );
    }
}

/// The summary of a ramp run: an episode on the tangential axis, declared past the lobes'
/// limit `limit_mm` and not far past it, at the tool's chatter frequency; logged.
fn assert_tangential_episode_past_the_limit(
    code: Option<i32>,
    stderr: &str,
    s: &serde_json::Value,
    limit_mm: f64,
) {
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(s["faults"], serde_json::json!([]), "alarm: control goes on");
    let episodes = &s["chatter"]["episodes"][1];
    let first = &episodes[0];
    let depth = first["depth_of_cut_mm"].as_f64().unwrap_or(f64::NAN);
    let frequency = first["frequency_hz"].as_f64().unwrap_or(f64::NAN);
    eprintln!("limit {limit_mm:.4} mm, episodes {episodes}");
    // Declared once the cut is past the lobes' limit, not before, and not far past it.
    assert!(
        depth >= limit_mm && depth <= 1.25 * limit_mm,
        "declared at {depth} mm against the limit {limit_mm} mm: {episodes}"
    );
    assert!((700.0..950.0).contains(&frequency), "{frequency} Hz");
    assert_eq!(s["chatter"]["action"], "alarm");
    assert_eq!(s["chatter"]["dropped"], 0, "{}", s["chatter"]);
    assert!(
        stderr.contains("chatter on the tangential axis at"),
        "the episode is logged: {stderr}"
    );
}

#[test]
fn chatter_action_fault_latches_fault_221_with_zero_command() {
    let name = "chatter-fault";
    let (code, stderr, s, _) = ramp_run(name, config_text(name, "fault"));
    assert_eq!(code, Some(2), "{stderr}");
    let fault = &s["faults"][0];
    assert_eq!(fault["code"], 221, "{s}");
    assert_eq!(s["state_at_stop"], "faulted");
    assert_eq!(s["final_command_N"], serde_json::json!([0.0, 0.0]));
    let start = s["chatter"]["episodes"][1][0]["start_cycle"]
        .as_u64()
        .unwrap_or(u64::MAX);
    let latched = fault["cycle"].as_u64().unwrap_or(0);
    eprintln!(
        "episode declared at cycle {start}, fault latched at cycle {latched} ({} cycles later)",
        latched.saturating_sub(start)
    );
    assert!(
        latched >= start,
        "latched {latched} before the episode {start}"
    );
}

#[test]
fn a_fault_that_zeroes_the_force_is_not_taken_for_chatter() {
    // The paper's lathe (no regeneration: it cannot chatter); a NaN reading latches a fault
    // 4 s in, after the detector has armed, and the force drops to zero in one cycle: the
    // step rings the tool, and the detector, told the loop stopped driving, learns the
    // passive tool anew instead of declaring it.
    let dir = scratch("chatter-fault-step");
    let service = format!(
        "\"lathe-avc-test/{}/chatter-fault-step\"",
        std::process::id()
    );
    let text = common::sim_text_with(&[
        ("missed_deadline_streak", "1000000"),
        ("service_name", &service),
    ]);
    let args = [
        "run",
        "--duration-s",
        "8",
        "--sim-fault",
        "nan:radial@40000",
    ];
    let (code, stderr, s) = run_daemon(&dir, &text, &args);
    assert_eq!(code, Some(2), "{stderr}");
    assert_eq!(s["faults"][0]["code"], 100, "{s}");
    assert_eq!(
        s["chatter"]["episodes"],
        serde_json::json!([[], []]),
        "{stderr}"
    );
    assert!(stderr.contains("learning the quiet cut anew"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
