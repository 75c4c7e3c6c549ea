//! Force models that are not minimal (issue 25, item 3): the design reduces them to a minimal
//! realization before the augmentation and says so; the truth plant keeps the model as given;
//! and the Riccati equation of the model as given converges too (the solver's failure on it
//! was numerical, not the equation's).

use crate::common;

use lathe_avc::config::LoadedConfig;
use lathe_avc::config_design::design;
use lathe_avc::study::{StudyOptions, run_study};
use lathe_design::linalg::solve_dare;
use lathe_design::model::{
    Augmentation, AugmentedModel, AugmentedParts, ForceModel, ForceModelRows, InputDelay,
    ToolActuator,
};
use nalgebra::DMatrix;

/// The force model table's keys for A, B, C, D as rows, identified at 10 kHz.
fn model_body(a: &[Vec<f64>], b: &[f64], c: &[f64]) -> String {
    let row = |r: &[f64]| {
        let items: Vec<String> = r.iter().map(|x| format!("{x:?}")).collect();
        format!("[{}]", items.join(", "))
    };
    let a_rows: Vec<String> = a.iter().map(|r| row(r)).collect();
    let b_rows: Vec<String> = b.iter().map(|x| format!("[{x:?}]")).collect();
    format!(
        "sample_rate_hz = 10000.0\na = [{}]\nb = [{}]\nc = [{}]\nd = [[0.0]]\nstatic_force_N = 8.0",
        a_rows.join(", "),
        b_rows.join(", "),
        row(c)
    )
}

/// configs/sim.toml with the force model of both axes replaced.
fn sim_with_force_model(body: &str) -> LoadedConfig {
    // The paper's lathe (the mechanism under test is the reduction, not the harsher truth).
    let mut text = common::classic(include_str!("../../configs/sim.toml"));
    for axis in ["radial", "tangential"] {
        text = common::with_table(&text, &format!("[axes.{axis}.force_model]"), body);
    }
    common::load_text(&text)
}

/// The case: A = 0.5 I, B = ones, C = ones (9 states; 8 neither controllable nor
/// observable), and its 1-state minimal form 9 / (z - 0.5).
fn nine_and_one() -> (LoadedConfig, LoadedConfig) {
    let a9: Vec<Vec<f64>> = (0..9)
        .map(|i| (0..9).map(|j| if i == j { 0.5 } else { 0.0 }).collect())
        .collect();
    let nine = sim_with_force_model(&model_body(&a9, &[1.0; 9], &[1.0; 9]));
    let one = sim_with_force_model(&model_body(&[vec![0.5]], &[3.0], &[3.0]));
    (nine, one)
}

fn sorted_moduli(p: &[nalgebra::Complex<f64>]) -> Vec<f64> {
    let mut m: Vec<f64> = p.iter().map(|z| z.norm()).collect();
    m.sort_by(f64::total_cmp);
    m
}

#[test]
fn nine_identical_modes_design_as_their_one_state_minimal_form() {
    let (nine, one) = nine_and_one();
    let d9 = design(&nine.config).unwrap_or_else(|e| panic!("{e}"));
    let d1 = design(&one.config).unwrap_or_else(|e| panic!("{e}"));
    for (a9, a1) in d9.axes.iter().zip(&d1.axes) {
        let r = a9
            .force
            .realization
            .as_ref()
            .unwrap_or_else(|| panic!("not reduced"));
        assert_eq!((r.states_given, a9.force.states()), (9, 1), "{}", a9.name);
        assert_eq!(a9.model.states(), a1.model.states());
        // The same law in another state basis: the same closed loop.
        for (p9, p1) in sorted_moduli(&a9.closed_loop_poles)
            .iter()
            .zip(sorted_moduli(&a1.closed_loop_poles))
        {
            assert!((p9 - p1).abs() < 1e-9, "{}: {p9} vs {p1}", a9.name);
        }
    }
    let summary = lathe_avc::commands::check::run(&nine).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        summary.contains("force model reduced to a minimal realization: 9 states as given, 1 used"),
        "{summary}"
    );
    let report = lathe_avc::commands::design::run(&nine, true, false, None)
        .unwrap_or_else(|e| panic!("{e}"));
    let json: serde_json::Value = serde_json::from_str(&report).unwrap_or_else(|e| panic!("{e}"));
    for axis in json["axes"].as_array().unwrap_or_else(|| panic!("axes")) {
        assert_eq!(axis["force_model_states_given"], 9);
        assert_eq!(axis["force_model_states_used"], 1);
    }
}

#[test]
fn nine_identical_modes_reach_the_reduction_of_their_minimal_form_within_a_tenth_of_a_point() {
    let (nine, one) = nine_and_one();
    let options = StudyOptions {
        duration_s: 5.0,
        seed: 1,
        cut: common::without_regeneration(&nine.config),
    };
    let run =
        |c: &LoadedConfig| run_study(c, options, &mut |_, _| {}).unwrap_or_else(|e| panic!("{e}"));
    let (s9, s1) = (run(&nine), run(&one));
    for (a9, a1) in s9.summary.axes.iter().zip(&s1.summary.axes) {
        println!(
            "{}: {:.4} % (9 states) vs {:.4} % (1 state)",
            a9.name, a9.reduction_percent, a1.reduction_percent
        );
        assert!(a9.reduction_percent > 90.0, "{}", a9.name);
        assert!(
            (a9.reduction_percent - a1.reduction_percent).abs() < 0.1,
            "{}: {} vs {}",
            a9.name,
            a9.reduction_percent,
            a1.reduction_percent
        );
    }
}

#[test]
fn the_truth_plant_keeps_the_force_model_as_given() {
    let (nine, _) = nine_and_one();
    let spec = lathe_avc::plant::sim_plant_spec(&nine.config, 1).unwrap_or_else(|e| panic!("{e}"));
    for axis in &spec.axes {
        assert_eq!(axis.force_model.a.len(), 9);
        assert_eq!(axis.force_model.b, vec![1.0; 9]);
        assert_eq!(axis.force_model.c, vec![1.0; 9]);
    }
}

/// The regulator's Riccati equation on the plant with the 9-state model as given (tool, the
/// nine force states, the delay's past command): stabilizable and detectable, so it has a
/// stabilizing solution, which the solver must find although the eight equal closed-loop
/// poles at 0.5 stall nalgebra's eigenvalue iteration.
#[test]
fn the_riccati_equation_of_the_model_as_given_converges() {
    let a9: Vec<Vec<f64>> = (0..9)
        .map(|i| (0..9).map(|j| if i == j { 0.5 } else { 0.0 }).collect())
        .collect();
    let (b, c, d) = (vec![vec![1.0]; 9], vec![vec![1.0; 9]], vec![vec![0.0]]);
    let rows = ForceModelRows {
        sample_rate_hz: 1e4,
        a: &a9,
        b: &b,
        c: &c,
        d: &d,
        output_scale: 1.0,
        static_force_n: 8.0,
    };
    let force = ForceModel::from_rows(&rows, 1e4).unwrap_or_else(|e| panic!("{e}"));
    let tool = ToolActuator {
        mass_kg: 0.53,
        stiffness_n_per_m: 14.6e6,
        damping_n_s_per_m: 10.0,
    };
    let delay = InputDelay::new(30e-6, 1e-4).unwrap_or_else(|e| panic!("{e}"));
    let structure = lathe_design::model::Structure::rigid(tool);
    let model = AugmentedModel::build(AugmentedParts {
        structure: &structure,
        force: &force,
        augmentation: Augmentation::Coupled,
        disturbance: None,
        delay: &delay,
        process_noise_force_n: 0.035,
        rolloff_hz: None,
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let (a, b, _) = model.physical();
    let mut q = DMatrix::zeros(a.nrows(), a.nrows());
    q[(0, 0)] = 2e14; // configs/sim.toml's q_x and r
    let r = DMatrix::from_element(1, 1, 7.5e-6);
    let sol = solve_dare(&a, &b, &q, &r, None).unwrap_or_else(|e| panic!("{e}"));
    assert!(sol.relative_residual < 1e-12, "{}", sol.relative_residual);
    let at_half = sol
        .closed_loop_eigenvalues
        .iter()
        .filter(|z| (*z - nalgebra::Complex::new(0.5, 0.0)).norm() < 1e-6)
        .count();
    assert!(
        at_half >= 8,
        "the eight modes no input moves stay at 0.5: {at_half}"
    );
}

/// k (z - z0) / ((z - 0.5)(z - 0.8)) in controllable canonical form.
fn pole_zero_body(z0: f64) -> String {
    let k = 1e5;
    model_body(
        &[vec![1.3, -0.4], vec![1.0, 0.0]],
        &[1.0, 0.0],
        &[k, -k * z0],
    )
}

#[test]
fn a_near_cancelling_pole_zero_pair_is_reduced_and_a_real_mode_is_kept() {
    let near = sim_with_force_model(&pole_zero_body(0.8 + 1e-9));
    let d = design(&near.config).unwrap_or_else(|e| panic!("{e}"));
    for axis in &d.axes {
        assert_eq!(axis.force.states(), 1, "{}", axis.name);
        assert!(
            (axis.force.ss.a[(0, 0)] - 0.5).abs() < 1e-6,
            "{}",
            axis.force.ss.a
        );
    }
    let summary = lathe_avc::commands::check::run(&near).unwrap_or_else(|e| panic!("{e}"));
    assert!(summary.contains("2 states as given, 1 used"), "{summary}");
    let apart = sim_with_force_model(&pole_zero_body(0.8 + 1e-2));
    let d = design(&apart.config).unwrap_or_else(|e| panic!("{e}"));
    for axis in &d.axes {
        assert_eq!(axis.force.states(), 2, "{}", axis.name);
    }
    let summary = lathe_avc::commands::check::run(&apart).unwrap_or_else(|e| panic!("{e}"));
    assert!(!summary.contains("minimal realization"), "{summary}");
}

/// A ring of six delays, x_(i+1)[k+1] = 0.9 x_i[k]: nalgebra's own eigenvalue routine loops for
/// ever on it; validation must finish (and the design too).
#[test]
fn a_force_model_that_is_a_ring_of_delays_is_checked_in_bounded_time() {
    let ring: Vec<Vec<f64>> = (0..6)
        .map(|i| {
            (0..6)
                .map(|j| if (j + 1) % 6 == i { 0.9 } else { 0.0 })
                .collect()
        })
        .collect();
    let mut b = [0.0; 6];
    b[0] = 1.0;
    let loaded = sim_with_force_model(&model_body(&ring, &b, &b));
    let d = design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.axes[0].force.states(), 6, "the ring is minimal");
    let poles = d.axes[0].force.ss.poles().unwrap_or_else(|e| panic!("{e}"));
    assert!(
        poles.iter().all(|z| (z.norm() - 0.9).abs() < 1e-12),
        "{poles:?}"
    );
}
