//! The design pipeline against independent references: the plant's ZOH model, dlqr and dlqe at
//! 10 kHz (computed at 50 digits, tests/reference/dare_cases.json), the published force
//! model's poles, and the structure of the literal and coupled augmentations.

use crate::common;

use lathe_avc::config_design::{design, margins};
use lathe_design::model::Augmentation;
use lathe_design::model::ToolActuator;
use nalgebra::DMatrix;
use serde_json::Value;

fn reference() -> Value {
    common::reference_json()
}

#[test]
fn the_vendored_reference_copy_matches_the_shared_one() {
    let vendored = include_str!("../reference/dare_cases.json");
    let shared = common::reference_path();
    if !shared.ends_with("tests/reference/dare_cases.json") {
        let text = std::fs::read_to_string(&shared).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            text,
            vendored,
            "tests/reference/dare_cases.json differs from {}",
            shared.display()
        );
    }
}

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap_or_else(|e| panic!("{e}"));
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[test]
fn tool_actuator_zoh_matches_the_50_digit_reference() {
    let r = &reference()["tool_actuator_plant"];
    let tool = ToolActuator {
        mass_kg: 0.53,
        stiffness_n_per_m: 14.6e6,
        damping_n_s_per_m: 10.0,
    };
    assert!(
        (tool.natural_frequency_hz() - r["natural_frequency_Hz"].as_f64().unwrap_or(0.0)).abs()
            < 1e-9
    );
    assert!((tool.damping_ratio() - r["damping_ratio"].as_f64().unwrap_or(0.0)).abs() < 1e-15);
    let d = tool.discretize(1e-4).unwrap_or_else(|e| panic!("{e}"));
    let (a_ref, b_ref) = (
        matrix(&r["zoh_10kHz"]["A_d"]),
        matrix(&r["zoh_10kHz"]["B_d"]),
    );
    for i in 0..2 {
        for j in 0..2 {
            assert!(
                (d.a[(i, j)] - a_ref[(i, j)]).abs() <= 1e-12 * a_ref[(i, j)].abs(),
                "A_d[{i},{j}] {} vs {}",
                d.a[(i, j)],
                a_ref[(i, j)]
            );
        }
        assert!(
            (d.b[(i, 0)] - b_ref[(i, 0)]).abs() <= 1e-12 * b_ref[(i, 0)].abs(),
            "B_d[{i}]"
        );
    }
}

#[test]
fn published_force_model_is_discrete_stable_with_the_known_poles() {
    let paper = common::shipped("el-sinawi-2011.toml");
    let d = design(&paper.config).unwrap_or_else(|e| panic!("{e}"));
    let moduli = common::force_pole_moduli(&d.axes[0]);
    for (got, want) in moduli.iter().zip([0.67431, 0.67431, 0.98762, 0.98762]) {
        assert!((got - want).abs() < 5e-6, "pole moduli {moduli:?}");
    }
    // Static stiffness: 2.02e8 N/m as published (factor 1500), 1.35e5 N/m without it.
    let k_paper = d.axes[0].force.static_stiffness_n_per_m().unwrap_or(0.0);
    let sim = design(&common::default_config().config).unwrap_or_else(|e| panic!("{e}"));
    let k_sim = sim.axes[0].force.static_stiffness_n_per_m().unwrap_or(0.0);
    assert!((k_paper / 2.019e8 - 1.0).abs() < 1e-3, "{k_paper}");
    assert!((k_sim / 1.346e5 - 1.0).abs() < 1e-3, "{k_sim}");
}

/// configs/sim.toml with `settings`, no actuation delay and no disturbance model: the design
/// model is then eq. 26 alone, comparable with the plain tool's references.
fn plain_tool_variant(settings: &[(&str, &str)]) -> lathe_avc::config::LoadedConfig {
    let text = common::sim_text_with(settings);
    let text = common::with_line(&text, "[controller]", "actuation_delay_s = 0.0");
    common::load_text(&common::without_disturbance_model(&text))
}

#[test]
fn literal_augmentation_regulator_is_the_plain_tool_dlqr() {
    // Eq. 26 as printed: the force states do not act on the tool, so with no weight on them the
    // LQR gain on the tool states is the tool's own dlqr, and the gain on the force states is 0.
    // The reference's weights: Q = diag(1e12, 1e4), R = 1e-4.
    let c = plain_tool_variant(&[
        ("augmentation", "\"literal\""),
        ("displacement_weight_per_m2", "1.0e12"),
        ("velocity_weight_s2_per_m2", "1.0e4"),
        ("control_force_weight_per_N2", "1.0e-4"),
    ]);
    let d = design(&c.config).unwrap_or_else(|e| panic!("{e}"));
    let r = &reference()["tool_actuator_plant"]["zoh_10kHz"]["dlqr"];
    let k_ref = matrix(&r["K_expected"]);
    let axis = &d.axes[0];
    assert_eq!(axis.model.augmentation, Augmentation::Literal);
    let k_tool = axis.regulator_gain.columns(0, 2).into_owned();
    assert!(
        rel(&k_tool, &k_ref) < 1e-9,
        "K_R tool part {k_tool} vs dlqr {k_ref}"
    );
    let k_force = axis.regulator_gain.columns(2, 4).norm();
    assert!(
        k_force < 1e-9 * k_ref.norm(),
        "force-state gains should vanish: {k_force}"
    );
}

#[test]
fn literal_augmentation_estimator_is_the_plain_tool_dlqe() {
    // Noise as in the reference: Qn = 100 N^2 entering like the force, Rn = 1e-14 m^2.
    let c = plain_tool_variant(&[
        ("augmentation", "\"literal\""),
        ("process_noise_force_N", "10.0"),
        ("measurement_noise_m", "1.0e-7"),
    ]);
    let d = design(&c.config).unwrap_or_else(|e| panic!("{e}"));
    let r = &reference()["tool_actuator_plant"]["zoh_10kHz"]["dlqe"];
    // The reference's K is the dual DARE's gain: its transpose is the predictor gain A M.
    let l_ref = matrix(&r["K_expected"]).transpose();
    let l_tool = d.axes[0].predictor_gain.rows(0, 2).into_owned();
    assert!(
        rel(&l_tool, &l_ref) < 1e-9,
        "L_e tool part {l_tool} vs dlqe {l_ref}"
    );
    let p_ref = matrix(&r["X_expected"]);
    let p_tool = d.axes[0].error_covariance.view((0, 0), (2, 2)).into_owned();
    assert!(
        rel(&p_tool, &p_ref) < 1e-9,
        "P tool block {p_tool} vs {p_ref}"
    );
}

#[test]
fn coupled_design_uses_the_force_states_and_is_stable() {
    let d = design(&common::default_config().config).unwrap_or_else(|e| panic!("{e}"));
    for axis in &d.axes {
        let layout = &axis.model.layout;
        assert_eq!(axis.model.augmentation, Augmentation::Coupled);
        assert_eq!(layout.force.len(), 4, "eq. 28 has 4 states");
        assert_eq!(
            layout.disturbance.len(),
            axis.disturbance.states(),
            "the disturbance model's states"
        );
        assert!(axis.disturbance.states() >= 3, "resonators, hardness, bias");
        assert_eq!(
            layout.past_inputs.len(),
            axis.delay().past_inputs(),
            "the delay's past commands"
        );
        assert!(
            axis.regulator_gain
                .columns(layout.force.start, layout.force.len())
                .norm()
                > 0.0,
            "the coupled regulator acts on the force states"
        );
        let radius = |p: &[nalgebra::Complex<f64>]| p.iter().map(|z| z.norm()).fold(0.0, f64::max);
        assert!(radius(&axis.regulator_poles) < 1.0);
        assert!(radius(&axis.estimator_poles) < 1.0);
        assert!(radius(&axis.closed_loop_poles) < 1.0);
        let physical = layout.n - layout.disturbance.len();
        assert_eq!(
            axis.closed_loop_poles.len(),
            physical + layout.n,
            "the physical plant's states and the controller's"
        );
        assert!(axis.regulator_residual < 1e-12 && axis.estimator_residual < 1e-12);
        let m = margins(axis);
        assert!(
            m.gain_margin_db.is_some_and(|g| g > 0.0)
                && m.phase_margin_deg.is_some_and(|p| p > 0.0)
                && m.delay_margin_s.is_some_and(|t| t > 0.0),
            "{m:?}"
        );
    }
}

/// The bias state is integral action: against its own model with a constant 1 N force on
/// the tool (the bias state held at 1 N), the law brings the displacement to zero, where the
/// passive tool would sit at 1 N over its stiffness.
#[test]
fn the_bias_state_takes_the_mean_deflection_to_zero() {
    let d = design(&common::default_config().config).unwrap_or_else(|e| panic!("{e}"));
    let axis = &d.axes[0];
    let layout = &axis.model.layout;
    let bias = layout.disturbance.end - 1;
    assert!(axis.model.state_names[bias].starts_with("bias"));
    let mut law =
        lathe_control::AxisController::new(&axis.law_matrices()).unwrap_or_else(|e| panic!("{e}"));
    let (a, b) = (&axis.model.ss.a, &axis.model.ss.b);
    let mut z = nalgebra::DVector::zeros(layout.n);
    z[bias] = 1.0;
    for _ in 0..20_000 {
        let out = law.tick(Some(z[0]), true);
        z = a * &z + b * out.force_applied_n;
        z[bias] = 1.0;
    }
    let passive = 1.0 / (14.6e6 + 1.346e5);
    assert!(
        z[0].abs() < 1e-3 * passive,
        "x = {:e} m, passive {passive:e} m",
        z[0]
    );
}

#[test]
fn a_destabilizing_proportional_gain_is_refused() {
    let c = common::sim_with(&[("proportional_gain_N_per_m", "1.0e9")]);
    let err = design(&c.config)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("radial") && err.contains("unstable") && err.contains("P gain"),
        "{err}"
    );
}

/// The corners of the screen (k, m and delay at their extremes together) are computed for
/// every shipped configuration, each exactly as a screen point would be (stable iff its
/// spectral radius is below 1), the worst corner is an unstable one whenever there is one,
/// and the gate that `run` applies looks at the one-at-a-time points only.
#[test]
fn the_screen_corners_are_reported_beside_the_gated_points() {
    for name in ["sim.toml", "lathe-can-sync.toml", "el-sinawi-2011.toml"] {
        let loaded = common::shipped(name);
        let d = design(&loaded.config).unwrap_or_else(|e| panic!("{name}: {e}"));
        let r = lathe_avc::config_design::Robustness::assess(&d, &loaded.config)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            r.require_stable().is_ok(),
            "{name}: the shipped design is gated out"
        );
        for a in &r.axes {
            let corners = &a.screen.corners;
            assert_eq!(corners.len(), 8, "{name} {}", a.axis);
            let mut labels: Vec<_> = corners.iter().map(|c| c.point.label).collect();
            labels.dedup();
            assert_eq!(labels.len(), 8, "{name} {}: {labels:?}", a.axis);
            for c in corners {
                assert_eq!(
                    c.stable,
                    c.spectral_radius < 1.0,
                    "{name} {} {}",
                    a.axis,
                    c.point.label
                );
                let t = c.point.truth;
                assert!(
                    [0.8, 1.2].contains(&t.stiffness_factor)
                        && [0.8, 1.2].contains(&t.mass_factor)
                        && [0.5, 1.5].contains(&t.delay_factor),
                    "{name}: {} is not a corner",
                    c.point.label
                );
            }
            let worst = a
                .screen
                .worst_corner()
                .unwrap_or_else(|| panic!("no corners"));
            if corners.iter().any(|c| !c.stable) {
                assert!(
                    !worst.stable,
                    "{name} {}: worst corner {} is stable",
                    a.axis, worst.point.label
                );
                let largest = corners
                    .iter()
                    .map(|c| c.spectral_radius)
                    .fold(0.0, f64::max);
                assert_eq!(worst.spectral_radius, largest);
            }
            eprintln!(
                "{name} {}: {} of 8 corners unstable, worst {} (spectral radius {:.5})",
                a.axis,
                a.screen.unstable_corners().len(),
                worst.point.label,
                worst.spectral_radius
            );
        }
    }
}
