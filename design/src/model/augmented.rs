//! Eq. 26: the tool-actuator model augmented with the cutting-force model, the disturbance
//! model and the actuation delay, discrete at the loop rate.
//!
//! States, in order: the tool holder's structure (eq. 25's [x, v], then any tool modes and the
//! amplifier's lag, see [`super::structure`]); the force-model states X_r; the disturbance
//! states (see [`super::disturbance`]); the past force commands u[k-1], u[k-2], ... that are
//! still to act (see [`super::delay`]). Input: the force command u[k] (N). Outputs: row 0 the
//! probe's displacement (m, at the sampling instant), row 1 the dynamic cutting force
//! f = C_r X_r + D_r x_edge (N, eq. 26's output C_a). The force model is driven by the
//! cutting edge's displacement and acts on the edge; the disturbance forces act on the holder.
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
//!
//! Last, optionally, the roll-off states: a second-order Butterworth high-pass of the command,
//! which acts on nothing; the regulator weights its output, so that control above the corner
//! costs more (the law's gain rolls off there, against spillover into the tool's own modes).

use super::delay::{DelayedZoh, InputDelay, discretize_delayed};
use super::disturbance::DiscreteDisturbance;
use super::{ContinuousStructure, DiscreteStateSpace, ForceModel, ModelError, Structure};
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

/// The structure the coupled augmentation needs: the force model's feed-through D_r is an
/// instantaneous stiffness at the edge, so it joins the structure before the exact
/// discretization (the truth plant integrates it as a stiffness as well).
pub fn coupled_structure(structure: &Structure, force: &ForceModel) -> ContinuousStructure {
    structure
        .continuous()
        .with_edge_stiffness(force.ss.d[(0, 0)])
}

/// Where each part of the model sits in the augmented state vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateLayout {
    /// The structure's states (tool displacement and velocity first).
    pub tool: Range<usize>,
    /// Force-model states.
    pub force: Range<usize>,
    /// Disturbance states (empty without a disturbance model).
    pub disturbance: Range<usize>,
    /// Past commands u[k-1], u[k-2], ... (empty without a delay).
    pub past_inputs: Range<usize>,
    /// The command's high-pass for the roll-off cost (empty without one).
    pub rolloff: Range<usize>,
    /// Total number of states.
    pub n: usize,
}

impl StateLayout {
    /// The states of the physical plant (tool, force model, past commands) and the roll-off's
    /// (driven by the command too): everything but the disturbance, which is exogenous to the
    /// feedback loop.
    pub fn physical(&self) -> Vec<usize> {
        self.tool
            .clone()
            .chain(self.force.clone())
            .chain(self.past_inputs.clone())
            .chain(self.rolloff.clone())
            .collect()
    }

    /// The states the law knows exactly (the past commands and the roll-off, which it put
    /// there): the estimator leaves them out.
    pub fn known(&self) -> Vec<usize> {
        self.past_inputs
            .clone()
            .chain(self.rolloff.clone())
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
    /// The roll-off's output, when the model has one.
    pub rolloff: Option<RolloffOutput>,
}

/// What the augmented model is built from.
#[derive(Debug, Clone, Copy)]
pub struct AugmentedParts<'a> {
    /// Eq. 25 and the structure around it, continuous.
    pub structure: &'a Structure,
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
    /// The corner of the roll-off's high-pass, Hz (None: no roll-off states).
    pub rolloff_hz: Option<f64>,
}

/// The roll-off's output: the command's high-pass, hp\[k\] = C x\[k\] + D u\[k\].
#[derive(Debug, Clone, PartialEq)]
pub struct RolloffOutput {
    /// 1 x n.
    pub c: DMatrix<f64>,
    /// The feed-through of the command.
    pub d: f64,
}

impl StateLayout {
    /// The blocks of `ns` tool, `nf` force-model, `nd` disturbance, `np` past-input and `nr`
    /// roll-off states, stacked in that order.
    fn stacked(ns: usize, nf: usize, nd: usize, np: usize, nr: usize) -> Self {
        let p0 = ns + nf + nd;
        StateLayout {
            tool: 0..ns,
            force: ns..ns + nf,
            disturbance: ns + nf..p0,
            past_inputs: p0..p0 + np,
            rolloff: p0 + np..p0 + np + nr,
            n: p0 + np + nr,
        }
    }
}

impl AugmentedModel {
    /// Builds the model (module documentation).
    pub fn build(parts: AugmentedParts<'_>) -> Result<Self, ModelError> {
        parts.structure.check()?;
        let force = parts.force;
        let coupled = parts.augmentation == Augmentation::Coupled;
        let structure = if coupled {
            coupled_structure(parts.structure, force)
        } else {
            parts.structure.continuous()
        };
        let zoh = discretize_delayed(&structure.a, &structure.b_command, parts.delay)?;
        let forces = held_force_inputs(&structure, parts.delay.tick_s)?;
        let ns = structure.states();
        let nf = force.states();
        let nd = parts.disturbance.map_or(0, |d| d.a.nrows());
        let np = parts.delay.past_inputs();
        let nr = if parts.rolloff_hz.is_some() { 2 } else { 0 };
        let layout = StateLayout::stacked(ns, nf, nd, np, nr);
        let n = layout.n;
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, 1);
        a.view_mut((0, 0), (ns, ns)).copy_from(&zoh.phi);
        place_force_model(&mut a, &layout, force, &structure, &forces.edge, coupled);
        let mut process_noise = DMatrix::zeros(n, n);
        let mut disturbance_output = DMatrix::zeros(1, n);
        if let Some(d) = parts.disturbance {
            let r = layout.disturbance.clone();
            a.view_mut((r.start, r.start), (nd, nd)).copy_from(&d.a);
            a.view_mut((0, r.start), (ns, nd))
                .copy_from(&(&forces.holder * &d.output));
            process_noise
                .view_mut((r.start, r.start), (nd, nd))
                .copy_from(&d.q);
            disturbance_output
                .view_mut((0, r.start), (1, nd))
                .copy_from(&d.output);
        }
        place_delay_chain(&mut a, &mut b, &layout, &zoh, parts.delay);
        let rolloff = match parts.rolloff_hz {
            Some(corner_hz) => Some(place_rolloff(
                &mut a,
                &mut b,
                &layout,
                corner_hz,
                parts.delay.tick_s,
            )?),
            None => None,
        };
        let white =
            &forces.holder * forces.holder.transpose() * parts.process_noise_force_n.powi(2);
        let tool_noise = process_noise.view((0, 0), (ns, ns)) + white;
        process_noise
            .view_mut((0, 0), (ns, ns))
            .copy_from(&tool_noise);
        let mut c = DMatrix::zeros(2, n);
        c.view_mut((0, 0), (1, ns)).copy_from(&structure.c_probe);
        if let Some(d) = parts.disturbance {
            c.view_mut((0, layout.disturbance.start), (1, nd))
                .copy_from(&d.measurement);
        }
        c.view_mut((1, 0), (1, ns))
            .copy_from(&(&structure.c_edge * force.ss.d[(0, 0)]));
        c.view_mut((1, ns), (1, nf)).copy_from(&force.ss.c);
        let state_names = state_names(parts.structure, &layout, parts.disturbance);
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
            rolloff,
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

/// The forces held over a tick with no delay, on the edge (the cutting force) and on the holder
/// (the disturbance), as input matrices over one tick: int_0^T e^(A s) ds B.
struct HeldForceInputs {
    edge: DMatrix<f64>,
    holder: DMatrix<f64>,
}

fn held_force_inputs(s: &ContinuousStructure, tick_s: f64) -> Result<HeldForceInputs, ModelError> {
    let ns = s.states();
    let mut b = DMatrix::zeros(ns, 2);
    b.set_column(0, &s.b_edge.column(0));
    b.set_column(1, &s.b_holder.column(0));
    let (_, gamma) =
        crate::linalg::zoh(&s.a, &b, tick_s).map_err(|source| ModelError::Numerics {
            what: "discretizing the held forces on the tool over one tick".into(),
            source,
        })?;
    Ok(HeldForceInputs {
        edge: gamma.columns(0, 1).into_owned(),
        holder: gamma.columns(1, 1).into_owned(),
    })
}

/// X_r[k+1] = A_r X_r + B_r x_edge[k]; coupled: the edge feels -C_r X_r held over the tick (the
/// feed-through D_r is in the structure's stiffness already).
fn place_force_model(
    a: &mut DMatrix<f64>,
    layout: &StateLayout,
    force: &ForceModel,
    structure: &ContinuousStructure,
    gamma_edge: &DMatrix<f64>,
    coupled: bool,
) {
    let nf = force.states();
    let ns = layout.tool.len();
    let f0 = layout.force.start;
    a.view_mut((f0, f0), (nf, nf)).copy_from(&force.ss.a);
    a.view_mut((f0, 0), (nf, ns))
        .copy_from(&(&force.ss.b * &structure.c_edge));
    if coupled {
        a.view_mut((0, f0), (ns, nf))
            .copy_from(&(-(gamma_edge * &force.ss.c)));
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
    let ns = layout.tool.len();
    // u[k-d]: the command itself when d = 0, else the past input p_d.
    if d == 0 {
        let add = b.view((0, 0), (ns, 1)) + &zoh.gamma0;
        b.view_mut((0, 0), (ns, 1)).copy_from(&add);
    } else {
        let col = p0 + d - 1;
        let add = a.view((0, col), (ns, 1)) + &zoh.gamma0;
        a.view_mut((0, col), (ns, 1)).copy_from(&add);
    }
    if delay.has_fraction() {
        let col = p0 + d;
        let add = a.view((0, col), (ns, 1)) + &zoh.gamma1;
        a.view_mut((0, col), (ns, 1)).copy_from(&add);
    }
}

/// The roll-off: H(s) = s^2 / (s^2 + sqrt(2) w s + w^2) of the command, in states scaled to N
/// (z1 = w^2 x1, z2 = w x2 of the canonical form), discretized exactly for the command held
/// over the tick.
fn place_rolloff(
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
    layout: &StateLayout,
    corner_hz: f64,
    tick_s: f64,
) -> Result<RolloffOutput, ModelError> {
    let w = 2.0 * std::f64::consts::PI * corner_hz;
    let r2 = std::f64::consts::SQRT_2;
    let a_c = DMatrix::from_row_slice(2, 2, &[0.0, w, -w, -r2 * w]);
    let b_c = DMatrix::from_row_slice(2, 1, &[0.0, w]);
    let (ad, bd) =
        crate::linalg::zoh(&a_c, &b_c, tick_s).map_err(|source| ModelError::Numerics {
            what: format!("discretizing the {corner_hz} Hz roll-off"),
            source,
        })?;
    let r = layout.rolloff.start;
    a.view_mut((r, r), (2, 2)).copy_from(&ad);
    b.view_mut((r, 0), (2, 1)).copy_from(&bd);
    let mut c = DMatrix::zeros(1, layout.n);
    c[(0, r)] = -1.0;
    c[(0, r + 1)] = -r2;
    Ok(RolloffOutput { c, d: 1.0 })
}

fn state_names(
    structure: &Structure,
    layout: &StateLayout,
    disturbance: Option<&DiscreteDisturbance>,
) -> Vec<String> {
    let mut names = structure.state_names();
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
    names.extend((1..=layout.rolloff.len()).map(|j| format!("rolloff{j}_N")));
    names
}
