//! The delay model against independent references and physics: the delayed discretization
//! against the 50-digit cases of `tests/reference/delay_cases.json`; the truth plant's
//! actuation at an exact instant between its steps and its cutting stiffness acting
//! continuously, against closed-form solutions; the delay margin against the loop with that
//! much more delay, modelled exactly; and the fragile-design refusals of `design` and `run`.

use crate::common;

use lathe_avc::config_design::{LoopGain, TruthPerturbation, design, margins, perturbed_truth};
use lathe_design::linalg::spectral_radius;
use lathe_design::model::{InputDelay, ToolActuator, discretize_delayed};
use nalgebra::DMatrix;
use serde_json::Value;

/// The delay cases: the shared file beside the checkout, or the verbatim copy here.
fn delay_cases() -> Value {
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = manifest
        .ancestors()
        .skip(1)
        .map(|dir| dir.join("shared/reference/delay_cases.json"))
        .find(|p| p.exists())
        .unwrap_or_else(|| manifest.join("tests/reference/delay_cases.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn number(v: &Value) -> f64 {
    v.as_str()
        .and_then(|s| s.parse::<f64>().ok())
        .or_else(|| v.as_f64())
        .unwrap_or_else(|| panic!("not a number: {v}"))
}

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = v
        .as_array()
        .unwrap_or_else(|| panic!("not rows: {v}"))
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap_or_else(|| panic!("not a row"))
                .iter()
                .map(number)
                .collect()
        })
        .collect();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// Largest entrywise error relative to the entry (absolute for entries that are exactly 0).
fn entry_error(got: &DMatrix<f64>, want: &DMatrix<f64>) -> f64 {
    got.iter()
        .zip(want.iter())
        .map(|(g, w)| {
            if *w == 0.0 {
                g.abs()
            } else {
                (g - w).abs() / w.abs()
            }
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_vendored_delay_cases_match_the_shared_ones() {
    let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .skip(1)
        .map(|dir| dir.join("shared/reference/delay_cases.json"))
        .find(|p| p.exists());
    if let Some(path) = shared {
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            text,
            include_str!("../reference/delay_cases.json"),
            "tests/reference/delay_cases.json differs from {}",
            path.display()
        );
    }
}

#[test]
fn the_delayed_discretization_matches_the_50_digit_cases() {
    let cases = delay_cases();
    let cases = cases["cases"]
        .as_array()
        .unwrap_or_else(|| panic!("no cases"));
    assert!(cases.len() >= 7);
    for c in cases {
        let tool = ToolActuator {
            mass_kg: number(&c["m_kg"]),
            stiffness_n_per_m: number(&c["k_N_per_m"]),
            damping_n_s_per_m: number(&c["b_N_s_per_m"]),
        };
        let tick_s = 1.0 / number(&c["sample_rate_hz"]);
        let delay =
            InputDelay::new(number(&c["delay_s"]), tick_s).unwrap_or_else(|e| panic!("{e}"));
        let name = c["name"].as_str().unwrap_or("?");
        assert_eq!(
            u64::from(delay.whole_ticks),
            c["whole_periods_d"].as_u64().unwrap_or(99),
            "{name}"
        );
        assert!(
            (delay.fraction_s - number(&c["fraction_f_s"])).abs() < 1e-15,
            "{name}"
        );
        let (a, b) = tool.continuous();
        let z = discretize_delayed(&a, &b, &delay).unwrap_or_else(|e| panic!("{e}"));
        for (what, got, want) in [
            ("Phi", &z.phi, matrix(&c["Phi"])),
            ("Gamma0", &z.gamma0, matrix(&c["Gamma0"])),
            ("Gamma1", &z.gamma1, matrix(&c["Gamma1"])),
        ] {
            let err = entry_error(got, &want);
            // Absolute entries of Gamma1 that are exactly 0 in the reference must be 0 here.
            assert!(
                err < 1e-12,
                "{name}: {what} off by {err:e}: {got} vs {want}"
            );
        }
    }
}

/// A truth plant with no disturbance and no cutting force: only the tool and the actuator.
fn quiet_spec(rate_hz: f64, oversample: u32, delay_s: f64) -> lathe_hal::sim::SimPlantSpec {
    let text = common::sim_text_with(&[
        ("loop_rate_hz", &format!("{rate_hz:?}")),
        ("sample_rate_hz", &format!("{rate_hz:?}")),
        ("oversample", &oversample.to_string()),
        ("output_scale", "0.0"),
        ("static_force_N", "0.0"),
        ("sigma_hv", "0.0"),
        ("force_rms_N", "1e-30"),
    ]);
    let text = common::with_line(&text, "[sim]", &format!("actuation_delay_s = {delay_s:?}"));
    let loaded = common::load_text(&text);
    lathe_avc::plant::sim_plant_spec(&loaded.config, 1).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_command_acts_at_its_instant_between_truth_steps() {
    // 10 kHz, 4 truth steps per tick, a delay of 1.37 ticks: the command of tick 0 acts from
    // 137 us on, inside the second step of tick 1. The state at tick 2 must be the exact
    // delayed discretization's: x2 = Phi x1 + Gamma1 u[-1] + Gamma0 u[0], x1 = Phi x0.
    let tick_s = 1e-4;
    let delay_s = 1.37e-4;
    let mut hal = lathe_hal::sim::SimHal::new(quiet_spec(1e4, 4, delay_s), Vec::new());
    use lathe_hal::Hal;
    hal.configure().unwrap_or_else(|e| panic!("{e}"));
    hal.activate().unwrap_or_else(|e| panic!("{e}"));
    let mut reading = lathe_hal::Reading::default();
    let push = lathe_hal::Command {
        force_n: [100.0, 0.0],
        enable: true,
    };
    let mut states = Vec::new();
    for k in 0..3 {
        hal.read(&mut reading).unwrap_or_else(|e| panic!("{e}"));
        let cmd = if k == 0 {
            push
        } else {
            lathe_hal::Command::ZERO
        };
        hal.write(&cmd).unwrap_or_else(|e| panic!("{e}"));
        let t = hal.plant().last_truth()[0];
        states.push([t.displacement_m, t.velocity_m_s]);
    }
    let x_end = [hal.plant().displacement_m(0)];
    let tool = ToolActuator {
        mass_kg: 0.53,
        stiffness_n_per_m: 14.6e6,
        damping_n_s_per_m: 10.0,
    };
    let (a, b) = tool.continuous();
    let delay = InputDelay::new(delay_s, tick_s).unwrap_or_else(|e| panic!("{e}"));
    let z = discretize_delayed(&a, &b, &delay).unwrap_or_else(|e| panic!("{e}"));
    // Tick 0 -> 1: nothing acts (x stays 0). Tick 1 -> 2: u[0] = 100 N acts from 137 us on,
    // i.e. as u[k-d] with d = 1 (Gamma0); u[-1] = 0 (Gamma1). Tick 2 -> 3: u[0] as u[k-d-1]
    // (Gamma1) and u[1] = 0.
    let x0 = DMatrix::from_column_slice(2, 1, &states[0]);
    assert_eq!(x0.norm(), 0.0);
    let x2_want = &z.gamma0 * 100.0;
    let x2 = DMatrix::from_column_slice(2, 1, &states[2]);
    assert!(
        (&x2 - &x2_want).norm() <= 1e-12 * x2_want.norm(),
        "tick 2: {x2} vs {x2_want}"
    );
    let x3_want = &z.phi * &x2_want + &z.gamma1 * 100.0;
    assert!(
        ((x_end[0] - x3_want[(0, 0)]) / x3_want[(0, 0)]).abs() < 1e-10,
        "tick 3: {} vs {}",
        x_end[0],
        x3_want[(0, 0)]
    );
}

#[test]
fn the_cutting_stiffness_acts_continuously_with_no_negative_damping() {
    // A stiff cut (D = 50 x the default, 6.7e6 N/m) acting once per truth step at the step's
    // start adds negative damping of about D h / 2; as a continuous stiffness it adds none.
    // Free decay from a push: the envelope's decay rate must be b / (2 m) (10 / 1.06 per s),
    // and the frequency sqrt((k + D) / m).
    // A static force large enough that the cut never lets go of the tool (the cutting force
    // cannot pull, which would be a nonlinearity of its own).
    let text = common::sim_text_with(&[
        ("output_scale", "50.0"),
        ("static_force_N", "200.0"),
        ("sigma_hv", "0.0"),
        ("force_rms_N", "1e-30"),
        ("oversample", "2"),
    ]);
    // The force model's dynamics off: its state part C X is zero, only D acts.
    let text = text
        .replace(
            "c = [[-266.2, 153.9, -213.8, 460.7]]",
            "c = [[0.0, 0.0, 0.0, 0.0]]",
        )
        .replace("d = [[0.0]]", "d = [[1.346e5]]");
    let loaded = common::load_text(&text);
    let spec =
        lathe_avc::plant::sim_plant_spec(&loaded.config, 1).unwrap_or_else(|e| panic!("{e}"));
    let d = spec.axes[0].edge_stiffness_n_per_m;
    assert!((d / 6.73e6 - 1.0).abs() < 1e-3, "D = {d}");
    let op = spec.axes[0].operating_probe_m();
    let mut plant = lathe_hal::sim::SimPlant::new(spec);
    plant.step(&[100.0, 0.0]);
    let mut peaks = Vec::new();
    let mut last = [0.0; 3];
    for k in 0..20_000 {
        plant.step(&[0.0, 0.0]);
        let x = plant.displacement_m(0) - op;
        last = [last[1], last[2], x];
        if k > 2 && last[1] > last[0] && last[1] > last[2] && last[1] > 0.0 {
            peaks.push((k, last[1]));
        }
    }
    let (k0, p0) = peaks[2];
    let (k1, p1) = *peaks.last().unwrap_or_else(|| panic!("no peaks"));
    let dt = (k1 - k0) as f64 * 1e-4;
    let rate = (p0 / p1).ln() / dt;
    let want = 10.0 / (2.0 * 0.53);
    assert!(
        (rate / want - 1.0).abs() < 0.02,
        "decay rate {rate:.3} 1/s, want b/(2m) = {want:.3} 1/s (negative damping of a once-per-step stiffness would give {:.1})",
        want - d * 0.5e-4 / 2.0 / (2.0 * 0.53)
    );
}

#[test]
fn the_delay_margin_is_the_extra_delay_the_loop_survives() {
    // The margin from the frequency response, against the loop closed around the exact
    // delayed discretization with that much more delay: stable a little below, unstable a
    // little above.
    for name in ["sim.toml", "lathe-can-sync.toml"] {
        let loaded = common::shipped(name);
        let d = design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
        for axis in &d.axes {
            let m = margins(axis);
            let dm = m
                .delay_margin_s
                .unwrap_or_else(|| panic!("{name}: no delay margin"));
            let delay = axis.delay().delay_s;
            let radius = |extra_s: f64| {
                let p = TruthPerturbation {
                    delay_factor: (delay + extra_s) / delay,
                    ..TruthPerturbation::NOMINAL
                };
                let truth = perturbed_truth(axis, &p, &[]).unwrap_or_else(|e| panic!("{e}"));
                let (a, b, c) = truth.physical();
                spectral_radius(&axis.law().loop_matrix(&a, &b, &c))
                    .unwrap_or_else(|e| panic!("{e}"))
            };
            let (below, above) = (radius(0.9 * dm), radius(1.1 * dm));
            assert!(
                below < 1.0 && above > 1.0,
                "{name} {}: delay margin {:.1} us, spectral radius {below:.5} at 0.9x, {above:.5} at 1.1x",
                axis.name,
                dm * 1e6
            );
        }
    }
}

#[test]
fn the_modulus_margin_is_the_distance_of_the_loop_to_minus_one() {
    // Against a dense sweep of the loop gain, independently of the margins' own grid.
    let loaded = common::default_config();
    let d = design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
    for axis in &d.axes {
        let m = margins(axis);
        let l = LoopGain::new(axis);
        let nyquist = l.nyquist_hz();
        let dense = (1..200_000)
            .map(|i| l.at(i as f64 / 200_000.0 * nyquist))
            .map(|z| (1.0 + z).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(
            m.modulus_margin <= dense * (1.0 + 1e-9) && m.modulus_margin > 0.98 * dense,
            "{}: modulus margin {} vs dense sweep {dense}",
            axis.name,
            m.modulus_margin
        );
        assert!((m.sensitivity_peak_db + 20.0 * m.modulus_margin.log10()).abs() < 1e-12);
    }
}

#[test]
fn design_refuses_a_design_unstable_on_the_screen_and_run_will_not_start_it() {
    // A design that is stable on its model but not on every screen point.
    let text = common::with_line(
        &common::sim_text_with(&[
            ("measurement_noise_m", "1.0e-10"),
            ("displacement_weight_per_m2", "1.0e16"),
        ]),
        "[controller]",
        "actuation_delay_s = 1.0e-4",
    );
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let path = dir.path().join("fragile.toml");
    std::fs::write(&path, &text).unwrap_or_else(|e| panic!("{e}"));
    let loaded = common::load_text(&text);
    let d = design(&loaded.config).unwrap_or_else(|e| panic!("the nominal design must exist: {e}"));
    let robustness = lathe_avc::config_design::Robustness::assess(&d, &loaded.config)
        .unwrap_or_else(|e| panic!("{e}"));
    let unstable = robustness.unstable_points();
    assert!(
        !unstable.is_empty(),
        "the variant must be fragile somewhere"
    );
    let bin = env!("CARGO_BIN_EXE_lathe-avc");
    let out = std::process::Command::new(bin)
        .args(["design", "--config"])
        .arg(&path)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "design must fail on a fragile design"
    );
    assert!(
        stderr.contains("fragile")
            && stderr.contains(unstable[0].split(" (").next().unwrap_or("?")),
        "{stderr}"
    );
    let out = std::process::Command::new(bin)
        .args(["design", "--allow-fragile", "--config"])
        .arg(&path)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.status.success(),
        "--allow-fragile reports without failing"
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("UNSTABLE"));
    let out = std::process::Command::new(bin)
        .args(["run", "--duration-s", "0.5", "--config"])
        .arg(&path)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        out.status.code(),
        Some(1),
        "run refuses to start a fragile design"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("fragile"));
    let out = std::process::Command::new(bin)
        .args(["check", "--config"])
        .arg(&path)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.status.success(), "check says what run would refuse");
}

#[test]
fn over_the_in_memory_bus_an_arrival_amplifier_acts_after_the_bus_times_the_design_models() {
    // configs/lathe-can-sync.toml with an amplifier that applies commands on arrival: the design
    // models TPDO + compute allowance + RPDO + processing (worst-case wire times); the bus
    // emulation takes exactly those times, so the emulator must measure that delay, and the
    // closed loop over the bus must be the simulated backend's with the same delay.
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/lathe-can-sync.toml"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let text = common::with_line(&text, "[can]", "amplifier_apply = \"arrival\"");
    let config = common::load_text(&text);
    let modelled = lathe_avc::actuation_delay::controller_delay(&config.config);
    assert!(modelled.source.contains("arrival"), "{}", modelled.source);
    let d = design(&config.config).unwrap_or_else(|e| panic!("{e}"));
    assert!((d.delay.delay_s - modelled.delay_s).abs() < 1e-15);
    let (mut control, emulator) =
        common::can_loop(&config, 1, lathe_hal::can::DeviceFaults::default(), true);
    let cycles = 8_401_u64;
    for k in 0..cycles {
        control.cycle(k, 0);
    }
    assert_eq!(
        control.state(),
        lathe_control::ControllerState::Running,
        "{:?}",
        control.stats().faults
    );
    let device = emulator.lock().unwrap_or_else(|e| e.into_inner());
    let report = device.report();
    let measured = report.actuation_delay_us;
    assert!(measured.count > 8_000, "{measured:?}");
    assert!(
        (measured.min - modelled.delay_s * 1e6).abs() < 1e-3
            && (measured.max - modelled.delay_s * 1e6).abs() < 1e-3,
        "measured {measured:?} us, modelled {:.3} us",
        modelled.delay_s * 1e6
    );
    let trace: Vec<[f64; 2]> = device.trace().unwrap_or(&[]).to_vec();
    drop(device);
    let rate = config.config.controller.loop_rate_hz;
    let study = lathe_avc::study::run_study(
        &config,
        lathe_avc::study::StudyOptions {
            duration_s: trace.len() as f64 / rate,
            seed: 1,
            cut: None,
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let skip = (study.summary.settle_s * rate) as usize;
    for axis in 0..2 {
        let can: Vec<f64> = trace.iter().map(|x| x[axis]).collect();
        let rms_can = lathe_avc::study::dynamic_rms(&can[skip..]);
        let rms_sim = study.summary.axes[axis].dynamic_displacement_rms_closed_m;
        eprintln!(
            "axis {axis}: arrival mode, delay {:.1} us: RMS over the bus {:.3} nm, simulated {:.3} nm, reduction {:.1} %",
            modelled.delay_s * 1e6,
            rms_can * 1e9,
            rms_sim * 1e9,
            study.summary.axes[axis].reduction_percent
        );
        assert!(
            (rms_can - rms_sim).abs() <= 2e-3 * rms_sim,
            "axis {axis}: {rms_can:e} vs {rms_sim:e}"
        );
    }
}

#[test]
fn the_intersample_cost_is_the_integral_of_the_displacement_over_the_tick() {
    // Against the tool integrated on a fine grid: for random physical states and a random
    // command, [p; u]' W [p; u] = q_x / T int x^2 over the tick, with the delay's two pieces
    // (sim.toml: u[k-1] then u[k] after 30 us; lathe-can-sync.toml: u[k-2] then u[k-1] after 20 us).
    let mut state = 987_654_321_u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for name in ["sim.toml", "lathe-can-sync.toml"] {
        let loaded = common::shipped(name);
        let d = design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
        let axis = &d.axes[0];
        let model = &axis.model;
        let q_x = 1.0;
        let structure = lathe_design::model::coupled_structure(&axis.structure, &axis.force);
        let lathe_avc::config_design::IntersampleWeights { q, s, r } =
            lathe_avc::config_design::intersample_weights(
                model,
                &structure,
                &axis.force,
                true,
                q_x,
            )
            .unwrap_or_else(|e| panic!("{e}"));
        let np = q.nrows();
        let ns = structure.states();
        let delay = axis.delay();
        assert!(delay.has_fraction());
        let nf = model.layout.force.len();
        let past = np - ns - nf;
        let dw = delay.whole_ticks as usize;
        for _ in 0..5 {
            // p = [structure (x, v, ...), X_r (nf), u[k-1], ...], u = u[k].
            let mut p = DMatrix::zeros(np, 1);
            p[(0, 0)] = 1e-7 * rnd();
            p[(1, 0)] = 1e-3 * rnd();
            for j in 0..nf {
                p[(ns + j, 0)] = 1e-7 * rnd();
            }
            for j in 0..past {
                p[(ns + nf + j, 0)] = 50.0 * rnd();
            }
            let u = 50.0 * rnd();
            let w = (p.transpose() * &q * &p)[(0, 0)]
                + 2.0 * (p.transpose() * &s)[(0, 0)] * u
                + r[(0, 0)] * u * u;
            let older = p[(ns + nf + dw, 0)];
            let newer = if dw == 0 { u } else { p[(ns + nf + dw - 1, 0)] };
            let held = -(axis.force.ss.c.clone() * p.view((ns, 0), (nf, 1)))[(0, 0)];
            let mut b_c = DMatrix::zeros(ns, 2);
            b_c.set_column(0, &structure.b_command.column(0));
            b_c.set_column(1, &structure.b_edge.column(0));
            let steps = 20_000;
            let h = delay.tick_s / steps as f64;
            let (phi, gam) =
                lathe_design::linalg::zoh(&structure.a, &b_c, h).unwrap_or_else(|e| panic!("{e}"));
            let mut z = p.rows(0, ns).into_owned();
            let mut sum = 0.0;
            let x = |z: &DMatrix<f64>| (&structure.c_probe * z)[(0, 0)];
            for k in 0..steps {
                let t0 = (k as f64 + 0.5) * h;
                let command = if t0 < delay.fraction_s { older } else { newer };
                let inputs = DMatrix::from_column_slice(2, 1, &[command, held]);
                let z1 = &phi * &z + &gam * inputs;
                sum += 0.5 * (x(&z).powi(2) + x(&z1).powi(2)) * h;
                z = z1;
            }
            let want = q_x / delay.tick_s * sum;
            assert!((w / want - 1.0).abs() < 1e-4, "{name}: {w:e} vs {want:e}");
        }
    }
}

/// The shipped CAN configuration, amplifier applying on arrival, with `controller` lines
/// added, loaded from `dir`.
fn measured_config(
    dir: &std::path::Path,
    controller: &[&str],
) -> Result<lathe_avc::config::LoadedConfig, lathe_avc::config::ConfigError> {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/lathe-can-sync.toml"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut text = common::with_line(&text, "[can]", "amplifier_apply = \"arrival\"");
    for line in controller {
        text = common::with_line(&text, "[controller]", line);
    }
    lathe_avc::config::load_str(&text, "measured.toml", dir)
}

#[test]
fn a_measured_delay_is_the_calibration_runs_p99_plus_the_rpdo_and_the_amplifier() {
    let dir = std::env::temp_dir().join(format!("lathe-avc-measured-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(
        dir.join("summary.json"),
        r#"{"sample_to_command_us": {"p50": 120.0, "p99": 150.0, "max": 400.0, "count": 5000}}"#,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let loaded = measured_config(
        &dir,
        &[
            "actuation_delay_s = \"measured\"",
            "calibration_summary_file = \"summary.json\"",
        ],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let d = design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));
    // 150 us + the FD RPDO (64.6 us) + the amplifier's 20 us.
    assert!(
        (d.delay.delay_s - (150e-6 + 64.6e-6 + 20e-6)).abs() < 0.1e-6,
        "{} s",
        d.delay.delay_s
    );
    assert!(
        d.delay.source.contains("measured") && d.delay.source.contains("summary.json"),
        "{}",
        d.delay.source
    );
    // A summary without the measurement (a sim run) is refused, naming the key.
    std::fs::write(dir.join("sim.json"), r#"{"cycles": 10}"#).unwrap_or_else(|e| panic!("{e}"));
    let e = measured_config(
        &dir,
        &[
            "actuation_delay_s = \"measured\"",
            "calibration_summary_file = \"sim.json\"",
        ],
    )
    .err()
    .unwrap_or_else(|| panic!("a summary without sample_to_command_us loaded"))
    .to_string();
    assert!(
        e.contains("calibration_summary_file") && e.contains("sample_to_command_us"),
        "{e}"
    );
    // Without the file key.
    let e = measured_config(&dir, &["actuation_delay_s = \"measured\""])
        .err()
        .unwrap_or_else(|| panic!("measured without a summary loaded"))
        .to_string();
    assert!(e.contains("calibration_summary_file"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_measured_delay_is_refused_where_the_amplifier_applies_at_sync() {
    let text = common::with_line(
        &std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/lathe-can-sync.toml"),
        )
        .unwrap_or_else(|e| panic!("{e}")),
        "[controller]",
        "actuation_delay_s = \"measured\"\ncalibration_summary_file = \"x.json\"",
    );
    let e = lathe_avc::config::load_str(&text, "x.toml", std::path::Path::new("/nonexistent"))
        .err()
        .unwrap_or_else(|| panic!("loaded"))
        .to_string();
    assert!(e.contains("cannot read the calibration summary"), "{e}");
}
