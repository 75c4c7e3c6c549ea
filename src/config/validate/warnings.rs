//! Warnings: values that pass validation (hard limits stay errors, in the other modules) but lie
//! outside the physical range of this machine, and keys the configured mode ignores. A
//! configuration with warnings loads and runs; `check`, `design` and `run` show every warning
//! at start, with its reason.
//!
//! Each subject is one function taking the list and the configuration; to add a warning, write
//! one (or add to the function of its subject), call it from [`warnings`], and give it a test
//! that fails without it (`tests/it/warnings.rs`). A warning that needs the designed loop is
//! pushed where the design is made: onto `Assessed::warnings` in `commands::design::assess`
//! (what `check` lists and `design --json` carries), and for `run` logged with
//! [`crate::config::show_warnings`] in `realtime::daemon::prepare::robust_controller`.

use super::super::schema::*;
use lathe_hal::can::CycleMode;
use serde::Serialize;
use std::fmt;

/// A loop sampling the tool mode more often than this per period gets no control benefit from
/// it and crowds the discrete poles against z = 1 (the shipped loops: 3.4 to 12).
pub const MAX_SAMPLES_PER_TOOL_PERIOD: f64 = 1000.0;
/// The plausible tool mass (tool, holder and actuator moving mass), kg: a cutting tool's moving
/// mass is grams to a few kilograms (0.53 kg here); above this it is a machine part, or a unit
/// slip (g for kg).
pub const MAX_TOOL_MASS_KG: f64 = 50.0;
/// Below this mass, kg, the tool would be lighter than its insert alone (a unit slip, kg for g).
pub const MIN_TOOL_MASS_KG: f64 = 1e-3;
/// A Gauss-Markov time constant below this fraction of a tick decorrelates within the tick
/// (exp(-10) = 5e-5 of it is left after one): to the loop the force is white, the filter has
/// nothing to predict, and a unit slip (ns for us) is the likelier cause. The shipped loops have
/// 0.38 to 1.36 ticks.
pub const MIN_TIME_CONSTANT_TICKS: f64 = 0.1;
/// Forces above the blocked force by more than this fraction (rounding of k x stroke) warn.
const BLOCKED_FORCE_RTOL: f64 = 1e-6;

/// What a warning is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WarningKind {
    /// A value outside the physical range of the machine (it loads; it is probably wrong).
    Implausible,
    /// A key the configured mode does not use (it has no effect on the daemon).
    Ignored,
    /// The configured cut lies beyond the designed loop's chatter-free depth (the lobes).
    Chatter,
}

/// One warning of a configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Warning {
    /// Implausible value or ignored key.
    pub kind: WarningKind,
    /// Dotted key path, e.g. `axes.radial.tool.mass_kg`.
    pub key: String,
    /// The axis it concerns, when it concerns one.
    pub axis: Option<&'static str>,
    /// What is odd, with the value and its unit.
    pub message: String,
    /// Why it matters: the physical range and where it comes from, or the mode that would use
    /// the key.
    pub reason: String,
    /// Where the key is, `file:line:col` (set by the loader when it finds it).
    pub location: Option<String>,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = match self.kind {
            WarningKind::Implausible | WarningKind::Chatter => "warning",
            WarningKind::Ignored => "ignored",
        };
        write!(f, "{kind}: ")?;
        if let Some(at) = &self.location {
            write!(f, "{at}: ")?;
        }
        write!(f, "`{}`", self.key)?;
        if let Some(axis) = self.axis {
            write!(f, " ({axis})")?;
        }
        write!(f, ": {}; {}", self.message, self.reason)
    }
}

/// The warnings of a configuration under construction.
#[derive(Default)]
pub(crate) struct Warnings(Vec<Warning>);

impl Warnings {
    /// A value outside the machine's physical range.
    pub(crate) fn implausible(
        &mut self,
        key: String,
        axis: Option<&'static str>,
        message: String,
        reason: String,
    ) {
        self.push(WarningKind::Implausible, key, axis, message, reason);
    }

    /// A key the configured mode ignores.
    pub(crate) fn ignored(&mut self, key: String, message: String, reason: String) {
        self.push(WarningKind::Ignored, key, None, message, reason);
    }

    fn push(
        &mut self,
        kind: WarningKind,
        key: String,
        axis: Option<&'static str>,
        message: String,
        reason: String,
    ) {
        self.0.push(Warning {
            kind,
            key,
            axis,
            message,
            reason,
            location: None,
        });
    }
}

/// Every warning of a validated `config`; `is_set(key)` tells whether a dotted key is set in the
/// files as loaded (a key left out is never "ignored").
pub fn warnings(config: &Config, is_set: &dyn Fn(&str) -> bool) -> Vec<Warning> {
    let mut w = Warnings::default();
    for (name, axis) in config.axes.iter() {
        tool_warnings(&mut w, name, axis, config.controller.loop_rate_hz);
        force_warnings(&mut w, name, axis);
        time_constant_warnings(&mut w, name, axis, config.controller.loop_rate_hz);
    }
    ignored_can_keys(&mut w, config, is_set);
    w.0
}

/// The tool's mass against its physical range, and its mode against the loop rate.
fn tool_warnings(w: &mut Warnings, name: &'static str, axis: &AxisConfig, loop_rate_hz: f64) {
    let t = &axis.tool;
    let key = format!("axes.{name}.tool.mass_kg");
    if t.mass_kg > MAX_TOOL_MASS_KG || t.mass_kg < MIN_TOOL_MASS_KG {
        w.implausible(
            key.clone(),
            Some(name),
            format!("{:e} kg", t.mass_kg),
            format!(
                "a cutting tool's moving mass (tool, holder, actuator) lies between {MIN_TOOL_MASS_KG} and {MAX_TOOL_MASS_KG} kg: a unit slip (g for kg)?"
            ),
        );
    }
    let f_n = (t.stiffness_n_per_m / t.mass_kg).sqrt() / (2.0 * std::f64::consts::PI);
    if f_n.is_finite() && f_n > 0.0 && loop_rate_hz / f_n > MAX_SAMPLES_PER_TOOL_PERIOD {
        w.implausible(
            key,
            Some(name),
            format!(
                "with stiffness_N_per_m = {:e} it makes a {f_n:.3} Hz tool mode, {:.0} loop periods long",
                t.stiffness_n_per_m,
                loop_rate_hz / f_n
            ),
            format!(
                "a loop at {loop_rate_hz} Hz controls a tool mode well at 3 to {MAX_SAMPLES_PER_TOOL_PERIOD} samples per period; beyond, the mass or the stiffness is off by orders of magnitude"
            ),
        );
    }
}

/// Forces the actuator could never produce: beyond its blocked force, stiffness x half stroke.
fn force_warnings(w: &mut Warnings, name: &'static str, axis: &AxisConfig) {
    let blocked_n = axis.tool.stiffness_n_per_m * axis.actuator.stroke_limit_m();
    if !(blocked_n.is_finite() && blocked_n > 0.0) {
        return;
    }
    let reason = format!(
        "the actuator's blocked force, stiffness_N_per_m x half the stroke, is {blocked_n:.4} N: it delivers no more"
    );
    let mut forces = vec![(
        format!("axes.{name}.actuator.force_limit_N"),
        axis.actuator.force_limit_n,
        "force limit",
    )];
    if let Some(fm) = axis.force_model() {
        let key = format!("axes.{name}.force_model.static_force_N");
        forces.push((key, fm.static_force_n, "static cutting force"));
    }
    if let Some(d) = &axis.disturbance_model {
        let key = format!("axes.{name}.disturbance_model");
        if let Some(rms) = d.hardness_force_rms_n {
            forces.push((
                format!("{key}.hardness_force_rms_N"),
                rms,
                "hardness force RMS",
            ));
        }
        for (i, r) in d.resonators.iter().enumerate() {
            let k = format!("{key}.resonator.{i}.force_rms_N");
            forces.push((k, r.force_rms_n, "resonator force RMS"));
        }
    }
    for (i, m) in axis.machine_modes.iter().enumerate() {
        let k = format!("axes.{name}.machine_mode.{i}.force_rms_N");
        forces.push((k, m.force_rms_n, "machine-mode force RMS"));
    }
    for (i, o) in axis.spindle_orders.iter().enumerate() {
        let k = format!("axes.{name}.spindle_order.{i}.force_N");
        forces.push((k, o.force_n, "spindle-order force amplitude"));
    }
    for (key, force, what) in forces {
        if force > blocked_n * (1.0 + BLOCKED_FORCE_RTOL) {
            w.implausible(key, Some(name), format!("{what} {force} N"), reason.clone());
        }
    }
}

/// Time constants of the disturbance model against the tick.
fn time_constant_warnings(
    w: &mut Warnings,
    name: &'static str,
    axis: &AxisConfig,
    loop_rate_hz: f64,
) {
    let Some(tau) = axis
        .disturbance_model
        .as_ref()
        .and_then(|d| d.hardness_time_constant_s)
    else {
        return;
    };
    let tick_s = 1.0 / loop_rate_hz;
    if tau < MIN_TIME_CONSTANT_TICKS * tick_s {
        w.implausible(
            format!("axes.{name}.disturbance_model.hardness_time_constant_s"),
            Some(name),
            format!("{tau:e} s, {:.2e} ticks of {tick_s:e} s", tau / tick_s),
            format!(
                "below {MIN_TIME_CONSTANT_TICKS} tick it decorrelates within the tick: white noise to the loop, nothing for the filter to predict; the time a hardness sample is under the tool (microhardness) is tens to hundreds of us: a unit slip (ns for us)?"
            ),
        );
    }
}

/// The keys of `[can]` that only one cycle mode uses.
const SYNC_CYCLE_KEYS: [&str; 1] = ["tpdo_timeout_us"];
const PROBE_CYCLE_KEYS: [&str; 4] = [
    "probe_late_fraction",
    "probe_early_fraction",
    "probe_drift_tolerance_ppm",
    "probe_lost_cycles",
];

/// Keys of the other CAN cycle mode, set in the files to something else than their default
/// (the template writes every key with its default): the daemon's cycle does not read them.
fn ignored_can_keys(w: &mut Warnings, config: &Config, is_set: &dyn Fn(&str) -> bool) {
    let table = |c: lathe_hal::can::CanConfig| toml::Table::try_from(c).unwrap_or_default();
    let (given, default) = (
        table(config.can_config()),
        table(lathe_hal::can::CanConfig::default()),
    );
    let (unused, how, users) = match config.can_config().cycle {
        CycleMode::Probe => (
            &SYNC_CYCLE_KEYS[..],
            "the probe's clock starts each cycle and probe_late_fraction bounds the TPDO's window",
            "can.cycle = \"sync\" would use it (so do `plan`'s sync rows and the SYNC phase of `can-conformance`)",
        ),
        CycleMode::Sync => (
            &PROBE_CYCLE_KEYS[..],
            "the daemon's SYNC starts each cycle and tpdo_timeout_us bounds the TPDO's wait",
            "can.cycle = \"probe\" would use it",
        ),
    };
    let mode = config.can_config().cycle.as_str();
    for key in unused {
        let changed = given.get(*key) != default.get(*key);
        let key = format!("can.{key}");
        if changed && is_set(&key) {
            w.ignored(
                key,
                format!("not used by the daemon's cycle, can.cycle = {mode:?}: {how}"),
                users.to_string(),
            );
        }
    }
}
