//! The study of section 6 on the default configuration: what the controller achieves, what the
//! summary holds, and that the same seed gives the same result.

use crate::common;

use lathe_avc::study::{StudyOptions, run_study, write_outputs};

fn study(seed: u64, seconds: f64) -> lathe_avc::study::Study {
    let config = common::default_config();
    run_study(
        &config,
        StudyOptions {
            duration_s: seconds,
            seed,
            cut: common::without_regeneration(&config.config),
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_default_controller_cuts_the_radial_vibration_by_more_than_60_percent_within_limits() {
    // Issue 3's target (the paper reports 40-50 %), on 3 s of cutting at 10 kHz; the timing
    // issue's 90 % is checked on 10 s in `the_shipped_configurations_meet_their_targets`.
    let s = study(1, 3.0);
    for a in &s.summary.axes {
        assert!(
            a.reduction_percent >= 60.0,
            "{}: {:.1} % reduction",
            a.name,
            a.reduction_percent
        );
        assert!(
            a.control_force_peak_N <= a.control_force_limit_N,
            "{}: {} N",
            a.name,
            a.control_force_peak_N
        );
        assert_eq!(a.saturated_fraction, 0.0, "{}: saturated", a.name);
        assert!(a.dynamic_displacement_rms_closed_m < a.dynamic_displacement_rms_open_m);
    }
    let radial = &s.summary.axes[0];
    let (open, closed) = (
        radial.surface_open.unwrap_or_else(|| panic!("Ra")),
        radial.surface_closed.unwrap_or_else(|| panic!("Ra")),
    );
    assert!(
        closed.ra_m < open.ra_m && closed.rz_m < open.rz_m,
        "surface {open:?} -> {closed:?}"
    );
}

#[test]
fn the_same_seed_gives_the_same_bits() {
    let (a, b, c) = (study(7, 0.3), study(7, 0.3), study(8, 0.3));
    let bits = |s: &lathe_avc::study::Study| {
        s.closed.axes[0]
            .displacement_m
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&c));
}

#[test]
fn the_study_writes_traces_summary_and_figures() {
    let s = study(1, 0.3);
    let dir = std::env::temp_dir().join(format!("lathe-avc-study-{}", std::process::id()));
    let files = write_outputs(&s, &dir).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<String> = files
        .files
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    for want in [
        "traces-radial.csv",
        "traces-tangential.csv",
        "summary.json",
        "fig10-displacement.png",
        "fig11-control-force.svg",
        "fig12-cutting-force.png",
        "psd-radial.png",
        "psd-radial.svg",
        "psd-tangential.png",
        "psd-tangential.svg",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "{want} missing from {names:?}"
        );
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).unwrap_or_default(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    for key in [
        "dynamic_displacement_rms_open_m",
        "dynamic_displacement_rms_closed_m",
        "dynamic_displacement_pp_open_m",
        "dynamic_displacement_pp_closed_m",
        "reduction_percent",
        "control_force_peak_N",
        "control_force_limit_N",
        "saturated_fraction",
        "cutting_force_dynamic_rms_open_N",
        "cutting_force_dynamic_rms_closed_N",
    ] {
        assert!(
            summary["axes"][0][key].is_number() && summary["axes"][1][key].is_number(),
            "{key}"
        );
    }
    assert!(summary["axes"][0]["surface_open"]["ra_m"].is_number());
    let csv = std::fs::read_to_string(dir.join("traces-radial.csv")).unwrap_or_default();
    assert_eq!(csv.lines().count(), 1 + 3000, "header + one row per tick");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_figures_leave_out_the_transient_scale_to_the_data_and_carry_the_rms() {
    let s = study(1, 0.5);
    let specs = lathe_avc::study::figure_specs(&s);
    let stems: Vec<&str> = specs.iter().map(|f| f.stem.as_str()).collect();
    assert_eq!(
        stems,
        [
            "fig08-base-force",
            "fig09-random-displacement",
            "fig10-displacement",
            "fig11-control-force",
            "fig12-cutting-force",
            "psd-radial",
            "psd-tangential"
        ]
    );
    let settle_s = s.summary.settle_s;
    assert!(settle_s > 0.0);
    let by_stem = |stem: &str| {
        specs
            .iter()
            .find(|f| f.stem == stem)
            .unwrap_or_else(|| panic!("{stem}"))
    };
    // Item 1: the time figures start where the metrics do; the label says so.
    for f in specs.iter().filter(|f| f.stem.starts_with("fig")) {
        for p in &f.panels {
            let first = p.x.first().copied().unwrap_or(f64::NAN);
            assert!(
                (first - settle_s).abs() < 0.5 * s.tick_s,
                "{}: starts at {first} s, the metrics at {settle_s} s",
                f.stem
            );
            assert!(p.x_label.starts_with("time [s]"), "{}", p.x_label);
            assert!(p.x_label.contains("transient"), "{}", p.x_label);
            assert!(p.series.iter().all(|(_, y)| y.len() == p.x.len()));
        }
    }
    // Item 2: fig. 11 follows the force (tens of N), the 365 N limit is named, not drawn.
    for (p, a) in by_stem("fig11-control-force")
        .panels
        .iter()
        .zip(&s.summary.axes)
    {
        assert!(a.control_force_peak_N < 0.5 * a.control_force_limit_N);
        assert!(!p.shows_limits(), "{}", p.title);
        assert!(p.title.contains("off the scale"), "{}", p.title);
        let (lo, hi) = lathe_plot::y_range(&p.panel());
        assert!(hi < 0.5 * a.control_force_limit_N && lo > -0.5 * a.control_force_limit_N);
    }
    // Items 3 and 4: passive below controlled, RMS in the legends (the summary's values).
    for (p, a) in by_stem("fig10-displacement")
        .panels
        .iter()
        .zip(&s.summary.axes)
    {
        assert!(p.largest_first);
        let panel = p.panel();
        assert_eq!(lathe_plot::draw_order(&panel.series), vec![0, 1]);
        let want = [
            lathe_plot::rms_label(
                "passive (without control)",
                a.dynamic_displacement_rms_open_m * 1e6,
                "µm",
            ),
            lathe_plot::rms_label(
                "with control",
                a.dynamic_displacement_rms_closed_m * 1e6,
                "µm",
            ),
        ];
        let got: Vec<&str> = p.series.iter().map(|(l, _)| l.as_str()).collect();
        assert_eq!(got, want);
        assert_eq!(p.y_label, "dynamic displacement [µm]");
        // The drawn trace's RMS is the metric's.
        let drawn = lathe_plot::spread(&p.series[0].1) * 1e-6;
        assert!((drawn / a.dynamic_displacement_rms_open_m - 1.0).abs() < 1e-9);
    }
    for f in &specs {
        for p in &f.panels {
            for (label, _) in &p.series {
                assert!(label.contains(", RMS "), "{}: {label}", f.stem);
                assert!(!label.contains("um"), "{}: {label}", f.stem);
            }
        }
    }
    // Item 5: the density per axis, passive above controlled overall, modes marked.
    for (i, name) in ["radial", "tangential"].iter().enumerate() {
        let f = by_stem(&format!("psd-{name}"));
        let p = &f.panels[0];
        assert!(p.log_x && p.x[0] > 0.0);
        assert!(p.legend_lower_left, "the legend would hide the tool mode");
        assert_eq!(p.y_label, "PSD [dB re 1 µm²/Hz]");
        let labels: Vec<&str> = p.vlines.iter().map(|(_, l)| l.as_str()).collect();
        assert!(labels[0].starts_with("tool mode"), "{labels:?}");
        for m in &s.marks[i].machine_modes_hz {
            assert!(p.vlines.iter().any(|(f, _)| f == m), "{m} Hz not marked");
        }
        // The densities integrate to the variances: passive above controlled.
        let power = |db: &[f64]| db.iter().map(|d| 10f64.powf(d / 10.0)).sum::<f64>();
        assert!(power(&p.series[0].1) > 4.0 * power(&p.series[1].1));
    }
    assert!(!s.marks[0].machine_modes_hz.is_empty());
    let tool = s.design.axes[0].tool();
    let model_hz = (tool.stiffness_n_per_m / tool.mass_kg).sqrt() / (2.0 * std::f64::consts::PI);
    assert!(
        (s.marks[0].tool_hz / model_hz - 1.0).abs() < 0.5,
        "{}",
        s.marks[0].tool_hz
    );
}

#[test]
fn a_bad_duration_is_refused() {
    for d in [0.0, -1.0, f64::NAN, 1e9] {
        let e = run_study(
            &common::default_config(),
            StudyOptions {
                duration_s: d,
                seed: 1,
                cut: None,
            },
            &mut |_, _| {},
        );
        assert!(
            e.is_err_and(|e| e.to_string().contains("--duration")),
            "{d}"
        );
    }
}

/// `simulate --duration-s 10 --seed 1 --overlap 0` of a shipped configuration: the forced
/// vibration the paper's figure measures.
fn shipped_study(name: &str) -> lathe_avc::study::Study {
    let config = common::shipped(name);
    run_study(
        &config,
        StudyOptions {
            duration_s: 10.0,
            seed: 1,
            cut: common::without_regeneration(&config.config),
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn the_shipped_configurations_meet_their_targets() {
    // Each axis, on the forced vibration (no regeneration): sim.toml >= 88 % with its default
    // delay on its truth (a 3 kHz tool mode the design rolls off against, the amplifier's
    // 2.5 kHz lag, the actuator's hysteresis: they cost it 4 points of the 93 % it had on the
    // paper's lathe) and every screen point stable at >= 80 %; lathe-can-sync.toml (here on the
    // simulated backend at the bus's one-period delay; over the bus in can_loop.rs and the VM
    // test) >= 60 %, stable on the screen, delay margin >= 0.5 tick; el-sinawi-2011.toml (the
    // paper's lathe) stable, above the paper's 40 % (radial, the direction the paper reports,
    // above 50 %).
    for (name, least, screen_least, radial_least) in [
        ("sim.toml", 88.0, Some(80.0), 88.0),
        ("lathe-can-sync.toml", 60.0, None, 60.0),
        ("el-sinawi-2011.toml", 40.0, None, 50.0),
    ] {
        let s = shipped_study(name);
        assert!(
            s.summary.fragile_points.is_empty(),
            "{name}: {:?}",
            s.summary.fragile_points
        );
        for a in &s.summary.axes {
            let want = if a.name == "radial" {
                radial_least
            } else {
                least
            };
            assert!(
                a.reduction_percent >= want,
                "{name} {}: {:.1} %",
                a.name,
                a.reduction_percent
            );
            assert!(a.faults.is_empty(), "{name} {}: {:?}", a.name, a.faults);
            let (label, worst, radius) = a
                .screen_worst
                .clone()
                .unwrap_or_else(|| panic!("no screen"));
            assert!(radius < 1.0, "{name} {}: unstable at {label}", a.name);
            if let Some(least) = screen_least {
                let worst = worst.unwrap_or(f64::NEG_INFINITY);
                assert!(worst >= least, "{name} {}: {worst:.1} % at {label}", a.name);
            }
            if name == "lathe-can-sync.toml" {
                let dm = a.margins.delay_margin_ticks.unwrap_or(0.0);
                assert!(dm >= 0.5, "{name} {}: delay margin {dm:.2} tick", a.name);
            }
        }
    }
}

#[test]
fn the_covariance_prediction_agrees_with_the_simulation() {
    // The design's Lyapunov prediction (against its disturbance model, fitted from a passive
    // record of another seed) within 3 points of the simulated reduction.
    for name in ["sim.toml", "lathe-can-sync.toml"] {
        let s = shipped_study(name);
        for a in &s.summary.axes {
            let predicted = a
                .predicted_reduction_percent
                .unwrap_or_else(|| panic!("{name}: no prediction"));
            assert!(
                (predicted - a.reduction_percent).abs() <= 3.0,
                "{name} {}: predicted {predicted:.1} %, simulated {:.1} %",
                a.name,
                a.reduction_percent
            );
        }
    }
}

#[test]
fn simulate_runs_the_daemons_own_loop() {
    // The study's controlled run and the daemon's ControlLoop driven by hand over the same
    // simulated backend give the same bits (one loop, supervisor included).
    let config = common::default_config();
    let s = study(3, 0.2);
    let cut = common::without_regeneration(&config.config).unwrap_or_else(|| panic!("a cut"));
    let spec = lathe_avc::plant::sim_plant_spec_cutting(&config.config, 3, &cut)
        .unwrap_or_else(|e| panic!("{e}"));
    let hal: Box<dyn lathe_hal::Hal + Send> =
        Box::new(lathe_hal::sim::SimHal::new(spec, Vec::new()));
    let p =
        lathe_avc::realtime::daemon::prepare_with(&config, hal).unwrap_or_else(|e| panic!("{e}"));
    let period_ns = p.period_ns;
    let mut control = common::loop_of(p);
    for k in 0..s.closed.axes[0].force_lqg_n.len() {
        control.cycle(k as u64 * period_ns, 0);
        for axis in 0..2 {
            assert_eq!(
                control.outputs()[axis].force_lqg_n.to_bits(),
                s.closed.axes[axis].force_lqg_n[k].to_bits(),
                "tick {k} axis {axis}"
            );
        }
    }
}

#[test]
fn the_supervisor_acts_in_the_study_too() {
    // A force limit the controller must hit all the time: the study's loop latches the
    // limit fault as the daemon would, and the summary says so.
    let loaded = common::sim_with(&[("force_limit_N", "1.0"), ("limit_exceeded_cycles", "100")]);
    let s = run_study(
        &loaded,
        StudyOptions {
            duration_s: 0.3,
            seed: 1,
            cut: None,
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let faults = &s.summary.axes[0].faults;
    assert!(!faults.is_empty(), "no fault latched");
    assert_eq!(
        faults[0].1, 200,
        "the limit fault of the radial axis: {faults:?}"
    );
}

#[test]
fn the_intersample_rms_is_the_rms_over_every_truth_step() {
    // The study's between-samples figure against the same plant sampled at every truth step:
    // a 2800 Hz loop with 4 steps per tick against an 11.2 kHz one with 1 (no force-model
    // dynamics, so both truths are the same continuous system, and the same random draws per
    // truth step).
    let passive = |rate: &str, oversample: &str| {
        let loaded = common::sim_with(&[
            ("loop_rate_hz", rate),
            ("sample_rate_hz", rate),
            ("oversample", oversample),
            ("output_scale", "0.0"),
        ]);
        let spec =
            lathe_avc::plant::sim_plant_spec(&loaded.config, 5).unwrap_or_else(|e| panic!("{e}"));
        let mut plant = lathe_hal::sim::SimPlant::new(spec);
        let mut truths = Vec::new();
        let ticks = if oversample == "4" { 5_000 } else { 20_000 };
        for _ in 0..ticks {
            plant.step(&[0.0, 0.0]);
            truths.push(plant.last_truth()[0]);
        }
        truths
    };
    let coarse = passive("2800.0", "4");
    let fine = passive("11200.0", "1");
    let fine_x: Vec<f64> = fine.iter().map(|t| t.displacement_m).collect();
    let means: Vec<f64> = coarse.iter().map(|t| t.substep_mean_m).collect();
    let squares: Vec<f64> = coarse.iter().map(|t| t.substep_mean_square_m2).collect();
    let mean = means.iter().sum::<f64>() / means.len() as f64;
    let ms = squares.iter().sum::<f64>() / squares.len() as f64;
    let coarse_rms = (ms - mean * mean).sqrt();
    let fine_rms = lathe_avc::study::dynamic_rms(&fine_x);
    assert!(
        (coarse_rms / fine_rms - 1.0).abs() < 1e-9,
        "{coarse_rms:e} vs {fine_rms:e}"
    );
}

/// A loop made unstable by a delay the design does not know (110 us on the machine, 30 us
/// modelled; its delay margin is 70 us): with the vibration check it latches within 0.2 s;
/// without it, the tool rings at the force limit, crossing zero, so the limit's run of cycles
/// never completes and nothing latches.
#[test]
fn an_unstable_loop_oscillating_through_its_limits_latches_the_vibration_fault() {
    let run = |limit: &str| {
        let text = common::sim_text_with(&[("vibration_limit_m", limit)]);
        let text = common::with_line(&text, "[sim]", "actuation_delay_s = 110e-6");
        run_study(
            &common::load_text(&text),
            StudyOptions {
                duration_s: 0.5,
                seed: 1,
                cut: None,
            },
            &mut |_, _| {},
        )
        .unwrap_or_else(|e| panic!("{e}"))
        .summary
    };
    let watched = run("1e-6");
    let faults = &watched.axes[0].faults;
    let (cycle, code, reason) = faults
        .first()
        .unwrap_or_else(|| panic!("the unstable loop latched nothing"));
    assert!(
        [210, 211].contains(code) && *cycle < 2_000,
        "first fault {code} at cycle {cycle}: {reason}"
    );
    assert!(reason.contains("vibration_limit_m"), "{reason}");
    let unwatched = run("0");
    for a in &unwatched.axes {
        assert!(a.faults.is_empty(), "{}: {:?}", a.name, a.faults);
        assert!(
            a.dynamic_displacement_rms_closed_m > 5e-6,
            "{}: {} m RMS: the unwatched loop was expected to ring",
            a.name,
            a.dynamic_displacement_rms_closed_m
        );
    }
}
