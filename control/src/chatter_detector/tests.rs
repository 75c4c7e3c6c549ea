use super::*;
use std::f64::consts::PI;

const FS: f64 = 10_000.0;

fn settings() -> ChatterSettings {
    ChatterSettings {
        sample_rate_hz: FS,
        band_low_hz: 500.0,
        band_high_hz: 4000.0,
        window_s: 0.01,
        baseline_s: 2.0,
        long_baseline_s: 2.0,
        enter_ratio: 4.0,
        exit_ratio: 2.0,
        floor_rms_m: 0.5e-9,
        ceiling_rms_m: 1e-6,
        speed_tolerance: 0.06,
        harmonic_min_correlation: 0.8,
    }
}

/// Gaussian samples (xorshift and Box-Muller: no random crate on the control side).
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn gaussian(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
    }
}

/// A spindle at `rpm`: its first 120 harmonics at 10 nm each (runout and forced vibration far
/// above the noise, a third of them in the chatter band), 1 nm of white noise.
fn spindle(rpm: f64) -> impl FnMut(f64) -> f64 {
    let f = rpm / 60.0;
    let mut noise = Noise(0x9e37_79b9_7f4a_7c15);
    move |t| {
        let harmonics: f64 = (1..=120)
            .map(|k| 10e-9 * (2.0 * PI * f * k as f64 * t + 0.7 * k as f64).sin())
            .sum();
        harmonics + 1e-9 * noise.gaussian()
    }
}

/// Runs `d` over `seconds` of `signal` on both axes; the first sample detected and its status.
fn run(
    d: &mut ChatterDetector,
    seconds: f64,
    mut signal: impl FnMut(f64) -> f64,
) -> Option<(f64, ChatterStatus)> {
    let mut first = None;
    for k in 0..(seconds * FS) as usize {
        let x = signal(k as f64 / FS);
        let s = d.update([x, x]);
        if first.is_none() && s[0].detected {
            first = Some((k as f64 / FS, s[0]));
        }
    }
    first
}

/// A tone at `hz` switched on at `t0_s` from 1 pm, growing by e^(rate t) to a 1 um limit
/// cycle.
fn growing(hz: f64, t0_s: f64, rate: f64) -> impl Fn(f64) -> f64 {
    move |t| {
        if t < t0_s {
            0.0
        } else {
            (1e-12 * (rate * (t - t0_s)).exp()).min(1e-6) * (2.0 * PI * hz * t).sin()
        }
    }
}

#[test]
fn spindle_harmonics_and_noise_are_not_chatter() {
    let mut d = ChatterDetector::new(settings(), 1500.0).unwrap();
    let first = run(&mut d, 10.0, spindle(1500.0));
    assert!(first.is_none(), "{first:?}");
    // The harmonics were taken out: what is left is near the noise, not their 39 nm RMS.
    let s = d.status()[0];
    assert!(s.severity < 1.5, "{s:?}");
}

#[test]
fn a_growing_tone_off_the_harmonics_is_chatter_at_its_frequency() {
    let mut d = ChatterDetector::new(settings(), 1500.0).unwrap();
    let mut base = spindle(1500.0);
    // 837 Hz = 33.48 spindle orders; growing 20 per second from 1 pm at 4 s.
    let tone = growing(837.0, 4.0, 20.0);
    let first = run(&mut d, 6.0, |t| base(t) + tone(t));
    let (t, s) = first.expect("the growing tone was not detected");
    // At the threshold the noise (a sixteenth of the power, centred higher) pulls the
    // pulse-pair estimate up by ~20 %.
    assert!((s.frequency_hz - 837.0).abs() < 250.0, "{s:?}");
    // The tone's RMS reaches 4x the residual's ~0.85 nm noise (the band's share of 1 nm white)
    // at 3.4 nm, amplitude 4.8 nm, e^(20 (t - 4)) = 4800: t = 4.42 s.
    assert!((4.3..4.55).contains(&t), "detected at {t} s: {s:?}");
    // By the end, the frequency is the tone's within a few Hz.
    assert!(
        (d.status()[0].frequency_hz - 837.0).abs() < 3.0,
        "{:?}",
        d.status()
    );
    assert!(d.status()[0].since_s == Some(t + 1.0 / FS));
}

#[test]
fn a_long_baseline_arms_the_verdicts_as_early_as_the_shipped_one() {
    // A minute's baseline goes on learning for a minute, but the verdicts count from 2.5 s on:
    // the same tone is declared when it is with a 2 s baseline.
    let s = ChatterSettings {
        baseline_s: 60.0,
        long_baseline_s: 60.0,
        ..settings()
    };
    let mut d = ChatterDetector::new(s, 1500.0).unwrap();
    let mut base = spindle(1500.0);
    let tone = growing(837.0, 4.0, 20.0);
    let (t, s) = run(&mut d, 6.0, |t| base(t) + tone(t)).expect("not declared");
    assert!((4.3..4.55).contains(&t), "detected at {t} s: {s:?}");
}

#[test]
fn a_configured_speed_5_percent_off_is_refined_from_the_harmonics() {
    let mut d = ChatterDetector::new(settings(), 1425.0).unwrap();
    let mut base = spindle(1500.0);
    let tone = growing(837.0, 4.0, 20.0);
    let first = run(&mut d, 6.0, |t| base(t) + tone(t));
    assert!(d.speed_refined());
    let rpm = d.spindle_speed_rpm();
    assert!((rpm / 1500.0 - 1.0).abs() < 1e-3, "{rpm}");
    let (t, s) = first.expect("not detected");
    // Later than with the speed told right: the refined period is held within 1e-4 of the
    // estimate, so the highest harmonics leak a little into the baseline. The speed was not
    // pulled by the tone on its way up (it is held above the exit level).
    assert!((4.3..4.7).contains(&t), "detected at {t} s: {s:?}");
}

#[test]
fn without_the_refinement_the_harmonics_5_percent_off_mask_the_tone() {
    // The negative control of the test above: searching no lag but the set one, the harmonics
    // stay in, the baseline learns their 39 nm and the same tone, stopped at 10 nm, is lost.
    let s = ChatterSettings {
        speed_tolerance: 0.0,
        ..settings()
    };
    let mut d = ChatterDetector::new(s, 1425.0).unwrap();
    let mut base = spindle(1500.0);
    let tone = growing(837.0, 4.0, 20.0);
    let first = run(&mut d, 6.0, |t| base(t) + tone(t).clamp(-10e-9, 10e-9));
    assert!(!d.speed_refined());
    assert!(first.is_none(), "{first:?}");
}

#[test]
fn an_episode_ends_below_the_exit_ratio() {
    let mut d = ChatterDetector::new(settings(), 3000.0).unwrap();
    let mut noise = Noise(7);
    let burst = |t: f64| {
        if (3.0..3.5).contains(&t) {
            50e-9 * (2.0 * PI * 1210.0 * t).sin()
        } else {
            0.0
        }
    };
    let mut episodes = 0;
    let mut was = false;
    for k in 0..(5.0 * FS) as usize {
        let t = k as f64 / FS;
        let s = d.update([2e-9 * noise.gaussian() + burst(t), 0.0]);
        if s[0].detected && !was {
            episodes += 1;
        }
        was = s[0].detected;
    }
    assert_eq!(episodes, 1);
    assert!(!d.status()[0].detected);
    assert!(!d.status()[1].detected, "a quiet axis stays quiet");
}

#[test]
fn settings_that_cannot_work_are_refused() {
    for bad in [
        ChatterSettings {
            band_high_hz: 4800.0,
            ..settings()
        },
        ChatterSettings {
            exit_ratio: 5.0,
            ..settings()
        },
        ChatterSettings {
            window_s: 3.0,
            ..settings()
        },
        ChatterSettings {
            floor_rms_m: 0.0,
            ..settings()
        },
        ChatterSettings {
            long_baseline_s: 1.0,
            ..settings()
        },
    ] {
        assert!(ChatterDetector::new(bad, 1500.0).is_err(), "{bad:?}");
    }
}

/// A lightly damped mode under white force, as the passive tool's near its limit: 840 Hz,
/// damping ratio 0.02 % (its envelope's correlation time 1 / (zeta w), about 1 s), 9.66 nm RMS.
fn ringing(seed: u64) -> impl FnMut() -> f64 {
    random_mode(840.0, 0.0002, 9.664e-9, seed)
}

/// The least of the detector's reference (its baselines' larger mean square) over the chatter
/// energy's mean, over 10 minutes of `ringing` from the first minute on.
fn least_reference(long_baseline_s: f64, seed: u64) -> f64 {
    let s = ChatterSettings {
        baseline_s: 5.0,
        long_baseline_s,
        ..settings()
    };
    let mut d = ChatterDetector::new(s, 1500.0).unwrap();
    let mut signal = ringing(seed);
    let (mut least, mut energy, mut n) = (f64::INFINITY, 0.0, 0.0);
    for k in 0..(660.0 * FS) as usize {
        d.update([signal(); 2]);
        if k >= (60.0 * FS) as usize {
            let a = &d.axes[0];
            energy += a.energy_m2;
            n += 1.0;
            least = least.min(a.reference_m2(d.settings()));
        }
    }
    least / (energy / n)
}

#[test]
fn a_long_baseline_keeps_a_lightly_damped_cuts_reference_from_dipping() {
    // A stable response this lightly damped is quiet for seconds at a time: a 5 s mean of its
    // power dips below half of the true one, and 4.5 times the RMS it gives is then only 3.2
    // times the true RMS (an exceedance of e^-10 per correlation time, not e^-20). With a 30 s
    // baseline beside it, the reference stays above 0.55 of the true mean.
    for seed in [1, 2] {
        let (short, both) = (least_reference(5.0, seed), least_reference(30.0, seed));
        let line =
            format!("seed {seed}: least reference 5 s alone {short:.2}, with 30 s {both:.2}");
        eprintln!("{line}");
        assert!(short < 0.5 && both > 0.55, "{line}");
    }
}

/// Narrow-band random vibration: unit white noise through a resonator at `hz` with damping
/// `zeta`, scaled to `rms_m`.
fn random_mode(hz: f64, zeta: f64, rms_m: f64, seed: u64) -> impl FnMut() -> f64 {
    let w = 2.0 * PI * hz / FS;
    let r = (-zeta * w).exp();
    let (a1, a2) = (2.0 * r * w.cos(), -r * r);
    // The stationary variance of y = a1 y' + a2 y'' + e for unit e.
    let var = (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2).powi(2) - a1 * a1));
    let scale = rms_m / var.sqrt();
    let (mut y1, mut y2, mut noise) = (0.0, 0.0, Noise(seed));
    move || {
        let y = a1 * y1 + a2 * y2 + noise.gaussian();
        (y2, y1) = (y1, y);
        scale * y
    }
}

/// A fast spindle as the simulated lathe has it at 6000 rev/min: its low band holds only the
/// first two orders (100 and 200 Hz), beside random machine modes of their size, so its
/// correlation one revolution back sits near the threshold and its peak wanders; the orders
/// until `orders_until_s`.
fn fast_spindle(orders_until_s: f64) -> impl FnMut(f64) -> f64 {
    let mut bed = random_mode(48.0, 0.03, 20e-9, 11);
    let mut slide = random_mode(160.0, 0.02, 10e-9, 12);
    let mut noise = Noise(13);
    move |t| {
        let w = 2.0 * PI * 100.0 * t;
        let on = f64::from(u8::from(t < orders_until_s));
        on * (100e-9 * (w + 0.3).sin() + 30e-9 * (2.0 * w + 1.1).sin())
            + bed()
            + slide()
            + 1e-9 * noise.gaussian()
    }
}

#[test]
fn a_wandering_refinement_neither_keeps_the_verdicts_waiting_nor_loses_a_tone() {
    // Told 5 % off. Each refinement that moved the comb's period made the verdicts wait for it
    // to learn again: the peak wandered by 0.5 % between refinements, flipped between the
    // refined and the set speed, and the detector never armed.
    let mut d = ChatterDetector::new(settings(), 6300.0).unwrap();
    let mut base = fast_spindle(f64::INFINITY);
    let tone = growing(837.0, 8.0, 20.0);
    let (mut armed, mut samples) = (0usize, 0usize);
    let mut first = None;
    for k in 0..(10.0 * FS) as usize {
        let t = k as f64 / FS;
        let s = d.update([base(t) + tone(t); 2]);
        if (3.0..8.0).contains(&t) {
            samples += 1;
            armed += usize::from(s[0].severity > 0.0);
        }
        if first.is_none() && s[0].detected {
            first = Some(t);
        }
    }
    assert!(
        armed as f64 > 0.99 * samples as f64,
        "armed {armed} of {samples}"
    );
    assert!(d.speed_refined());
    let rpm = d.spindle_speed_rpm();
    assert!((rpm / 6000.0 - 1.0).abs() < 5e-3, "{rpm}");
    let t = first.expect("the tone was not detected");
    assert!((8.3..8.6).contains(&t), "detected at {t} s");
}

#[test]
fn a_refined_speed_outlasts_a_fade_of_its_harmonics_and_is_given_back_when_they_stay_gone() {
    // The fast spindle's orders vanish at 6 s (its random machine modes go on): the refined
    // speed is held through a fade of a few seconds, then the set one is taken back.
    let mut d = ChatterDetector::new(settings(), 6300.0).unwrap();
    let mut spindle = fast_spindle(6.0);
    let mut changes = 0;
    let mut refined = false;
    let at = |d: &ChatterDetector, t: f64| (t, d.speed_refined(), d.spindle_speed_rpm());
    let mut seen = Vec::new();
    for k in 0..(16.0 * FS) as usize {
        let t = k as f64 / FS;
        d.update([spindle(t); 2]);
        if d.speed_refined() != refined {
            refined = d.speed_refined();
            changes += 1;
        }
        if [5.9, 9.0, 15.9].iter().any(|s| (t - s).abs() < 0.5 / FS) {
            seen.push(at(&d, t));
        }
    }
    assert_eq!(seen.len(), 3, "{seen:?}");
    let near = |rpm: f64, want: f64| (rpm / want - 1.0).abs() < 5e-3;
    assert!(
        seen[0].1 && near(seen[0].2, 6000.0),
        "refined before the fade: {seen:?}"
    );
    assert!(
        seen[1].1 && near(seen[1].2, 6000.0),
        "held 3 s into it: {seen:?}"
    );
    assert!(!seen[2].1 && seen[2].2 == 6300.0, "given back: {seen:?}");
    assert_eq!(changes, 2, "taken once, given back once: {seen:?}");
}
