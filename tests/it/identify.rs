//! Tests of the identification pipeline (issue 7). Each one compares against a known
//! truth, so each can fail.

use std::path::Path;

use lathe_avc::identify::arx::ArxModel;
use lathe_avc::identify::data::{IoData, parse_csv};
use lathe_avc::identify::experiment::{ExperimentConfig, run_experiment};
use lathe_avc::identify::hw::{HwModel, HwOptions};
use lathe_avc::identify::narx::{NarxModel, NarxOptions};
use lathe_avc::identify::output::{Provenance, model_toml};
use lathe_avc::identify::subspace::{SsModel, SsOptions};
use lathe_avc::identify::{
    ForceModel, IdentifyError, LinearModel, Orders, validation_fit, verify_linearization,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::pty;

fn gaussian(rng: &mut ChaCha8Rng, n: usize, sd: f64) -> Vec<f64> {
    (0..n)
        .map(|_| sd * rng.sample::<f64, _>(StandardNormal))
        .collect()
}

/// `f(t) = -a1 f(t-1) - a2 f(t-2) + b1 x(t-1) + b2 x(t-2) + e(t)` (eq. 19 signs, nk = 1).
fn arx_data(n: usize, noise_n: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = gaussian(&mut rng, n, 2e-6);
    let e = gaussian(&mut rng, n, noise_n);
    let (a, b) = ([-1.5, 0.7], [4e5, -2e5]);
    let mut f = vec![30.0; n];
    for t in 2..n {
        f[t] = 30.0 * (1.0 + a[0] + a[1]) - a[0] * f[t - 1] - a[1] * f[t - 2]
            + b[0] * x[t - 1]
            + b[1] * x[t - 2]
            + e[t];
    }
    (x, f)
}

fn assert_arx_recovered(model: &ArxModel, tol: f64) {
    let truth_a = [-1.5, 0.7];
    let truth_b = [4e5, -2e5];
    for (got, want) in model.a.iter().zip(truth_a) {
        assert!(((got - want) / want).abs() < tol, "a = {:?}", model.a);
    }
    for (got, want) in model.b.iter().zip(truth_b) {
        assert!(((got - want) / want).abs() < tol, "b = {:?}", model.b);
    }
}

fn orders(na: usize, nb: usize, nk: usize) -> Orders {
    Orders {
        na,
        nb,
        nk,
        extra_input_lags: Vec::new(),
    }
}

#[test]
fn arx_recovers_coefficients_from_clean_data() {
    let (x, f) = arx_data(2000, 0.0, 1);
    let model = ArxModel::fit(&orders(2, 2, 1), &x, &f).expect("fit");
    assert_arx_recovered(&model, 1e-8);
}

#[test]
fn arx_recovers_coefficients_from_noisy_data() {
    // Equation-error noise 0.1 N against an input term of ~0.9 N rms.
    let (x, f) = arx_data(20_000, 0.1, 2);
    let model = ArxModel::fit(&orders(2, 2, 1), &x, &f).expect("fit");
    eprintln!("noisy ARX: a = {:?}, b = {:?}", model.a, model.b);
    assert_arx_recovered(&model, 0.01);
}

/// Hammerstein system: `w = tanh(2 u)`, `y(t) = 1.5 y(t-1) - 0.7 y(t-2) + w(t-1) + 0.5 w(t-2)`.
fn hammerstein_data(n: usize, seed: u64) -> IoData {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let u = gaussian(&mut rng, n, 1.0);
    let noise = gaussian(&mut rng, n, 0.01);
    let w: Vec<f64> = u.iter().map(|v| (2.0 * v).tanh()).collect();
    let mut y = vec![0.0; n];
    for t in 2..n {
        y[t] = 1.5 * y[t - 1] - 0.7 * y[t - 2] + w[t - 1] + 0.5 * w[t - 2];
    }
    let y = y.iter().zip(&noise).map(|(a, b)| a + b).collect();
    IoData::from_samples(u, y, 1000.0)
}

fn fitted_narx() -> (NarxModel, ArxModel, IoData) {
    let data = hammerstein_data(2500, 3);
    let (est, val) = data.split(0.3).expect("split");
    let opts = NarxOptions {
        orders: orders(2, 2, 1),
        units: 6,
        seed: 7,
        max_iterations: 60,
        progress: false,
    };
    let narx = NarxModel::fit(&opts, &est.displacement_m, &est.force_n).expect("narx");
    let arx = ArxModel::fit(&opts.orders, &est.displacement_m, &est.force_n).expect("arx");
    (narx, arx, val)
}

#[test]
fn narx_beats_arx_on_a_hammerstein_system() {
    let (narx, arx, val) = fitted_narx();
    let fit_narx = validation_fit(&narx, &val);
    let fit_arx = validation_fit(&arx, &val);
    eprintln!("Hammerstein tanh system: NARX fit {fit_narx:.2} %, ARX fit {fit_arx:.2} %");
    assert!(fit_narx >= 95.0, "NARX fit {fit_narx}");
    assert!(
        fit_arx < fit_narx - 5.0,
        "ARX fit {fit_arx} not clearly short of {fit_narx}"
    );
}

#[test]
fn narx_linearization_matches_finite_differences() {
    let (narx, _, _) = fitted_narx();
    let analytic = narx.regressor_gradient(&narx.r);
    for i in 0..narx.r.len() {
        let h = 1e-5;
        let mut plus = narx.r.clone();
        let mut minus = narx.r.clone();
        plus[i] += h;
        minus[i] -= h;
        let fd = (narx.predict_normalized(&plus) - narx.predict_normalized(&minus)) / (2.0 * h);
        let scale = analytic.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            (fd - analytic[i]).abs() <= 1e-6 * scale,
            "regressor {i}: fd {fd} vs {}",
            analytic[i]
        );
    }
    // linearize() is the same Jacobian in eq. 19 signs and physical units.
    let lin = narx.linearize();
    let gain = narx.scaling.gain_n_per_m();
    for i in 0..2 {
        assert!((lin.a[i] + analytic[i]).abs() < 1e-12);
        assert!((lin.b[i].1 - analytic[2 + i] * gain).abs() < 1e-9 * gain.abs().max(1.0));
    }
    // And the companion realization reproduces the nonlinear small-signal step.
    let check = verify_linearization(&narx, &LinearModel::companion(&lin), 300);
    eprintln!(
        "NARX small-signal step: relative difference {:.2e}",
        check.step_relative_error
    );
    assert!(check.step_relative_error < 1e-2, "{check:?}");
}

#[test]
fn subspace_recovers_eigenvalues_of_a_fourth_order_system() {
    // Poles 0.9 +- 0.3i and 0.6 +- 0.5i.
    let poles = [(0.9, 0.3), (0.6, 0.5)];
    let [p1, p2] = poles;
    let den1 = [-2.0 * p1.0, p1.0 * p1.0 + p1.1 * p1.1];
    let den2 = [-2.0 * p2.0, p2.0 * p2.0 + p2.1 * p2.1];
    let a = [
        den1[0] + den2[0],
        den1[1] + den2[1] + den1[0] * den2[0],
        den1[0] * den2[1] + den1[1] * den2[0],
        den1[1] * den2[1],
    ];
    let n = 6000;
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let u = gaussian(&mut rng, n, 1.0);
    let mut y = vec![0.0; n];
    for t in 4..n {
        y[t] = -a[0] * y[t - 1] - a[1] * y[t - 2] - a[2] * y[t - 3] - a[3] * y[t - 4]
            + u[t - 1]
            + 0.5 * u[t - 2];
    }
    let sd = lathe_avc::identify::regress::mean_std(&y).1;
    let noise = gaussian(&mut rng, n, 0.05 * sd);
    let y: Vec<f64> = y.iter().zip(&noise).map(|(a, b)| a + b).collect();
    let model = SsModel::fit(
        &SsOptions {
            states: 4,
            horizon: 0,
        },
        &u,
        &y,
    )
    .expect("ss");
    let got = model.poles();
    eprintln!("subspace poles: {got:?}");
    for (re, im) in [p1, (p1.0, -p1.1), p2, (p2.0, -p2.1)] {
        let nearest = got
            .iter()
            .map(|p| ((p.re - re).powi(2) + (p.im - im).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(nearest < 0.02, "pole {re}+{im}i missed by {nearest}");
    }
    // PEM refinement keeps the poles and does not lose fit on fresh data.
    let refined = model.refine_pem(30, false, &u, &y).expect("pem");
    let mut got = refined.poles();
    got.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    eprintln!("PEM-refined poles: {got:?}");
    for (re, im) in [p1, (p1.0, -p1.1), p2, (p2.0, -p2.1)] {
        assert!(
            got.iter()
                .any(|p| ((p.re - re).powi(2) + (p.im - im).powi(2)).sqrt() < 0.02)
        );
    }
    let data = IoData::from_samples(u, y, 1000.0);
    let (fit_ss, fit_pem) = (
        validation_fit(&model, &data),
        validation_fit(&refined, &data),
    );
    eprintln!("subspace fit {fit_ss:.3} %, after PEM {fit_pem:.3} %");
    assert!(
        fit_pem >= fit_ss - 0.1,
        "PEM lost fit: {fit_ss} -> {fit_pem}"
    );
}

fn csv_error(text: &str) -> IdentifyError {
    match parse_csv(text, Path::new("cut.csv")) {
        Ok(_) => panic!("accepted bad CSV"),
        Err(e) => e,
    }
}

fn good_rows(n: usize) -> String {
    (0..n)
        .map(|i| format!("{:.4},1e-6,30.0\n", i as f64 * 1e-4))
        .collect()
}

const HEADER: &str = "time_s,displacement_m,force_N\n";

#[test]
fn csv_missing_column_names_its_row() {
    let text = format!("{HEADER}{}0.0025,1e-6\n{}", good_rows(25), "");
    let e = csv_error(&text);
    assert!(
        matches!(
            e,
            IdentifyError::ColumnCount {
                row: 27,
                found: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("cut.csv: row 27"), "{e}");
}

#[test]
fn csv_extra_column_names_its_row() {
    let mut text = format!("{HEADER}{}", good_rows(30));
    text = text.replacen("0.0004,1e-6,30.0", "0.0004,1e-6,30.0,7", 1);
    let e = csv_error(&text);
    assert!(
        matches!(
            e,
            IdentifyError::ColumnCount {
                row: 6,
                found: 4,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("row 6"), "{e}");
}

#[test]
fn csv_header_without_a_force_column_is_named_at_row_one() {
    let e = csv_error(&format!("time_s,x_m,temperature_C\n{}", good_rows(30)));
    assert!(
        matches!(
            e,
            IdentifyError::Record(lathe_avc::record_csv::RecordError::MissingColumn {
                line: 1,
                ..
            })
        ),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.contains("line 1") && text.contains("force_N") && text.contains("temperature_C"),
        "{text}"
    );
}

#[test]
fn csv_a_daq_export_with_comments_units_and_its_own_order_reads_as_si() {
    // The same samples as `good_rows`, exported as a DAQ might: a comment block, semicolons,
    // the columns in another order with their units, and a column identify does not use.
    let rows: String = (0..30)
        .map(|i| {
            format!(
                "{};{:.1};1.0;{:.4}\n",
                0.030,
                23.5 + i as f64 * 0.0,
                i as f64 * 0.1
            )
        })
        .collect();
    let text = format!(
        "# exported 2026-12-16\n# channel map: F, T, x, t\nforce [kN];temperature_C;displacement_um;Time (ms)\n{rows}"
    );
    let data = parse_csv(&text, Path::new("daq.csv")).unwrap_or_else(|e| panic!("{e}"));
    let reference = parse_csv(&format!("{HEADER}{}", good_rows(30)), Path::new("x.csv"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(data.len(), 30);
    for i in 0..30 {
        assert!(
            (data.time_s[i] - reference.time_s[i]).abs() < 1e-12,
            "time row {i}"
        );
        assert!((data.displacement_m[i] - reference.displacement_m[i]).abs() < 1e-18);
        assert!((data.force_n[i] - reference.force_n[i]).abs() < 1e-9);
    }
    assert!((data.sample_rate_hz - reference.sample_rate_hz).abs() < 1e-6);
    // An error in it names the file's line, comments counted.
    let bad = text.replacen("0.03;23.5;1.0;0.5000", "0.03;23.5;1.0;0.5O00", 1);
    let e = csv_error(&bad);
    assert!(
        matches!(
            e,
            IdentifyError::NotANumber {
                row: 9,
                column: "time_s",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn csv_non_numeric_value_names_row_and_column() {
    let text =
        format!("{HEADER}{}", good_rows(30)).replacen("0.0009,1e-6,30.0", "0.0009,1e-6,abc", 1);
    let e = csv_error(&text);
    assert!(
        matches!(
            e,
            IdentifyError::NotANumber {
                row: 11,
                column: "force_N",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("row 11, column force_N"), "{e}");
}

#[test]
fn csv_non_finite_value_names_its_row() {
    let text =
        format!("{HEADER}{}", good_rows(30)).replacen("0.0012,1e-6,30.0", "0.0012,NaN,30.0", 1);
    let e = csv_error(&text);
    assert!(
        matches!(
            e,
            IdentifyError::NotFinite {
                row: 14,
                column: "displacement_m",
                ..
            }
        ),
        "{e}"
    );
    let text =
        format!("{HEADER}{}", good_rows(30)).replacen("0.0012,1e-6,30.0", "0.0012,1e-6,inf", 1);
    let e = csv_error(&text);
    assert!(matches!(e, IdentifyError::NotFinite { row: 14, .. }), "{e}");
}

#[test]
fn csv_non_uniform_sampling_names_the_rows() {
    // Sample 10 (row 12) is 1e-5 s late: the steps into row 12 and row 13 are off.
    let text = format!("{HEADER}{}", good_rows(30)).replacen("0.0010,1e-6", "0.00101,1e-6", 1);
    let e = csv_error(&text);
    assert!(
        matches!(e, IdentifyError::NonUniformSampling { row: 12, .. }),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("before row 12") && msg.contains("offending rows: 12, 13"),
        "{msg}"
    );
}

#[test]
fn csv_too_few_rows_names_the_last_row() {
    let e = csv_error(&format!("{HEADER}{}", good_rows(5)));
    assert!(
        matches!(
            e,
            IdentifyError::TooFewRows {
                row: 6,
                found: 5,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("row 6"), "{e}");
}

#[test]
fn csv_round_trip_keeps_the_rate() {
    let data = IoData::from_samples(vec![1e-6; 40], vec![30.0; 40], 10_000.0);
    let back = parse_csv(&data.to_csv_string(), Path::new("x.csv")).expect("parse");
    assert!((back.sample_rate_hz - 10_000.0).abs() < 1e-6);
    assert_eq!(back.force_n, data.force_n);
}

#[test]
fn experiment_is_deterministic_in_its_seed() {
    let cfg = ExperimentConfig {
        duration_s: 0.05,
        warmup_s: 0.03,
        ..ExperimentConfig::default()
    };
    let a = run_experiment(&cfg).expect("run").data.to_csv_string();
    let b = run_experiment(&cfg).expect("run").data.to_csv_string();
    assert_eq!(a.as_bytes(), b.as_bytes());
    let other = ExperimentConfig { seed: 2, ..cfg };
    let c = run_experiment(&other).expect("run").data.to_csv_string();
    assert_ne!(a, c);
}

#[test]
fn companion_form_reproduces_the_arx_response_and_writes_valid_toml() {
    let (x, f) = arx_data(3000, 0.0, 5);
    let model = ArxModel::fit(&orders(2, 3, 0), &x, &f).expect("fit");
    let lin = LinearModel::companion(&model.linearize());
    // Step of the difference equation, computed directly.
    let mut direct = vec![0.0; 50];
    for t in 0..50 {
        let mut v: f64 = model
            .b
            .iter()
            .enumerate()
            .filter(|(j, _)| *j <= t)
            .map(|(_, b)| b)
            .sum();
        for (i, a) in model.a.iter().enumerate() {
            if t > i {
                v -= a * direct[t - 1 - i];
            }
        }
        direct[t] = v;
    }
    let step = lin.step_response(50);
    for (s, d) in step.iter().zip(&direct) {
        assert!((s - d).abs() < 1e-6 * d.abs().max(1.0), "{s} vs {d}");
    }
    let prov = Provenance {
        description: model.describe(),
        data_file: "mem".into(),
        fit_percent: 99.0,
        sample_rate_hz: 10_000.0,
        static_force_n: 30.0,
        mean_displacement_m: 0.0,
    };
    let text = model_toml(&lin, &prov).expect("toml");
    let parsed: toml::Table = toml::from_str(&text).expect("valid TOML");
    for key in ["sample_rate_hz", "a", "b", "c", "d", "output_scale"] {
        assert!(parsed.contains_key(key), "missing {key}");
    }
    assert_eq!(parsed["a"].as_array().map(|r| r.len()), Some(lin.order()));
}

/// The whole pipeline on the default virtual experiment; prints the report. Slow in
/// debug builds: `cargo test --release --test identify -- --ignored --nocapture`.
/// `EXPERIMENT_OVERLAP=1 IDENTIFY_INPUT_LAGS=271..274` shows the regenerative case.
#[test]
#[ignore]
fn experiment_then_identify_all_models() {
    use lathe_avc::commands::{experiment, identify};
    let dir = std::env::temp_dir().join(format!("lathe-avc-identify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let csv = dir.join("cut.csv");
    let config = ExperimentConfig {
        force_feedback: std::env::var("EXPERIMENT_FORCE_FEEDBACK").is_ok(),
        overlap: std::env::var("EXPERIMENT_OVERLAP")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0),
        ..ExperimentConfig::default()
    };
    let summary = experiment::write_record(&csv, &config).expect("experiment");
    eprintln!("{summary}");
    let lags = std::env::var("IDENTIFY_INPUT_LAGS").unwrap_or_default();
    let input_lags =
        lathe_avc::pipelines::identify::parse_lags(&lags).expect("IDENTIFY_INPUT_LAGS");
    // Lags at the spindle period give a model `--out` refuses; write the traces only then.
    let out = input_lags.is_empty().then(|| dir.join("force.toml"));
    let id_args = identify::IdentifyArgs {
        data: csv,
        model: lathe_avc::identify::ModelKind::Narx,
        input_lags,
        pem: std::env::var("IDENTIFY_PEM").is_ok(),
        out,
        compare_csv: Some(dir.join("force-compare.csv")),
        ..identify::IdentifyArgs::default()
    };
    let report = identify::run(&id_args).expect("identify");
    eprintln!("{report}");
    if id_args.out.is_some() {
        let toml_text = std::fs::read_to_string(dir.join("force.toml")).expect("model file");
        let parsed: toml::Table = toml::from_str(&toml_text).expect("valid TOML");
        assert!(parsed.contains_key("a"));
    }
    assert!(dir.join("force-compare.csv").exists());
}

#[test]
fn hammerstein_wiener_fits_a_system_of_its_class() {
    // w = u + 0.3 u^3, z(t) = 1.2 z(t-1) - 0.5 z(t-2) + w(t-1) + 0.3 w(t-2), y = z + 0.1 z^2.
    let n = 2500;
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let u = gaussian(&mut rng, n, 1.0);
    let noise = gaussian(&mut rng, n, 0.01);
    let w: Vec<f64> = u.iter().map(|v| v + 0.3 * v.powi(3)).collect();
    let mut z = vec![0.0; n];
    for t in 2..n {
        z[t] = 1.2 * z[t - 1] - 0.5 * z[t - 2] + w[t - 1] + 0.3 * w[t - 2];
    }
    let y: Vec<f64> = z
        .iter()
        .zip(&noise)
        .map(|(z, e)| z + 0.1 * z * z + e)
        .collect();
    let data = IoData::from_samples(u, y, 1000.0);
    let (est, val) = data.split(0.3).expect("split");
    let opts = HwOptions {
        orders: orders(2, 2, 1),
        degree: 3,
        max_iterations: 100,
        progress: false,
    };
    let hw = HwModel::fit(&opts, &est.displacement_m, &est.force_n).expect("hw");
    let arx = ArxModel::fit(&opts.orders, &est.displacement_m, &est.force_n).expect("arx");
    let (fit_hw, fit_arx) = (validation_fit(&hw, &val), validation_fit(&arx, &val));
    eprintln!("HW system: HW fit {fit_hw:.2} %, ARX fit {fit_arx:.2} %");
    assert!(fit_hw >= 95.0, "HW fit {fit_hw}");
    assert!(fit_arx < fit_hw - 5.0, "ARX fit {fit_arx}");
}

#[test]
fn arx_on_the_virtual_experiment_recovers_the_kienzle_stiffness() {
    // Full overlap (mu = 1): the force law has an instantaneous and a regenerative path.
    let cfg = ExperimentConfig {
        duration_s: 0.6,
        warmup_s: 0.3,
        overlap: 1.0,
        ..ExperimentConfig::default()
    };
    let record = run_experiment(&cfg).expect("experiment");
    let lag = record.truth.spindle_period_samples.floor() as usize;
    let o = Orders {
        na: 2,
        nb: 4,
        nk: 0,
        extra_input_lags: (lag - 1..=lag + 2).collect(),
    };
    let d = &record.data;
    let arx = ArxModel::fit(&o, &d.displacement_m, &d.force_n).expect("arx");
    let lin = arx.linearize();
    let a1 = 1.0 + lin.a.iter().sum::<f64>();
    let instantaneous = lin.input_gain_n_per_m(0..=3) / a1;
    let regenerative = lin.input_gain_n_per_m(lag - 1..=lag + 2) / a1;
    let k = record.truth.cutting_stiffness_n_per_m;
    eprintln!(
        "experiment ARX: paths {instantaneous:.4e} / {regenerative:.4e} N/m vs Kienzle {k:.4e}"
    );
    // Signs: x is positive into the workpiece, so a deeper cut now (+x(t)) thickens the
    // chip and a deeper cut one revolution ago (+x(t - T)) thins it.
    // 5 %: a linear ARX on mildly nonlinear (power-law) data is slightly biased
    // (measured: -1.5 % and +2.2 % in magnitude); a unit, sign or (1 - m_c) error is far larger.
    assert!(
        (instantaneous - k).abs() < 0.05 * k,
        "instantaneous {instantaneous} vs {k}"
    );
    assert!(
        (regenerative + k).abs() < 0.05 * k,
        "regenerative {regenerative} vs -{k}"
    );
    assert_eq!(record.truth.static_stiffness_n_per_m, 0.0);
    let mean_f = lathe_avc::identify::regress::mean_std(&d.force_n).0;
    assert!((mean_f - record.truth.static_force_n).abs() < 0.01 * record.truth.static_force_n);
}

/// The default record (mu = 0) is what the paper's pipeline assumes: ARX at the paper's
/// orders fits it and has the Kienzle stiffness; with full overlap the same orders miss the
/// regenerative path (the figure the earlier engineer found, ~30 %).
#[test]
fn regeneration_is_an_option_and_off_by_default() {
    assert_eq!(ExperimentConfig::default().overlap, 0.0);
    let fit_at_paper_orders = |overlap: f64| {
        let cfg = ExperimentConfig {
            duration_s: 0.6,
            warmup_s: 0.3,
            overlap,
            ..ExperimentConfig::default()
        };
        let record = run_experiment(&cfg).expect("experiment");
        let (est, val) = record.data.split(0.3).expect("split");
        let arx = ArxModel::fit(&orders(4, 4, 0), &est.displacement_m, &est.force_n).expect("arx");
        let lin = LinearModel::companion(&arx.linearize());
        (validation_fit(&arx, &val), lin, record.truth)
    };
    let (fit, lin, truth) = fit_at_paper_orders(0.0);
    let k = truth.static_stiffness_n_per_m;
    eprintln!(
        "mu = 0: ARX 4/4 fit {fit:.2} %, static gain {:.4e} N/m vs Kienzle {k:.4e} N/m",
        lin.dc_gain()
    );
    // 95 %: 1 % measurement noise on both signals and the power law's curvature leave
    // ~2 % of misfit (measured 97.8 %); a missed term costs tens of percent.
    assert!(fit >= 95.0, "fit {fit}");
    assert_eq!(lin.order(), 4);
    // 2 %: the least-squares secant of the concave power law (measured -0.7 %).
    assert!(
        (lin.dc_gain() - k).abs() < 0.02 * k,
        "{} vs {k}",
        lin.dc_gain()
    );
    assert_eq!(k, truth.cutting_stiffness_n_per_m);
    let (fit_regen, _, _) = fit_at_paper_orders(1.0);
    eprintln!("mu = 1: ARX 4/4 fit {fit_regen:.2} %");
    assert!(fit_regen < 50.0, "fit {fit_regen}");
}

#[test]
fn experiment_rejects_an_overlap_outside_zero_to_one() {
    for overlap in [-0.1, 1.5, f64::NAN] {
        let cfg = ExperimentConfig {
            overlap,
            ..ExperimentConfig::default()
        };
        match run_experiment(&cfg) {
            Err(IdentifyError::InvalidOption(msg)) => {
                assert!(msg.contains("--overlap"), "{msg}")
            }
            other => panic!("overlap {overlap} accepted: {:?}", other.map(|r| r.truth)),
        }
    }
}

#[test]
fn identify_command_writes_json_model_file_and_traces() {
    use lathe_avc::commands::identify;
    let dir = std::env::temp_dir().join(format!("lathe-avc-identify-cmd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let csv = dir.join("cut.csv");
    let cfg = ExperimentConfig {
        duration_s: 0.4,
        warmup_s: 0.2,
        ..ExperimentConfig::default()
    };
    let record = run_experiment(&cfg).expect("experiment");
    std::fs::write(&csv, record.data.to_csv_string()).expect("write csv");
    let args = identify::IdentifyArgs {
        data: csv,
        model: lathe_avc::identify::ModelKind::Arx,
        compare_all: false,
        json: true,
        progress: false,
        out: Some(dir.join("force.toml")),
        ..identify::IdentifyArgs::default()
    };
    let out: serde_json::Value =
        serde_json::from_str(&identify::run(&args).expect("run")).expect("json");
    assert_eq!(out["a"].as_array().map(|a| a.len()), Some(4));
    assert_eq!(out["b"].as_array().map(|b| b.len()), Some(4));
    let fit = out["fit_percent"].as_f64().expect("fit");
    assert!(fit > 95.0, "ARX fit {fit}");
    // The file reads as the configuration's force model, with every key it has.
    let text = std::fs::read_to_string(dir.join("force.toml")).expect("toml");
    let model: lathe_avc::config::ForceModelConfig = toml::from_str(&text).expect("parse");
    assert_eq!(model.a.len(), 4);
    let table: toml::Table = toml::from_str(&text).expect("parse");
    let mut keys: Vec<&str> = table.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "a",
            "b",
            "c",
            "d",
            "mean_displacement_m",
            "output_scale",
            "sample_rate_hz",
            "static_force_N"
        ]
    );
    assert!(
        (model.static_force_n - record.truth.static_force_n).abs() < 0.01 * model.static_force_n
    );
    let traces = std::fs::read_to_string(dir.join("force-compare.csv")).expect("traces");
    assert!(
        traces.lines().nth(1) == Some("time_s,measured_force_N,arx_force_N"),
        "{}",
        &traces[..100]
    );
    // The figure: PNG and SVG, the overview, the zoom and the one model's error.
    let png = image::open(dir.join("force-compare.png")).expect("png");
    assert_eq!(
        (png.width(), png.height()),
        (lathe_plot::WIDTH_PX, lathe_plot::figure_height_px(3))
    );
    let svg = std::fs::read_to_string(dir.join("force-compare.svg")).expect("svg");
    assert!(svg.contains("arx simulated (fit"), "legend with the fit");
    assert!(svg.contains("arx: fit"), "the model's own panel");
    assert!(svg.contains("arx - measured, RMS"), "its error and its RMS");
}

/// `--out` refuses what the controller cannot take, before fitting and without writing.
#[test]
fn identify_out_refuses_a_model_with_more_states_than_the_controller_supports() {
    use lathe_avc::commands::identify;
    use lathe_avc::config::MAX_FORCE_MODEL_STATES;
    let dir = std::env::temp_dir().join(format!("lathe-avc-identify-big-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let csv = dir.join("regen.csv");
    let cfg = ExperimentConfig {
        duration_s: 0.4,
        warmup_s: 0.2,
        overlap: 1.0,
        ..ExperimentConfig::default()
    };
    let record = run_experiment(&cfg).expect("experiment");
    std::fs::write(&csv, record.data.to_csv_string()).expect("write csv");
    let out = dir.join("force.toml");
    let args = identify::IdentifyArgs {
        data: csv,
        model: lathe_avc::identify::ModelKind::Arx,
        input_lags: lathe_avc::pipelines::identify::parse_lags("271..274").expect("lags"),
        compare_all: false,
        progress: false,
        out: Some(out.clone()),
        ..identify::IdentifyArgs::default()
    };
    let err = identify::run(&args).expect_err("274 states accepted");
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            IdentifyError::TooManyStates {
                states: 274,
                limit: MAX_FORCE_MODEL_STATES,
                ..
            }
        ),
        "{msg}"
    );
    assert!(
        msg.contains("274 states") && msg.contains("at most 9"),
        "{msg}"
    );
    assert!(msg.contains("lower the orders"), "{msg}");
    assert!(!out.exists(), "a model file was written");
    // Without --out the same model is fitted and reported (for analysis).
    let report = identify::run(&identify::IdentifyArgs {
        out: None,
        ..args.clone()
    })
    .expect("fit");
    assert!(report.contains("274 states"), "{report}");
    // A state-space model with too many states is refused too.
    let ss = identify::IdentifyArgs {
        model: lathe_avc::identify::ModelKind::Ss,
        input_lags: Vec::new(),
        states: MAX_FORCE_MODEL_STATES + 1,
        ..args
    };
    let err = identify::run(&ss).expect_err("10 states accepted");
    assert!(err.to_string().contains("lower --states"), "{err}");
}

#[test]
fn parse_lags_takes_lists_and_inclusive_ranges() {
    use lathe_avc::pipelines::identify::parse_lags;
    assert_eq!(parse_lags("").expect("empty"), Vec::<usize>::new());
    assert_eq!(parse_lags("271, 272,273").expect("list"), [271, 272, 273]);
    assert_eq!(parse_lags("271..274").expect("range"), [271, 272, 273, 274]);
    assert_eq!(parse_lags("1,5..=6").expect("mixed"), [1, 5, 6]);
    assert!(parse_lags("3,x").is_err());
    assert!(parse_lags("5..3").is_err());
    assert!(parse_lags("-1").is_err());
}

/// A static force law fitted with more states than it has: the subspace estimate must stay
/// stable (it diverged to a -1e86 % fit before the stabilized fallback).
#[test]
fn subspace_model_of_a_static_force_law_is_stable() {
    let cfg = ExperimentConfig {
        duration_s: 0.6,
        warmup_s: 0.3,
        ..ExperimentConfig::default()
    };
    let record = run_experiment(&cfg).expect("experiment");
    let (est, val) = record.data.split(0.3).expect("split");
    let model = SsModel::fit(&SsOptions::default(), &est.displacement_m, &est.force_n).expect("ss");
    let radius = model.poles().iter().map(|p| p.norm()).fold(0.0, f64::max);
    let fit = validation_fit(&model, &val);
    eprintln!("ss on the static force law: pole radius {radius:.4}, fit {fit:.2} %");
    assert!(radius < 1.0, "unstable: {:?}", model.poles());
    assert!(fit > 95.0, "fit {fit}");
}

/// A short virtual-experiment record in `dir`, for the command tests.
fn short_record(dir: &std::path::Path) -> std::path::PathBuf {
    let csv = dir.join("cut.csv");
    let cfg = ExperimentConfig {
        duration_s: 0.4,
        warmup_s: 0.2,
        ..ExperimentConfig::default()
    };
    let record = run_experiment(&cfg).expect("experiment");
    std::fs::write(&csv, record.data.to_csv_string()).expect("write csv");
    csv
}

#[test]
fn identify_defaults_to_narx_and_keeps_stderr_to_a_few_log_lines() {
    let dir = tempfile::tempdir().expect("tmp dir");
    let csv = short_record(dir.path());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["identify", "--data"])
        .arg(&csv)
        .env("RUST_LOG", "info")
        .output()
        .expect("run identify");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "identify without --model: {stderr}");
    assert!(
        stdout.contains("narx") && stdout.contains("<- chosen"),
        "{stdout}"
    );
    assert!(
        stdout
            .lines()
            .any(|l| l.trim_start().starts_with("narx") && l.contains("<- chosen")),
        "narx is the default model:\n{stdout}"
    );
    // Off a terminal: no optimiser lines and no progress bar, one log line per model fitted.
    assert!(!stderr.contains("LM iteration"), "{stderr}");
    assert!(
        !stderr.contains('\r') && !stderr.contains('\u{1b}'),
        "{stderr:?}"
    );
    assert_eq!(stderr.lines().count(), 4, "{stderr}");
    assert!(
        stderr.lines().all(|l| l.contains("INFO identify: fitting")),
        "{stderr}"
    );
    // The iterations are debug events.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["identify", "--no-compare", "--data"])
        .arg(&csv)
        .env("RUST_LOG", "debug")
        .output()
        .expect("run identify");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("narx (10 units): LM iteration 1,"),
        "{stderr}"
    );
    // --help: no empty default for --input-lags; narx is the default model.
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["identify", "--help"])
        .output()
        .expect("help");
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        !help.contains("[default: ]") && !help.contains("[default: \"\"]"),
        "{help}"
    );
    assert!(help.contains("[default: narx]"), "{help}");
}

#[test]
fn identify_shows_a_progress_bar_on_a_terminal() {
    let dir = tempfile::tempdir().expect("tmp dir");
    let csv = short_record(dir.path());
    let mut term = pty::Pty::open(120, 40);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["identify", "--no-compare", "--data"])
        .arg(&csv)
        .env("RUST_LOG", "info")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(term.slave_stdio())
        .spawn()
        .expect("spawn identify");
    term.close_slave();
    let ended = pty::wait_with_cpu(&mut child, std::time::Duration::from_secs(120));
    std::thread::sleep(std::time::Duration::from_millis(100));
    let text = term.output();
    assert_eq!(ended.code, Some(0), "{text}");
    assert!(
        text.contains("identify: narx (10 units): cost"),
        "no bar:\n{text:?}"
    );
    assert!(!text.contains("LM iteration"), "{text:?}");
}
