//! The disturbance model: `disturbance-fit` finds the truth's machine modes in a passive
//! record; the controller never reads the truth's tables; the design holds with the truth's
//! modes 5 % away from its model; and `design --json` is the law the daemon runs.

use crate::common;

use lathe_avc::study::{StudyOptions, run_study};
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_lathe-avc")
}

/// The truth's machine modes of configs/sim.toml (frequency Hz, damping, force N RMS).
const RADIAL_MODES: [(f64, f64, f64); 3] =
    [(48.0, 0.03, 1.5), (160.0, 0.02, 0.8), (420.0, 0.02, 0.3)];
const TANGENTIAL_MODES: [(f64, f64, f64); 3] =
    [(36.7, 0.01, 1.0), (95.0, 0.03, 1.2), (260.0, 0.02, 0.5)];

#[test]
fn disturbance_fit_finds_the_machine_modes_of_a_passive_record() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = Command::new(bin())
        .args([
            "simulate",
            "--duration-s",
            "20",
            "--seed",
            "3",
            "--overlap",
            "0",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (axis, truth) in [("radial", RADIAL_MODES), ("tangential", TANGENTIAL_MODES)] {
        let record = dir.path().join(format!("traces-{axis}.csv"));
        let fragment_path = dir.path().join(format!("{axis}.toml"));
        let out = Command::new(bin())
            .args(["disturbance-fit", "--json", "--axis", axis, "--record"])
            .arg(&record)
            .arg("--out")
            .arg(&fragment_path)
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let fit: serde_json::Value =
            serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
        let modes = fit["modes"]
            .as_array()
            .unwrap_or_else(|| panic!("no modes"));
        assert_eq!(modes.len(), 3, "{axis}: {modes:?}");
        for (f, zeta, rms) in truth {
            let found = modes
                .iter()
                .find(|m| (m["frequency_hz"].as_f64().unwrap_or(0.0) / f - 1.0).abs() < 0.015)
                .unwrap_or_else(|| panic!("{axis}: no mode within 1.5 % of {f} Hz in {modes:?}"));
            let got_rms = found["force_rms_N"].as_f64().unwrap_or(0.0);
            let got_zeta = found["damping_ratio"].as_f64().unwrap_or(0.0);
            assert!(
                (got_rms / rms - 1.0).abs() < 0.25,
                "{axis} {f} Hz: {got_rms} N vs {rms} N"
            );
            assert!(
                got_zeta > 0.4 * zeta && got_zeta < 2.0 * zeta,
                "{axis} {f} Hz: zeta {got_zeta} vs {zeta}"
            );
        }
        // The fragment is a disturbance-model table the loader takes in place of the shipped one.
        let fragment = std::fs::read_to_string(&fragment_path).unwrap_or_else(|e| panic!("{e}"));
        let text = common::without_disturbance_model(include_str!("../../configs/sim.toml"));
        let other = common::default_config().config;
        let other_axis = if axis == "radial" {
            &other.axes.tangential
        } else {
            &other.axes.radial
        };
        assert!(other_axis.disturbance_model.is_some());
        let loaded = common::load_text(&format!("{text}\n{fragment}"));
        let a = if axis == "radial" {
            &loaded.config.axes.radial
        } else {
            &loaded.config.axes.tangential
        };
        let dm = a
            .disturbance_model
            .as_ref()
            .unwrap_or_else(|| panic!("{axis}: fragment not taken"));
        assert_eq!(dm.resonators.len(), 3);
        assert!(dm.bias_drift_n_per_sqrt_s.is_some() && dm.hardness_force_rms_n.is_some());
    }
}

/// configs/sim.toml with the truth's machine-mode frequencies times `factor`.
fn truth_modes_scaled(factor: f64) -> String {
    let mut out = Vec::new();
    let mut in_mode = false;
    for line in include_str!("../../configs/sim.toml").lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            in_mode = t.contains("machine_mode");
        }
        if in_mode && t.starts_with("frequency_hz") {
            let value: f64 = t
                .split('=')
                .nth(1)
                .and_then(|v| v.split('#').next())
                .and_then(|v| v.trim().parse().ok())
                .unwrap_or_else(|| panic!("{line}"));
            out.push(format!("frequency_hz = {:?}", value * factor));
        } else {
            out.push(line.to_string());
        }
    }
    out.join("\n")
}

#[test]
fn the_design_never_reads_the_truths_machine_modes() {
    let a = lathe_avc::config_design::design(&common::default_config().config)
        .unwrap_or_else(|e| panic!("{e}"));
    let shifted = common::load_text(&truth_modes_scaled(1.05));
    assert_ne!(
        shifted.config.axes.radial.machine_modes[0].frequency_hz,
        common::default_config().config.axes.radial.machine_modes[0].frequency_hz
    );
    let b = lathe_avc::config_design::design(&shifted.config).unwrap_or_else(|e| panic!("{e}"));
    for (x, y) in a.axes.iter().zip(&b.axes) {
        assert_eq!(x.regulator_gain, y.regulator_gain);
        assert_eq!(x.filter_gain, y.filter_gain);
        assert_eq!(x.model.ss.a, y.model.ss.a);
    }
}

#[test]
fn the_design_holds_with_the_truths_modes_five_percent_off() {
    // The truth's modes shifted while the controller keeps its fitted model: stable, and most
    // of the nominal 93 % kept.
    for factor in [0.95, 1.05] {
        let loaded = common::load_text(&truth_modes_scaled(factor));
        let s = run_study(
            &loaded,
            StudyOptions {
                duration_s: 10.0,
                seed: 1,
                cut: common::without_regeneration(&loaded.config),
            },
            &mut |_, _| {},
        )
        .unwrap_or_else(|e| panic!("{e}"));
        for a in &s.summary.axes {
            eprintln!("modes x{factor}: {} {:.1} %", a.name, a.reduction_percent);
            assert!(a.faults.is_empty());
            assert!(
                a.reduction_percent >= 85.0,
                "modes x{factor}: {} {:.1} %",
                a.name,
                a.reduction_percent
            );
        }
    }
}

#[test]
fn design_json_is_the_law_the_daemon_runs() {
    // Rebuild the law from `design --json` alone (A, B, C, regulator_gain, filter_gain,
    // proportional_gain_N_per_m, force_limit_N) and run it on the readings the daemon's loop
    // read: every command must be the daemon's.
    for name in ["sim.toml", "lathe-can-sync.toml"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name);
        let out = Command::new(bin())
            .args(["design", "--json", "--config"])
            .arg(&path)
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value =
            serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
        assert!(json["actuation_delay_s"].as_f64().is_some_and(|d| d > 0.0));
        let mat = |v: &serde_json::Value| -> nalgebra::DMatrix<f64> {
            let rows: Vec<Vec<f64>> = v
                .as_array()
                .unwrap_or_else(|| panic!("rows"))
                .iter()
                .map(|r| {
                    r.as_array()
                        .unwrap_or_else(|| panic!("row"))
                        .iter()
                        .map(|x| x.as_f64().unwrap_or(f64::NAN))
                        .collect()
                })
                .collect();
            nalgebra::DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
        };
        let loaded = common::shipped(name);
        let spec =
            lathe_avc::plant::sim_plant_spec(&loaded.config, 1).unwrap_or_else(|e| panic!("{e}"));
        let hal: Box<dyn lathe_hal::Hal + Send> =
            Box::new(lathe_hal::sim::SimHal::new(spec, Vec::new()));
        let mut control = common::loop_of(
            lathe_avc::realtime::daemon::prepare_with(&loaded, hal)
                .unwrap_or_else(|e| panic!("{e}")),
        );
        struct Law {
            a: nalgebra::DMatrix<f64>,
            b: nalgebra::DMatrix<f64>,
            c: nalgebra::DMatrix<f64>,
            k: nalgebra::DMatrix<f64>,
            m: nalgebra::DMatrix<f64>,
            p: f64,
            limit: f64,
            x_pred: nalgebra::DMatrix<f64>,
        }
        let mut laws: Vec<Law> = (0..2)
            .map(|i| {
                let a = &json["axes"][i];
                let am = mat(&a["A"]);
                let n = am.nrows();
                Law {
                    a: am,
                    b: mat(&a["B"]),
                    c: mat(&a["C"]),
                    k: mat(&a["regulator_gain"]),
                    m: mat(&a["filter_gain"]),
                    p: a["proportional_gain_N_per_m"].as_f64().unwrap_or(f64::NAN),
                    limit: a["force_limit_N"].as_f64().unwrap_or(f64::NAN),
                    x_pred: nalgebra::DMatrix::zeros(n, 1),
                }
            })
            .collect();
        let mut worst: f64 = 0.0;
        for k in 0..20_000_u64 {
            control.cycle(k, 0);
            for (i, law) in laws.iter_mut().enumerate() {
                let y = control.reading().axes[i].displacement_m;
                let innovation = y - (&law.c * &law.x_pred)[(0, 0)];
                let x_f = &law.x_pred + &law.m * innovation;
                let u = (-(&law.k * &x_f)[(0, 0)] - law.p * y).clamp(-law.limit, law.limit);
                law.x_pred = &law.a * &x_f + &law.b * u;
                let daemon = control.outputs()[i].force_applied_n;
                worst = worst.max((u - daemon).abs() / daemon.abs().max(1e-3));
            }
        }
        assert!(
            worst < 1e-9,
            "{name}: the JSON law's command differs from the daemon's by {worst:e} (relative)"
        );
    }
}

/// `disturbance-fit` reads a record through the shared DAQ reader: a monitor-style export with
/// comments, semicolons and units in the names reads in SI; a gap and a missing column are
/// named with the file's line and the way out.
#[test]
fn the_passive_record_reader_takes_daq_exports_and_names_what_it_cannot_use() {
    use lathe_avc::pipelines::disturbance_fit::read_record;
    let dir = std::env::temp_dir().join(format!("lathe-avc-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
        p
    };
    let rows: String = (0..100)
        .map(|k| format!("{};{}\n", k as f64 * 0.1, (k % 7) as f64))
        .collect();
    let good = write(
        "export.csv",
        &format!("# DAQ export\nTime [ms];radial_measured_um\n{rows}"),
    );
    let r = read_record(&good, None, "radial").unwrap_or_else(|e| panic!("{e}"));
    assert!((r.rate_hz - 10_000.0).abs() < 1e-6, "{} Hz", r.rate_hz);
    assert_eq!(r.values.len(), 100);
    assert!((r.values[3] - 3e-6).abs() < 1e-18, "{}", r.values[3]);
    assert_eq!(r.column, "radial_measured_um");
    let gap = write(
        "gap.csv",
        &format!(
            "# DAQ export\nTime [ms];radial_measured_um\n{}",
            rows.replacen(";5\n", ";NaN\n", 1)
        ),
    );
    let e = read_record(&gap, None, "radial")
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("line 8") && e.contains("gap"), "{e}");
    let e = read_record(&good, None, "tangential")
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        e.contains("tangential_measured_m") && e.contains("--column"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
