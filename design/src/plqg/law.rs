//! The control law as matrices, exactly as `lathe_control` runs it every tick:
//!
//!   x_f = x_pred + M (y - C x_pred),   u = -K_R x_f - P y,   x_pred+ = A x_f + B u,
//!
//! and what follows from it for analysis: the controller as a system from the measured
//! displacement y to the force command u, and the closed loop around a plant.

use nalgebra::DMatrix;

/// The law's matrices (borrowed from a design).
#[derive(Debug, Clone)]
pub struct LawMatrices<'a> {
    /// The model's A (n x n).
    pub a: &'a DMatrix<f64>,
    /// The model's B (n x 1).
    pub b: &'a DMatrix<f64>,
    /// The measurement row C (1 x n).
    pub c: DMatrix<f64>,
    /// The regulator gain K_R (1 x n).
    pub k: &'a DMatrix<f64>,
    /// The filter gain M (n x 1).
    pub m: &'a DMatrix<f64>,
    /// The proportional gain P, N/m.
    pub p: f64,
}

/// The controller from y to u: x_pred+ = A_c x_pred + B_c y, u = C_c x_pred + D_c y.
#[derive(Debug, Clone)]
pub struct ControllerSystem {
    /// (A - B K)(I - M C).
    pub a: DMatrix<f64>,
    /// A M - B (K M + P).
    pub b: DMatrix<f64>,
    /// -K (I - M C).
    pub c: DMatrix<f64>,
    /// -(K M + P).
    pub d: f64,
}

impl LawMatrices<'_> {
    /// Number of controller states.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// The controller as a system from y to u (substituting the measurement update into the
    /// prediction).
    pub fn controller(&self) -> ControllerSystem {
        let n = self.states();
        let i_mc = DMatrix::identity(n, n) - self.m * &self.c;
        let km_p = (self.k * self.m)[(0, 0)] + self.p;
        ControllerSystem {
            a: (self.a - self.b * self.k) * &i_mc,
            b: self.a * self.m - self.b * km_p,
            c: -(self.k * &i_mc),
            d: -km_p,
        }
    }

    /// The closed loop around the plant z+ = A_p z + B_p u, y = C_p z, on the states
    /// [z; x_pred] (the plant's first, then the controller's).
    pub fn loop_matrix(
        &self,
        a_p: &DMatrix<f64>,
        b_p: &DMatrix<f64>,
        c_p: &DMatrix<f64>,
    ) -> DMatrix<f64> {
        let k = self.controller();
        let (np, n) = (a_p.nrows(), self.states());
        let mut cl = DMatrix::zeros(np + n, np + n);
        cl.view_mut((0, 0), (np, np))
            .copy_from(&(a_p + b_p * k.d * c_p));
        cl.view_mut((0, np), (np, n)).copy_from(&(b_p * &k.c));
        cl.view_mut((np, 0), (n, np)).copy_from(&(&k.b * c_p));
        cl.view_mut((np, np), (n, n)).copy_from(&k.a);
        cl
    }

    /// How the probe noise v enters the loop of [`LawMatrices::loop_matrix`] (y = C_p z + v):
    /// the column [B_p D_c; B_c].
    pub fn noise_column(&self, b_p: &DMatrix<f64>) -> DMatrix<f64> {
        let k = self.controller();
        let (np, n) = (b_p.nrows(), self.states());
        let mut col = DMatrix::zeros(np + n, 1);
        col.view_mut((0, 0), (np, 1)).copy_from(&(b_p * k.d));
        col.view_mut((np, 0), (n, 1)).copy_from(&k.b);
        col
    }
}
