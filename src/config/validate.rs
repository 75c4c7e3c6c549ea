//! Physical-sense checks of a parsed configuration. Each check adds `(key, message)`; the
//! loader attaches line and column. Messages say what was expected, with unit and range.

use super::schema::*;
use nalgebra::DMatrix;

/// The loop must sample the tool mode at least this many times per period (Nyquist is 2; at 3
/// the mode sits at 0.33 of the sample rate, where a ZOH loop still has phase to spare).
pub const MIN_SAMPLES_PER_PERIOD: f64 = 3.0;

/// The largest cutting-force model order the fixed-size controller supports.
pub const MAX_FORCE_MODEL_STATES: usize = 9;

/// The most resonators a disturbance model may have (two states each).
pub const MAX_RESONATORS: usize = 6;

/// The longest sample-to-actuation delay, in loop periods (the design carries the past inputs
/// as states, see `model::delay`; the robustness screen models 1.5 times it).
pub const MAX_DELAY_TICKS: f64 = 4.0;
/// The largest `actuator.force_limit_N` accepted, N. A magnetostrictive actuator's force is
/// bounded by its blocked force, stiffness x free stroke: the tool holder's ETREMA actuator gives
/// 14.6e6 N/m x 25 um = 365 N, and the largest Terfenol-D actuators built deliver a few tens of
/// kN. 1e5 N is above any actuator an amplifier of this kind drives, so a larger value is a typo
/// or a unit slip (mN for N), which would otherwise disarm the saturation and the limit fault.
pub const MAX_FORCE_LIMIT_N: f64 = 1.0e5;

/// Every problem in `config`; empty when it is sound.
pub fn validate(config: &Config) -> Vec<(String, String)> {
    let mut v = Checks::default();
    check_controller(&mut v, config);
    check_measured_delay(&mut v, config);
    check_cutting(&mut v, &config.cutting);
    check_microhardness(&mut v, &config.microhardness);
    for (name, axis) in config.axes.iter() {
        check_axis(
            &mut v,
            &format!("axes.{name}"),
            axis,
            config.controller.loop_rate_hz,
        );
    }
    check_sim(&mut v, &config.sim);
    check_runtime(&mut v, config);
    check_can(&mut v, config);
    v.problems
}

/// The CAN table's own checks, and whether the bus can carry the loop (only when the daemon
/// drives the socketcan backend; a [can] table next to the sim backend is checked for sense).
fn check_can(v: &mut Checks, config: &Config) {
    let can = config.can_config();
    if let Err(errors) = can.validate() {
        for e in errors.0 {
            v.fail(&format!("can.{}", e.key), e.problem);
        }
        return;
    }
    if config.hal.backend == HalBackend::Socketcan
        && let Err(e) =
            lathe_hal::can::bus_load::check_loop_rate(&can, config.controller.loop_rate_hz)
    {
        let key = match e {
            lathe_hal::can::BusLoadError::RpdoTimeout { .. } => "can.amplifier_rpdo_timeout_us",
            _ => "controller.loop_rate_hz",
        };
        v.fail(key, e.to_string());
    }
    if config.hal.backend == HalBackend::Socketcan {
        // A command above the RPDO's full scale is clipped on the wire: the amplifier would
        // apply less than the controller thinks, with the saturation logic none the wiser.
        let layout = can.rpdo_layout();
        let table = if can.fd { "rpdo_fd" } else { "rpdo_classic" };
        // Rounded for the message (32767 x 0.02 N prints as 655.34 N).
        let full_scale = (layout.full_scale_n() * 1e6).round() / 1e6;
        for (name, axis) in config.axes.iter() {
            let limit = axis.actuator.force_limit_n;
            if limit.is_finite() && limit > full_scale {
                v.fail(
                    &format!("axes.{name}.actuator.force_limit_N"),
                    format!(
                        "{limit} N is above the RPDO's full scale of +/- {full_scale} N \
                         (can.{table}: {} byte(s) x force_lsb_n {} N): the amplifier could not \
                         be commanded up to the limit; lower it to at most {full_scale} N or \
                         widen the field (force_width_byte) or coarsen force_lsb_n",
                        layout.force_width_byte, layout.force_lsb_n
                    ),
                );
            }
        }
    }
    if can.emulated_bus && config.realtime.require_realtime {
        v.fail(
            "can.emulated_bus",
            "true (timing of an emulated bus means nothing) contradicts realtime.require_realtime = true: a real machine needs emulated_bus = false".into(),
        );
    }
}

#[derive(Default)]
struct Checks {
    problems: Vec<(String, String)>,
}

impl Checks {
    fn fail(&mut self, key: &str, message: String) {
        self.problems.push((key.to_string(), message));
    }

    /// `value` must be finite and > 0.
    fn positive(&mut self, key: &str, value: f64, what: &str) {
        if !(value.is_finite() && value > 0.0) {
            self.fail(key, format!("expected {what}, finite and > 0, got {value}"));
        }
    }

    /// `value` must be finite and >= 0.
    fn non_negative(&mut self, key: &str, value: f64, what: &str) {
        if !(value.is_finite() && value >= 0.0) {
            self.fail(
                key,
                format!("expected {what}, finite and >= 0, got {value}"),
            );
        }
    }

    /// `value` must lie in [lo, hi].
    fn within(&mut self, key: &str, value: f64, lo: f64, hi: f64, what: &str) {
        if !(value.is_finite() && value >= lo && value <= hi) {
            self.fail(key, format!("expected {what} in [{lo}, {hi}], got {value}"));
        }
    }
}

fn check_controller(v: &mut Checks, config: &Config) {
    let rate = config.controller.loop_rate_hz;
    v.within(
        "controller.loop_rate_hz",
        rate,
        1.0,
        1.0e6,
        "a loop rate in Hz",
    );
    if config.controller.disturbance_state.is_some() {
        v.fail(
            "controller.disturbance_state",
            "removed: each axis has its own [axes.<axis>.disturbance_model] table now (resonators, hardness_*, bias_*; README, configuration reference)".into(),
        );
    }
    for (key, delay) in [
        (
            "controller.actuation_delay_s",
            config
                .controller
                .actuation_delay_s
                .and_then(|d| d.seconds()),
        ),
        ("sim.actuation_delay_s", config.sim.actuation_delay_s),
    ] {
        if let Some(d) = delay {
            v.within(
                key,
                d,
                0.0,
                MAX_DELAY_TICKS / rate,
                "a delay in s (0 to 4 loop periods)",
            );
        }
    }
    for (name, axis) in config.axes.iter() {
        let t = &axis.tool;
        if t.mass_kg > 0.0 && t.stiffness_n_per_m > 0.0 && rate.is_finite() {
            let f_n = (t.stiffness_n_per_m / t.mass_kg).sqrt() / (2.0 * std::f64::consts::PI);
            if rate < MIN_SAMPLES_PER_PERIOD * f_n {
                v.fail(
                    "controller.loop_rate_hz",
                    format!(
                        "{rate} Hz is below {MIN_SAMPLES_PER_PERIOD} x the {name} tool-actuator natural frequency ({f_n:.1} Hz): \
                         the loop cannot damp a mode that close to Nyquist; use >= {:.0} Hz",
                        MIN_SAMPLES_PER_PERIOD * f_n
                    ),
                );
            }
        }
    }
}

/// `actuation_delay_s = "measured"`: only where a measurement means the delay (a CAN
/// amplifier applying on arrival), and with the calibration run to take it from.
fn check_measured_delay(v: &mut Checks, config: &Config) {
    if config.controller.actuation_delay_s != Some(DelaySetting::Keyword(DelayKeyword::Measured)) {
        return;
    }
    let can = config.can_config();
    if config.hal.backend != HalBackend::Socketcan
        || can.amplifier_apply != lathe_hal::can::AmplifierApply::Arrival
    {
        v.fail(
            "controller.actuation_delay_s",
            "\"measured\" is for a CAN amplifier applying on arrival (hal.backend = \"socketcan\", can.amplifier_apply = \"arrival\"): applying at SYNC the delay is one period, whatever the bus does".into(),
        );
    }
    if config.controller.calibration_summary_file.is_none() {
        v.fail(
            "controller.calibration_summary_file",
            "missing: actuation_delay_s = \"measured\" takes the p99 of sample_to_command_us from the `run --summary` JSON of a calibration run named here".into(),
        );
    }
}

fn check_cutting(v: &mut Checks, c: &CuttingConfig) {
    v.positive(
        "cutting.workpiece_diameter_mm",
        c.workpiece_diameter_mm,
        "a diameter in mm",
    );
    v.positive(
        "cutting.feed_mm_per_rev",
        c.feed_mm_per_rev,
        "a feed in mm/rev",
    );
    v.positive(
        "cutting.depth_of_cut_mm",
        c.depth_of_cut_mm,
        "a depth of cut in mm",
    );
    v.positive(
        "cutting.spindle_speed_rpm",
        c.spindle_speed_rpm,
        "a spindle speed in rev/min",
    );
}

fn check_microhardness(v: &mut Checks, m: &MicrohardnessConfig) {
    v.positive(
        "microhardness.mean_hv",
        m.mean_hv,
        "a mean microhardness in HV",
    );
    v.non_negative(
        "microhardness.sigma_hv",
        m.sigma_hv,
        "a standard deviation in HV",
    );
    v.positive(
        "microhardness.correlation_length_um",
        m.correlation_length_um,
        "a correlation length in µm",
    );
    if m.samples_per_rev == 0 {
        v.fail(
            "microhardness.samples_per_rev",
            "expected a number of samples per revolution >= 1, got 0".into(),
        );
    }
}

fn check_axis(v: &mut Checks, key: &str, axis: &AxisConfig, loop_rate_hz: f64) {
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
    }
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

fn check_probe(v: &mut Checks, key: &str, p: &ProbeConfig, a: &ActuatorConfig) {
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

fn check_lqg(v: &mut Checks, key: &str, l: &LqgConfig) {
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
                    "removed: the disturbance model is now its own table, [{}.disturbance_model] (resonators, hardness_*, bias_*; README, configuration reference)",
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

fn check_disturbance_model(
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
        v.within(
            &format!("{k}.frequency_hz"),
            r.frequency_hz,
            1e-3,
            0.45 * loop_rate_hz,
            "a frequency in Hz below 0.9 x Nyquist",
        );
        v.within(
            &format!("{k}.damping_ratio"),
            r.damping_ratio,
            1e-4,
            1.0,
            "a damping ratio",
        );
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

fn check_force_model(v: &mut Checks, key: &str, fm: &ForceModelConfig) {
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
fn check_shape(v: &mut Checks, key: &str, rows: &[Vec<f64>], n_rows: usize, n_cols: usize) -> bool {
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
fn check_discrete_stable(v: &mut Checks, key: &str, rows: &[Vec<f64>]) {
    let n = rows.len();
    let a = DMatrix::from_fn(n, n, |i, j| rows[i][j]);
    let radius = a
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0_f64, f64::max);
    if radius.is_nan() || radius >= 1.0 {
        v.fail(
            key,
            format!("the force model is not stable as a discrete-time model: its largest pole modulus is {radius:.6} (must be < 1)"),
        );
    }
}

fn check_sim(v: &mut Checks, s: &SimConfig) {
    if !(1..=64).contains(&s.oversample) {
        v.fail(
            "sim.oversample",
            format!(
                "expected an integer in [1, 64] truth steps per tick, got {}",
                s.oversample
            ),
        );
    }
    v.within(
        "sim.stiffness_factor",
        s.stiffness_factor,
        0.1,
        10.0,
        "a stiffness ratio",
    );
    v.within("sim.mass_factor", s.mass_factor, 0.1, 10.0, "a mass ratio");
    v.within(
        "sim.probe_noise_factor",
        s.probe_noise_factor,
        0.0,
        100.0,
        "a noise ratio",
    );
    v.within(
        "sim.idle_vibration_factor",
        s.idle_vibration_factor,
        0.0,
        1.0,
        "a fraction of the cut's vibration",
    );
}

fn check_runtime(v: &mut Checks, c: &Config) {
    if !(1..=99).contains(&c.realtime.priority) {
        v.fail(
            "realtime.priority",
            format!(
                "expected a SCHED_FIFO priority in [1, 99], got {}",
                c.realtime.priority
            ),
        );
    }
    let s = &c.supervisor;
    for (key, n) in [
        ("supervisor.probe_stale_cycles", s.probe_stale_cycles),
        ("supervisor.probe_stuck_cycles", s.probe_stuck_cycles),
        ("supervisor.limit_exceeded_cycles", s.limit_exceeded_cycles),
        (
            "supervisor.missed_deadline_streak",
            s.missed_deadline_streak,
        ),
        (
            "supervisor.vibration_window_cycles",
            s.vibration_window_cycles,
        ),
    ] {
        if n == 0 {
            v.fail(key, "expected a number of cycles >= 1, got 0".into());
        }
    }
    if !(s.vibration_limit_m.is_finite() && s.vibration_limit_m >= 0.0) {
        v.fail(
            "supervisor.vibration_limit_m",
            format!(
                "expected a displacement RMS in m, finite and >= 0 (0 = off), got {}",
                s.vibration_limit_m
            ),
        );
    }
    let t = &c.telemetry;
    if t.service_name.trim().is_empty() {
        v.fail(
            "telemetry.service_name",
            "expected a non-empty iceoryx2 service name".into(),
        );
    }
    if t.decimation == 0 {
        v.fail(
            "telemetry.decimation",
            "expected a decimation factor >= 1 (1 = every cycle), got 0".into(),
        );
    }
    if !(16..=1 << 22).contains(&t.ring_capacity) {
        v.fail(
            "telemetry.ring_capacity",
            format!(
                "expected a number of samples in [16, 4194304], got {}",
                t.ring_capacity
            ),
        );
    }
}
