//! The rate planner: for the CAN bus of a configuration, both cycle modes (`sync`: SYNC + TPDO +
//! RPDO; `probe`: TPDO + RPDO) and the loop rates the bus carries within
//! `can.max_bus_load_fraction`, the bus load, the sample-to-actuation delay the delay model
//! gives at that rate and mode ([`crate::actuation_delay`]), and what the design reaches there: the
//! predicted RMS reduction per axis from the loop's covariance (the design's own prediction,
//! [`crate::config_design::predict`] through its robustness screen) and the screen's worst case.
//!
//! Every candidate is the configuration itself with the loop rate (and in probe mode the cycle)
//! changed, designed with the configuration's weights: [`config_at`] builds it, so that
//! `simulate` can run exactly the design the planner predicts for. A force model that is a pure
//! feed-through (its B or C zero: a static cutting stiffness, the same at every rate) is
//! re-stated at the candidate rate; one with dynamics is resampled by the design as usual (and
//! a rate it cannot be resampled to is reported as the candidate's error).
//!
//! Runs before the loop; allocation is fine here.

use crate::actuation_delay::{ActuationDelay, controller_delay};
use crate::config::Config;
use crate::config_design::{DesignError, Robustness, design};
use lathe_hal::can::CycleMode;
use lathe_hal::can::bus_load::{BitRates, cycle_budget};
use serde::Serialize;

/// Why there is no plan.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The configuration has no CAN bus to plan for.
    #[error(
        "plan: hal.backend is {0:?}; the planner plans the loop rate of a CAN bus (hal.backend = \"socketcan\" with its [can] table)"
    )]
    NotCan(&'static str),
    /// The step between candidate rates is not usable.
    #[error("plan: --step-hz {0}: expected a rate step in Hz, finite and >= 1")]
    Step(f64),
    /// Even the slowest rate the tool mode allows does not fit on the bus.
    #[error(
        "plan: the bus at {rates} carries at most {max_hz:.0} Hz within can.max_bus_load_fraction = {max_load_fraction}, below the {min_hz:.0} Hz the tool mode needs (3 samples per period)"
    )]
    NoRate {
        /// The bus.
        rates: BitRates,
        /// Highest rate in the faster mode.
        max_hz: f64,
        /// The configured limit.
        max_load_fraction: f64,
        /// The slowest admissible rate.
        min_hz: f64,
    },
}

/// One axis at one candidate.
#[derive(Debug, Clone, Serialize)]
pub struct AxisOutlook {
    /// "radial" or "tangential".
    pub axis: &'static str,
    /// The nominal predicted RMS reduction, percent (None: no disturbance model to predict
    /// against, or the nominal loop is unstable).
    pub predicted_reduction_percent: Option<f64>,
    /// The screen's worst point.
    pub worst_point: String,
    /// Its predicted reduction, percent (None: unstable there).
    pub worst_reduction_percent: Option<f64>,
    /// The largest spectral radius over the screen.
    pub worst_spectral_radius: f64,
    /// How many of the screen's corners (k, m and delay at their extremes together) are
    /// unstable: reported, not part of the pick.
    pub unstable_corners: usize,
    /// The largest spectral radius over the corners.
    pub worst_corner_spectral_radius: f64,
}

/// One loop rate in one cycle mode.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    /// "sync" or "probe".
    pub cycle: CycleMode,
    /// The loop rate, Hz.
    pub loop_rate_hz: f64,
    /// The bus load of the cycle at this rate, heartbeats included (fraction).
    pub bus_load_fraction: f64,
    /// The sample-to-actuation delay the design models, s.
    pub actuation_delay_s: f64,
    /// The same in loop periods.
    pub actuation_delay_ticks: f64,
    /// Where the delay came from.
    pub actuation_delay_source: String,
    /// Per axis; empty when the design failed.
    pub axes: Vec<AxisOutlook>,
    /// Every screen point of both axes is stable.
    pub robust: bool,
    /// Why the design failed, when it did.
    pub error: Option<String>,
}

impl Candidate {
    /// The smaller nominal predicted reduction of the two axes, percent.
    pub fn least_predicted_percent(&self) -> Option<f64> {
        least(self.axes.iter().map(|a| a.predicted_reduction_percent))
    }

    /// The smaller screen-worst predicted reduction of the two axes, percent.
    pub fn least_worst_percent(&self) -> Option<f64> {
        least(self.axes.iter().map(|a| a.worst_reduction_percent))
    }
}

fn least(v: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    v.collect::<Option<Vec<f64>>>()
        .and_then(|v| v.into_iter().reduce(f64::min))
}

/// One cycle mode's bus budget.
#[derive(Debug, Clone, Serialize)]
pub struct ModeBudget {
    /// The mode.
    pub cycle: CycleMode,
    /// Its frames, in words.
    pub frames: &'static str,
    /// Bus time of one cycle, worst case, s.
    pub cycle_time_s: f64,
    /// The highest loop rate within `max_bus_load_fraction`, Hz.
    pub max_loop_rate_hz: f64,
    /// When the amplifier applies a command in this mode: the configured
    /// `can.amplifier_apply` for SYNC, on arrival for the probe cycle (see [`config_at`]).
    pub amplifier_apply: &'static str,
}

/// The plan.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// The bus, e.g. "1 Mbit/s nominal / 5 Mbit/s data".
    pub bus: String,
    /// CAN FD.
    pub fd: bool,
    /// The configured `can.max_bus_load_fraction`.
    pub max_bus_load_fraction: f64,
    /// The slowest rate the tool mode admits (3 samples per period), Hz.
    pub min_loop_rate_hz: f64,
    /// Per mode.
    pub modes: Vec<ModeBudget>,
    /// Every candidate, sync first, by rate.
    pub candidates: Vec<Candidate>,
    /// Index into `candidates` of the best: robust on the whole screen, then the highest
    /// smaller-axis nominal prediction (ties: the higher screen worst case).
    pub best: Option<usize>,
}

impl Plan {
    /// The best candidate.
    pub fn best(&self) -> Option<&Candidate> {
        self.best.and_then(|i| self.candidates.get(i))
    }
}

/// Candidate rates are multiples of this step (plus each mode's highest rate), Hz.
pub const DEFAULT_STEP_HZ: f64 = 200.0;

/// The configuration `config` at `loop_rate_hz` in cycle `mode`: the loop rate, the cycle
/// (probe mode has no SYNC to latch a command at, so the amplifier applies on arrival), the
/// delay from the delay model (a configured `controller.actuation_delay_s` is dropped: it
/// was for the configured rate), and pure feed-through force models re-stated at the rate.
pub fn config_at(config: &Config, loop_rate_hz: f64, mode: CycleMode) -> Config {
    let mut c = config.clone();
    let from_hz = c.controller.loop_rate_hz;
    c.controller.loop_rate_hz = loop_rate_hz;
    c.controller.actuation_delay_s = None;
    c.controller.measured_sample_to_command = None;
    let mut can = c.can_config();
    can.cycle = mode;
    if mode == CycleMode::Probe {
        can.amplifier_apply = lathe_hal::can::AmplifierApply::Arrival;
    }
    c.can = Some(can);
    for axis in [&mut c.axes.radial, &mut c.axes.tangential] {
        if let Some(f) = axis.force_model.as_mut() {
            let zero = |m: &Vec<Vec<f64>>| m.iter().flatten().all(|x| *x == 0.0);
            let feed_through = zero(&f.b) || zero(&f.c);
            let at_loop_rate = ((f.sample_rate_hz - from_hz) / from_hz).abs() < 1e-9;
            if feed_through && at_loop_rate {
                f.sample_rate_hz = loop_rate_hz;
            }
        }
    }
    c
}

/// The slowest loop rate the configuration's tool modes admit, Hz.
pub fn min_loop_rate_hz(config: &Config) -> f64 {
    config
        .axes
        .iter()
        .iter()
        .map(|(_, a)| {
            crate::model_config::tool_actuator(&a.tool).natural_frequency_hz()
                * crate::config::MIN_SAMPLES_PER_PERIOD
        })
        .fold(0.0, f64::max)
}

/// Plans the loop rate of `config`'s bus with candidates every `step_hz`.
pub fn plan(config: &Config, step_hz: f64) -> Result<Plan, PlanError> {
    let backend = crate::config::backend::of(config);
    let Some(can) = backend.planned_bus(config) else {
        return Err(PlanError::NotCan(backend.name()));
    };
    if !(step_hz.is_finite() && step_hz >= 1.0) {
        return Err(PlanError::Step(step_hz));
    }
    let budget = cycle_budget(&can);
    let max_load = can.max_bus_load_fraction;
    let min_hz = min_loop_rate_hz(config);
    let modes: Vec<ModeBudget> = CycleMode::ALL
        .iter()
        .map(|&m| ModeBudget {
            cycle: m,
            frames: m.frames(),
            cycle_time_s: budget.cycle_time_in_s(m),
            max_loop_rate_hz: budget.max_loop_rate_hz_in(m, max_load),
            amplifier_apply: match config_at(config, config.controller.loop_rate_hz, m)
                .can_config()
                .amplifier_apply
            {
                lathe_hal::can::AmplifierApply::Sync => "at the next SYNC",
                lathe_hal::can::AmplifierApply::Arrival => "on arrival",
            },
        })
        .collect();
    let top = modes.iter().map(|m| m.max_loop_rate_hz).fold(0.0, f64::max);
    if top < min_hz {
        return Err(PlanError::NoRate {
            rates: budget.rates,
            max_hz: top,
            max_load_fraction: max_load,
            min_hz,
        });
    }
    let mut candidates = Vec::new();
    for m in &modes {
        for rate in candidate_rates(min_hz, m.max_loop_rate_hz, step_hz) {
            candidates.push(evaluate(config, rate, m.cycle, &budget));
        }
    }
    let best = best_of(&candidates);
    Ok(Plan {
        bus: budget.rates.to_string(),
        fd: can.fd,
        max_bus_load_fraction: max_load,
        min_loop_rate_hz: min_hz,
        modes,
        candidates,
        best,
    })
}

/// Multiples of `step_hz` from the first at or above `min_hz`, and `max_hz` floored to 10 Hz.
fn candidate_rates(min_hz: f64, max_hz: f64, step_hz: f64) -> Vec<f64> {
    let top = (max_hz / 10.0).floor() * 10.0;
    if top < min_hz {
        return Vec::new();
    }
    let mut v = Vec::new();
    let mut r = (min_hz / step_hz).ceil() * step_hz;
    while r < top - 1e-9 {
        v.push(r);
        r += step_hz;
    }
    v.push(top);
    v
}

fn evaluate(
    config: &Config,
    rate: f64,
    mode: CycleMode,
    budget: &lathe_hal::can::CycleBudget,
) -> Candidate {
    let c = config_at(config, rate, mode);
    let delay: ActuationDelay = controller_delay(&c);
    let mut cand = Candidate {
        cycle: mode,
        loop_rate_hz: rate,
        bus_load_fraction: budget.load_fraction_in(mode, rate),
        actuation_delay_s: delay.delay_s,
        actuation_delay_ticks: delay.ticks(rate),
        actuation_delay_source: delay.source,
        axes: Vec::new(),
        robust: false,
        error: None,
    };
    let assessed = design(&c).and_then(|d| Robustness::assess(&d, &c));
    match assessed {
        Ok(r) => {
            cand.robust = r.unstable_points().is_empty();
            cand.axes = r
                .axes
                .iter()
                .map(|a| {
                    let worst = a.screen.worst();
                    AxisOutlook {
                        axis: a.axis,
                        predicted_reduction_percent: a
                            .screen
                            .nominal()
                            .map(|p| p.reduction_percent),
                        worst_point: worst.map_or(String::new(), |w| w.point.label.to_string()),
                        worst_reduction_percent: worst
                            .and_then(|w| w.prediction)
                            .map(|p| p.reduction_percent),
                        worst_spectral_radius: a.screen.worst_spectral_radius(),
                        unstable_corners: a.screen.unstable_corners().len(),
                        worst_corner_spectral_radius: a.screen.worst_corner_spectral_radius(),
                    }
                })
                .collect();
        }
        Err(e) => cand.error = Some(describe(&e)),
    }
    cand
}

fn describe(e: &DesignError) -> String {
    e.to_string()
}

/// Robust on the whole screen, then the highest smaller-axis nominal prediction, then the
/// higher smaller-axis worst case.
fn best_of(candidates: &[Candidate]) -> Option<usize> {
    candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| c.robust && c.error.is_none())
        .filter_map(|(i, c)| Some((i, c.least_predicted_percent()?, c.least_worst_percent()?)))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(a.2.total_cmp(&b.2)))
        .map(|(i, _, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidate_rates_step_up_to_the_highest() {
        assert_eq!(
            candidate_rates(2529.0, 2939.7, 200.0),
            vec![2600.0, 2800.0, 2930.0]
        );
        assert_eq!(candidate_rates(2529.0, 2605.0, 200.0), vec![2600.0]);
        assert!(candidate_rates(2529.0, 2500.0, 200.0).is_empty());
    }
}
