//! The checks of one axis: tool, actuator, probe, LQG weights, disturbance and force models.

use super::*;

pub(super) fn check_axis(v: &mut Checks, key: &str, axis: &AxisConfig, loop_rate_hz: f64) {
    v.non_negative(
        &format!("{key}.proportional_gain_N_per_m"),
        axis.proportional_gain_n_per_m,
        "a gain in N/m",
    );
    v.positive(
        &format!("{key}.tool.mass_kg"),
        axis.tool.mass_kg,
        "a mass in kg",
    );
    v.positive(
        &format!("{key}.tool.stiffness_N_per_m"),
        axis.tool.stiffness_n_per_m,
        "a stiffness in N/m",
    );
    v.non_negative(
        &format!("{key}.tool.damping_N_s_per_m"),
        axis.tool.damping_n_s_per_m,
        "a damping in N s/m",
    );
    v.positive(
        &format!("{key}.actuator.stroke_peak_to_peak_m"),
        axis.actuator.stroke_peak_to_peak_m,
        "a stroke in m",
    );
    let limit = axis.actuator.force_limit_n;
    if !(limit.is_finite() && limit > 0.0 && limit <= MAX_FORCE_LIMIT_N) {
        v.fail(
            &format!("{key}.actuator.force_limit_N"),
            format!(
                "expected a force in N, finite, > 0 and at most {MAX_FORCE_LIMIT_N:e} N (more \
                 than any magnetostrictive actuator delivers: a typo or a unit slip?), got {limit}"
            ),
        );
    }
    if let Some(fm) = axis.force_model() {
        check_force_model(v, &format!("{key}.force_model"), fm);
    }
    check_probe(v, &format!("{key}.probe"), &axis.probe, &axis.actuator);
    check_lqg(v, &format!("{key}.lqg"), &axis.lqg);
    if let Some(d) = &axis.disturbance_model {
        check_disturbance_model(v, &format!("{key}.disturbance_model"), d, loop_rate_hz);
        super::cut::check_probe_resonators(v, &format!("{key}.disturbance_model"), d, loop_rate_hz);
    }
    super::cut::check_cut_keys(v, key, axis, loop_rate_hz);
    for (i, mode) in axis.machine_modes.iter().enumerate() {
        let k = format!("{key}.machine_mode.{i}");
        v.within(
            &format!("{k}.frequency_hz"),
            mode.frequency_hz,
            1e-3,
            0.5 * loop_rate_hz,
            "a frequency in Hz below Nyquist",
        );
        v.within(
            &format!("{k}.damping_ratio"),
            mode.damping_ratio,
            1e-6,
            1.0,
            "a damping ratio",
        );
        v.non_negative(
            &format!("{k}.force_rms_N"),
            mode.force_rms_n,
            "an RMS force in N",
        );
    }
}

pub(super) fn check_probe(v: &mut Checks, key: &str, p: &ProbeConfig, a: &ActuatorConfig) {
    v.positive(
        &format!("{key}.range_m"),
        p.range_m,
        "a measuring range in m",
    );
    if p.range_m.is_finite() && p.range_m > 0.0 && p.range_m < a.stroke_limit_m() {
        v.fail(
            &format!("{key}.range_m"),
            format!(
                "the probe range (+/-{} m) is smaller than the actuator's half stroke ({} m): readings inside the stroke would be out of range",
                p.range_m,
                a.stroke_limit_m()
            ),
        );
    }
    v.within(
        &format!("{key}.relative_noise"),
        p.relative_noise,
        0.0,
        0.5,
        "a noise fraction",
    );
    v.non_negative(
        &format!("{key}.noise_floor_m"),
        p.noise_floor_m,
        "a noise standard deviation in m",
    );
    v.non_negative(
        &format!("{key}.resolution_m"),
        p.resolution_m,
        "a resolution in m",
    );
}

pub(super) fn check_lqg(v: &mut Checks, key: &str, l: &LqgConfig) {
    v.non_negative(
        &format!("{key}.displacement_weight_per_m2"),
        l.displacement_weight_per_m2,
        "a weight in 1/m^2",
    );
    v.non_negative(
        &format!("{key}.velocity_weight_s2_per_m2"),
        l.velocity_weight_s2_per_m2,
        "a weight in s^2/m^2",
    );
    v.non_negative(
        &format!("{key}.cutting_force_weight_per_N2"),
        l.cutting_force_weight_per_n2,
        "a weight in 1/N^2",
    );
    if l.displacement_weight_per_m2 == 0.0 && l.velocity_weight_s2_per_m2 == 0.0 {
        v.fail(
            &format!("{key}.displacement_weight_per_m2"),
            "the state weight Q is zero: give displacement_weight_per_m2 or velocity_weight_s2_per_m2 > 0".into(),
        );
    }
    v.positive(
        &format!("{key}.control_force_weight_per_N2"),
        l.control_force_weight_per_n2,
        "a weight in 1/N^2 (R must be positive definite)",
    );
    v.non_negative(
        &format!("{key}.process_noise_force_N"),
        l.process_noise_force_n,
        "a force standard deviation in N",
    );
    for (removed, present) in [
        ("disturbance_sigma_N", l.disturbance_sigma_n.is_some()),
        (
            "disturbance_time_constant_s",
            l.disturbance_time_constant_s.is_some(),
        ),
    ] {
        if present {
            v.fail(
                &format!("{key}.{removed}"),
                format!(
                    "removed: the disturbance model is now its own table, [{}.disturbance_model] (resonators, hardness_*, bias_*; docs/src/configuration.md)",
                    key.trim_end_matches(".lqg")
                ),
            );
        }
    }
    v.positive(
        &format!("{key}.measurement_noise_m"),
        l.measurement_noise_m,
        "a noise standard deviation in m (the filter's R must be positive definite)",
    );
}

pub(super) fn check_disturbance_model(
    v: &mut Checks,
    key: &str,
    d: &DisturbanceModelConfig,
    loop_rate_hz: f64,
) {
    if d.resonators.len() > MAX_RESONATORS {
        v.fail(
            &format!("{key}.resonator"),
            format!(
                "{} resonators: the fixed-size controller takes at most {MAX_RESONATORS}",
                d.resonators.len()
            ),
        );
    }
    for (i, r) in d.resonators.iter().enumerate() {
        let k = format!("{key}.resonator.{i}");
        super::cut::check_shaping_filter(v, &k, r.frequency_hz, r.damping_ratio, loop_rate_hz);
        v.positive(
            &format!("{k}.force_rms_N"),
            r.force_rms_n,
            "an RMS force in N",
        );
    }
    match (d.hardness_time_constant_s, d.hardness_force_rms_n) {
        (Some(tau), Some(rms)) => {
            v.positive(
                &format!("{key}.hardness_time_constant_s"),
                tau,
                "a correlation time in s",
            );
            v.positive(
                &format!("{key}.hardness_force_rms_N"),
                rms,
                "an RMS force in N",
            );
        }
        (None, None) => {}
        (Some(_), None) => v.fail(
            &format!("{key}.hardness_time_constant_s"),
            "given without hardness_force_rms_N: give both, or neither".into(),
        ),
        (None, Some(_)) => v.fail(
            &format!("{key}.hardness_force_rms_N"),
            "given without hardness_time_constant_s: give both, or neither".into(),
        ),
    }
    if let Some(drift) = d.bias_drift_n_per_sqrt_s {
        v.positive(
            &format!("{key}.bias_drift_N_per_sqrt_s"),
            drift,
            "a drift intensity in N/sqrt(s)",
        );
    }
}

pub(super) fn check_force_model(v: &mut Checks, key: &str, fm: &ForceModelConfig) {
    v.positive(
        &format!("{key}.sample_rate_hz"),
        fm.sample_rate_hz,
        "a sample rate in Hz",
    );
    if !fm.output_scale.is_finite() {
        v.fail(
            &format!("{key}.output_scale"),
            format!("expected a finite factor, got {}", fm.output_scale),
        );
    }
    if !fm.static_force_n.is_finite() || fm.static_force_n < 0.0 {
        v.fail(
            &format!("{key}.static_force_N"),
            format!(
                "expected a force in N >= 0 (it pushes the tool out of the cut), got {}",
                fm.static_force_n
            ),
        );
    }
    let n = fm.a.len();
    if n == 0 || n > MAX_FORCE_MODEL_STATES {
        v.fail(
            &format!("{key}.a"),
            format!(
                "expected an n x n matrix with 1 <= n <= {MAX_FORCE_MODEL_STATES}, got {n} rows"
            ),
        );
        return;
    }
    let shapes_ok = [
        check_shape(v, &format!("{key}.a"), &fm.a, n, n),
        check_shape(v, &format!("{key}.b"), &fm.b, n, 1),
        check_shape(v, &format!("{key}.c"), &fm.c, 1, n),
        check_shape(v, &format!("{key}.d"), &fm.d, 1, 1),
    ];
    if shapes_ok.iter().all(|ok| *ok) {
        check_discrete_stable(v, &format!("{key}.a"), &fm.a);
    }
}

/// Checks a matrix given as rows: shape and finite entries. True when both hold.
pub(super) fn check_shape(
    v: &mut Checks,
    key: &str,
    rows: &[Vec<f64>],
    n_rows: usize,
    n_cols: usize,
) -> bool {
    if rows.len() != n_rows || rows.iter().any(|r| r.len() != n_cols) {
        let got_cols: Vec<usize> = rows.iter().map(Vec::len).collect();
        v.fail(key, format!("expected a {n_rows} x {n_cols} matrix (list of {n_rows} rows of {n_cols}), got {} rows of lengths {got_cols:?}", rows.len()));
        return false;
    }
    for (i, row) in rows.iter().enumerate() {
        for (j, x) in row.iter().enumerate() {
            if !x.is_finite() {
                v.fail(
                    key,
                    format!("entry ({}, {}) is not finite: {x}", i + 1, j + 1),
                );
                return false;
            }
        }
    }
    true
}

/// A force model is a discrete-time model: all its poles must lie strictly inside the unit circle.
/// (The design's eigenvalue routine, bounded: nalgebra's own loops for ever on some matrices,
/// such as a ring of delays.)
pub(super) fn check_discrete_stable(v: &mut Checks, key: &str, rows: &[Vec<f64>]) {
    let n = rows.len();
    let a = DMatrix::from_fn(n, n, |i, j| rows[i][j]);
    match lathe_design::linalg::spectral_radius(&a) {
        Ok(radius) if radius < 1.0 => {}
        Ok(radius) => v.fail(
            key,
            format!("the force model is not stable as a discrete-time model: its largest pole modulus is {radius:.6} (must be < 1)"),
        ),
        Err(e) => v.fail(key, format!("the force model's poles cannot be computed: {e}")),
    }
}

/// The spindle's orders: a frequency the loop resolves at the configured speed, a force, an
/// exponent of the speed.
pub(super) fn check_spindle_orders(v: &mut Checks, key: &str, axis: &AxisConfig, config: &Config) {
    let rpm = config.cutting.spindle_speed_rpm;
    let nyquist_hz = 0.5 * config.controller.loop_rate_hz;
    for (i, o) in axis.spindle_orders.iter().enumerate() {
        let k = format!("{key}.spindle_order.{i}");
        v.positive(&format!("{k}.order"), o.order, "cycles per revolution");
        let frequency_hz = o.order * rpm / 60.0;
        if o.order.is_finite() && rpm.is_finite() && frequency_hz >= nyquist_hz {
            v.fail(
                &format!("{k}.order"),
                format!(
                    "order {} at cutting.spindle_speed_rpm {rpm} rev/min is {frequency_hz:.1} Hz: \
                     expected below half the loop rate, {nyquist_hz} Hz",
                    o.order
                ),
            );
        }
        v.non_negative(&format!("{k}.force_N"), o.force_n, "an amplitude in N");
        v.within(
            &format!("{k}.speed_exponent"),
            o.speed_exponent,
            0.0,
            3.0,
            "an exponent of the speed",
        );
    }
}
