//! The regulator's displacement cost between the samples: q_x / T int_0^T x(t_k + s)^2 ds
//! instead of q_x x[k]^2, where it matters (low loop rates, where the tool mode moves a lot
//! within a tick).
//!
//! Within tick k the structure integrates z' = A z + B_e F_e + B_u u(s) from its state z_k, with
//! the inputs held piecewise: the cutting force's state part -C_r X_r[k] on the edge all tick,
//! the older command u[k-d-1] until the delay's fraction f and the newer u[k-d] after it
//! (modified z-transform); x is the probe's reading C_p z.
//! So x(t_k + s) = L(s) [p_k; u_k], linear in the physical states p and the command u, and
//! the cost is [p; u]' (q_x / T int L(s)' L(s) ds) [p; u]: a state weight, a cross weight and
//! an input weight for the Riccati equation. The integral is taken by 8-point Gauss-Legendre
//! quadrature on each piece, exact to rounding for a tick of at most a few radians of the
//! tool mode.

use crate::linalg::{self, LinalgError};
use crate::model::{AugmentedModel, ContinuousStructure, ForceModel};
use nalgebra::DMatrix;

/// Gauss-Legendre nodes and weights on [-1, 1], 8 points.
const GAUSS_8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_2, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_2, 0.101_228_536_290_376_26),
];

/// The cost q_x / T int x^2 over the tick as weights on [p; u] (p the physical states in the
/// order of `model.layout.physical()`): p' Q p + 2 p' S u + u' R u.
#[derive(Debug, Clone)]
pub struct IntersampleWeights {
    /// On the physical states.
    pub q: DMatrix<f64>,
    /// The cross term, states by command.
    pub s: DMatrix<f64>,
    /// On the command, 1 x 1.
    pub r: DMatrix<f64>,
}

/// The weights of q_x / T int x^2 over the tick (see [`IntersampleWeights`]).
pub fn intersample_weights(
    model: &AugmentedModel,
    structure: &ContinuousStructure,
    force: &ForceModel,
    coupled: bool,
    q_x: f64,
) -> Result<IntersampleWeights, LinalgError> {
    let layout = &model.layout;
    let delay = &model.delay;
    let np = layout.n - layout.disturbance.len();
    let ns = layout.tool.len();
    let nf = layout.force.len();
    // Indices in [p; u]: the structure 0..ns; force states ns..ns + nf; past commands after;
    // u last.
    let past0 = ns + nf;
    let u_idx = np;
    let d = delay.whole_ticks as usize;
    let newer = if d == 0 { u_idx } else { past0 + d - 1 };
    let older = past0 + d; // only used with a fraction
    let a_c = &structure.a;
    let mut b_c = DMatrix::zeros(ns, 2);
    b_c.set_column(0, &structure.b_command.column(0));
    b_c.set_column(1, &structure.b_edge.column(0));
    let c_p = &structure.c_probe;
    let t = delay.tick_s;
    let f = delay.fraction_s;
    // x(s) = C_p [Phi(s) z0 + Gamma(s) [u_piece; F_e]], with the pieces split at f.
    let row_at = |s: f64| -> Result<DMatrix<f64>, LinalgError> {
        let mut row = DMatrix::zeros(1, np + 1);
        let (phi, gam) = linalg::zoh(a_c, &b_c, s)?;
        row.view_mut((0, 0), (1, ns)).copy_from(&(c_p * &phi));
        let g = (c_p * &gam).transpose();
        let (g_u, g_e) = (g[(0, 0)], g[(1, 0)]);
        if coupled {
            for j in 0..nf {
                row[(0, ns + j)] -= g_e * force.ss.c[(0, j)];
            }
        }
        if f > 0.0 && s <= f {
            row[(0, older)] += g_u;
        } else if f > 0.0 {
            // u_older acted over [0, f), then evolved; u_newer from f to s.
            let (_, gam_f) = linalg::zoh(a_c, &b_c.columns(0, 1).into_owned(), f)?;
            let (phi_rest, gam_rest) = linalg::zoh(a_c, &b_c.columns(0, 1).into_owned(), s - f)?;
            row[(0, older)] += (c_p * &phi_rest * &gam_f)[(0, 0)];
            row[(0, newer)] += (c_p * &gam_rest)[(0, 0)];
        } else {
            row[(0, newer)] += g_u;
        }
        Ok(row)
    };
    let mut total = DMatrix::zeros(np + 1, np + 1);
    let pieces: Vec<(f64, f64)> = if f > 0.0 {
        vec![(0.0, f), (f, t)]
    } else {
        vec![(0.0, t)]
    };
    for (lo, hi) in pieces {
        let half = 0.5 * (hi - lo);
        let mid = 0.5 * (hi + lo);
        for (node, weight) in GAUSS_8 {
            // Nodes strictly inside the piece: s > 0, and s != f.
            let row = row_at(mid + half * node)?;
            total += row.transpose() * &row * (weight * half);
        }
    }
    total *= q_x / t;
    let total = 0.5 * (&total + total.transpose());
    Ok(IntersampleWeights {
        q: total.view((0, 0), (np, np)).into_owned(),
        s: total.view((0, np), (np, 1)).into_owned(),
        r: total.view((np, np), (1, 1)).into_owned(),
    })
}
