//! One axis: the augmented model, the LQR gain with its disturbance feedforward, the Kalman
//! filter, and the check that the whole P-LQG loop is stable on the physical plant.

use super::intersample::intersample_weights;
use super::law::LawMatrices;
use crate::linalg::{self, DareSolution, LinalgError};
use crate::model::{
    Augmentation, AugmentedModel, AugmentedParts, DisturbanceModel, ForceModel, InputDelay,
    ModelError, Structure, ToolActuator, coupled_structure,
};
use lathe_control::AxisLawMatrices;
use nalgebra::{Complex, DMatrix};

/// Why an axis could not be designed.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    /// Building the models failed.
    #[error("axis {axis}: {source}")]
    Model {
        /// Axis name.
        axis: &'static str,
        /// The model error.
        source: ModelError,
    },
    /// A Riccati (or the feedforward's Stein) equation had no acceptable solution.
    #[error("axis {axis}: the {which}: {source}")]
    Riccati {
        /// Axis name.
        axis: &'static str,
        /// Which equation.
        which: &'static str,
        /// What the solver said.
        source: LinalgError,
    },
    /// The regulator and estimator are stable but the whole loop with the P gain is not.
    #[error(
        "axis {axis}: the P-LQG loop with proportional_gain_N_per_m = {p_n_per_m} is unstable on the model (spectral radius {spectral_radius:.6}); lower the P gain, or trust the probe less (lqg.measurement_noise_m)"
    )]
    ClosedLoopUnstable {
        /// Axis name.
        axis: &'static str,
        /// The P gain, N/m.
        p_n_per_m: f64,
        /// Largest closed-loop pole modulus.
        spectral_radius: f64,
    },
    /// Some point of the mismatch screen is unstable.
    #[error(
        "the design is fragile: its loop is unstable at screen points {points}; retune it (README, \"Tuning\"), or for a study pass design --allow-fragile"
    )]
    Fragile {
        /// The unstable points, "axis: point (spectral radius r)".
        points: String,
    },
    /// A figure of the design could not be written.
    #[error("design --plot: {message}")]
    Plot {
        /// What failed, with the file.
        message: String,
    },
    /// An eigenvalue computation failed.
    #[error("axis {axis}: computing the poles of the {what}: {source}")]
    Poles {
        /// Axis name.
        axis: &'static str,
        /// Which matrix.
        what: &'static str,
        /// What the numerics said.
        source: LinalgError,
    },
}

/// The design of one axis.
#[derive(Debug, Clone)]
pub struct AxisDesign {
    /// "radial" or "tangential".
    pub name: &'static str,
    /// Eq. 25 and the amplifier's bandwidth as configured (before the coupled augmentation
    /// adds the cutting stiffness).
    pub structure: Structure,
    /// Eq. 23/28 at the loop rate, as a minimal realization (see [`ForceModel::minimal`]):
    /// the model the law is designed on.
    pub force: ForceModel,
    /// The disturbance model the filter assumes.
    pub disturbance: DisturbanceModel,
    /// Eq. 26 with the disturbance model and the delay.
    pub model: AugmentedModel,
    /// K_R (1 x n): u = -K_R x_f - P y (eq. 27).
    pub regulator_gain: DMatrix<f64>,
    /// Kalman filter (measurement-update) gain M = P C' (C P C' + V)^-1 (n x 1).
    pub filter_gain: DMatrix<f64>,
    /// Kalman predictor gain L_e = A M (n x 1), the form of eq. 27 and of `dlqe`-style tools.
    pub predictor_gain: DMatrix<f64>,
    /// The a-priori error covariance P of the steady-state filter.
    pub error_covariance: DMatrix<f64>,
    /// P of figure 7, N/m.
    pub proportional_gain_n_per_m: f64,
    /// Largest actuator force, N.
    pub force_limit_n: f64,
    /// Half stroke, m.
    pub stroke_limit_m: f64,
    /// The probe noise the filter assumes, m RMS.
    pub measurement_noise_m: f64,
    /// eig(A_p - B_p K_p): the regulator on the physical plant.
    pub regulator_poles: Vec<Complex<f64>>,
    /// eig(A - A M C): the estimator error dynamics.
    pub estimator_poles: Vec<Complex<f64>>,
    /// The loop of the physical plant (tool, force model, delay) and the controller.
    pub closed_loop_poles: Vec<Complex<f64>>,
    /// Relative residual of the regulator DARE.
    pub regulator_residual: f64,
    /// Relative residual of the estimator DARE.
    pub estimator_residual: f64,
}

impl AxisDesign {
    /// Eq. 25 as configured.
    pub fn tool(&self) -> &ToolActuator {
        &self.structure.tool
    }

    /// The law as the control loop runs it.
    pub fn law(&self) -> LawMatrices<'_> {
        LawMatrices {
            a: &self.model.ss.a,
            b: &self.model.ss.b,
            c: self.model.ss.c.rows(0, 1).into_owned(),
            k: &self.regulator_gain,
            m: &self.filter_gain,
            p: self.proportional_gain_n_per_m,
        }
    }

    /// The law's matrices for `lathe-control` (the controller is built from them).
    pub fn law_matrices(&self) -> AxisLawMatrices {
        AxisLawMatrices {
            name: self.name,
            a: self.model.ss.a.clone(),
            b: self.model.ss.b.clone(),
            regulator_gain: self.regulator_gain.clone(),
            filter_gain: self.filter_gain.clone(),
            cutting_force_row: self.model.cutting_force_row(),
            disturbance_row: self.model.disturbance_output.clone(),
            proportional_gain_n_per_m: self.proportional_gain_n_per_m,
            force_limit_n: self.force_limit_n,
            stroke_limit_m: self.stroke_limit_m,
        }
    }

    /// The delay the design models.
    pub fn delay(&self) -> &InputDelay {
        &self.model.delay
    }

    /// Largest pole modulus of the loop on the physical plant.
    pub fn spectral_radius(&self) -> f64 {
        max_modulus(&self.closed_loop_poles)
    }
}

/// The LQG weights and noises of one axis (`[axes.<name>.lqg]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqgWeights {
    /// Weight on the displacement, 1/m^2.
    pub displacement_weight_per_m2: f64,
    /// Weight on the velocity, s^2/m^2.
    pub velocity_weight_s2_per_m2: f64,
    /// Weight on the cutting force, 1/N^2.
    pub cutting_force_weight_per_n2: f64,
    /// Weight the displacement over the whole tick, not only at the samples.
    pub intersample_cost: bool,
    /// Weight on the control force, 1/N^2.
    pub control_force_weight_per_n2: f64,
    /// Process noise of the force the filter assumes, N RMS.
    pub process_noise_force_n: f64,
    /// Probe noise the filter assumes, m RMS.
    pub measurement_noise_m: f64,
    /// The roll-off: the corner of the command's high-pass whose output the regulator
    /// weights, Hz (None: no roll-off).
    pub control_rolloff_hz: Option<f64>,
    /// Its weight, 1/N^2.
    pub control_rolloff_weight_per_n2: f64,
}

/// What one axis is designed from: its models, weights, gain and limits (the app fills it from
/// `[axes.<name>]` and `[controller]`).
#[derive(Debug, Clone)]
pub struct AxisSpec {
    /// Eq. 25 and the amplifier's bandwidth as configured.
    pub structure: Structure,
    /// Eq. 23/28 at the loop rate.
    pub force: ForceModel,
    /// The disturbance model (empty: none).
    pub disturbance: DisturbanceModel,
    /// How the force model joins the tool model.
    pub augmentation: Augmentation,
    /// The LQG weights and noises.
    pub lqg: LqgWeights,
    /// The proportional gain P, N/m.
    pub proportional_gain_n_per_m: f64,
    /// The actuator's force limit, N.
    pub force_limit_n: f64,
    /// The stroke guard's limit, m.
    pub stroke_limit_m: f64,
}

/// Designs one axis at `loop_rate_hz` with the sample-to-actuation delay `delay_s`.
pub fn design_axis(
    name: &'static str,
    axis: AxisSpec,
    loop_rate_hz: f64,
    delay_s: f64,
) -> Result<AxisDesign, DesignError> {
    let model_err = |source| DesignError::Model { axis: name, source };
    let tick_s = 1.0 / loop_rate_hz;
    let AxisSpec {
        structure,
        force,
        disturbance,
        augmentation,
        lqg,
        proportional_gain_n_per_m,
        force_limit_n,
        stroke_limit_m,
    } = axis;
    // Non-minimal parts (an identified model of too high an order) only make the equations
    // ill-conditioned: the law is designed on the minimal realization.
    let force = force.minimal().map_err(model_err)?;
    let delay = InputDelay::new(delay_s, tick_s).map_err(model_err)?;
    let discrete = disturbance.discretize(tick_s).map_err(model_err)?;
    let model = AugmentedModel::build(AugmentedParts {
        structure: &structure,
        force: &force,
        augmentation,
        disturbance: (disturbance.states() > 0).then_some(&discrete),
        delay: &delay,
        process_noise_force_n: lqg.process_noise_force_n,
        rolloff_hz: lqg.control_rolloff_hz,
    })
    .map_err(model_err)?;

    let riccati = |which| {
        move |source| DesignError::Riccati {
            axis: name,
            which,
            source,
        }
    };
    let regulator = solve_regulator(&model, &lqg, &structure, &force)
        .map_err(riccati("regulator (LQR) Riccati equation"))?;
    let estimator = solve_estimator(&model, lqg.measurement_noise_m)
        .map_err(riccati("estimator (Kalman) Riccati equation"))?;
    let (filter_gain, predictor_gain) = kalman_gains(&model, &estimator.x, lqg.measurement_noise_m);
    let p_gain = proportional_gain_n_per_m;
    let (estimator_poles, closed_loop_poles) = loop_poles(
        name,
        &model,
        &regulator.gain,
        (&filter_gain, &predictor_gain),
        p_gain,
    )?;
    Ok(AxisDesign {
        name,
        structure,
        force,
        disturbance,
        regulator_gain: regulator.gain,
        filter_gain,
        predictor_gain,
        error_covariance: estimator.x.clone(),
        proportional_gain_n_per_m: p_gain,
        force_limit_n,
        stroke_limit_m,
        measurement_noise_m: lqg.measurement_noise_m,
        regulator_poles: regulator.poles,
        estimator_poles,
        closed_loop_poles,
        regulator_residual: regulator.residual,
        estimator_residual: estimator.relative_residual,
        model,
    })
}

/// Eigenvalues, as the design reports them.
type Poles = Vec<Complex<f64>>;

/// The estimator's and the closed loop's poles of the law with the regulator gain `k`, the
/// filter and predictor gains and the proportional gain `p_gain`; an error when the loop is
/// not stable.
fn loop_poles(
    name: &'static str,
    model: &AugmentedModel,
    k: &DMatrix<f64>,
    (filter_gain, predictor_gain): (&DMatrix<f64>, &DMatrix<f64>),
    p_gain: f64,
) -> Result<(Poles, Poles), DesignError> {
    let poles = |what: &'static str, m: &DMatrix<f64>| {
        linalg::eigenvalues(m).map_err(|source| DesignError::Poles {
            axis: name,
            what,
            source,
        })
    };
    let c = model.measurement_row();
    let estimator_poles = poles("estimator", &(&model.ss.a - predictor_gain * &c))?;
    let law = LawMatrices {
        a: &model.ss.a,
        b: &model.ss.b,
        c: c.clone(),
        k,
        m: filter_gain,
        p: p_gain,
    };
    let (a_p, b_p, c_p) = model.physical();
    let closed_loop_poles = poles("closed loop", &law.loop_matrix(&a_p, &b_p, &c_p))?;
    let spectral_radius = max_modulus(&closed_loop_poles);
    if spectral_radius.is_nan() || spectral_radius >= 1.0 {
        return Err(DesignError::ClosedLoopUnstable {
            axis: name,
            p_n_per_m: p_gain,
            spectral_radius,
        });
    }
    Ok((estimator_poles, closed_loop_poles))
}

fn max_modulus(poles: &[Complex<f64>]) -> f64 {
    poles.iter().map(|z| z.norm()).fold(0.0, f64::max)
}

/// The regulator: LQR on the physical plant, plus the feedforward of the disturbance states.
struct Regulator {
    /// K over the whole augmented state (1 x n).
    gain: DMatrix<f64>,
    poles: Vec<Complex<f64>>,
    residual: f64,
}

/// LQR with Q = q_x x^2 + q_v v^2 + q_f f^2, R = r on the physical plant, and the disturbance
/// cancelled by output regulation (the internal-model principle).
///
/// With the physical states p and the exogenous disturbance states w,
/// p+ = A_pp p + A_pw w + B_p u, w+ = A_ww w, x = C_x p: the regulator equations
/// Pi A_ww = A_pp Pi + A_pw + B_p Gamma, C_x Pi = 0 give the trajectory p = Pi w along which
/// the input u = Gamma w holds the tool exactly at x = 0 whatever the disturbance does (it
/// predicts the disturbance over the actuation delay through the past-input rows of Pi). The
/// LQR then acts on the deviation from it, p - Pi w, with the cost on the displacement and
/// on u - Gamma w, so cancelling the disturbance costs nothing and a constant force (the bias)
/// leaves no mean deflection: u = -K_p p + (K_p Pi + Gamma) w.
fn solve_regulator(
    model: &AugmentedModel,
    l: &LqgWeights,
    structure: &Structure,
    force: &ForceModel,
) -> Result<Regulator, LinalgError> {
    let phys = model.layout.physical();
    let exo = model.layout.exogenous();
    let a = &model.ss.a;
    let a_pp = a.select_rows(&phys).select_columns(&phys);
    let b_p = model.ss.b.select_rows(&phys);
    let np = phys.len();
    let mut q = DMatrix::zeros(np, np);
    q[(1, 1)] = l.velocity_weight_s2_per_m2;
    if l.cutting_force_weight_per_n2 > 0.0 {
        let cf = model.cutting_force_row().select_columns(&phys);
        q += cf.transpose() * &cf * l.cutting_force_weight_per_n2;
    }
    let mut r = DMatrix::from_element(1, 1, l.control_force_weight_per_n2);
    let coupled = model.augmentation == Augmentation::Coupled;
    let cross = if l.intersample_cost {
        // The displacement weighted over the whole tick, not only at the samples.
        let design_structure = if coupled {
            coupled_structure(structure, force)
        } else {
            structure.continuous()
        };
        let weights = intersample_weights(
            model,
            &design_structure,
            force,
            coupled,
            l.displacement_weight_per_m2,
        )?;
        q += weights.q;
        r += weights.r;
        Some(weights.s)
    } else {
        // The displacement the probe measures (the holder's, in the design model).
        let x = model.measurement_row().select_columns(&phys);
        q += x.transpose() * &x * l.displacement_weight_per_m2;
        None
    };
    // The roll-off: control above its corner costs more.
    let cross = match &model.rolloff {
        Some(h) if l.control_rolloff_weight_per_n2 > 0.0 => {
            let w = l.control_rolloff_weight_per_n2;
            let c = h.c.select_columns(&phys);
            q += c.transpose() * &c * w;
            r[(0, 0)] += w * h.d * h.d;
            let s = c.transpose() * (w * h.d);
            Some(cross.map_or(s.clone(), |x| x + s))
        }
        _ => cross,
    };
    let plant: DareSolution = linalg::solve_dare(&a_pp, &b_p, &q, &r, cross.as_ref())?;
    let mut gain = DMatrix::zeros(1, model.states());
    for (j, &i) in phys.iter().enumerate() {
        gain[(0, i)] = plant.k[(0, j)];
    }
    if !exo.is_empty() {
        disturbance_feedforward(model, (&a_pp, &b_p), &plant.k, &mut gain)?;
    }
    Ok(Regulator {
        gain,
        poles: plant.closed_loop_eigenvalues,
        residual: plant.relative_residual,
    })
}

/// The regulator's gain on the disturbance states (into `gain`): from the regulator equations
/// of the physical plant (`a_pp`, `b_p`) under the plant's LQR gain `k_p`.
fn disturbance_feedforward(
    model: &AugmentedModel,
    (a_pp, b_p): (&DMatrix<f64>, &DMatrix<f64>),
    k_p: &DMatrix<f64>,
    gain: &mut DMatrix<f64>,
) -> Result<(), LinalgError> {
    let phys = model.layout.physical();
    let exo = model.layout.exogenous();
    let a = &model.ss.a;
    let a_pw = a.select_rows(&phys).select_columns(&exo);
    let a_ww = a.select_rows(&exo).select_columns(&exo);
    let c_x = model.measurement_row().select_columns(&phys);
    // The disturbance's blocks (one per resonator, hardness, bias) are independent: solve
    // the regulator equations block by block (small systems instead of one large one).
    for block in diagonal_blocks(&a_ww) {
        let s = a_ww.select_rows(&block).select_columns(&block);
        let e = a_pw.select_columns(&block);
        let (pi, gamma) = linalg::solve_regulator_equations(a_pp, b_p, &c_x, &e, &s)?;
        // u = -K_p p + (K_p Pi + Gamma) w, so the gain on w (u = -K w) is -(K_p Pi + Gamma).
        let k_w = -(k_p * &pi + &gamma);
        for (j, &w) in block.iter().enumerate() {
            gain[(0, exo[w])] = k_w[(0, j)];
        }
    }
    Ok(())
}

/// The index sets of the diagonal blocks of `a` (the states that reach one another through
/// non-zero entries), each in ascending order.
fn diagonal_blocks(a: &DMatrix<f64>) -> Vec<Vec<usize>> {
    let n = a.nrows();
    let mut block_of: Vec<Option<usize>> = vec![None; n];
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    for start in 0..n {
        if block_of[start].is_some() {
            continue;
        }
        let id = blocks.len();
        let mut members = vec![start];
        block_of[start] = Some(id);
        let mut i = 0;
        while i < members.len() {
            let r = members[i];
            for c in 0..n {
                if block_of[c].is_none() && (a[(r, c)] != 0.0 || a[(c, r)] != 0.0) {
                    block_of[c] = Some(id);
                    members.push(c);
                }
            }
            i += 1;
        }
        members.sort_unstable();
        blocks.push(members);
    }
    blocks
}

/// Kalman: the dual DARE (A', C', W, V). Its solution is the a-priori covariance P.
///
/// The past commands of the delay are known exactly (the law put them there), so their
/// estimation error is zero: P is zero on their rows and columns, and the DARE is solved on
/// the other states alone (the past commands enter those only as known inputs).
fn solve_estimator(
    model: &AugmentedModel,
    measurement_noise_m: f64,
) -> Result<DareSolution, LinalgError> {
    let known = model.layout.known();
    let keep: Vec<usize> = (0..model.states()).filter(|i| !known.contains(i)).collect();
    let a = model.ss.a.select_rows(&keep).select_columns(&keep);
    let w = model.process_noise.select_rows(&keep).select_columns(&keep);
    let w = 0.5 * (&w + w.transpose());
    let c = model.measurement_row().select_columns(&keep);
    let v = DMatrix::from_element(1, 1, measurement_noise_m.powi(2));
    let reduced = linalg::solve_dare(&a.transpose(), &c.transpose(), &w, &v, None)?;
    let n = model.states();
    let mut x = DMatrix::zeros(n, n);
    for (i, &ri) in keep.iter().enumerate() {
        for (j, &rj) in keep.iter().enumerate() {
            x[(ri, rj)] = reduced.x[(i, j)];
        }
    }
    Ok(DareSolution { x, ..reduced })
}

/// Filter gain M = P C' (C P C' + V)^-1 and predictor gain A M.
fn kalman_gains(
    model: &AugmentedModel,
    p: &DMatrix<f64>,
    measurement_noise_m: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let c = model.measurement_row();
    let s = (&c * p * c.transpose())[(0, 0)] + measurement_noise_m.powi(2);
    let m = p * c.transpose() / s;
    let l = &model.ss.a * &m;
    (m, l)
}
