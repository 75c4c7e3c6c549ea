//! The simulated lathe plant against physics it must reproduce: the static deflection under the
//! static cutting force, the microhardness process of section 2, the probe's noise model, the
//! machine modes' RMS, the spindle's orders, reproducibility.

use crate::common;

use lathe_avc::config::{LoadedConfig, load_str};
use lathe_avc::plant::{Cut, Spindle, sim_plant_spec, sim_plant_spec_cutting, sim_plant_spec_for};
use lathe_avc::study::{dynamic_rms, mean};
use lathe_hal::sim::SimPlant;
use std::path::Path;

fn passive(
    config: &LoadedConfig,
    seed: u64,
    ticks: usize,
) -> (SimPlant, Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let spec = sim_plant_spec(&config.config, seed).unwrap_or_else(|e| panic!("{e}"));
    let mut plant = SimPlant::new(spec);
    let (mut x, mut f) = (Vec::with_capacity(ticks), Vec::with_capacity(ticks));
    for _ in 0..ticks {
        plant.step(&[0.0, 0.0]);
        let t = plant.last_truth();
        x.push([t[0].displacement_m, t[1].displacement_m]);
        f.push([t[0].cutting_force_n, t[1].cutting_force_n]);
    }
    (plant, x, f)
}

fn column(v: &[[f64; 2]], i: usize) -> Vec<f64> {
    v.iter().map(|r| r[i]).collect()
}

/// No machine modes, no hardness scatter: only the static force remains.
fn quiet(extra: &[(&str, &str)]) -> LoadedConfig {
    let mut text = common::classic(include_str!("../../configs/sim.toml"));
    // Drop every machine mode.
    while let Some(start) = text.find("[[axes.") {
        let end = text[start..]
            .find("force_rms_N")
            .map(|i| start + i)
            .unwrap_or(text.len());
        let end = text[end..].find('\n').map_or(text.len(), |i| end + i + 1);
        text.replace_range(start..end, "");
    }
    text = text.replace("sigma_hv = 4.0", "sigma_hv = 0.0");
    for (from, to) in extra {
        assert!(text.contains(from), "{from}");
        text = text.replace(from, to);
    }
    load_str(&text, "quiet.toml", Path::new("configs")).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn static_deflection_is_force_over_tool_stiffness() {
    // The force model works about the operating point x_op = -F0 / k, where its dynamic force
    // is zero: at rest the tool sits there, with or without the force acting back on it.
    let c = quiet(&[]);
    let (_, x, f) = passive(&c, 1, 40_000);
    for (axis, f0) in [(0, 8.0), (1, 16.0)] {
        let tail = &column(&x, axis)[30_000..];
        let want = -f0 / 14.6e6;
        assert!(
            (mean(tail) / want - 1.0).abs() < 1e-3,
            "axis {axis}: {} vs {want}",
            mean(tail)
        );
        assert!(
            (mean(&column(&f, axis)[30_000..]) / f0 - 1.0).abs() < 1e-4,
            "the cutting force is the static force"
        );
    }
}

#[test]
fn a_push_into_the_cut_raises_the_force_by_the_cutting_stiffness() {
    // With the force acting back, a steady actuator force F moves the tool by F / (k + k_c)
    // and the cutting force by k_c F / (k + k_c) (k_c = 1.346e5 N/m radial).
    let c = quiet(&[]);
    let spec = sim_plant_spec(&c.config, 1).unwrap_or_else(|e| panic!("{e}"));
    let mut plant = SimPlant::new(spec);
    let push = 50.0;
    let (mut x, mut f) = (Vec::new(), Vec::new());
    for _ in 0..40_000 {
        plant.step(&[push, 0.0]);
        x.push(plant.last_truth()[0].displacement_m);
        f.push(plant.last_truth()[0].cutting_force_n);
    }
    let (k, k_c) = (14.6e6, 1.3460e5);
    let dx = mean(&x[30_000..]) - (-8.0 / k);
    assert!((dx / (push / (k + k_c)) - 1.0).abs() < 2e-3, "{dx}");
    assert!(((mean(&f[30_000..]) - 8.0) / (k_c * push / (k + k_c)) - 1.0).abs() < 5e-3);
}

#[test]
fn without_feedback_a_push_moves_the_tool_by_force_over_tool_stiffness() {
    let c = quiet(&[(
        "cutting_force_feedback = true ",
        "cutting_force_feedback = false",
    )]);
    let spec = sim_plant_spec(&c.config, 1).unwrap_or_else(|e| panic!("{e}"));
    let mut plant = SimPlant::new(spec);
    let mut x = Vec::new();
    for _ in 0..40_000 {
        plant.step(&[50.0, 0.0]);
        x.push(plant.last_truth()[0].displacement_m);
    }
    let want = (50.0 - 8.0) / 14.6e6;
    assert!(
        (mean(&x[30_000..]) / want - 1.0).abs() < 1e-3,
        "{}",
        mean(&x[30_000..])
    );
}

#[test]
fn microhardness_force_is_held_per_sample_with_the_eq17_scatter() {
    // Force model off (output_scale 0): the cutting force is F0 h / mu, h held per sample.
    let c = common::sim_with(&[("output_scale", "0.0")]);
    let spec = sim_plant_spec(&c.config, 3).unwrap_or_else(|e| panic!("{e}"));
    let (sigma_s, hold_s, tick_s) = (
        spec.microhardness.sigma_s_hv,
        spec.microhardness.hold_s,
        spec.tick_s,
    );
    assert!((hold_s - 60.0 / (2200.0 * 100.0)).abs() < 1e-15);
    let (_, _, f) = passive(&c, 3, 400_000);
    let radial = column(&f, 0);
    // Mean F0, relative scatter sigma_s / mu (sample means are N(mu, sigma_s^2)); ~14700 samples.
    // The trace is the mean over each tick, and a tick that straddles two samples averages them:
    // for a value held H ticks that leaves a variance fraction 1 - 1/(3H).
    let rel_sigma = dynamic_rms(&radial) / 8.0;
    let hold_ticks = hold_s / tick_s;
    let want = sigma_s / 107.0 * (1.0 - 1.0 / (3.0 * hold_ticks)).sqrt();
    assert!(
        (mean(&radial) / 8.0 - 1.0).abs() < 3.0 * want / 14_000f64.sqrt() + 1e-9,
        "mean {}",
        mean(&radial)
    );
    assert!(
        (rel_sigma / want - 1.0).abs() < 0.03,
        "relative scatter {rel_sigma} vs {want}"
    );
    // Tangential sees the same hardness: the same relative force.
    let tangential = column(&f, 1);
    for k in (0..radial.len()).step_by(997) {
        assert!((radial[k] / 8.0 - tangential[k] / 16.0).abs() < 1e-12);
    }
    // Piecewise constant: a sample boundary at a tick start changes one tick's mean, one inside a
    // tick (3 in 4 of them, with 4 truth steps per tick) changes that tick's and the next's:
    // 1.75 changes per boundary.
    let changes = radial.windows(2).filter(|w| w[0] != w[1]).count() as f64;
    let boundaries = radial.len() as f64 * tick_s / hold_s;
    assert!(
        (changes / boundaries / 1.75 - 1.0).abs() < 0.03,
        "{changes} changes, ~{boundaries} sample boundaries"
    );
}

#[test]
fn machine_modes_reach_their_configured_rms() {
    // Radial modes: 1.5, 0.8 and 0.3 N RMS, independent: sqrt(sum of squares) = 1.726 N.
    let c = common::default_config();
    let spec = sim_plant_spec(&c.config, 5).unwrap_or_else(|e| panic!("{e}"));
    let mut plant = SimPlant::new(spec);
    let mut base = Vec::new();
    for _ in 0..200_000 {
        plant.step(&[0.0, 0.0]);
        base.push(plant.last_truth()[0].base_force_n);
    }
    let rms = dynamic_rms(&base[20_000..]);
    // 18 s of a 48 Hz mode with 3 % damping: about 80 correlation times, so ~10 % spread.
    assert!((rms / 1.726 - 1.0).abs() < 0.2, "base force RMS {rms}");
}

/// The base force's amplitude and phase (of sin) at `hz` over `seconds` from `skip_s`, from the
/// truth's tick means.
fn tone(plant: &mut SimPlant, hz: f64, skip_s: f64, seconds: f64) -> (f64, f64) {
    let tick_s = plant.spec().tick_s;
    let (mut s, mut c, mut n) = (0.0, 0.0, 0.0);
    while plant.time_s() < skip_s + seconds {
        // The truth's mean over the tick, centred half a tick after the tick's start.
        let t = plant.time_s() + 0.5 * tick_s;
        plant.step(&[0.0, 0.0]);
        if t > skip_s {
            let f = plant.last_truth()[0].base_force_n;
            let w = std::f64::consts::TAU * hz * t;
            (s, c, n) = (s + f * w.sin(), c + f * w.cos(), n + 1.0);
        }
    }
    // The truth's tick mean of a tone held at its substeps' midpoints is the tone at the tick's
    // centre times the mean of cos(w offset) over those midpoints (0.989 at 843 Hz, 4 substeps).
    let m = plant.spec().oversample;
    let h = tick_s / f64::from(m);
    let hold = (0..m)
        .map(|j| (std::f64::consts::TAU * hz * (f64::from(j) + 0.5 - 0.5 * f64::from(m)) * h).cos())
        .sum::<f64>()
        / f64::from(m);
    ((s * s + c * c).sqrt() * 2.0 / n / hold, c.atan2(s))
}

/// [`quiet`] with sim-spindle.toml's radial orders alone (no machine modes): order 1 at 0.5 N
/// scaling with the square of the speed, order 2 at 0.2 N, order 23 at 0.03 N, at 2200 rev/min.
fn with_radial_orders() -> lathe_avc::config::Config {
    let text = include_str!("../../configs/sim-spindle.toml");
    let radial = &text[text
        .find("[[axes.radial.spindle_order]]")
        .expect("shipped orders")..];
    let radial = &radial[..radial.find("[[axes.tangential.").expect("tangential after")];
    let mut config = quiet(&[]).config;
    let orders: toml::Table =
        toml::from_str(&radial.replace("[[axes.radial.", "[[")).expect("toml");
    config.axes.radial.spindle_orders = orders["spindle_order"].clone().try_into().expect("orders");
    assert_eq!(config.axes.radial.spindle_orders.len(), 3);
    config
}

#[test]
fn a_spindle_order_is_a_tone_at_its_order_of_the_speed_that_scales_with_its_exponent() {
    let config = with_radial_orders();
    let f1 = 2200.0 / 60.0;
    let at = |cut: &Cut, seed: u64| {
        SimPlant::new(sim_plant_spec_cutting(&config, seed, cut).unwrap_or_else(|e| panic!("{e}")))
    };
    let configured = Cut::configured(&config);
    // 3 s: a whole number of revolutions is not needed, the other orders are far in frequency.
    let (a1, p1) = tone(&mut at(&configured, 1), f1, 0.1, 3.0);
    let (a2, _) = tone(&mut at(&configured, 1), 2.0 * f1, 0.1, 3.0);
    let (a23, _) = tone(&mut at(&configured, 1), 23.0 * f1, 0.1, 3.0);
    assert!((a1 / 0.5 - 1.0).abs() < 2e-3, "order 1: {a1} N");
    assert!((a2 / 0.2 - 1.0).abs() < 2e-3, "order 2: {a2} N");
    assert!((a23 / 0.03 - 1.0).abs() < 2e-3, "order 23: {a23} N");
    // Nothing between the orders (1.5 x the speed).
    let (between, _) = tone(&mut at(&configured, 1), 1.5 * f1, 0.1, 3.0);
    assert!(between < 0.005, "{between} N at 1.5 orders");
    // Another seed, another angle of the spindle; the same seed, the same.
    let (_, p1_again) = tone(&mut at(&configured, 1), f1, 0.1, 3.0);
    let (_, p1_other) = tone(&mut at(&configured, 2), f1, 0.1, 3.0);
    assert_eq!(p1.to_bits(), p1_again.to_bits());
    assert!((p1 - p1_other).abs() > 1e-3, "{p1} {p1_other}");
    // At twice the speed: order 1 at 4 times its force (the exponent 2), order 2 as it was,
    // each at twice its frequency.
    let fast = Cut {
        spindle_speed_rpm: 4400.0,
        ..configured
    };
    let (a1_fast, _) = tone(&mut at(&fast, 1), 2.0 * f1, 0.1, 3.0);
    let (a2_fast, _) = tone(&mut at(&fast, 1), 4.0 * f1, 0.1, 3.0);
    assert!(
        (a1_fast / 2.0 - 1.0).abs() < 2e-3,
        "order 1 at 4400: {a1_fast} N"
    );
    assert!(
        (a2_fast / 0.2 - 1.0).abs() < 2e-3,
        "order 2 at 4400: {a2_fast} N"
    );
    // The spindle stopped: no order at all.
    let mut stopped = SimPlant::new(
        sim_plant_spec_for(&config, 1, Spindle::Stopped).unwrap_or_else(|e| panic!("{e}")),
    );
    for _ in 0..1000 {
        stopped.step(&[0.0, 0.0]);
        assert_eq!(stopped.last_truth()[0].base_force_n, 0.0);
    }
}

#[test]
fn a_wandering_spindle_keeps_its_orders_force_but_smears_their_lines() {
    // sim-spindle.toml's wander (0.2 % RMS, 0.5 s) against the held speed, over four 5 s
    // blocks: the orders' RMS stays sqrt((0.5^2 + 0.2^2 + 0.03^2) / 2) = 0.381 N, but order
    // 23's line (843 Hz, moving by 1.7 Hz RMS) no longer holds its phase over a block.
    let shipped = common::shipped("sim-spindle.toml").config.sim;
    assert_eq!(shipped.spindle_speed_wander, 0.002);
    let held = with_radial_orders();
    let mut wandering = held.clone();
    wandering.sim.spindle_speed_wander = shipped.spindle_speed_wander;
    wandering.sim.spindle_speed_wander_s = shipped.spindle_speed_wander_s;
    let f23 = 23.0 * 2200.0 / 60.0;
    let blocks = |config: &lathe_avc::config::Config| {
        let cut = Cut::configured(config);
        let spec = sim_plant_spec_cutting(config, 1, &cut).unwrap_or_else(|e| panic!("{e}"));
        let mut plant = SimPlant::new(spec);
        let mut square = 0.0;
        let mut lines = Vec::new();
        for block in 0..4 {
            let start = f64::from(block) * 5.0;
            let (a, _) = tone(&mut plant, f23, start, 5.0);
            lines.push(a);
        }
        // The RMS over a fresh run of the same 20 s.
        let mut plant = SimPlant::new(
            sim_plant_spec_cutting(config, 1, &cut).unwrap_or_else(|e| panic!("{e}")),
        );
        let ticks = (20.0 / plant.spec().tick_s) as usize;
        for _ in 0..ticks {
            plant.step(&[0.0, 0.0]);
            square += plant.last_truth()[0].base_force_n.powi(2);
        }
        ((square / ticks as f64).sqrt(), lines)
    };
    let (rms_held, lines_held) = blocks(&held);
    let (rms_wandering, lines_wandering) = blocks(&wandering);
    let want = ((0.25f64 + 0.04 + 0.0009) / 2.0).sqrt();
    assert!((rms_held / want - 1.0).abs() < 0.01, "{rms_held} N");
    assert!(
        (rms_wandering / want - 1.0).abs() < 0.01,
        "{rms_wandering} N"
    );
    for a in &lines_held {
        assert!((a / 0.03 - 1.0).abs() < 0.01, "held: {lines_held:?}");
    }
    let mean = lines_wandering.iter().sum::<f64>() / 4.0;
    assert!(mean < 0.5 * 0.03, "wandering: {lines_wandering:?}");
}

#[test]
fn probe_noise_is_within_ten_percent_plus_floor() {
    let c = quiet(&[]);
    let spec = sim_plant_spec(&c.config, 9).unwrap_or_else(|e| panic!("{e}"));
    let mut plant = SimPlant::new(spec);
    for _ in 0..30_000 {
        plant.step(&[0.0, 0.0]);
    }
    let x = plant.displacement_m(0);
    let mut err = Vec::new();
    for _ in 0..20_000 {
        err.push(plant.probe(0).displacement_m - x);
    }
    // Uniform +/-10 % of |x| (std 0.1|x|/sqrt(3)) plus 2 nm Gaussian, quantized to 1 nm.
    let want = ((0.1 * x.abs()).powi(2) / 3.0 + 2e-9_f64.powi(2) + 1e-18 / 12.0).sqrt();
    assert!(
        (dynamic_rms(&err) / want - 1.0).abs() < 0.05,
        "{} vs {want}",
        dynamic_rms(&err)
    );
    assert!(
        mean(&err).abs() < 4.0 * want / 20_000f64.sqrt() + 0.5e-9,
        "zero mean: {}",
        mean(&err)
    );
    let worst = err.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
    assert!(
        worst < 0.1 * x.abs() + 6.0 * 2e-9 + 1e-9,
        "bounded: {worst}"
    );
}

#[test]
fn same_seed_same_bits_other_seed_other_bits() {
    let c = common::default_config();
    let (_, a, _) = passive(&c, 42, 5_000);
    let (_, b, _) = passive(&c, 42, 5_000);
    let (_, other, _) = passive(&c, 43, 5_000);
    assert!(
        a.iter()
            .zip(&b)
            .all(|(p, q)| p[0].to_bits() == q[0].to_bits() && p[1].to_bits() == q[1].to_bits())
    );
    assert!(a.iter().zip(&other).any(|(p, q)| p[0] != q[0]));
}
