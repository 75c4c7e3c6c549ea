//! The stability lobes against what they stand for: the single-mode floor, an independent
//! method (the spectral radius of the simulated lathe's own linear map over a tick, every
//! harmonic included), and the simulated lathe itself (where it starts to chatter).

use crate::common;

use lathe_avc::chatter::{LobeOptions, LobeSource, axis_curves};
use lathe_design::chatter::{CutDynamics, LiftedCheck, LiftedLoop};

/// The lobes' limit and the lifted map's spectral radius just below and above it, for one
/// axis of `name` at `speed_rpm`, passive and controlled, on the truth.
fn lifted_bracket(name: &str, axis: usize, speed_rpm: f64) -> Vec<(String, f64, f64, f64)> {
    let loaded = common::shipped(name);
    let config = &loaded.config;
    let design = lathe_avc::config_design::design(config).unwrap_or_else(|e| panic!("{e}"));
    let (axis_name, axis_config) = config.axes.iter()[axis];
    let d = &design.axes[axis];
    let opts = LobeOptions {
        source: LobeSource::Truth,
        ..LobeOptions::DEFAULT
    };
    let curves =
        axis_curves(config, &design, axis_config, d, &opts).unwrap_or_else(|e| panic!("{e}"));
    let structure = lathe_avc::plant::truth_structure(config, axis_config);
    let cut = CutDynamics {
        force: &d.force,
        tick_s: 1.0 / config.controller.loop_rate_hz,
        identified_depth_mm: config.cutting.depth_of_cut_mm,
        overlap: curves.overlap,
    };
    let controller = d.law().controller();
    let delay_s = lathe_avc::actuation_delay::truth_delay(config).delay_s;
    let lp = LiftedLoop {
        controller: &controller,
        delay_s,
    };
    let oversample = config.sim.oversample as usize;
    let mut out = Vec::new();
    for (state, curve, lp) in [
        ("passive", &curves.passive, None),
        ("controlled", &curves.controlled, Some(&lp)),
    ] {
        let b = curve.at(speed_rpm).depth_limit_mm;
        let radius = |depth: f64| {
            LiftedCheck::new(&structure, &cut, oversample, depth, speed_rpm, lp)
                .and_then(|c| {
                    c.spectral_radius().map_err(|source| {
                        lathe_design::model::ModelError::Numerics {
                            what: "radius".into(),
                            source,
                        }
                    })
                })
                .unwrap_or_else(|e| panic!("{e}"))
        };
        let (below, above) = (radius(0.99 * b), radius(1.01 * b));
        eprintln!(
            "{name} {axis_name} {state} at {speed_rpm} rev/min: b_lim {b:.5} mm; lifted radius {below:.6} at 0.99 b, {above:.6} at 1.01 b"
        );
        out.push((
            format!("{name} {axis_name} {state} {speed_rpm}"),
            b,
            below,
            above,
        ));
    }
    out
}

#[test]
fn the_lobes_agree_with_the_lifted_map_of_the_truth_within_one_percent() {
    // At three speeds for the 10 kHz and the 3860 Hz configuration, radially, passive and
    // controlled: the truth's exact linear map is stable 1 % below the lobes' limit and
    // unstable 1 % above it.
    let mut report = Vec::new();
    for (name, speeds) in [
        ("sim.toml", [5000.0, 6500.0, 8000.0]),
        ("lathe-can.toml", [5000.0, 6500.0, 8000.0]),
    ] {
        for speed in speeds {
            report.extend(lifted_bracket(name, 0, speed));
        }
    }
    for (what, b, below, above) in &report {
        assert!(
            *below < 1.0 && *above > 1.0,
            "{what}: b_lim {b} mm, radius {below} at 0.99 b and {above} at 1.01 b"
        );
    }
}

#[test]
fn the_simulated_lathe_starts_to_chatter_within_ten_percent_of_the_lobes() {
    // Six speeds from 600 to 8000 rev/min, the passive and the controlled tool, both axes, the
    // 10 kHz and the 3860 Hz configuration, on their (harsher) truth: stable at 0.9 b_lim,
    // chattering at 1.1 b_lim (what `lobes --truth --time-domain` runs and marks).
    let speeds = [600.0, 1500.0, 2200.0, 3500.0, 5000.0, 8000.0];
    for name in ["sim.toml", "lathe-can.toml"] {
        let loaded = common::shipped(name);
        let design =
            lathe_avc::config_design::design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
        let runs =
            lathe_avc::study::chatter::time_domain_check(&loaded, &design, &speeds, &[0.9, 1.1])
                .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(runs.len(), 2 * 2 * speeds.len() * 2);
        for t in &runs {
            let line = format!(
                "{name} {} {} {} rev/min: {:.2} x {:.4} mm: chattered {} (growth {:.2}, {:?} Hz)",
                t.axis,
                t.state,
                t.spindle_speed_rpm,
                t.factor,
                t.depth_limit_mm,
                t.chatter.detected,
                t.chatter.growth_ratio,
                t.chatter.frequency_hz
            );
            eprintln!("{line}");
            assert_eq!(t.chatter.detected, t.factor > 1.0, "{line}");
        }
    }
}

#[test]
fn at_the_papers_cut_the_passive_tool_chatters_and_the_controlled_one_does_not() {
    // 0.4 mm at 2200 rev/min, mu = 1 (configs/sim.toml as shipped).
    let loaded = common::default_config();
    let cut = lathe_avc::plant::Cut::configured(&loaded.config);
    let passive = lathe_avc::study::chatter_of_cut(&loaded, &cut, false, 2.0, 1)
        .unwrap_or_else(|e| panic!("{e}"));
    let controlled = lathe_avc::study::chatter_of_cut(&loaded, &cut, true, 2.0, 1)
        .unwrap_or_else(|e| panic!("{e}"));
    for i in 0..2 {
        assert!(passive[i].detected, "axis {i}: {:?}", passive[i]);
        assert!(!controlled[i].detected, "axis {i}: {:?}", controlled[i]);
    }
}

#[test]
fn a_pure_cutting_stiffness_has_the_single_mode_floor() {
    // configs/lathe-can.toml's force model is a stiffness: the passive floor at mu = 1 is
    // 2 k zeta (1 + zeta) / K_c (K_c the stiffness per mm of depth), within 5 %.
    let loaded = common::shipped("lathe-can.toml");
    let config = &loaded.config;
    let design = lathe_avc::config_design::design(config).unwrap_or_else(|e| panic!("{e}"));
    let lobes = lathe_avc::chatter::lobes(config, &design, &LobeOptions::DEFAULT)
        .unwrap_or_else(|e| panic!("{e}"));
    let tool = &config.axes.radial.tool;
    let zeta = tool.damping_n_s_per_m / (2.0 * (tool.stiffness_n_per_m * tool.mass_kg).sqrt());
    let k_c = design.axes[0].force.ss.d[(0, 0)] / config.cutting.depth_of_cut_mm;
    let want = 2.0 * tool.stiffness_n_per_m * zeta * (1.0 + zeta) / k_c;
    let got = lobes[0].passive.min_depth_limit_mm;
    assert!((got / want - 1.0).abs() < 0.05, "{got} mm vs {want} mm");
}

#[test]
fn chatter_is_seen_sooner_on_a_faster_ramp_after_a_steady_lead_in() {
    // The controlled tool at 2200 rev/min, both axes: its chatter grows in proportion to how far
    // the cut is past the limit, so a ramp ten times faster is seen in under half the time; the
    // lead-in holds the start depth, so the truth cannot start to chatter in it.
    use lathe_avc::study::detection::{DetectionOptions, ramp_checks};
    let loaded = common::default_config();
    let run = |ramp_s: f64, lead_in_s: f64| {
        let opts = DetectionOptions {
            ramp_s,
            lead_in_s,
            ..DetectionOptions::default()
        };
        ramp_checks(&loaded, &[2200.0], &opts, &mut |_| {}).unwrap_or_else(|e| panic!("{e}"))
    };
    let (slow, fast) = (run(20.0, 0.0), run(2.0, 6.0));
    for (s, f) in slow
        .iter()
        .zip(&fast)
        .filter(|(s, _)| s.state == "controlled")
    {
        let line = format!(
            "{} slow {:?} s, fast {:?} s",
            s.axis, s.latency_s, f.latency_s
        );
        eprintln!("{line}");
        assert_eq!((f.ramp_mm.lead_in_s, f.duration_s), (6.0, 8.0), "{line}");
        assert!(f.truth_onset_s.is_some_and(|t| t > 6.0), "{line}");
        let (Some(ls), Some(lf)) = (s.latency_s, f.latency_s) else {
            panic!("{line}: both ramps must chatter and be seen");
        };
        assert!(ls > 0.3 && lf < 0.5 * ls, "{line}");
    }
}

#[test]
fn a_wandering_spindle_chatters_under_the_pocket_but_not_under_its_least_limit() {
    // configs/sim-spindle.toml's spindle wanders by 0.2 % RMS (bounded to 0.8 %). At 800
    // rev/min the passive tangential pocket (0.044 mm) is a few rev/min wide: 0.8 times it
    // leaves the cut on the simulated lathe, 0.8 times the least limit over the band does not
    // chatter (that limit is the safe side: the cut meets a slower speed's lobe only while the
    // speed dwells there).
    let loaded = common::shipped("sim-spindle.toml");
    let config = &loaded.config;
    let design = lathe_avc::config_design::design(config).unwrap_or_else(|e| panic!("{e}"));
    let opts = LobeOptions {
        source: LobeSource::Truth,
        speeds_rpm: (790.0, 810.0, 201),
        ..LobeOptions::DEFAULT
    };
    let lobes = lathe_avc::chatter::lobes(config, &design, &opts).unwrap_or_else(|e| panic!("{e}"));
    let tangential = &lobes[1];
    let wander = tangential
        .wander
        .as_ref()
        .unwrap_or_else(|| panic!("the truth wanders: its lobes say so"));
    assert!((wander.band_fraction - 0.008).abs() < 1e-12);
    // Nowhere deeper than the limit at the speed itself, and under half of it at the pocket.
    for (b, w) in tangential
        .passive
        .depth_limit_mm
        .iter()
        .zip(&wander.passive_depth_limit_mm)
    {
        assert!(w.is_some_and(|w| w <= *b * (1.0 + 1e-9)), "{w:?} over {b}");
    }
    let curves = axis_curves(
        config,
        &design,
        &config.axes.tangential,
        &design.axes[1],
        &opts,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let pocket_mm = curves.passive.at(800.0).depth_limit_mm;
    let least_mm = curves
        .passive
        .least_within(800.0, wander.band_fraction)
        .depth_limit_mm;
    assert!(least_mm < 0.5 * pocket_mm, "{least_mm} vs {pocket_mm}");
    // 60 s of the passive tool: the speed dwells below the pocket for a few tenths of a
    // second at a time, and the lightly damped tool's chatter needs about as long to grow.
    let at = |depth_of_cut_mm: f64, seed: u64| {
        let cut = lathe_avc::plant::Cut {
            depth_of_cut_mm,
            spindle_speed_rpm: 800.0,
            overlap_factor: config.cutting.overlap_factor,
        };
        lathe_avc::study::chatter_of_cut(&loaded, &cut, false, 60.0, seed)
            .unwrap_or_else(|e| panic!("{e}"))[1]
    };
    let under_pocket = at(0.8 * pocket_mm, 1);
    assert!(
        under_pocket.detected && under_pocket.out_of_cut_fraction > 0.01,
        "{under_pocket:?}"
    );
    for seed in [1, 2] {
        let under_least = at(0.8 * least_mm, seed);
        assert!(!under_least.detected, "seed {seed}: {under_least:?}");
    }
}
