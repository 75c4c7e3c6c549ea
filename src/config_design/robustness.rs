//! Robustness as a first-class output: per axis the margins and the mismatch screen, and the
//! verdict that `design`, `check` and `run` act on.

use super::{Design, DesignError, Margins, Screen, ScreenTruth, margins, probe_noise, screen};
use crate::config::Config;
use lathe_hal::AXES;
use serde::Serialize;

/// One axis's margins and screen.
#[derive(Debug, Clone, Serialize)]
pub struct AxisRobustness {
    /// The axis.
    pub axis: &'static str,
    /// Margins at the plant input, with the modelled delay.
    pub margins: Margins,
    /// The mismatch screen (the nominal point first).
    pub screen: Screen,
}

/// Both axes.
#[derive(Debug, Clone, Serialize)]
pub struct Robustness {
    /// Radial, tangential.
    pub axes: [AxisRobustness; AXES],
}

impl Robustness {
    /// Margins and screen of both axes of `design` (the probe noise from `config`).
    pub fn assess(design: &Design, config: &Config) -> Result<Self, DesignError> {
        let [(_, r), (_, t)] = config.axes.iter();
        let probes = [probe_noise(&r.probe), probe_noise(&t.probe)];
        let machines = [r, t].map(|a| ScreenTruth {
            tool_modes: crate::model_config::tool_modes(a),
            actuator_gain: 1.0 - a.actuator.hysteresis_fraction,
        });
        let axis = |i: usize| -> Result<AxisRobustness, DesignError> {
            let a = &design.axes[i];
            Ok(AxisRobustness {
                axis: a.name,
                margins: margins(a),
                screen: screen(a, &probes[i], &machines[i])?,
            })
        };
        Ok(Self {
            axes: [axis(0)?, axis(1)?],
        })
    }

    /// Every unstable screen point, as "axis: point (spectral radius r)".
    pub fn unstable_points(&self) -> Vec<String> {
        self.axes
            .iter()
            .flat_map(|a| {
                a.screen.unstable().into_iter().map(move |r| {
                    format!(
                        "{}: {} (spectral radius {:.4})",
                        a.axis, r.point.label, r.spectral_radius
                    )
                })
            })
            .collect()
    }

    /// `Err` naming the unstable points, if any.
    pub fn require_stable(&self) -> Result<(), DesignError> {
        let points = self.unstable_points();
        if points.is_empty() {
            Ok(())
        } else {
            Err(DesignError::Fragile {
                points: points.join("; "),
            })
        }
    }
}
