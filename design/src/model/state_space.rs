//! A discrete-time state-space model on dynamic matrices (design-time only).

use crate::linalg::{self, LinalgError};
use nalgebra::{Complex, DMatrix};

/// x[k+1] = A x\[k\] + B u\[k\], y\[k\] = C x\[k\] + D u\[k\], sampled every `ts_s` seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteStateSpace {
    /// n x n state matrix.
    pub a: DMatrix<f64>,
    /// n x m input matrix.
    pub b: DMatrix<f64>,
    /// p x n output matrix.
    pub c: DMatrix<f64>,
    /// p x m feed-through.
    pub d: DMatrix<f64>,
    /// Sample period, s.
    pub ts_s: f64,
}

impl DiscreteStateSpace {
    /// Number of states.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// The poles (eigenvalues of A), in the z-plane.
    pub fn poles(&self) -> Result<Vec<Complex<f64>>, LinalgError> {
        linalg::eigenvalues(&self.a)
    }

    /// Static gain C (I - A)^-1 B + D (p x m); `None` when A has a pole at z = 1.
    pub fn dc_gain(&self) -> Option<DMatrix<f64>> {
        let n = self.states();
        let lu = (DMatrix::identity(n, n) - &self.a).lu();
        let x = lu.solve(&self.b)?;
        Some(&self.c * x + &self.d)
    }
}

/// A matrix from a list of rows, checking the shape.
pub(crate) fn matrix_from_rows(
    rows: &[Vec<f64>],
    n_rows: usize,
    n_cols: usize,
) -> Option<DMatrix<f64>> {
    if rows.len() != n_rows || rows.iter().any(|r| r.len() != n_cols) {
        return None;
    }
    Some(DMatrix::from_fn(n_rows, n_cols, |i, j| rows[i][j]))
}
