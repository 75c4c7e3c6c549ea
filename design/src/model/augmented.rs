//! Eq. 26: the tool-actuator model augmented with the cutting-force model, the disturbance
//! model and the actuation delay, discrete at the loop rate.
//!
//! States, in order: tool [x, v]; the force-model states X_r; the disturbance states (see
//! [`super::disturbance`]); the past force commands u[k-1], u[k-2], ... that are still to act
//! (see [`super::delay`]). Input: the force command u[k] (N). Outputs: row 0 the displacement x
//! (m, what the probe measures at the sampling instant), row 1 the dynamic cutting force
//! f = C_r X_r + D_r x (N, eq. 26's output C_a).
//!
//! Two augmentations are offered:
//! - `Literal`, eq. 26 as printed: X_r is driven by the displacement, but f does not act on the
//!   tool. The regulator then cannot see the force it should cancel: with a state weight on x
//!   only, its gains on X_r are zero.
//! - `Coupled` (the default): the cutting force acts back on the tool, m x'' + b x' + k x =
//!   u(t - tau) - f + d, with the force model's state part held over the tick and its
//!   feed-through D_r acting at once, a true stiffness, as the truth plant applies them.
//!
//! The disturbance forces and the cutting force act without delay, held over the tick; the
//! command acts `tau` after its sample, so over a tick the tool sees the older command until
//! the fraction f and the newer one after it (modified z-transform).

use super::delay::{DelayedZoh, InputDelay, discretize_delayed};
use super::disturbance::DiscreteDisturbance;
use super::{DiscreteStateSpace, ForceModel, ModelError, ToolActuator};
use nalgebra::DMatrix;
use std::ops::Range;

/// How the force model is augmented to the tool-actuator model (`controller.augmentation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Augmentation {
    /// The cutting force acts back on the tool: m x'' + b x' + k x = F_a - f_c (physical).
    #[default]
    Coupled,
    /// Eq. 26 as printed: the force model is driven by the tool displacement but does not act
    /// on the tool, so the regulator cannot see the force it should cancel.
    Literal,
}

/// The tool model the coupled augmentation needs: the force model's feed-through D_r is an
/// instantaneous stiffness acting on the tool, so it joins the actuator's stiffness before the
/// exact discretization (the truth plant integrates it as a stiffness as well).
pub fn coupled_tool(tool: &ToolActuator, force: &ForceModel) -> ToolActuator {
    ToolActuator {
        stiffness_n_per_m: tool.stiffness_n_per_m + force.ss.d[(0, 0)],
        ..*tool
    }
}

/// Where each part of the model sits in the augmented state vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateLayout {
    /// Tool displacement and velocity.
    pub tool: Range<usize>,
    /// Force-model states.
    pub force: Range<usize>,
    /// Disturbance states (empty without a disturbance model).
    pub disturbance: Range<usize>,
    /// Past commands u[k-1], u[k-2], ... (empty without a delay).
    pub past_inputs: Range<usize>,
    /// Total number of states.
    pub n: usize,
}

impl StateLayout {
    /// The states of the physical plant (tool, force model, past commands): everything but the
    /// disturbance, which is exogenous to the feedback loop.
    pub fn physical(&self) -> Vec<usize> {
        self.tool
            .clone()
            .chain(self.force.clone())
            .chain(self.past_inputs.clone())
            .collect()
    }

    /// The disturbance states.
    pub fn exogenous(&self) -> Vec<usize> {
        self.disturbance.clone().collect()
    }
}

/// The augmented design model of one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentedModel {
    /// A, B, C (2 outputs: displacement, cutting force), D.
    pub ss: DiscreteStateSpace,
    /// State layout.
    pub layout: StateLayout,
    /// Which augmentation this is.
    pub augmentation: Augmentation,
    /// The delay the model carries.
    pub delay: InputDelay,
    /// Covariance of the process noise per tick (n x n): a white force on the tool and the
    /// disturbance model's driving noise.
    pub process_noise: DMatrix<f64>,
    /// The modelled disturbance force on the tool, N (1 x n; zero without a disturbance model).
    pub disturbance_output: DMatrix<f64>,
    /// State names with units, in order.
    pub state_names: Vec<String>,
}

/// What the augmented model is built from.
#[derive(Debug, Clone, Copy)]
pub struct AugmentedParts<'a> {
    /// Eq. 25, continuous.
    pub tool: &'a ToolActuator,
    /// Eq. 23/28 at the loop rate.
    pub force: &'a ForceModel,
    /// How the force model joins the tool.
    pub augmentation: Augmentation,
    /// The disturbance model at the loop rate, if any.
    pub disturbance: Option<&'a DiscreteDisturbance>,
    /// The sample-to-actuation delay.
    pub delay: &'a InputDelay,
    /// RMS of the white force on the tool per tick the filter assumes, N.
    pub process_noise_force_n: f64,
}

impl AugmentedModel {
    /// Builds the model (module documentation).
    pub fn build(parts: AugmentedParts<'_>) -> Result<Self, ModelError> {
        let force = parts.force;
        let coupled = parts.augmentation == Augmentation::Coupled;
        let tool = if coupled {
            coupled_tool(parts.tool, force)
        } else {
            *parts.tool
        };
        let (a_c, b_c) = tool.continuous();
        let zoh = discretize_delayed(&a_c, &b_c, parts.delay)?;
        let nf = force.states();
        let nd = parts.disturbance.map_or(0, |d| d.a.nrows());
        let np = parts.delay.past_inputs();
        let layout = StateLayout {
            tool: 0..2,
            force: 2..2 + nf,
            disturbance: 2 + nf..2 + nf + nd,
            past_inputs: 2 + nf + nd..2 + nf + nd + np,
            n: 2 + nf + nd + np,
        };
        let n = layout.n;
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, 1);
        a.view_mut((0, 0), (2, 2)).copy_from(&zoh.phi);
        place_force_model(&mut a, &layout, force, &zoh.gamma_full, coupled);
        let mut process_noise = DMatrix::zeros(n, n);
        let mut disturbance_output = DMatrix::zeros(1, n);
        if let Some(d) = parts.disturbance {
            let r = layout.disturbance.clone();
            a.view_mut((r.start, r.start), (nd, nd)).copy_from(&d.a);
            a.view_mut((0, r.start), (2, nd))
                .copy_from(&(&zoh.gamma_full * &d.output));
            process_noise
                .view_mut((r.start, r.start), (nd, nd))
                .copy_from(&d.q);
            disturbance_output
                .view_mut((0, r.start), (1, nd))
                .copy_from(&d.output);
        }
        place_delay_chain(&mut a, &mut b, &layout, &zoh, parts.delay);
        let white =
            &zoh.gamma_full * zoh.gamma_full.transpose() * parts.process_noise_force_n.powi(2);
        let tool_noise = process_noise.view((0, 0), (2, 2)) + white;
        process_noise
            .view_mut((0, 0), (2, 2))
            .copy_from(&tool_noise);
        let mut c = DMatrix::zeros(2, n);
        c[(0, 0)] = 1.0;
        c[(1, 0)] = force.ss.d[(0, 0)];
        c.view_mut((1, 2), (1, nf)).copy_from(&force.ss.c);
        let state_names = state_names(&layout, parts.disturbance);
        Ok(Self {
            ss: DiscreteStateSpace {
                a,
                b,
                c,
                d: DMatrix::zeros(2, 1),
                ts_s: parts.delay.tick_s,
            },
            layout,
            augmentation: parts.augmentation,
            delay: *parts.delay,
            process_noise,
            disturbance_output,
            state_names,
        })
    }

    /// Number of states.
    pub fn states(&self) -> usize {
        self.layout.n
    }

    /// The measurement row (displacement), 1 x n.
    pub fn measurement_row(&self) -> DMatrix<f64> {
        self.ss.c.rows(0, 1).into_owned()
    }

    /// The dynamic cutting-force row, 1 x n.
    pub fn cutting_force_row(&self) -> DMatrix<f64> {
        self.ss.c.rows(1, 1).into_owned()
    }

    /// The physical plant alone (tool, force model, past commands; no disturbance states):
    /// (A, B, C measurement row), for loop analysis.
    pub fn physical(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let idx = self.layout.physical();
        let a = self.ss.a.select_rows(&idx).select_columns(&idx);
        let b = self.ss.b.select_rows(&idx);
        let c = self.measurement_row().select_columns(&idx);
        (a, b, c)
    }
}

/// X_r[k+1] = A_r X_r + B_r x[k]; coupled: the tool feels -C_r X_r held over the tick (the
/// feed-through D_r is in the tool's stiffness already).
fn place_force_model(
    a: &mut DMatrix<f64>,
    layout: &StateLayout,
    force: &ForceModel,
    gamma_full: &DMatrix<f64>,
    coupled: bool,
) {
    let nf = force.states();
    let f0 = layout.force.start;
    a.view_mut((f0, f0), (nf, nf)).copy_from(&force.ss.a);
    a.view_mut((f0, 0), (nf, 1)).copy_from(&force.ss.b);
    if coupled {
        a.view_mut((0, f0), (2, nf))
            .copy_from(&(-(gamma_full * &force.ss.c)));
    }
}

/// The past commands: p_1 = u[k-1], ..., p_m = u[k-m] with p_1[k+1] = u[k] and
/// p_j[k+1] = p_(j-1)[k]; the tool gets Gamma0 u[k-d] and Gamma1 u[k-d-1].
fn place_delay_chain(
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
    layout: &StateLayout,
    zoh: &DelayedZoh,
    delay: &InputDelay,
) {
    let p0 = layout.past_inputs.start;
    let np = layout.past_inputs.len();
    if np > 0 {
        b[(p0, 0)] = 1.0;
        for j in 1..np {
            a[(p0 + j, p0 + j - 1)] = 1.0;
        }
    }
    let d = delay.whole_ticks as usize;
    // u[k-d]: the command itself when d = 0, else the past input p_d.
    if d == 0 {
        let add = b.view((0, 0), (2, 1)) + &zoh.gamma0;
        b.view_mut((0, 0), (2, 1)).copy_from(&add);
    } else {
        let col = p0 + d - 1;
        let add = a.view((0, col), (2, 1)) + &zoh.gamma0;
        a.view_mut((0, col), (2, 1)).copy_from(&add);
    }
    if delay.has_fraction() {
        let col = p0 + d;
        let add = a.view((0, col), (2, 1)) + &zoh.gamma1;
        a.view_mut((0, col), (2, 1)).copy_from(&add);
    }
}

fn state_names(layout: &StateLayout, disturbance: Option<&DiscreteDisturbance>) -> Vec<String> {
    let mut names = vec!["x_m".to_string(), "v_m_per_s".to_string()];
    names.extend(
        layout
            .force
            .clone()
            .map(|i| format!("X_r{}", i - layout.force.start + 1)),
    );
    if let Some(d) = disturbance {
        names.extend(d.names.iter().cloned());
    }
    names.extend((1..=layout.past_inputs.len()).map(|j| format!("u[k-{j}]_N")));
    names
}
