//! The tool holder as the actuator, the probe and the cut see it: eq. 25's mass on the
//! actuator's spring, the amplifier's bandwidth, and the structural modes of the tool beyond
//! the actuator (shank, insert holder) as a chain of masses.
//!
//! Bodies: 0 is the holder on the actuator (stiffness k_ac, damping b_ac to the machine);
//! body j (1..=n) is the j-th tool mode's mass m_j on a spring k_j = m_j (2 pi f_j)^2 and a
//! damper c_j = 2 zeta_j m_j 2 pi f_j to body j - 1, each f_j being the mode's frequency with
//! the body before it held still. The moving mass of eq. 25 is the whole chain's, so the
//! holder carries m - sum m_j and the chain's low-frequency behaviour is eq. 25's. The
//! cutting edge sits on the last body; the probe reads x_0 + sum_j p_j (x_j - x_(j-1)) (p_j
//! the mode's `probe_fraction`: 0 on the holder, 1 on the mode's mass). The actuator's force
//! acts on the holder, through a first-order lag F_a' = w_b (u - F_a) when a bandwidth is
//! given (the amplifier and the coil), directly otherwise.
//!
//! States, in order: x_0, v_0, x_1, v_1, ..., x_n, v_n, then F_a with a lag. Positive
//! displacement and force point into the workpiece.

use nalgebra::DMatrix;
use std::f64::consts::PI;

use super::{ModelError, ToolActuator};

/// The most tool modes a structure carries (the truth plant's fixed-size state holds them).
pub const MAX_TOOL_MODES: usize = 2;

/// The most states of a structure: the holder, the modes and the lag.
pub const MAX_STRUCTURE_STATES: usize = 2 + 2 * MAX_TOOL_MODES + 1;

/// One structural mode of the tool beyond the actuator's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ToolMode {
    /// Natural frequency with the body before it held still, Hz.
    pub frequency_hz: f64,
    /// Damping ratio, dimensionless.
    pub damping_ratio: f64,
    /// The mode's mass (the part of the moving mass beyond its spring), kg.
    pub mass_kg: f64,
    /// How much of the mode's relative motion the probe reads (0: the probe is before the
    /// mode's spring, on the holder side; 1: on the mode's mass).
    pub probe_fraction: f64,
}

impl ToolMode {
    /// The mode's spring, N/m.
    pub fn stiffness_n_per_m(&self) -> f64 {
        self.mass_kg * (2.0 * PI * self.frequency_hz).powi(2)
    }

    /// The mode's damper, N s/m.
    pub fn damping_n_s_per_m(&self) -> f64 {
        2.0 * self.damping_ratio * self.mass_kg * 2.0 * PI * self.frequency_hz
    }
}

/// The tool holder: eq. 25, the amplifier's bandwidth, the tool's own modes.
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// Eq. 25: the whole moving mass on the actuator.
    pub tool: ToolActuator,
    /// The tool's modes beyond the actuator, from the holder outwards (the last carries the
    /// cutting edge).
    pub modes: Vec<ToolMode>,
    /// The amplifier-coil bandwidth (first-order lag), Hz; `None`: the force follows the
    /// command at once.
    pub actuator_bandwidth_hz: Option<f64>,
    /// The actuator's small-signal gain from command to force (1 in the design model; below 1
    /// in a truth whose actuator has hysteresis).
    pub actuator_gain: f64,
}

/// A structure's continuous state-space model (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousStructure {
    /// n x n.
    pub a: DMatrix<f64>,
    /// The actuator command, N (n x 1): into the lag, or onto the holder without one (times
    /// the actuator's small-signal gain).
    pub b_command: DMatrix<f64>,
    /// A force on the cutting edge, N (n x 1).
    pub b_edge: DMatrix<f64>,
    /// A force on the holder (the machine's base force, the actuator's hysteresis), N (n x 1).
    pub b_holder: DMatrix<f64>,
    /// The probe's reading, m (1 x n).
    pub c_probe: DMatrix<f64>,
    /// The cutting edge's displacement, m (1 x n).
    pub c_edge: DMatrix<f64>,
    /// The actuator's force, N (1 x n; the command itself is not a state without a lag, and
    /// this row is zero then).
    pub c_actuator: DMatrix<f64>,
}

impl ContinuousStructure {
    /// Number of states.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// The same with a stiffness `k_n_per_m` between the edge and the workpiece (the cut's
    /// feed-through): the edge feels -k x_edge, continuously.
    pub fn with_edge_stiffness(&self, k_n_per_m: f64) -> Self {
        let mut s = self.clone();
        s.a -= &self.b_edge * &self.c_edge * k_n_per_m;
        s
    }
}

impl Structure {
    /// Eq. 25 alone: one body, no lag.
    pub fn rigid(tool: ToolActuator) -> Self {
        Self {
            tool,
            modes: Vec::new(),
            actuator_bandwidth_hz: None,
            actuator_gain: 1.0,
        }
    }

    /// Number of states.
    pub fn states(&self) -> usize {
        2 + 2 * self.modes.len() + usize::from(self.actuator_bandwidth_hz.is_some())
    }

    /// The mass the holder carries itself, kg.
    pub fn holder_mass_kg(&self) -> f64 {
        self.tool.mass_kg - self.modes.iter().map(|m| m.mass_kg).sum::<f64>()
    }

    /// Checks that the structure is physical: positive masses, frequencies and bandwidth,
    /// damping >= 0, probe fractions in [0, 1], at most [`MAX_TOOL_MODES`] modes.
    pub fn check(&self) -> Result<(), ModelError> {
        let bad = |reason: String| Err(ModelError::Structure { reason });
        if self.modes.len() > MAX_TOOL_MODES {
            return bad(format!(
                "{} tool modes; at most {MAX_TOOL_MODES}",
                self.modes.len()
            ));
        }
        for (j, m) in self.modes.iter().enumerate() {
            let ok = m.frequency_hz.is_finite()
                && m.frequency_hz > 0.0
                && m.mass_kg.is_finite()
                && m.mass_kg > 0.0
                && m.damping_ratio.is_finite()
                && m.damping_ratio >= 0.0
                && (0.0..=1.0).contains(&m.probe_fraction);
            if !ok {
                return bad(format!(
                    "tool mode {}: expected frequency > 0 Hz, mass > 0 kg, damping >= 0 and a probe fraction in [0, 1], got {m:?}",
                    j + 1
                ));
            }
        }
        if self.holder_mass_kg() <= 0.0 {
            return bad(format!(
                "the tool modes' masses ({} kg) leave no mass for the holder (eq. 25's moving mass {} kg)",
                self.tool.mass_kg - self.holder_mass_kg(),
                self.tool.mass_kg
            ));
        }
        if let Some(bw) = self.actuator_bandwidth_hz
            && !(bw.is_finite() && bw > 0.0)
        {
            return bad(format!("actuator bandwidth {bw} Hz: expected > 0"));
        }
        if !(self.actuator_gain.is_finite() && self.actuator_gain > 0.0) {
            return bad(format!(
                "actuator gain {}: expected > 0",
                self.actuator_gain
            ));
        }
        Ok(())
    }

    /// The continuous model (module documentation).
    pub fn continuous(&self) -> ContinuousStructure {
        let n = self.states();
        let bodies = 1 + self.modes.len();
        let mut a = DMatrix::zeros(n, n);
        let mut mass = vec![self.holder_mass_kg()];
        mass.extend(self.modes.iter().map(|m| m.mass_kg));
        // Springs and dampers: the actuator from the machine to body 0, mode j from body j - 1
        // to body j.
        let mut link = |from: Option<usize>, to: usize, k: f64, c: f64| {
            let (xt, vt) = (2 * to, 2 * to + 1);
            a[(vt, xt)] -= k / mass[to];
            a[(vt, vt)] -= c / mass[to];
            if let Some(f) = from {
                let (xf, vf) = (2 * f, 2 * f + 1);
                a[(vt, xf)] += k / mass[to];
                a[(vt, vf)] += c / mass[to];
                a[(vf, xt)] += k / mass[f];
                a[(vf, vt)] += c / mass[f];
                a[(vf, xf)] -= k / mass[f];
                a[(vf, vf)] -= c / mass[f];
            }
        };
        link(
            None,
            0,
            self.tool.stiffness_n_per_m,
            self.tool.damping_n_s_per_m,
        );
        for (j, m) in self.modes.iter().enumerate() {
            link(Some(j), j + 1, m.stiffness_n_per_m(), m.damping_n_s_per_m());
        }
        for body in 0..bodies {
            a[(2 * body, 2 * body + 1)] = 1.0;
        }
        let mut b_holder = DMatrix::zeros(n, 1);
        b_holder[(1, 0)] = 1.0 / mass[0];
        let mut b_edge = DMatrix::zeros(n, 1);
        b_edge[(2 * bodies - 1, 0)] = 1.0 / mass[bodies - 1];
        let mut c_edge = DMatrix::zeros(1, n);
        c_edge[(0, 2 * (bodies - 1))] = 1.0;
        let mut c_probe = DMatrix::zeros(1, n);
        c_probe[(0, 0)] = 1.0;
        for (j, m) in self.modes.iter().enumerate() {
            c_probe[(0, 2 * (j + 1))] += m.probe_fraction;
            c_probe[(0, 2 * j)] -= m.probe_fraction;
        }
        let mut c_actuator = DMatrix::zeros(1, n);
        let b_command = match self.actuator_bandwidth_hz {
            Some(bw) => {
                let w = 2.0 * PI * bw;
                let lag = n - 1;
                a[(lag, lag)] = -w;
                a[(1, lag)] = 1.0 / mass[0];
                c_actuator[(0, lag)] = 1.0;
                let mut b = DMatrix::zeros(n, 1);
                b[(lag, 0)] = w * self.actuator_gain;
                b
            }
            None => &b_holder * self.actuator_gain,
        };
        ContinuousStructure {
            a,
            b_command,
            b_edge,
            b_holder,
            c_probe,
            c_edge,
            c_actuator,
        }
    }

    /// State names with units, in order.
    pub fn state_names(&self) -> Vec<String> {
        let mut names = vec!["x_m".to_string(), "v_m_per_s".to_string()];
        for j in 1..=self.modes.len() {
            names.push(format!("x_tool_mode{j}_m"));
            names.push(format!("v_tool_mode{j}_m_per_s"));
        }
        if self.actuator_bandwidth_hz.is_some() {
            names.push("F_actuator_N".into());
        }
        names
    }

    /// The static deflection of every state under a force `f_edge_n` on the edge and
    /// `f_holder_n` on the holder (zero command).
    pub fn static_state(&self, f_edge_n: f64, f_holder_n: f64) -> Result<Vec<f64>, ModelError> {
        let s = self.continuous();
        let rhs = -(&s.b_edge * f_edge_n + &s.b_holder * f_holder_n);
        let x = s.a.clone().lu().solve(&rhs).ok_or(ModelError::Structure {
            reason: "the structure's stiffness matrix is singular".into(),
        })?;
        Ok(x.iter().copied().collect())
    }
}

/// The shipped truth's tool mode (configs/sim.toml), for tests.
#[cfg(test)]
pub(crate) fn shank_mode() -> ToolMode {
    ToolMode {
        frequency_hz: 3000.0,
        damping_ratio: 0.03,
        mass_kg: 0.12,
        probe_fraction: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Complex;

    fn tool() -> ToolActuator {
        ToolActuator {
            mass_kg: 0.53,
            stiffness_n_per_m: 14.6e6,
            damping_n_s_per_m: 10.0,
        }
    }

    fn compliance(
        s: &ContinuousStructure,
        w: f64,
        b: &DMatrix<f64>,
        c: &DMatrix<f64>,
    ) -> Complex<f64> {
        let n = s.states();
        let m = DMatrix::from_fn(n, n, |i, j| {
            let d = if i == j {
                Complex::new(0.0, w)
            } else {
                Complex::new(0.0, 0.0)
            };
            d - Complex::new(s.a[(i, j)], 0.0)
        });
        let rhs = b.map(|x| Complex::new(x, 0.0));
        let x = m.lu().solve(&rhs).unwrap();
        (c.map(|x| Complex::new(x, 0.0)) * x)[(0, 0)]
    }

    #[test]
    fn the_rigid_structure_is_eq_25() {
        let s = Structure::rigid(tool()).continuous();
        let (a, b) = tool().continuous();
        assert_eq!(s.a, a);
        assert_eq!(s.b_command, b);
        assert_eq!(s.b_edge, b);
        assert_eq!(s.c_probe, s.c_edge);
    }

    #[test]
    fn a_stiff_tool_mode_leaves_the_low_frequency_compliance_of_eq_25() {
        let mode = shank_mode();
        let s = Structure {
            modes: vec![mode],
            ..Structure::rigid(tool())
        };
        let c = s.continuous();
        // Static compliance at the edge: the actuator's and the shank's in series.
        let k_shank = mode.stiffness_n_per_m();
        let g0 = compliance(&c, 0.0, &c.b_edge, &c.c_edge).re;
        let want = 1.0 / 14.6e6 + 1.0 / k_shank;
        assert!((g0 / want - 1.0).abs() < 1e-12, "{g0} vs {want}");
        // At the probe (on the holder) the shank's compliance is not seen.
        let g0p = compliance(&c, 0.0, &c.b_edge, &c.c_probe).re;
        assert!((g0p * 14.6e6 - 1.0).abs() < 1e-12);
        // The edge's compliance has two resonances: eq. 25's near 835 Hz and the tool mode's
        // above 3 kHz (the holder's reduced mass raises it).
        let eig = crate::linalg::eigenvalues(&c.a).unwrap();
        let mut f: Vec<f64> = eig.iter().map(|z| z.norm() / (2.0 * PI)).collect();
        f.sort_by(f64::total_cmp);
        assert!((f[0] / 835.0 - 1.0).abs() < 0.05, "{f:?}");
        assert!(f[3] > 3000.0 && f[3] < 3600.0, "{f:?}");
    }

    #[test]
    fn the_lag_filters_the_command() {
        let s = Structure {
            actuator_bandwidth_hz: Some(1000.0),
            ..Structure::rigid(tool())
        };
        let c = s.continuous();
        let w = 2.0 * PI * 1000.0;
        // The actuator force over the command at the bandwidth: 1 / (1 + j).
        let g = compliance(&c, w, &c.b_command, &c.c_actuator);
        assert!((g - Complex::new(0.5, -0.5)).norm() < 1e-12, "{g}");
    }

    #[test]
    fn unphysical_structures_are_refused() {
        let mode = ToolMode {
            frequency_hz: 3000.0,
            damping_ratio: 0.03,
            mass_kg: 0.6,
            probe_fraction: 0.0,
        };
        let s = Structure {
            modes: vec![mode],
            ..Structure::rigid(tool())
        };
        assert!(s.check().is_err(), "heavier than the moving mass");
        let s = Structure {
            actuator_bandwidth_hz: Some(0.0),
            ..Structure::rigid(tool())
        };
        assert!(s.check().is_err());
    }
}
