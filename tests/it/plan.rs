//! The rate planner (`lathe-avc plan`): its predictions against the simulated lathe, and its
//! bus figures against the bus budget.

use crate::common;

use lathe_avc::config::LoadedConfig;
use lathe_avc::plan::{DEFAULT_STEP_HZ, config_at, plan};
use lathe_avc::study::{StudyOptions, run_study};
use lathe_hal::can::CycleMode;

/// Simulated time per run, s: long enough for the RMS of the slowest disturbance mode (37 Hz)
/// to settle within a point.
const DURATION_S: f64 = 6.0;

#[test]
fn the_planner_predicts_what_simulate_measures_at_three_rates() {
    // On the paper's lathe, where the planner's model is the truth (on the harsher one the
    // tool modes and the hysteresis, which the model leaves out, cost up to 4 points more).
    let loaded = common::load_text(&common::classic(include_str!(
        "../../configs/lathe-can-sync.toml"
    )));
    let p = plan(&loaded.config, DEFAULT_STEP_HZ).unwrap_or_else(|e| panic!("{e}"));
    // Both modes, a slow and a fast rate, one tick of delay and a fraction of one.
    let picks = [
        (CycleMode::Sync, 2600.0),
        (CycleMode::Probe, 3000.0),
        (CycleMode::Probe, p.modes[1].max_loop_rate_hz),
    ];
    let mut report = Vec::new();
    for (mode, rate) in picks {
        let c = p
            .candidates
            .iter()
            .filter(|c| c.cycle == mode)
            .min_by(|a, b| {
                (a.loop_rate_hz - rate)
                    .abs()
                    .total_cmp(&(b.loop_rate_hz - rate).abs())
            })
            .unwrap_or_else(|| panic!("no {mode:?} candidate"));
        assert!(c.error.is_none(), "{:?}", c.error);
        let variant = LoadedConfig {
            config: config_at(&loaded.config, c.loop_rate_hz, mode),
            ..loaded.clone()
        };
        let study = run_study(
            &variant,
            StudyOptions {
                duration_s: DURATION_S,
                seed: 3,
                cut: common::without_regeneration(&variant.config),
            },
            &mut |_, _| {},
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(
            (study.summary.actuation_delay_s - c.actuation_delay_s).abs() < 1e-12,
            "simulate runs the delay the planner planned with"
        );
        for (a, s) in c.axes.iter().zip(&study.summary.axes) {
            let predicted = a
                .predicted_reduction_percent
                .unwrap_or_else(|| panic!("no prediction"));
            report.push(format!(
                "{} {:.0} Hz {}: predicted {predicted:.1} %, simulated {:.1} %",
                mode.as_str(),
                c.loop_rate_hz,
                a.axis,
                s.reduction_percent
            ));
            assert!(
                (predicted - s.reduction_percent).abs() <= 3.0,
                "{}",
                report.join("\n")
            );
        }
    }
    println!("{}", report.join("\n"));
}

#[test]
fn the_plan_stays_on_the_bus_and_names_a_robust_best() {
    let loaded = common::shipped("lathe-can-sync.toml");
    let p = plan(&loaded.config, DEFAULT_STEP_HZ).unwrap_or_else(|e| panic!("{e}"));
    let can = loaded.config.can_config();
    let budget = lathe_hal::can::bus_load::cycle_budget(&can);
    assert_eq!(p.candidates.first().map(|c| c.cycle), Some(CycleMode::Sync));
    for c in &p.candidates {
        assert!(
            c.bus_load_fraction <= can.max_bus_load_fraction,
            "{} Hz {:?} loads {}",
            c.loop_rate_hz,
            c.cycle,
            c.bus_load_fraction
        );
        assert!(c.loop_rate_hz >= p.min_loop_rate_hz);
        assert_eq!(
            c.bus_load_fraction,
            budget.load_fraction_in(c.cycle, c.loop_rate_hz)
        );
    }
    // The configured rate in SYNC mode is the design `design` makes: same delay, same figure.
    let sync_2800 = p
        .candidates
        .iter()
        .find(|c| c.cycle == CycleMode::Sync && c.loop_rate_hz == 2800.0)
        .unwrap_or_else(|| panic!("2800 Hz is a candidate"));
    let d = lathe_avc::config_design::design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
    assert!((sync_2800.actuation_delay_s - d.delay.delay_s).abs() < 1e-15);
    let r = lathe_avc::config_design::Robustness::assess(&d, &loaded.config)
        .unwrap_or_else(|e| panic!("{e}"));
    for (a, r) in sync_2800.axes.iter().zip(&r.axes) {
        assert_eq!(
            a.predicted_reduction_percent,
            r.screen.nominal().map(|p| p.reduction_percent)
        );
        // The corners the planner reports are the design's.
        assert_eq!(a.unstable_corners, r.screen.unstable_corners().len());
        let largest = r
            .screen
            .corners
            .iter()
            .map(|c| c.spectral_radius)
            .fold(0.0, f64::max);
        assert_eq!(a.worst_corner_spectral_radius, largest);
    }
    let best = p.best().unwrap_or_else(|| panic!("no best"));
    assert!(best.robust);
    for c in p.candidates.iter().filter(|c| c.robust) {
        assert!(c.least_predicted_percent() <= best.least_predicted_percent());
    }
    // Without the SYNC frame the probe-timed cycle carries more.
    assert!(p.modes[1].max_loop_rate_hz > p.modes[0].max_loop_rate_hz);
}

#[test]
fn the_plan_command_prints_a_table_and_json() {
    let bin = env!("CARGO_BIN_EXE_lathe-avc");
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/lathe-can-sync.toml");
    let out = std::process::Command::new(bin)
        .args(["plan", "--config", config])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("<- best") && text.contains("best: can.cycle"),
        "{text}"
    );
    let out = std::process::Command::new(bin)
        .args(["plan", "--json", "--config", config])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
    assert!(v["best"].is_u64(), "{v}");
    assert!(v["candidates"][0]["bus_load_fraction"].is_f64(), "{v}");
    // The simulated backend has no bus to plan.
    let sim = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/sim.toml");
    let out = std::process::Command::new(bin)
        .args(["plan", "--config", sim])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("hal.backend"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The shipped CAN configuration runs the planner's pick for its own weights.
#[test]
fn the_shipped_can_configuration_is_the_planners_pick() {
    let loaded = common::shipped("lathe-can.toml");
    let p = plan(&loaded.config, DEFAULT_STEP_HZ).unwrap_or_else(|e| panic!("{e}"));
    let best = p.best().unwrap_or_else(|| panic!("no robust candidate"));
    let shipped = &loaded.config;
    assert_eq!(shipped.can_config().cycle, best.cycle);
    assert!(
        (shipped.controller.loop_rate_hz - best.loop_rate_hz).abs() < 1.0,
        "shipped {} Hz, the planner picks {} Hz",
        shipped.controller.loop_rate_hz,
        best.loop_rate_hz
    );
    // The target, predicted on both axes, and every screen point stable.
    for a in &best.axes {
        let predicted = a.predicted_reduction_percent.unwrap_or(f64::NAN);
        assert!(predicted >= 75.0, "{}: {predicted:.1} %", a.axis);
    }
    assert!(best.robust);
}
