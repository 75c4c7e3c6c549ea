//! `commission --closed-loop` on the simulated lathe of configs/sim.toml as shipped: the
//! truth differs from the design model by the 3 kHz tool mode and the actuator's hysteresis
//! (the model has neither). The controlled compliance measured with the law running must be
//! the truth's prediction (the compliance `lobes --truth` computes, taken at the probe) where
//! the coherence is high, and unlike the design model's; the run keeps the open-loop run's
//! safety rules. The lobes from its report (`lobes --frf`) must be the truth's lobes at the
//! probe.

use crate::common;

use lathe_avc::chatter::{AxisLobes, LobeOptions, LobeSource, compliances, cut_dynamics};
use lathe_avc::commission::closed_loop::{COHERENT, ClosedLoopAxis};
use lathe_avc::commission::lobes::{self, FrfCompliances};
use lathe_avc::commission::{CommissionError, CommissionOptions, Commissioning, commission};
use lathe_avc::config::LoadedConfig;
use lathe_design::chatter::{CompliancePoint, LobeCurve};
use lathe_hal::Axis;
use nalgebra::Complex;
use std::sync::OnceLock;

/// The median of the coherent lines' relative error may be at most this...
const MEDIAN_TOLERANCE: f64 = 0.03;
/// ... and 95 % of them within this.
const P95_TOLERANCE: f64 = 0.10;

struct ClosedLoop {
    config: LoadedConfig,
    result: Commissioning,
}

fn closed_loop() -> &'static ClosedLoop {
    static RUN: OnceLock<ClosedLoop> = OnceLock::new();
    RUN.get_or_init(|| {
        let config = common::default_config();
        let options = CommissionOptions {
            closed_loop: true,
            ..CommissionOptions::default()
        };
        let result = commission(&config, &options, &mut |_, _| {})
            .unwrap_or_else(|e| panic!("commission --closed-loop: {e}"));
        ClosedLoop { config, result }
    })
}

/// The truth's controlled compliance at the probe at `cl`'s lines, per commanded N: the
/// compliance per N of force times the actuator's small-signal gain 1 - h (the hysteresis;
/// commissioning's forces are commanded ones).
fn truth_prediction(c: &ClosedLoop, axis: Axis, cl: &ClosedLoopAxis) -> Vec<Complex<f64>> {
    let config = &c.config.config;
    let design = lathe_avc::config_design::design(config).unwrap_or_else(|e| panic!("design: {e}"));
    let [(_, r), (_, t)] = config.axes.iter();
    let cfg = [r, t][axis.index()];
    let (_, controlled) = compliances(
        config,
        &design,
        cfg,
        &design.axes[axis.index()],
        LobeSource::Truth,
        CompliancePoint::Probe,
    )
    .unwrap_or_else(|e| panic!("the truth's compliance: {e}"));
    let gain = 1.0 - cfg.actuator.hysteresis_fraction;
    cl.frf
        .frequency_hz
        .iter()
        .map(|&f| controlled.at(f) * gain)
        .collect()
}

/// The relative errors of `measured` against `predicted` on the lines of coherence at least
/// [`COHERENT`], sorted.
fn errors(cl: &ClosedLoopAxis, predicted: &[Complex<f64>]) -> Vec<f64> {
    let mut e: Vec<f64> = (0..predicted.len())
        .filter(|&j| cl.frf.coherence[j] >= COHERENT)
        .map(|j| (cl.compliance[j] / predicted[j] - 1.0).norm())
        .collect();
    e.sort_by(f64::total_cmp);
    e
}

#[test]
fn the_controlled_compliance_measured_is_the_truths_prediction() {
    let c = closed_loop();
    for a in &c.result.axes {
        let name = a.axis.name();
        let cl = a
            .closed_loop
            .as_ref()
            .unwrap_or_else(|| panic!("{name}: no closed-loop result"));
        let e = errors(cl, &truth_prediction(c, a.axis, cl));
        assert!(
            e.len() > cl.frf.frequency_hz.len() * 9 / 10,
            "{name}: only {} of {} lines coherent",
            e.len(),
            cl.frf.frequency_hz.len()
        );
        let (median, p95) = (e[e.len() / 2], e[e.len() * 95 / 100]);
        eprintln!(
            "{name}: measured against the truth on {} lines: median {:.2} %, 95 % within {:.2} %, largest {:.1} %",
            e.len(),
            100.0 * median,
            100.0 * p95,
            100.0 * e[e.len() - 1]
        );
        assert!(
            median < MEDIAN_TOLERANCE && p95 < P95_TOLERANCE,
            "{name}: median {median}, 95th percentile {p95}"
        );
    }
}

#[test]
fn the_design_models_prediction_is_not_what_the_loop_does_on_this_machine() {
    // The model has no tool mode and no hysteresis: what the measurement adds.
    let c = closed_loop();
    for a in &c.result.axes {
        let cl = a
            .closed_loop
            .as_ref()
            .unwrap_or_else(|| panic!("no result"));
        let e = errors(cl, &cl.predicted);
        let median = e[e.len() / 2];
        eprintln!(
            "{}: the model's prediction off by {:.1} % (median)",
            a.axis.name(),
            100.0 * median
        );
        assert!(
            median > 3.0 * MEDIAN_TOLERANCE,
            "{}: {median}",
            a.axis.name()
        );
    }
}

#[test]
fn the_closed_loop_run_stays_within_its_bounds_and_counts_its_machine_time() {
    let c = closed_loop();
    let (excitation, limited) = c
        .result
        .closed_loop
        .as_ref()
        .unwrap_or_else(|| panic!("no closed-loop excitation"));
    let limit = c.config.config.supervisor.vibration_limit_m;
    for i in 0..2 {
        let rms_bound = excitation.worst_displacement_m[i]
            / lathe_avc::commission::excitation::DISPLACEMENT_CREST;
        assert!(
            rms_bound <= 0.5 * limit * (1.0 + 1e-9),
            "axis {i}: {rms_bound} m RMS planned"
        );
    }
    assert_eq!(*limited, 0, "the force limit or stroke guard cut the sum");
    let rate = c.config.config.controller.loop_rate_hz;
    let cycles = c.result.excitation.cycles() + excitation.cycles();
    assert!((c.result.machine_time_s - cycles as f64 / rate).abs() < 1e-9);
}

#[test]
fn on_socketcan_the_closed_loop_run_needs_the_spindle_stopped() {
    let cfg = common::shipped("lathe-can-sync.toml");
    let options = CommissionOptions {
        closed_loop: true,
        ..CommissionOptions::default()
    };
    let err = commission(&cfg, &options, &mut |_, _| {})
        .err()
        .unwrap_or_else(|| panic!("socketcan commissioning ran without --spindle-stopped"));
    assert!(matches!(err, CommissionError::SpindleRunning), "{err}");
}

#[test]
fn a_fault_in_the_closed_loop_run_aborts_it_with_zero_force() {
    // The open-loop run takes 200224 cycles; the tangential probe goes stale 30000 cycles
    // into the closed-loop run, where the law drives.
    let options = CommissionOptions {
        closed_loop: true,
        ..CommissionOptions::default()
    };
    crate::commission::assert_a_dropout_aborts_with_zero_force(
        options,
        (Axis::Tangential, 200_224 + 30_000, 30_000),
        "closed-loop",
        0.1,
    );
}

/// `c`'s report.json (as `commission` writes it, without the closed-loop run when
/// `open_loop_only`) in a scratch directory named `name`; its path.
fn report_file(c: &ClosedLoop, name: &str, open_loop_only: bool) -> std::path::PathBuf {
    let mut result = c.result.clone();
    if open_loop_only {
        result.closed_loop = None;
        for a in &mut result.axes {
            a.closed_loop = None;
        }
    }
    let dir = std::env::temp_dir().join(format!(
        "lathe-avc-commission-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    lathe_avc::commission::output::write_all(&dir, &c.config, &result, "2026-12-16")
        .unwrap_or_else(|e| panic!("writing the output: {e}"));
    dir.join("report.json")
}

/// The lobes of `config` from the report at `path`.
fn frf_lobes(config: &LoadedConfig, path: &std::path::Path) -> Vec<(AxisLobes, FrfCompliances)> {
    let design = lathe_avc::config_design::design(&config.config).unwrap_or_else(|e| panic!("{e}"));
    let report = lobes::read(path).unwrap_or_else(|e| panic!("{e}"));
    lobes::frf_lobes(
        &config.config,
        &design,
        &report,
        path,
        &LobeOptions::DEFAULT,
    )
    .unwrap_or_else(|e| panic!("lobes --frf: {e}"))
}

/// The floors (mm) of the truth's compliances at the probe per commanded N (as `truth_prediction`)
/// over `band_hz`, passive and controlled.
fn truth_floors_at_the_probe(c: &ClosedLoop, axis: Axis, band_hz: (f64, f64)) -> [f64; 2] {
    let config = &c.config.config;
    let design = lathe_avc::config_design::design(config).unwrap_or_else(|e| panic!("design: {e}"));
    let [(_, r), (_, t)] = config.axes.iter();
    let (cfg, d) = ([r, t][axis.index()], &design.axes[axis.index()]);
    let gain = 1.0 - cfg.actuator.hysteresis_fraction;
    let (passive, controlled) = compliances(
        config,
        &design,
        cfg,
        d,
        LobeSource::Truth,
        CompliancePoint::Probe,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let cut = cut_dynamics(config, cfg, d, None);
    [passive, controlled].map(|g| LobeCurve::of(|f| g.at(f) * gain, &cut, band_hz).floor().0)
}

#[test]
fn the_lobes_of_the_measured_compliances_are_the_truths_at_the_probe() {
    let c = closed_loop();
    let path = report_file(c, "lobes-frf", false);
    let truth = lathe_avc::chatter::lobes(
        &c.config.config,
        &lathe_avc::config_design::design(&c.config.config).unwrap_or_else(|e| panic!("{e}")),
        &LobeOptions {
            source: LobeSource::Truth,
            ..LobeOptions::DEFAULT
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    for ((lobes, g), edge) in frf_lobes(&c.config, &path).iter().zip(&truth) {
        let axis = Axis::ALL[usize::from(lobes.name == "tangential")];
        assert_eq!(g.controlled_from, lobes::MEASURED, "{}", lobes.name);
        let [passive, controlled] = truth_floors_at_the_probe(c, axis, g.passive.band_hz());
        let measured = [
            lobes.passive.floor_depth_mm,
            lobes.controlled.floor_depth_mm,
        ];
        eprintln!(
            "{}: floors from the FRF {:.4} / {:.4} mm, the truth's at the probe {passive:.4} / {controlled:.4} mm, at the edge (lobes --truth) {:.4} / {:.4} mm",
            lobes.name,
            measured[0],
            measured[1],
            edge.passive.floor_depth_mm,
            edge.controlled.floor_depth_mm
        );
        for (m, t) in measured.iter().zip([passive, controlled]) {
            assert!(
                (m / t - 1.0).abs() < 0.03,
                "{}: {m} mm against {t}",
                lobes.name
            );
        }
    }
}

#[test]
fn without_a_closed_loop_record_the_controlled_lobes_are_the_laws_on_the_commissioned_plant() {
    let c = closed_loop();
    let with = frf_lobes(&c.config, &report_file(c, "lobes-frf-both", false));
    let without = frf_lobes(&c.config, &report_file(c, "lobes-frf-open", true));
    for ((a, _), (b, g)) in with.iter().zip(&without) {
        assert_eq!(g.controlled_from, lobes::PREDICTED, "{}", b.name);
        let (m, p) = (a.controlled.floor_depth_mm, b.controlled.floor_depth_mm);
        eprintln!(
            "{}: controlled floor measured {m:.4} mm, predicted on the commissioned plant {p:.4} mm",
            a.name
        );
        assert!((p / m - 1.0).abs() < 0.05, "{}: {p} against {m}", a.name);
        assert_eq!(a.passive.floor_depth_mm, b.passive.floor_depth_mm);
    }
}

#[test]
fn a_closed_loop_record_of_another_law_is_not_taken_for_the_configurations() {
    let c = closed_loop();
    let path = report_file(c, "lobes-frf-other-law", false);
    // The same machine with another weight on the displacement: another law.
    let other = common::load_text(&include_str!("../../configs/sim.toml").replace(
        "displacement_weight_per_m2 = 2.5e14",
        "displacement_weight_per_m2 = 1.0e14",
    ));
    for (a, g) in frf_lobes(&other, &path) {
        assert_eq!(g.controlled_from, lobes::PREDICTED, "{}", a.name);
    }
}

#[test]
fn the_command_draws_lobes_from_a_report_and_refuses_one_of_another_rate() {
    let c = closed_loop();
    let path = report_file(c, "lobes-frf-cli", false);
    let run = |config: Option<&str>| {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"));
        cmd.args(["lobes", "--json", "--points", "50", "--frf"])
            .arg(&path);
        if let Some(c) = config {
            cmd.args(["--config", c]);
        }
        cmd.output().unwrap_or_else(|e| panic!("spawn: {e}"))
    };
    let out = run(None);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(json["source"], "frf");
    assert!(
        json["assumption"]
            .as_str()
            .is_some_and(|s| s.contains("probe"))
    );
    for axis in json["axes"].as_array().into_iter().flatten() {
        for state in ["passive", "controlled"] {
            assert!(
                axis[state]["min_depth_limit_mm"].as_f64().is_some(),
                "{axis}"
            );
        }
        assert_eq!(axis["controlled_from"], lobes::MEASURED);
        assert!(axis["operating_point"]["depth_limit_controlled_mm"].is_number());
    }
    let can = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/lathe-can.toml");
    let out = run(Some(can));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("Hz"), "{stderr}");
}

#[test]
fn the_command_runs_the_closed_loop_and_writes_its_figures_and_report() {
    let dir = std::env::temp_dir().join(format!(
        "lathe-avc-commission-cli-closed-loop-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["commission", "--closed-loop", "--duration-s", "2", "--out"])
        .arg(&dir)
        .env("NO_COLOR", "1")
        .output()
        .unwrap_or_else(|e| panic!("spawn: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("closed loop"), "{stdout}");
    for axis in ["radial", "tangential"] {
        let png = dir.join(format!("closed-loop-{axis}.png"));
        let len = std::fs::metadata(&png).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "{} is missing or empty", png.display());
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("report.json: {e}"));
    for axis in report["axes"].as_array().into_iter().flatten() {
        let cl = &axis["closed_loop"]["compliance"]["real_m_per_N"];
        assert!(cl.as_array().is_some_and(|v| !v.is_empty()), "{axis}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_gateway_recommends_speeds_from_the_lobes_of_the_commissioned_machine() {
    use lathe_avc::commands::gateway::{identity_and_speeds, speed_table};
    let c = closed_loop();
    let path = report_file(c, "gateway-lobes", false);
    // `gateway.lobes_report` names it, resolved as the configuration's other paths.
    let text = format!(
        "{}\n[gateway]\nlobes_report = {:?}\n",
        include_str!("../../configs/sim.toml"),
        path.display().to_string()
    );
    let keyed = common::load_text(&text);
    assert_eq!(keyed.config.gateway.lobes_report.as_deref(), Some(&*path));
    let (_, measured) = identity_and_speeds(&keyed, Some(&path)).unwrap_or_else(|e| panic!("{e}"));
    let (_, model) = identity_and_speeds(&c.config, None).unwrap_or_else(|e| panic!("{e}"));
    let frf: Vec<AxisLobes> = frf_lobes(&c.config, &path)
        .into_iter()
        .map(|(a, _)| a)
        .collect();
    let depth_mm = c.config.config.cutting.depth_of_cut_mm;
    assert_eq!(
        measured,
        speed_table(&frf, depth_mm),
        "the lobes --frf table"
    );
    assert_ne!(
        measured, model,
        "the measured machine is not the design model"
    );
    let speed = c.config.config.cutting.spindle_speed_rpm;
    eprintln!(
        "at {speed} rev/min: recommended from the report {:?}, from the design model {:?}",
        measured.recommend(speed),
        model.recommend(speed)
    );
    let missing = std::env::temp_dir().join("lathe-avc-no-such-report.json");
    let err = identity_and_speeds(&c.config, Some(&missing))
        .err()
        .unwrap_or_else(|| panic!("a missing report was taken"));
    assert!(
        err.to_string().contains("lathe-avc-no-such-report.json"),
        "{err}"
    );
}
