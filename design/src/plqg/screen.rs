//! The mismatch screen: the design's law against truths that are not its model.
//!
//! Each point changes one thing about the truth, as a real machine differs from its model:
//! the actuator's stiffness x0.8 and x1.2, the moving mass x0.8 and x1.2, the actuation delay
//! x0.5 and x1.5, and the frequencies of the disturbance's narrow-band modes -5 % and +5 %;
//! and what the machine has that the model leaves out ([`ScreenTruth`]): the tool's own modes
//! beyond the actuator (as configured, and their frequencies -10 % and +10 %), the amplifier's
//! bandwidth x0.5, and the actuator's hysteresis (its small-signal gain); and the tool out of
//! the cut (no cutting force: the approach, the retract, commissioning with the spindle
//! stopped), alone and with the tool modes.
//! At each point it computes the spectral radius of the feedback loop (the physical plant and
//! the controller; the disturbance is outside the loop) and, when the loop is stable, the
//! displacement RMS the loop reaches against the disturbance model's forces
//! ([`super::predict`]), and its reduction against the passive tool on the same truth (or, where
//! the passive tool chatters, against the nominal one). The first point is the nominal one.
//!
//! The corners combine the tool's three factors at their extremes (stiffness x0.8/x1.2, mass
//! x0.8/x1.2, delay x0.5/x1.5: 8 truths). They are reported beside the screen, not gated on: a
//! machine is rarely wrong in all three directions at once, and commissioning measures each.

use super::{AxisDesign, DesignError, Prediction, ProbeNoise, predict};
use crate::linalg;
use crate::model::{AugmentedModel, AugmentedParts, InputDelay, Structure, ToolActuator, ToolMode};
use serde::Serialize;

/// How a screen point's truth differs from the design model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TruthPerturbation {
    /// Truth / model actuator stiffness.
    pub stiffness_factor: f64,
    /// Truth / model moving mass.
    pub mass_factor: f64,
    /// Truth / model actuation delay.
    pub delay_factor: f64,
    /// Truth / model frequency of every disturbance resonator.
    pub mode_frequency_factor: f64,
    /// The machine's tool modes ([`ScreenTruth::tool_modes`]) with their frequencies times
    /// this; `None`: the truth has none, as the model.
    pub tool_mode_frequency_factor: Option<f64>,
    /// Truth / model bandwidth of the amplifier.
    pub bandwidth_factor: f64,
    /// The actuator's small-signal gain in the truth (its hysteresis).
    pub actuator_gain: f64,
    /// Truth / model cutting force (0: the tool out of the cut, as the approach, the retract
    /// and commissioning with the spindle stopped have it).
    pub cut_factor: f64,
}

impl TruthPerturbation {
    /// No change.
    pub const NOMINAL: TruthPerturbation = TruthPerturbation {
        stiffness_factor: 1.0,
        mass_factor: 1.0,
        delay_factor: 1.0,
        mode_frequency_factor: 1.0,
        tool_mode_frequency_factor: None,
        bandwidth_factor: 1.0,
        actuator_gain: 1.0,
        cut_factor: 1.0,
    };
}

/// What the machine has beyond the design model (the truth's tables), for the screen.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct ScreenTruth {
    /// The tool's modes beyond the actuator (`[[axes.<axis>.tool_mode]]`).
    pub tool_modes: Vec<ToolMode>,
    /// The actuator's small-signal gain (1 - `actuator.hysteresis_fraction`).
    pub actuator_gain: f64,
}

/// One point of the screen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScreenPoint {
    /// What the point changes, e.g. "stiffness x0.8".
    pub label: &'static str,
    /// The change.
    pub truth: TruthPerturbation,
}

/// The screen's points: the nominal one, then each factor alone.
pub fn screen_points() -> Vec<ScreenPoint> {
    model_points()
}

/// The points that change the model's own values.
fn model_points() -> Vec<ScreenPoint> {
    let n = TruthPerturbation::NOMINAL;
    let p = |label, truth| ScreenPoint { label, truth };
    vec![
        p("nominal", n),
        p(
            "stiffness x0.8",
            TruthPerturbation {
                stiffness_factor: 0.8,
                ..n
            },
        ),
        p(
            "stiffness x1.2",
            TruthPerturbation {
                stiffness_factor: 1.2,
                ..n
            },
        ),
        p(
            "mass x0.8",
            TruthPerturbation {
                mass_factor: 0.8,
                ..n
            },
        ),
        p(
            "mass x1.2",
            TruthPerturbation {
                mass_factor: 1.2,
                ..n
            },
        ),
        p(
            "delay x0.5",
            TruthPerturbation {
                delay_factor: 0.5,
                ..n
            },
        ),
        p(
            "delay x1.5",
            TruthPerturbation {
                delay_factor: 1.5,
                ..n
            },
        ),
        p(
            "modes -5 %",
            TruthPerturbation {
                mode_frequency_factor: 0.95,
                ..n
            },
        ),
        p(
            "modes +5 %",
            TruthPerturbation {
                mode_frequency_factor: 1.05,
                ..n
            },
        ),
    ]
}

/// The screen's points for a machine with `truth` beyond the model and an amplifier bandwidth
/// in the model or not: the model's points, then the machine's tool modes (as configured, -10 %,
/// +10 %), the bandwidth x0.5 and the hysteresis, where the machine has them.
pub fn machine_points(truth: &ScreenTruth, model_has_bandwidth: bool) -> Vec<ScreenPoint> {
    let n = TruthPerturbation::NOMINAL;
    let p = |label, truth| ScreenPoint { label, truth };
    let mut points = model_points();
    if !truth.tool_modes.is_empty() {
        for (label, f) in [
            ("tool modes", 1.0),
            ("tool modes -10 %", 0.9),
            ("tool modes +10 %", 1.1),
        ] {
            points.push(p(
                label,
                TruthPerturbation {
                    tool_mode_frequency_factor: Some(f),
                    ..n
                },
            ));
        }
    }
    let out = TruthPerturbation {
        cut_factor: 0.0,
        ..n
    };
    points.push(p("out of the cut", out));
    if !truth.tool_modes.is_empty() {
        for (label, f) in [
            ("tool modes, no cut", 1.0),
            ("tool modes -10 %, no cut", 0.9),
            ("tool modes +10 %, no cut", 1.1),
        ] {
            points.push(p(
                label,
                TruthPerturbation {
                    tool_mode_frequency_factor: Some(f),
                    ..out
                },
            ));
        }
    }
    if model_has_bandwidth {
        points.push(p(
            "bandwidth x0.5",
            TruthPerturbation {
                bandwidth_factor: 0.5,
                ..n
            },
        ));
    }
    if truth.actuator_gain != 1.0 {
        points.push(p(
            "hysteresis",
            TruthPerturbation {
                actuator_gain: truth.actuator_gain,
                ..n
            },
        ));
    }
    points
}

/// The corners of the tool's factors: every combination of stiffness x0.8/x1.2, mass
/// x0.8/x1.2 and delay x0.5/x1.5.
pub fn corner_points() -> Vec<ScreenPoint> {
    const CORNERS: [(&str, f64, f64, f64); 8] = [
        ("k x0.8, m x0.8, delay x0.5", 0.8, 0.8, 0.5),
        ("k x0.8, m x0.8, delay x1.5", 0.8, 0.8, 1.5),
        ("k x0.8, m x1.2, delay x0.5", 0.8, 1.2, 0.5),
        ("k x0.8, m x1.2, delay x1.5", 0.8, 1.2, 1.5),
        ("k x1.2, m x0.8, delay x0.5", 1.2, 0.8, 0.5),
        ("k x1.2, m x0.8, delay x1.5", 1.2, 0.8, 1.5),
        ("k x1.2, m x1.2, delay x0.5", 1.2, 1.2, 0.5),
        ("k x1.2, m x1.2, delay x1.5", 1.2, 1.2, 1.5),
    ];
    CORNERS
        .iter()
        .map(|&(label, k, m, d)| ScreenPoint {
            label,
            truth: TruthPerturbation {
                stiffness_factor: k,
                mass_factor: m,
                delay_factor: d,
                ..TruthPerturbation::NOMINAL
            },
        })
        .collect()
}

/// The outcome at one point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScreenResult {
    /// The point.
    pub point: ScreenPoint,
    /// Largest pole modulus of the loop on that truth.
    pub spectral_radius: f64,
    /// spectral_radius < 1.
    pub stable: bool,
    /// Displacement RMS passive and controlled (None when unstable, or without a disturbance
    /// model to predict against).
    pub prediction: Option<Prediction>,
}

/// The screen of one axis.
#[derive(Debug, Clone, Serialize)]
pub struct Screen {
    /// The axis.
    pub axis: &'static str,
    /// Per point, the nominal one first.
    pub results: Vec<ScreenResult>,
    /// The corners (`corner_points`): reported, not gated on.
    pub corners: Vec<ScreenResult>,
}

impl Screen {
    /// The nominal point's prediction (None when the nominal loop is unstable).
    pub fn nominal(&self) -> Option<Prediction> {
        self.results.first().and_then(|r| r.prediction)
    }

    /// The points whose loop is unstable.
    pub fn unstable(&self) -> Vec<&ScreenResult> {
        self.results.iter().filter(|r| !r.stable).collect()
    }

    /// The point with the least predicted reduction (an unstable point counts as the worst).
    pub fn worst(&self) -> Option<&ScreenResult> {
        worst_of(&self.results)
    }

    /// The corner with the least predicted reduction (an unstable one counts as the worst).
    pub fn worst_corner(&self) -> Option<&ScreenResult> {
        worst_of(&self.corners)
    }

    /// The corners whose loop is unstable.
    pub fn unstable_corners(&self) -> Vec<&ScreenResult> {
        self.corners.iter().filter(|r| !r.stable).collect()
    }

    /// The largest spectral radius over the points.
    pub fn worst_spectral_radius(&self) -> f64 {
        largest_spectral_radius(&self.results)
    }

    /// The largest spectral radius over the corners.
    pub fn worst_corner_spectral_radius(&self) -> f64 {
        largest_spectral_radius(&self.corners)
    }
}

fn largest_spectral_radius(results: &[ScreenResult]) -> f64 {
    results
        .iter()
        .map(|r| r.spectral_radius)
        .fold(0.0, f64::max)
}

/// The worst result: an unstable one (the largest spectral radius first), else the least
/// predicted reduction, else (nothing to predict with) the largest spectral radius.
fn worst_of(results: &[ScreenResult]) -> Option<&ScreenResult> {
    results.iter().min_by(|a, b| {
        let key = |r: &ScreenResult| {
            (
                r.stable,
                r.prediction
                    .map_or(f64::NEG_INFINITY, |p| p.reduction_percent),
                -r.spectral_radius,
            )
        };
        let (ka, kb) = (key(a), key(b));
        ka.0.cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
    })
}

/// Runs the screen of `axis` with the probe noise `noise` on a machine with `truth` beyond
/// the model.
pub fn screen(
    axis: &AxisDesign,
    noise: &ProbeNoise,
    truth: &ScreenTruth,
) -> Result<Screen, DesignError> {
    let mut results: Vec<ScreenResult> = Vec::new();
    let points = machine_points(truth, axis.structure.actuator_bandwidth_hz.is_some());
    for point in points {
        let nominal = results
            .first()
            .and_then(|r| r.prediction)
            .and_then(|p| p.passive_rms_m);
        results.push(screen_point(axis, noise, truth, point, nominal)?);
    }
    let nominal = results
        .first()
        .and_then(|r| r.prediction)
        .and_then(|p| p.passive_rms_m);
    let corners = corner_points()
        .into_iter()
        .map(|point| screen_point(axis, noise, truth, point, nominal))
        .collect::<Result<_, _>>()?;
    Ok(Screen {
        axis: axis.name,
        results,
        corners,
    })
}

fn screen_point(
    axis: &AxisDesign,
    noise: &ProbeNoise,
    machine: &ScreenTruth,
    point: ScreenPoint,
    nominal_passive_rms_m: Option<f64>,
) -> Result<ScreenResult, DesignError> {
    let truth = perturbed_truth(axis, &point.truth, &machine.tool_modes)?;
    let (a_p, b_p, c_p) = truth.physical();
    let cl = axis.law().loop_matrix(&a_p, &b_p, &c_p);
    let spectral_radius = linalg::spectral_radius(&cl).map_err(|source| DesignError::Poles {
        axis: axis.name,
        what: "screen loop",
        source,
    })?;
    let stable = spectral_radius < 1.0;
    // Without a disturbance model there are no forces to predict the motion under.
    let prediction = if stable && axis.disturbance.stationary().states() > 0 {
        Some(
            predict(axis, &truth, noise, nominal_passive_rms_m).map_err(|source| {
                DesignError::Riccati {
                    axis: axis.name,
                    which: "closed-loop covariance (Stein equation) of the screen",
                    source,
                }
            })?,
        )
    } else {
        None
    };
    Ok(ScreenResult {
        point,
        spectral_radius,
        stable,
        prediction,
    })
}

/// The design model's structure changed as `p` says (with the machine's `tool_modes` where `p`
/// has them).
pub fn perturbed_structure(
    axis: &AxisDesign,
    p: &TruthPerturbation,
    tool_modes: &[ToolMode],
) -> Structure {
    let tool = ToolActuator {
        stiffness_n_per_m: axis.tool().stiffness_n_per_m * p.stiffness_factor,
        mass_kg: axis.tool().mass_kg * p.mass_factor,
        ..*axis.tool()
    };
    let modes = p.tool_mode_frequency_factor.map_or_else(Vec::new, |f| {
        tool_modes
            .iter()
            .map(|m| ToolMode {
                frequency_hz: m.frequency_hz * f,
                ..*m
            })
            .collect()
    });
    Structure {
        tool,
        modes,
        actuator_bandwidth_hz: axis
            .structure
            .actuator_bandwidth_hz
            .map(|b| b * p.bandwidth_factor),
        actuator_gain: axis.structure.actuator_gain * p.actuator_gain,
    }
}

/// The design model with the truth changed as `p` says (with the machine's `tool_modes` where
/// `p` has them), its disturbance model the stationary part of the design's (the forces the
/// filter expects), and no fictitious white force.
pub fn perturbed_truth(
    axis: &AxisDesign,
    p: &TruthPerturbation,
    tool_modes: &[ToolMode],
) -> Result<AugmentedModel, DesignError> {
    let model_err = |source| DesignError::Model {
        axis: axis.name,
        source,
    };
    let structure = perturbed_structure(axis, p, tool_modes);
    let d = axis.delay();
    let delay = InputDelay::new(d.delay_s * p.delay_factor, d.tick_s).map_err(model_err)?;
    let disturbance = axis
        .disturbance
        .stationary()
        .with_frequencies_scaled(p.mode_frequency_factor);
    let discrete = disturbance.discretize(d.tick_s).map_err(model_err)?;
    let force = axis.force.scaled(p.cut_factor);
    AugmentedModel::build(AugmentedParts {
        structure: &structure,
        force: &force,
        augmentation: axis.model.augmentation,
        disturbance: (disturbance.states() > 0).then_some(&discrete),
        delay: &delay,
        process_noise_force_n: 0.0,
        rolloff_hz: None,
    })
    .map_err(model_err)
}
