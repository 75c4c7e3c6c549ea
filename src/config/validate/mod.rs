//! Physical-sense checks of a parsed configuration. Each check adds `(key, message)`; the
//! loader attaches line and column. Messages say what was expected, with unit and range.

use super::schema::*;
use nalgebra::DMatrix;

mod axes;
mod cut;
mod daemon;
mod warnings;

use axes::{check_axis, check_spindle_orders};
use daemon::{check_can, check_runtime, check_sim};
pub use warnings::{
    MAX_SAMPLES_PER_TOOL_PERIOD, MAX_TOOL_MASS_KG, MIN_TIME_CONSTANT_TICKS, MIN_TOOL_MASS_KG,
    Warning, WarningKind, warnings,
};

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
        check_spindle_orders(&mut v, &format!("axes.{name}"), axis, config);
    }
    check_sim(&mut v, &config.sim);
    check_runtime(&mut v, config);
    check_can(&mut v, config);
    v.problems.extend(crate::config::backend::validate(config));
    v.problems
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
            "removed: each axis has its own [axes.<axis>.disturbance_model] table now (resonators, hardness_*, bias_*; docs/src/configuration.md)".into(),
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
    if !crate::config::backend::of(config).measures_delay(config) {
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
    v.within(
        "cutting.overlap_factor",
        c.overlap_factor,
        0.0,
        1.0,
        "an overlap factor, 0..1",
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
