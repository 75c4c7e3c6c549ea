//! Tests of the microhardness model (paper section 2): the sample shape function `W(r)` and
//! the variance ratio of eq. 16, checked against exact identities, an exact small-`r`
//! polynomial, a known constant, Monte Carlo, and the limits of the correlation length.

use std::f64::consts::PI;

use lathe_design::microhardness::{
    Correlation, MicrohardnessError, SampleGeometry, sample_hold_time_s, shape_function,
    variance_ratio,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn boxed(length_m: f64, feed_m: f64, depth_m: f64) -> SampleGeometry {
    SampleGeometry {
        length_m,
        feed_m,
        depth_m,
    }
}

/// The paper's cut (section 5: feed 0.05 mm, depth 0.4 mm) on a 50 mm bar, 60 samples/rev:
/// 2.6 mm x 50 um x 400 um, an aspect ratio of 52.
fn paper_box() -> SampleGeometry {
    SampleGeometry::from_cutting(50e-3, 50e-6, 0.4e-3, 60).expect("valid cut")
}

/// Shapes tested: cube, moderate brick, the paper's sample, a needle (aspect ratio 1000).
fn shapes() -> Vec<(&'static str, SampleGeometry)> {
    vec![
        ("cube", boxed(1.0, 1.0, 1.0)),
        ("brick", boxed(5.0, 1.0, 2.0)),
        ("paper", paper_box()),
        ("needle", boxed(50e-3, 50e-6, 100e-6)),
    ]
}

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre recurrence).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 0.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// `E[g(|X - X'|)] = (4 pi / V) int g(r) r^2 W(r) dr`, by composite Gauss-Legendre between
/// the box's kinks (a test-side quadrature independent of the library's adaptive one).
fn distance_mean(geom: &SampleGeometry, g: impl Fn(f64) -> f64) -> f64 {
    let (a, b, c) = (geom.length_m, geom.feed_m, geom.depth_m);
    let mut cuts = vec![
        0.0,
        a,
        b,
        c,
        a.hypot(b),
        a.hypot(c),
        b.hypot(c),
        geom.diagonal_m(),
    ];
    // Octaves from the shortest side keep the long tail of a needle resolved.
    let mut x = a.min(b).min(c);
    while x < geom.diagonal_m() {
        cuts.push(x);
        x *= 2.0;
    }
    cuts.sort_by(f64::total_cmp);
    let rule = gauss_legendre(20);
    let mut sum = 0.0;
    for w in cuts.windows(2) {
        let pieces = 16;
        let h = (w[1] - w[0]) / pieces as f64;
        for k in 0..pieces {
            let mid = w[0] + (k as f64 + 0.5) * h;
            for &(x, wt) in &rule {
                let r = mid + 0.5 * h * x;
                sum += 0.5 * h * wt * g(r) * r * r * shape_function(geom, r);
            }
        }
    }
    4.0 * PI * sum / geom.volume_m3()
}

#[test]
fn shape_function_is_one_at_zero() {
    for (name, g) in shapes() {
        assert_eq!(shape_function(&g, 0.0), 1.0, "{name}");
        assert_eq!(shape_function(&g, g.diagonal_m() * 1.0001), 0.0, "{name}");
    }
}

#[test]
fn shell_volume_integrates_to_the_sample_volume() {
    for (name, g) in shapes() {
        let integral = distance_mean(&g, |_| 1.0);
        println!("{name}: int 4 pi r^2 W dr / V = {integral:.15}");
        assert!((integral - 1.0).abs() < 1e-9, "{name}: {integral}");
    }
}

/// For `r` up to the shortest side no shell is clipped by two opposite faces, and expanding
/// `prod (a_i - r |w_i|)` over the sphere gives the exact cubic
/// `W = 1 - S r / (4 V) + 2 (a + b + c) r^2 / (3 pi V) - r^3 / (4 pi V)`;
/// its linear term is the small-`r` slope `-S / (4 V)` of the spec.
#[test]
fn small_r_shape_function_is_the_exact_cubic() {
    for (name, g) in shapes() {
        let v = g.volume_m3();
        let s = g.surface_m2();
        let perimeter = g.length_m + g.feed_m + g.depth_m;
        let shortest = g.length_m.min(g.feed_m).min(g.depth_m);
        for frac in [1e-6, 1e-3, 0.1, 0.5, 0.999] {
            let r = frac * shortest;
            let exact = 1.0 - s * r / (4.0 * v) + 2.0 * perimeter * r * r / (3.0 * PI * v)
                - r.powi(3) / (4.0 * PI * v);
            let w = shape_function(&g, r);
            assert!((w - exact).abs() < 1e-12, "{name} r={r}: {w} vs {exact}");
        }
    }
}

#[test]
fn small_r_slope_is_minus_surface_over_four_volume() {
    for (name, g) in shapes() {
        let shortest = g.length_m.min(g.feed_m).min(g.depth_m);
        let r = 1e-4 * shortest;
        let slope = (1.0 - shape_function(&g, r)) / r;
        let expected = g.surface_m2() / (4.0 * g.volume_m3());
        assert!(
            (slope / expected - 1.0).abs() < 1e-3,
            "{name}: {slope} vs {expected}"
        );
    }
}

/// Mean distance of two random points in the unit cube: Robbins' constant
/// `(4 + 17 sqrt2 - 6 sqrt3 - 7 pi) / 105 + (ln(1 + sqrt2) + 2 ln(2 + sqrt3)) / 5`.
#[test]
fn mean_distance_in_the_unit_cube_is_robbins_constant() {
    let robbins = (4.0 + 17.0 * 2f64.sqrt() - 6.0 * 3f64.sqrt() - 7.0 * PI) / 105.0
        + ((1.0 + 2f64.sqrt()).ln() + 2.0 * (2.0 + 3f64.sqrt()).ln()) / 5.0;
    let mean = distance_mean(&boxed(1.0, 1.0, 1.0), |r| r);
    println!("unit cube E|X-X'| = {mean:.15}, Robbins = {robbins:.15}");
    assert!((mean - robbins).abs() < 1e-10);
}

/// Monte Carlo estimate of `E[rho(|X - X'|)]` and its standard error.
fn monte_carlo(g: &SampleGeometry, corr: Correlation, l_m: f64, n: usize, seed: u64) -> (f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sides = [g.length_m, g.feed_m, g.depth_m];
    let (mut sum, mut sum_sq) = (0.0, 0.0);
    for _ in 0..n {
        let r2: f64 = sides
            .iter()
            .map(|&s| (s * (rng.random::<f64>() - rng.random::<f64>())).powi(2))
            .sum();
        let rho = corr.rho(r2.sqrt(), l_m);
        sum += rho;
        sum_sq += rho * rho;
    }
    let mean = sum / n as f64;
    let var = (sum_sq / n as f64 - mean * mean).max(0.0);
    (mean, (var / n as f64).sqrt())
}

#[test]
fn variance_ratio_matches_monte_carlo() {
    let cases = [
        ("cube", boxed(1.0, 1.0, 1.0), 0.3),
        ("brick", boxed(5.0, 1.0, 2.0), 1.0),
        ("paper L=20um", paper_box(), 20e-6),
        ("paper L=200um", paper_box(), 200e-6),
        ("needle L=100um", boxed(50e-3, 50e-6, 100e-6), 100e-6),
    ];
    for (i, (name, g, l)) in cases.into_iter().enumerate() {
        for corr in [Correlation::Exponential, Correlation::Gaussian] {
            let q = variance_ratio(&g, corr, l).expect("valid input");
            let (mc, se) = monte_carlo(&g, corr, l, 400_000, 1000 + i as u64);
            let z = (q - mc) / se;
            println!(
                "{name:>15} {corr:>11}: quadrature {q:.6e}  MC {mc:.6e} +/- {se:.1e}  z={z:+.2}"
            );
            assert!(z.abs() < 4.5, "{name} {corr}: {q} vs {mc} +/- {se}");
        }
    }
}

#[test]
fn variance_ratio_vanishes_for_short_correlation() {
    // Leading term for L << sides: (4 pi / V) int rho(r) r^2 dr.
    for (name, g) in shapes() {
        let shortest = g.length_m.min(g.feed_m).min(g.depth_m);
        let l = 1e-5 * shortest;
        let v = g.volume_m3();
        let exp = variance_ratio(&g, Correlation::Exponential, l).expect("valid");
        let gau = variance_ratio(&g, Correlation::Gaussian, l).expect("valid");
        let exp_lead = 8.0 * PI * l.powi(3) / v;
        let gau_lead = PI.powf(1.5) * l.powi(3) / v;
        assert!(
            (exp / exp_lead - 1.0).abs() < 1e-3,
            "{name}: {exp} vs {exp_lead}"
        );
        assert!(
            (gau / gau_lead - 1.0).abs() < 1e-3,
            "{name}: {gau} vs {gau_lead}"
        );
        assert!(exp < 1e-12 && gau < 1e-12);
    }
}

#[test]
fn variance_ratio_tends_to_one_for_long_correlation() {
    // rho ~ 1 - r / L (exponential) and 1 - r^2 / L^2 (Gaussian) for L >> diagonal.
    let g = boxed(1.0, 1.0, 1.0);
    let mean_r = distance_mean(&g, |r| r);
    let mean_r2 = 3.0 / 6.0;
    let l = 1e4;
    let exp = variance_ratio(&g, Correlation::Exponential, l).expect("valid");
    let gau = variance_ratio(&g, Correlation::Gaussian, l).expect("valid");
    assert!(((1.0 - exp) * l / mean_r - 1.0).abs() < 1e-3, "{exp}");
    assert!(((1.0 - gau) * l * l / mean_r2 - 1.0).abs() < 1e-3, "{gau}");
    let paper = variance_ratio(&paper_box(), Correlation::Exponential, 1e3).expect("valid");
    assert!(paper > 1.0 - 1e-5 && paper <= 1.0);
}

#[test]
fn invalid_inputs_are_errors_naming_the_parameter() {
    let g = paper_box();
    let err = variance_ratio(&g, Correlation::Gaussian, 0.0).unwrap_err();
    assert!(err.to_string().contains("correlation_length_m"), "{err}");
    let err = variance_ratio(&boxed(1.0, f64::NAN, 1.0), Correlation::Gaussian, 1.0).unwrap_err();
    assert!(matches!(
        err,
        MicrohardnessError::NotPositive {
            name: "feed_m",
            unit: "m",
            ..
        }
    ));
    assert!(SampleGeometry::from_cutting(-1.0, 1e-4, 1e-4, 10).is_err());
    assert!(SampleGeometry::from_cutting(1.0, 1e-4, 1e-4, 0).is_err());
    assert!(shape_function(&boxed(0.0, 1.0, 1.0), 0.5).is_nan());
    assert!(variance_ratio(&boxed(1e200, 1e200, 1e200), Correlation::Exponential, 1.0).is_err());
    assert!(shape_function(&g, -1.0).is_nan());
    assert!(sample_hold_time_s(f64::INFINITY, 10).is_err());
    assert!(sample_hold_time_s(2200.0, 0).is_err());
}

#[test]
fn hold_time_is_one_sample_of_a_revolution() {
    let t = sample_hold_time_s(2200.0, 60).expect("valid");
    assert!((t - 60.0 / (2200.0 * 60.0)).abs() < 1e-18);
}

#[test]
fn correlation_parses_from_its_cli_names() {
    assert_eq!(
        "exponential".parse::<Correlation>(),
        Ok(Correlation::Exponential)
    );
    assert_eq!("Gaussian".parse::<Correlation>(), Ok(Correlation::Gaussian));
    assert!("cauchy".parse::<Correlation>().is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// W stays in [0, 1] and never increases with r.
    #[test]
    fn shape_function_is_monotone(a in 0.01f64..10.0, b in 0.01f64..10.0, c in 0.01f64..10.0,
                                  r1 in 0.0f64..20.0, r2 in 0.0f64..20.0) {
        let g = boxed(a, b, c);
        let (lo, hi) = if r1 <= r2 { (r1, r2) } else { (r2, r1) };
        let (w_lo, w_hi) = (shape_function(&g, lo), shape_function(&g, hi));
        prop_assert!((0.0..=1.0).contains(&w_lo) && (0.0..=1.0).contains(&w_hi));
        prop_assert!(w_hi <= w_lo + 1e-13);
    }

    /// Scaling the box and the correlation length together leaves the ratio unchanged.
    #[test]
    fn variance_ratio_is_scale_invariant(a in 0.01f64..10.0, b in 0.01f64..10.0,
                                         c in 0.01f64..10.0, l in 0.01f64..10.0,
                                         k in 1e-6f64..1e3) {
        for corr in [Correlation::Exponential, Correlation::Gaussian] {
            let r1 = variance_ratio(&boxed(a, b, c), corr, l).expect("valid");
            let r2 = variance_ratio(&boxed(k * a, k * b, k * c), corr, k * l).expect("valid");
            prop_assert!(r1 > 0.0 && r1 <= 1.0);
            prop_assert!((r1 - r2).abs() <= 1e-8 * r1, "{} vs {}", r1, r2);
        }
    }
}

/// `lathe-avc microhardness --json` with `args`, parsed.
fn microhardness_json(args: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .arg("microhardness")
        .args(args)
        .arg("--json")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{args:?}: {stderr}");
    serde_json::from_str(&String::from_utf8_lossy(&out.stdout))
        .unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

#[test]
fn the_command_reads_cutting_and_microhardness_from_the_config_and_flags_override() {
    use lathe_avc::commands::microhardness::{MicrohardnessInputs, compute};
    // No flags: the embedded configs/sim.toml (D 50 mm, f 0.05 mm/rev, d 0.4 mm, 2200 rev/min,
    // sigma_a 4 HV of mu_a 107 HV, exponential, L 50 um, 100 samples per revolution).
    let v = microhardness_json(&[]);
    let expected = compute(&MicrohardnessInputs {
        diameter_mm: 50.0,
        feed_mm: 0.05,
        depth_mm: 0.4,
        samples_per_rev: 100,
        correlation: Correlation::Exponential,
        correlation_length_um: 50.0,
        sigma_hv: Some(4.0),
        mean_hv: Some(107.0),
        static_force_n: None,
        spindle_rpm: Some(2200.0),
    })
    .expect("valid");
    assert_eq!(v["variance_ratio"].as_f64(), Some(expected.variance_ratio));
    assert_eq!(v["sigma_s_hv"].as_f64(), expected.sigma_s_hv);
    assert_eq!(v["hold_time_s"].as_f64(), expected.hold_time_s);
    assert_eq!(v["samples_per_rev"], 100);
    // Another file: its tables are read.
    let dir = tempfile::tempdir().expect("tmp");
    let text = include_str!("../../configs/sim.toml")
        .replacen(
            "correlation = \"exponential\"",
            "correlation = \"gaussian\"",
            1,
        )
        .replacen("samples_per_rev = 100 ", "samples_per_rev = 60 ", 1);
    let path = dir.path().join("c.toml");
    std::fs::write(&path, text).expect("write");
    let config = path.to_str().expect("utf-8");
    let v = microhardness_json(&["--config", config]);
    assert_eq!(v["correlation"], "gaussian");
    assert_eq!(v["samples_per_rev"], 60);
    // A flag overrides its key, the rest still comes from the file.
    let v = microhardness_json(&[
        "--config",
        config,
        "--samples-per-rev",
        "30",
        "--static-force-n",
        "16",
    ]);
    assert_eq!(v["samples_per_rev"], 30);
    assert_eq!(v["correlation"], "gaussian");
    let sigma = v["sigma_s_hv"].as_f64().expect("sigma_s");
    let force = v["force_sigma_N"].as_f64().expect("force sigma");
    assert!((force - 16.0 * sigma / 107.0).abs() < 1e-12, "{v}");
}
