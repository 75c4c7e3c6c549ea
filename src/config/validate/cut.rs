//! The checks of what the chatter analysis and the harsher truth add to an axis: the tool's
//! own modes, the amplifier's bandwidth and hysteresis, the regeneration factor, the roll-off
//! and the probe resonators.

use super::*;

/// Tool modes a structure may have (the truth plant's fixed-size state).
pub const MAX_TOOL_MODES: usize = lathe_design::model::MAX_TOOL_MODES;

/// Probe resonators a disturbance model may have.
pub const MAX_PROBE_RESONATORS: usize = 2;

pub(super) fn check_cut_keys(v: &mut Checks, key: &str, axis: &AxisConfig, loop_rate_hz: f64) {
    v.within(
        &format!("{key}.regeneration_factor"),
        axis.regeneration_factor,
        0.0,
        1.0,
        "a directional factor, 0..1",
    );
    if let Some(depth) = axis
        .force_model()
        .and_then(|f| f.identified_depth_of_cut_mm)
    {
        v.positive(
            &format!("{key}.force_model.identified_depth_of_cut_mm"),
            depth,
            "a depth of cut in mm",
        );
    }
    check_actuator_dynamics(v, &format!("{key}.actuator"), &axis.actuator, loop_rate_hz);
    check_tool_modes(v, key, axis);
    if let Some(hz) = axis.lqg.control_rolloff_hz {
        v.within(
            &format!("{key}.lqg.control_rolloff_hz"),
            hz,
            1.0,
            0.5 * loop_rate_hz,
            "a frequency in Hz below Nyquist",
        );
    }
    v.non_negative(
        &format!("{key}.lqg.control_rolloff_weight_per_N2"),
        axis.lqg.control_rolloff_weight_per_n2,
        "a weight in 1/N^2",
    );
    if axis.lqg.control_rolloff_weight_per_n2 > 0.0 && axis.lqg.control_rolloff_hz.is_none() {
        v.fail(
            &format!("{key}.lqg.control_rolloff_weight_per_N2"),
            "a roll-off weight without control_rolloff_hz: give the high-pass's corner".into(),
        );
    }
}

fn check_actuator_dynamics(v: &mut Checks, key: &str, a: &ActuatorConfig, loop_rate_hz: f64) {
    if let Some(bw) = a.bandwidth_hz {
        v.within(
            &format!("{key}.bandwidth_hz"),
            bw,
            1.0,
            1e3 * loop_rate_hz,
            "a bandwidth in Hz",
        );
    }
    v.within(
        &format!("{key}.hysteresis_fraction"),
        a.hysteresis_fraction,
        0.0,
        0.5,
        "a fraction, 0..0.5",
    );
}

fn check_tool_modes(v: &mut Checks, key: &str, axis: &AxisConfig) {
    if axis.tool_modes.len() > MAX_TOOL_MODES {
        v.fail(
            &format!("{key}.tool_mode"),
            format!(
                "{} tool modes: the simulated lathe steps at most {MAX_TOOL_MODES}",
                axis.tool_modes.len()
            ),
        );
    }
    for (i, m) in axis.tool_modes.iter().enumerate() {
        let k = format!("{key}.tool_mode.{i}");
        v.positive(
            &format!("{k}.frequency_hz"),
            m.frequency_hz,
            "a frequency in Hz",
        );
        v.within(
            &format!("{k}.damping_ratio"),
            m.damping_ratio,
            0.0,
            1.0,
            "a damping ratio",
        );
        v.positive(&format!("{k}.mass_kg"), m.mass_kg, "a mass in kg");
        v.within(
            &format!("{k}.probe_fraction"),
            m.probe_fraction,
            0.0,
            1.0,
            "a fraction, 0..1",
        );
    }
    let modes: f64 = axis.tool_modes.iter().map(|m| m.mass_kg).sum();
    // (A tool mass that is itself wrong is reported once, as its own key.)
    if modes.is_finite() && axis.tool.mass_kg > 0.0 && modes >= axis.tool.mass_kg {
        v.fail(
            &format!("{key}.tool_mode"),
            format!(
                "the tool modes' masses ({modes} kg) leave nothing of tool.mass_kg ({} kg, the whole moving mass) for the holder",
                axis.tool.mass_kg
            ),
        );
    }
}

/// The probe resonators of a disturbance model.
pub(super) fn check_probe_resonators(
    v: &mut Checks,
    key: &str,
    d: &DisturbanceModelConfig,
    loop_rate_hz: f64,
) {
    if d.probe_resonators.len() > MAX_PROBE_RESONATORS {
        v.fail(
            &format!("{key}.probe_resonator"),
            format!(
                "{} probe resonators: at most {MAX_PROBE_RESONATORS}",
                d.probe_resonators.len()
            ),
        );
    }
    for (i, r) in d.probe_resonators.iter().enumerate() {
        let k = format!("{key}.probe_resonator.{i}");
        check_shaping_filter(v, &k, r.frequency_hz, r.damping_ratio, loop_rate_hz);
        v.positive(&format!("{k}.rms_m"), r.rms_m, "an RMS in m");
    }
}

/// A resonator's shaping filter: its frequency below 0.9 x Nyquist, its damping ratio.
pub(super) fn check_shaping_filter(
    v: &mut Checks,
    key: &str,
    frequency_hz: f64,
    damping_ratio: f64,
    loop_rate_hz: f64,
) {
    v.within(
        &format!("{key}.frequency_hz"),
        frequency_hz,
        1e-3,
        0.45 * loop_rate_hz,
        "a frequency in Hz below 0.9 x Nyquist",
    );
    v.within(
        &format!("{key}.damping_ratio"),
        damping_ratio,
        1e-4,
        1.0,
        "a damping ratio",
    );
}
