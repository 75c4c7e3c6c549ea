//! The round trip of issue 7, through the built binary where a user would type a command:
//! `experiment` -> `identify` (ARX and NARX at the paper's orders, `--out`) -> a configuration
//! whose radial axis reads the model with `force_model_file` -> `check` and `design` accept it
//! -> the design is stable -> the study (the library's `run_study`) shows the controlled tool
//! moving less than the passive one.
//!
//! The record is the default virtual experiment (the paper's cut: Al 6061, 0.4 mm, 0.05
//! mm/rev, 2200 rev/min, no regeneration) with one change: the Kienzle constant is the RADIAL
//! (thrust) force's, 0.35 x the main cutting force's 700 N/mm^2 (thrust/cutting ratio 0.3-0.5
//! for aluminium at 0 deg rake), because the model goes into `[axes.radial]`. Its static
//! stiffness, 1.50e5 N/m, is next to the configured (paper) radial model's 1.35e5 N/m. With
//! the main-force constant (4.29e5 N/m) the simulated PASSIVE tool is unstable (the truth
//! plant holds the cutting force over a tick: negative damping ~ k_c Ts / 2 = 21 kg/s against
//! the actuator's 10 kg/s) and any reduction figure would only say that the controller
//! stabilizes it; the test checks that the passive tool is stable, so that the reduction it
//! asserts is disturbance rejection.

use std::path::{Path, PathBuf};
use std::process::Command;

use lathe_avc::config::{self, MAX_FORCE_MODEL_STATES};
use lathe_avc::identify::experiment::ExperimentConfig;
use lathe_avc::study::{StudyOptions, run_study};

/// Radial (thrust) Kienzle constant of the record, N/mm^2 (see the module doc).
const RADIAL_KC11_N_PER_MM2: f64 = 245.0;

/// Simulated time of each study run, s: 5000 ticks at 10 kHz, 13 spindle revolutions, far
/// longer than the closed loop's slowest pole (|z| 0.95 at 10 kHz: ~2 ms) and than the
/// lowest machine mode's period (48 Hz: 21 ms).
const STUDY_DURATION_S: f64 = 0.5;

/// The least reduction of the radial dynamic displacement RMS the controlled run must show,
/// %: the paper's own figure is "approximately 40%-50%" (section 6, figure 10). The simulated
/// lathe with the shipped configuration gives ~81 %; a controller that did nothing would give
/// ~0 %, and one designed on a model of the wrong sign or size would not stay near either.
const MIN_REDUCTION_PERCENT: f64 = 40.0;

fn lathe_avc(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(args)
        .output()
        .expect("run lathe-avc");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "lathe-avc {args:?} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn path_arg(p: &Path) -> &str {
    p.to_str().expect("temporary paths are UTF-8")
}

/// The shipped simulated-lathe configuration with the radial force model replaced by
/// `force_model_file = "<model_file>"` (relative to the configuration file).
fn config_with_radial_model(dir: &Path, model_file: &str) -> PathBuf {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sim.toml");
    let text = std::fs::read_to_string(&shipped).expect("configs/sim.toml");
    let mut doc: toml::Table = toml::from_str(&text).expect("sim.toml parses");
    let radial = doc
        .get_mut("axes")
        .and_then(|a| a.get_mut("radial"))
        .and_then(|r| r.as_table_mut())
        .expect("[axes.radial]");
    assert!(
        radial.remove("force_model").is_some(),
        "sim.toml has an inline radial force model"
    );
    radial.insert("force_model_file".into(), model_file.into());
    let path = dir.join(format!("config-{model_file}"));
    std::fs::write(&path, toml::to_string(&doc).expect("serialize")).expect("write config");
    path
}

/// Largest eigenvalue modulus.
fn spectral_radius(a: &nalgebra::DMatrix<f64>) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

/// What the round trip measured for one model kind.
struct Leg {
    fit_percent: f64,
    dc_gain_n_per_m: f64,
    reduction_percent: f64,
}

/// What one model kind must reach.
struct Bounds {
    /// Least fit, %.
    min_fit_percent: f64,
    /// Largest relative error of the static stiffness against the Kienzle value.
    stiffness_tolerance: f64,
}

fn round_trip(dir: &Path, csv: &Path, kind: &str, bounds: &Bounds, kienzle_n_per_m: f64) -> Leg {
    let model_file = format!("{kind}.toml");
    let model_path = dir.join(&model_file);
    let report = lathe_avc(&[
        "identify",
        "--data",
        path_arg(csv),
        "--model",
        kind,
        "--na",
        "4",
        "--nb",
        "4",
        "--nk",
        "0",
        "--no-compare",
        "--quiet",
        "--json",
        "--out",
        path_arg(&model_path),
    ]);
    let json: serde_json::Value = serde_json::from_str(&report).expect("identify --json");
    let fit_percent = json["fit_percent"].as_f64().expect("fit_percent");
    let dc_gain_n_per_m = json["linearized_dc_gain_N_per_m"]
        .as_f64()
        .expect("linearized_dc_gain_N_per_m");
    let states = json["linearized_states"].as_u64().expect("states");
    assert_eq!(states, 4, "the paper's orders give eq. 28's 4 states");
    assert!(states as usize <= MAX_FORCE_MODEL_STATES);
    assert!(dir.join(format!("{kind}-compare.png")).exists());
    eprintln!(
        "{kind}: fit {fit_percent:.2} %, static stiffness {dc_gain_n_per_m:.4e} N/m vs Kienzle {kienzle_n_per_m:.4e} N/m"
    );
    assert!(
        fit_percent >= bounds.min_fit_percent,
        "{kind} fit {fit_percent} % < {} %",
        bounds.min_fit_percent
    );
    assert!(
        (dc_gain_n_per_m - kienzle_n_per_m).abs() < bounds.stiffness_tolerance * kienzle_n_per_m,
        "{kind} static stiffness {dc_gain_n_per_m} N/m vs Kienzle {kienzle_n_per_m} N/m"
    );

    // The written file is what `check` and `design` read.
    let config_path = config_with_radial_model(dir, &model_file);
    let check = lathe_avc(&["check", "--config", path_arg(&config_path)]);
    assert!(
        check.contains("radial: ") && check.contains("force model 4 states"),
        "{check}"
    );
    let design_json: serde_json::Value = serde_json::from_str(&lathe_avc(&[
        "design",
        "--config",
        path_arg(&config_path),
        "--json",
    ]))
    .expect("design --json");
    let radial = &design_json["axes"][0];
    assert_eq!(radial["name"], "radial");
    let cli_stiffness = radial["force_model_static_stiffness_N_per_m"]
        .as_f64()
        .expect("stiffness");
    assert!(
        (cli_stiffness - dc_gain_n_per_m).abs() < 1e-6 * dc_gain_n_per_m.abs(),
        "the file changed the model: {cli_stiffness} vs {dc_gain_n_per_m}"
    );

    // Design and study through the library, on the same file.
    let loaded = config::load_file(&config_path).expect("config loads");
    let design = lathe_avc::config_design::design(&loaded.config).expect("design");
    let axis = &design.axes[0];
    let radius =
        |poles: &[nalgebra::Complex<f64>]| poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let closed = radius(&axis.closed_loop_poles);
    // The physical plant without control (the disturbance model's states are not part of it).
    let passive = spectral_radius(&axis.model.physical().0);
    eprintln!(
        "{kind}: design radial: closed loop |z| max {closed:.6}, regulator {:.6}, estimator {:.6}, passive (coupled, no control) {passive:.6}",
        radius(&axis.regulator_poles),
        radius(&axis.estimator_poles)
    );
    assert!(closed < 1.0, "closed loop unstable: {closed}");
    assert!(radius(&axis.regulator_poles) < 1.0);
    assert!(radius(&axis.estimator_poles) < 1.0);
    assert!(
        passive < 1.0,
        "the passive tool with this force model is unstable ({passive}): the reduction would not mean disturbance rejection"
    );

    let study = run_study(
        &loaded,
        StudyOptions {
            duration_s: STUDY_DURATION_S,
            seed: loaded.config.sim.seed,
            cut: None,
        },
        &mut |_, _| {},
    )
    .expect("study");
    let r = &study.summary.axes[0];
    eprintln!(
        "{kind}: radial dynamic displacement RMS {:.2} nm passive, {:.2} nm controlled: reduction {:.1} %",
        r.dynamic_displacement_rms_open_m * 1e9,
        r.dynamic_displacement_rms_closed_m * 1e9,
        r.reduction_percent
    );
    assert!(r.dynamic_displacement_rms_closed_m.is_finite());
    Leg {
        fit_percent,
        dc_gain_n_per_m,
        reduction_percent: r.reduction_percent,
    }
}

#[test]
fn experiment_identify_design_simulate() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let csv = dir.path().join("cut.csv");
    let kc11 = RADIAL_KC11_N_PER_MM2.to_string();
    let summary = lathe_avc(&[
        "experiment",
        "--out",
        path_arg(&csv),
        "--kc11-n-per-mm2",
        &kc11,
    ]);
    eprintln!("{summary}");
    let truth = ExperimentConfig {
        kc11_n_per_mm2: RADIAL_KC11_N_PER_MM2,
        ..ExperimentConfig::default()
    }
    .truth();
    assert_eq!(truth.overlap, 0.0, "the default record has no regeneration");
    let k = truth.static_stiffness_n_per_m;

    // Fits (simulated output on the held-out 30 %): 1 % measurement noise on both signals
    // caps them near 99 %; the Kienzle power law is mildly concave over the +/-10 % chip
    // thickness swing, which a linear ARX cannot follow and the sigmoid network can
    // (measured: ARX 97.8 %, NARX 98.7 %).
    // Static stiffness of the linearized models against (1 - m_c) F0 / h0: ARX is the
    // least-squares secant of the concave law (measured -0.8 %), NARX its tangent at the
    // operating point (measured -0.1 %). A sign slip, a unit slip or a missing (1 - m_c)
    // (23 %) is far outside either bound.
    let arx_bounds = Bounds {
        min_fit_percent: 96.0,
        stiffness_tolerance: 0.02,
    };
    let narx_bounds = Bounds {
        min_fit_percent: 98.0,
        stiffness_tolerance: 0.01,
    };
    let arx = round_trip(dir.path(), &csv, "arx", &arx_bounds, k);
    let narx = round_trip(dir.path(), &csv, "narx", &narx_bounds, k);
    assert!(
        narx.fit_percent > arx.fit_percent,
        "NARX {} does not beat ARX {} on a nonlinear force law",
        narx.fit_percent,
        arx.fit_percent
    );

    // The operating point written with the model: the mean force, the Kienzle force at h0
    // less the small curvature (Jensen) term.
    let file: config::ForceModelConfig =
        toml::from_str(&std::fs::read_to_string(dir.path().join("narx.toml")).expect("narx.toml"))
            .expect("force model file");
    assert!(
        (file.static_force_n - truth.static_force_n).abs() < 0.01 * truth.static_force_n,
        "static force {} vs Kienzle {}",
        file.static_force_n,
        truth.static_force_n
    );

    for (kind, leg) in [("ARX", &arx), ("NARX", &narx)] {
        eprintln!(
            "{kind}: fit {:.2} %, static stiffness {:+.2} % off Kienzle, radial reduction {:.1} %",
            leg.fit_percent,
            100.0 * (leg.dc_gain_n_per_m / k - 1.0),
            leg.reduction_percent
        );
        assert!(
            leg.reduction_percent >= MIN_REDUCTION_PERCENT,
            "{kind}: controlled run reduces the radial dynamic displacement by only {:.1} %",
            leg.reduction_percent
        );
    }
}
