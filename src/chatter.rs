//! A configuration's chatter analysis: per axis the stability lobes of the passive tool and of
//! the tool with its P-LQG loop closed (the numerics are `lathe_design::chatter`), from the
//! design model or from the simulated lathe's truth, and the operating point's margin.

use crate::config::{AxisConfig, Config, Warning, WarningKind};
use crate::config_design::Design;
use lathe_design::chatter::{
    CompliancePoint, ControlledLoop, CutDynamics, DepthLimit, EdgeCompliance, LobeCurve, Lobes,
};
use lathe_design::model::{ModelError, Structure};
use serde::Serialize;

/// What the tool's compliance is taken from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LobeSource {
    /// The design model: eq. 25 and the amplifier's bandwidth, as the controller knows them.
    Model,
    /// The simulated lathe's truth: the `[sim]` mismatch factors, the tool modes, the
    /// actuator's hysteresis (its small-signal gain) and the truth's delay.
    Truth,
}

impl LobeSource {
    /// Its name in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Model => "model",
            Self::Truth => "truth",
        }
    }
}

/// What to compute.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LobeOptions {
    /// The compliance's source.
    pub source: LobeSource,
    /// The overlap factor mu (None: `cutting.overlap_factor`).
    pub overlap: Option<f64>,
    /// The speed grid: first, last, points (rev/min).
    pub speeds_rpm: (f64, f64, usize),
}

impl LobeOptions {
    /// The design model's lobes over 300-8000 rev/min at 2000 speeds, at the configured overlap.
    pub const DEFAULT: LobeOptions = LobeOptions {
        source: LobeSource::Model,
        overlap: None,
        speeds_rpm: (300.0, 8000.0, 2000),
    };

    /// The speed grid.
    pub fn speeds(&self) -> Vec<f64> {
        let (lo, hi, n) = self.speeds_rpm;
        if n < 2 {
            return vec![lo];
        }
        (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect()
    }
}

/// The configured cut against the lobes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OperatingPoint {
    /// `cutting.spindle_speed_rpm`, rev/min.
    pub spindle_speed_rpm: f64,
    /// `cutting.depth_of_cut_mm`, mm.
    pub depth_of_cut_mm: f64,
    /// The passive tool's limit at that speed, mm.
    pub depth_limit_passive_mm: f64,
    /// The controlled tool's, mm.
    pub depth_limit_controlled_mm: f64,
    /// The passive chatter frequency there, Hz.
    pub chatter_frequency_passive_hz: f64,
    /// The controlled one, Hz.
    pub chatter_frequency_controlled_hz: f64,
    /// depth_limit_passive_mm / depth_of_cut_mm (below 1: the passive tool chatters).
    pub margin_passive: f64,
    /// depth_limit_controlled_mm / depth_of_cut_mm.
    pub margin_controlled: f64,
}

/// One axis's lobes.
#[derive(Debug, Clone)]
pub struct AxisLobes {
    /// "radial" or "tangential".
    pub name: &'static str,
    /// mu of the chip thickness (overlap factor x regeneration factor).
    pub overlap: f64,
    /// The axis's `regeneration_factor`.
    pub regeneration_factor: f64,
    /// The passive tool's lobes.
    pub passive: Lobes,
    /// With the P-LQG loop closed (every limit 0 when that loop is unstable out of the cut).
    pub controlled: Lobes,
    /// The largest pole modulus of the controlled loop out of the cut (the law on the tool
    /// alone): the controlled lobes hold only below 1.
    pub loop_spectral_radius: f64,
    /// The configured cut.
    pub operating_point: OperatingPoint,
    /// Where the controlled compliance comes from, where the source has a choice (`--frf`).
    pub controlled_from: Option<&'static str>,
    /// From the truth of a simulated lathe whose spindle's speed wanders: the depths it can
    /// cut.
    pub wander: Option<WanderLobes>,
}

/// The lobes of a spindle whose speed wanders: at each speed the least limit over the speeds
/// it wanders through ([`LobeCurve::least_within`]). At low speeds the lobes are a few rev/min
/// wide, so a pocket's peak is no depth such a spindle can cut.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WanderLobes {
    /// How far the speed wanders either way, a fraction of the set one.
    pub band_fraction: f64,
    /// The passive tool's least limit at each speed of the grid, mm (null: stable at any
    /// depth).
    pub passive_depth_limit_mm: Vec<Option<f64>>,
    /// The controlled tool's, mm.
    pub controlled_depth_limit_mm: Vec<Option<f64>>,
    /// At the configured speed, mm: passive and controlled.
    pub at_configured_speed_mm: [Option<f64>; 2],
}

/// How far (a fraction either way) the simulated spindle's speed can wander from the set one:
/// its RMS times the bound the truth holds it to (0: the speed held).
pub fn wander_band(config: &Config) -> f64 {
    config.sim.spindle_speed_wander * lathe_hal::sim::WANDER_BOUND_RMS
}

/// [`WanderLobes`] of `curves` over `speeds` for a band of `fraction`; a controlled loop
/// unstable out of the cut (not `stable`) is chatter-free at no depth.
fn wander_lobes(
    config: &Config,
    [passive, controlled]: [&LobeCurve; 2],
    speeds: &[f64],
    fraction: f64,
    stable: bool,
) -> WanderLobes {
    let least = |c: &LobeCurve, n: f64| {
        let b = c.least_within(n, fraction).depth_limit_mm;
        finite(b)
    };
    let controlled_least = |n: f64| {
        if stable {
            least(controlled, n)
        } else {
            Some(0.0)
        }
    };
    let n = config.cutting.spindle_speed_rpm;
    WanderLobes {
        band_fraction: fraction,
        passive_depth_limit_mm: speeds.iter().map(|&s| least(passive, s)).collect(),
        controlled_depth_limit_mm: speeds.iter().map(|&s| controlled_least(s)).collect(),
        at_configured_speed_mm: [least(passive, n), controlled_least(n)],
    }
}

/// `v` when finite (JSON has no infinity: null).
pub(crate) fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Why the lobes could not be computed.
#[derive(Debug, thiserror::Error)]
#[error("axis {axis}: the stability lobes: {source}")]
pub struct ChatterError {
    /// Axis name.
    pub axis: &'static str,
    /// The model error.
    pub source: ModelError,
}

/// The lobes of both axes of `config`, designed as `design`.
pub fn lobes(
    config: &Config,
    design: &Design,
    opts: &LobeOptions,
) -> Result<Vec<AxisLobes>, ChatterError> {
    let speeds = opts.speeds();
    config
        .axes
        .iter()
        .into_iter()
        .zip(&design.axes)
        .map(|((name, axis), d)| {
            axis_lobes(config, design, name, axis, d, opts, &speeds)
                .map_err(|source| ChatterError { axis: name, source })
        })
        .collect()
}

/// The two lobe curves of one axis (passive, controlled), ready for any speed, and the
/// compliances they come from.
pub struct AxisCurves {
    /// mu used.
    pub overlap: f64,
    /// The chatter frequencies searched, Hz.
    pub band_hz: (f64, f64),
    /// The passive tool's edge compliance.
    pub passive_compliance: EdgeCompliance,
    /// The controlled tool's.
    pub controlled_compliance: EdgeCompliance,
    /// The passive tool.
    pub passive: LobeCurve,
    /// The controlled tool.
    pub controlled: LobeCurve,
}

/// The tool holder and the delay `source` takes for one axis.
fn tool_of(
    config: &Config,
    design: &Design,
    axis: &AxisConfig,
    source: LobeSource,
) -> (Structure, f64) {
    match source {
        LobeSource::Model => (
            crate::model_config::design_structure(axis),
            design.delay.delay_s,
        ),
        LobeSource::Truth => (
            crate::plant::truth_structure(config, axis),
            crate::actuation_delay::truth_delay(config).delay_s,
        ),
    }
}

/// One axis's compliances at `point` from `source`: passive, and with the axis's P-LQG law
/// `d` closed around it.
pub fn compliances(
    config: &Config,
    design: &Design,
    axis: &AxisConfig,
    d: &crate::config_design::AxisDesign,
    source: LobeSource,
    point: CompliancePoint,
) -> Result<(EdgeCompliance, EdgeCompliance), ModelError> {
    let (structure, delay_s) = tool_of(config, design, axis, source);
    let tick_s = 1.0 / config.controller.loop_rate_hz;
    let controller = d.law().controller();
    let passive = EdgeCompliance::passive_at(&structure, tick_s, point)?;
    let controlled = EdgeCompliance::controlled_at(
        &structure,
        tick_s,
        &ControlledLoop {
            controller: &controller,
            delay_s,
        },
        point,
    )?;
    Ok((passive, controlled))
}

/// The cut of `config` on `axis` at the force model `d.force` (mu: `overlap`, or the
/// configured overlap factor, times the axis's regeneration factor).
pub fn cut_dynamics<'a>(
    config: &Config,
    axis: &AxisConfig,
    d: &'a crate::config_design::AxisDesign,
    overlap: Option<f64>,
) -> CutDynamics<'a> {
    CutDynamics {
        force: &d.force,
        tick_s: 1.0 / config.controller.loop_rate_hz,
        identified_depth_mm: config.cutting.depth_of_cut_mm,
        overlap: overlap.unwrap_or(config.cutting.overlap_factor) * axis.regeneration_factor,
    }
}

/// The passive and controlled lobe curves of one axis.
pub fn axis_curves(
    config: &Config,
    design: &Design,
    axis: &AxisConfig,
    d: &crate::config_design::AxisDesign,
    opts: &LobeOptions,
) -> Result<AxisCurves, ModelError> {
    let (structure, _) = tool_of(config, design, axis, opts.source);
    let cut = cut_dynamics(config, axis, d, opts.overlap);
    let band = frequency_band(&structure, config.controller.loop_rate_hz);
    let (passive, controlled) =
        compliances(config, design, axis, d, opts.source, CompliancePoint::Edge)?;
    Ok(AxisCurves {
        overlap: cut.overlap,
        band_hz: band,
        passive: LobeCurve::new(&passive, &cut, band),
        controlled: LobeCurve::new(&controlled, &cut, band),
        passive_compliance: passive,
        controlled_compliance: controlled,
    })
}

fn axis_lobes(
    config: &Config,
    design: &Design,
    name: &'static str,
    axis: &AxisConfig,
    d: &crate::config_design::AxisDesign,
    opts: &LobeOptions,
    speeds: &[f64],
) -> Result<AxisLobes, ModelError> {
    let curves = axis_curves(config, design, axis, d, opts)?;
    let states = [&curves.passive, &curves.controlled];
    let radius = curves
        .controlled_compliance
        .loop_spectral_radius()
        .unwrap_or(0.0);
    let mut lobes = lobes_of(config, name, axis, curves.overlap, states, radius, speeds);
    let band = wander_band(config);
    if opts.source == LobeSource::Truth && band > 0.0 {
        let stable = loop_is_stable(radius);
        lobes.wander = Some(wander_lobes(config, states, speeds, band, stable));
    }
    Ok(lobes)
}

/// One axis's lobes on `speeds` from its passive and controlled curves (at mu = `overlap`),
/// and the configured cut against them; a controlled loop unstable out of the cut
/// (`loop_spectral_radius` at least 1) is chatter-free at no depth.
pub fn lobes_of(
    config: &Config,
    name: &'static str,
    axis: &AxisConfig,
    overlap: f64,
    [passive, controlled]: [&LobeCurve; 2],
    loop_spectral_radius: f64,
    speeds: &[f64],
) -> AxisLobes {
    let c = &config.cutting;
    let passive_at = passive.at(c.spindle_speed_rpm);
    let mut controlled_at = controlled.at(c.spindle_speed_rpm);
    let mut controlled = controlled.envelope(speeds);
    // Unstable before any cut: chatter-free at no depth.
    if !loop_is_stable(loop_spectral_radius) {
        controlled.depth_limit_mm.fill(0.0);
        controlled.chatter_frequency_hz.fill(f64::NAN);
        controlled.min_depth_limit_mm = 0.0;
        controlled.floor_depth_mm = 0.0;
        controlled_at.depth_limit_mm = 0.0;
    }
    AxisLobes {
        name,
        overlap,
        regeneration_factor: axis.regeneration_factor,
        passive: passive.envelope(speeds),
        controlled,
        loop_spectral_radius,
        operating_point: operating_point(c.depth_of_cut_mm, &passive_at, &controlled_at),
        controlled_from: None,
        wander: None,
    }
}

/// Whether a controlled loop of this spectral radius is stable out of the cut (a NaN radius is
/// not).
fn loop_is_stable(spectral_radius: f64) -> bool {
    spectral_radius < 1.0
}

/// The configured cut against the limits at its speed.
pub fn operating_point(
    depth_of_cut_mm: f64,
    passive: &DepthLimit,
    controlled: &DepthLimit,
) -> OperatingPoint {
    OperatingPoint {
        spindle_speed_rpm: passive.spindle_speed_rpm,
        depth_of_cut_mm,
        depth_limit_passive_mm: passive.depth_limit_mm,
        depth_limit_controlled_mm: controlled.depth_limit_mm,
        chatter_frequency_passive_hz: passive.chatter_frequency_hz,
        chatter_frequency_controlled_hz: controlled.chatter_frequency_hz,
        margin_passive: passive.depth_limit_mm / depth_of_cut_mm,
        margin_controlled: controlled.depth_limit_mm / depth_of_cut_mm,
    }
}

/// The chatter frequencies searched: from 20 Hz to well above the structure's highest mode and
/// the loop rate (a controlled loop can chatter near its crossover or at an alias).
fn frequency_band(structure: &Structure, loop_rate_hz: f64) -> (f64, f64) {
    let highest = structure
        .modes
        .iter()
        .map(|m| m.frequency_hz)
        .fold(structure.tool.natural_frequency_hz(), f64::max);
    (20.0, (3.0 * highest).max(1.5 * loop_rate_hz))
}

/// The chatter figures `design` reports per axis (the design model's lobes at the configured
/// cut).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChatterSummary {
    /// mu of the chip thickness used.
    pub overlap: f64,
    /// The passive tool's least limit over the default speed grid (300-8000 rev/min), mm.
    pub passive_min_depth_mm: f64,
    /// The controlled tool's, mm.
    pub controlled_min_depth_mm: f64,
    /// The controlled limit at `cutting.spindle_speed_rpm`, mm.
    pub depth_limit_at_operating_speed_mm: f64,
    /// The passive limit there, mm.
    pub passive_depth_limit_at_operating_speed_mm: f64,
    /// Where the controlled tool would chatter there, Hz.
    pub chatter_frequency_hz: f64,
    /// The controlled loop's largest pole modulus out of the cut.
    pub loop_spectral_radius: f64,
}

impl ChatterSummary {
    /// The summary of one axis's lobes.
    pub fn of(a: &AxisLobes) -> Self {
        let o = &a.operating_point;
        Self {
            overlap: a.overlap,
            passive_min_depth_mm: a.passive.min_depth_limit_mm,
            controlled_min_depth_mm: a.controlled.min_depth_limit_mm,
            depth_limit_at_operating_speed_mm: o.depth_limit_controlled_mm,
            passive_depth_limit_at_operating_speed_mm: o.depth_limit_passive_mm,
            chatter_frequency_hz: o.chatter_frequency_controlled_hz,
            loop_spectral_radius: a.loop_spectral_radius,
        }
    }
}

impl ChatterSummary {
    /// In words, for `design` and `check`.
    pub fn line(&self) -> String {
        format!(
            "chatter-free depth (mu {:.2}): passive {:.4} mm, controlled {:.4} mm least over 300-8000 rev/min; {:.4} mm controlled at the configured speed ({:.4} mm passive)",
            self.overlap,
            self.passive_min_depth_mm,
            self.controlled_min_depth_mm,
            self.depth_limit_at_operating_speed_mm,
            self.passive_depth_limit_at_operating_speed_mm
        )
    }
}

/// A warning per axis whose configured cut lies beyond the controlled tool's limit at the
/// configured speed (it would chatter with the loop closed).
pub fn chatter_warnings(lobes: &[AxisLobes]) -> Vec<Warning> {
    lobes
        .iter()
        .filter(|a| a.operating_point.margin_controlled < 1.0)
        .map(|a| {
            let o = &a.operating_point;
            Warning {
                kind: WarningKind::Chatter,
                key: "cutting.depth_of_cut_mm".into(),
                axis: Some(a.name),
                message: format!(
                    "{} mm at {:.0} rev/min (mu {:.2}) is beyond the controlled tool's chatter-free depth there, {:.4} mm (it would chatter at {:.0} Hz)",
                    o.depth_of_cut_mm,
                    o.spindle_speed_rpm,
                    a.overlap,
                    o.depth_limit_controlled_mm,
                    o.chatter_frequency_controlled_hz
                ),
                reason: "the stability lobes of the design model (`lathe-avc lobes`): cut shallower, or move the spindle speed into a lobe's pocket".into(),
                location: None,
            }
        })
        .collect()
}

/// The least chatter-free depth at one point of the mismatch screen.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScreenFloor {
    /// The point, e.g. "tool modes -10 %".
    pub point: &'static str,
    /// The passive tool's least limit over the speed grid, mm.
    pub passive_min_depth_mm: f64,
    /// The controlled tool's, mm (0 where the loop is unstable out of the cut).
    pub controlled_min_depth_mm: f64,
}

/// The lobes' least depths of one axis at every point of its mismatch screen (the design's
/// law on each perturbed truth, the machine's tool modes and hysteresis as the screen has
/// them), over `opts`'s speeds.
pub fn screen_floors(
    config: &Config,
    design: &Design,
    axis_index: usize,
    opts: &LobeOptions,
) -> Result<Vec<ScreenFloor>, ModelError> {
    let (_, axis) = config.axes.iter()[axis_index];
    let d = &design.axes[axis_index];
    let machine = crate::config_design::ScreenTruth {
        tool_modes: crate::model_config::tool_modes(axis),
        actuator_gain: 1.0 - axis.actuator.hysteresis_fraction,
    };
    let tick_s = 1.0 / config.controller.loop_rate_hz;
    let overlap = opts.overlap.unwrap_or(config.cutting.overlap_factor) * axis.regeneration_factor;
    let cut = CutDynamics {
        force: &d.force,
        tick_s,
        identified_depth_mm: config.cutting.depth_of_cut_mm,
        overlap,
    };
    let controller = d.law().controller();
    let speeds = opts.speeds();
    let points =
        crate::config_design::machine_points(&machine, d.structure.actuator_bandwidth_hz.is_some());
    points
        .iter()
        .map(|point| {
            let structure =
                crate::config_design::perturbed_structure(d, &point.truth, &machine.tool_modes);
            let band = frequency_band(&structure, config.controller.loop_rate_hz);
            let passive = EdgeCompliance::passive(&structure, tick_s)?;
            let controlled = EdgeCompliance::controlled(
                &structure,
                tick_s,
                &ControlledLoop {
                    controller: &controller,
                    delay_s: design.delay.delay_s * point.truth.delay_factor,
                },
            )?;
            let stable = controlled
                .loop_spectral_radius()
                .is_some_and(loop_is_stable);
            Ok(ScreenFloor {
                point: point.label,
                passive_min_depth_mm: LobeCurve::new(&passive, &cut, band)
                    .envelope(&speeds)
                    .min_depth_limit_mm,
                controlled_min_depth_mm: if stable {
                    LobeCurve::new(&controlled, &cut, band)
                        .envelope(&speeds)
                        .min_depth_limit_mm
                } else {
                    0.0
                },
            })
        })
        .collect()
}
