//! Input validation shared by every public function: shapes, finiteness, symmetry,
//! sample times. Each check returns the precise [`LinalgError`] naming the matrix and entry.

use nalgebra::DMatrix;

use super::LinalgError;

/// Relative tolerance for symmetry: entries (i, j) and (j, i) may differ by this fraction of
/// the larger of |m_ij| + |m_ji| and sqrt(|m_ii m_jj|). Both scales are unchanged by a
/// diagonal state scaling, so badly scaled weights such as Q = diag(1e12, 1e4) are judged
/// fairly on their small entries too, while rounding noise in an entry that should be zero
/// (as from C'C) is measured against its row and column.
const SYMMETRY_RTOL: f64 = 1e-10;

/// Require every entry to be finite; report the first offender in row-major order.
pub(crate) fn finite(m: &DMatrix<f64>, matrix: &'static str) -> Result<(), LinalgError> {
    for row in 0..m.nrows() {
        for col in 0..m.ncols() {
            let value = m[(row, col)];
            if !value.is_finite() {
                return Err(LinalgError::NotFinite {
                    matrix,
                    row,
                    col,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// Require a non-empty square matrix with finite entries; return its order.
pub(crate) fn square(m: &DMatrix<f64>, matrix: &'static str) -> Result<usize, LinalgError> {
    let (rows, cols) = m.shape();
    if rows == 0 || cols == 0 {
        return Err(LinalgError::Empty { matrix, rows, cols });
    }
    if rows != cols {
        return Err(LinalgError::NotSquare { matrix, rows, cols });
    }
    finite(m, matrix)?;
    Ok(rows)
}

/// Require exactly `expected_rows x expected_cols` and finite entries.
pub(crate) fn shape(
    m: &DMatrix<f64>,
    matrix: &'static str,
    expected_rows: usize,
    expected_cols: usize,
) -> Result<(), LinalgError> {
    let (rows, cols) = m.shape();
    if (rows, cols) != (expected_rows, expected_cols) {
        return Err(LinalgError::ShapeMismatch {
            matrix,
            rows,
            cols,
            expected_rows,
            expected_cols,
        });
    }
    finite(m, matrix)
}

/// Require a square matrix symmetric to [`SYMMETRY_RTOL`] (see there), reporting the worst
/// pair. Shapes and finiteness must have been checked before.
pub(crate) fn symmetric(m: &DMatrix<f64>, matrix: &'static str) -> Result<(), LinalgError> {
    let mut worst: Option<(f64, usize, usize)> = None;
    for row in 0..m.nrows() {
        for col in (row + 1)..m.ncols() {
            let (value, transposed) = (m[(row, col)], m[(col, row)]);
            let gap = (value - transposed).abs();
            let own = value.abs() + transposed.abs();
            let diagonal = (m[(row, row)].abs() * m[(col, col)].abs()).sqrt();
            let allowed = SYMMETRY_RTOL * own.max(diagonal);
            if gap <= allowed {
                continue;
            }
            let ratio = if allowed > 0.0 {
                gap / allowed
            } else {
                f64::INFINITY
            };
            if worst.is_none_or(|(w, _, _)| ratio > w) {
                worst = Some((ratio, row, col));
            }
        }
    }
    match worst {
        None => Ok(()),
        Some((_, row, col)) => Err(LinalgError::NotSymmetric {
            matrix,
            row,
            col,
            value: m[(row, col)],
            transposed: m[(col, row)],
        }),
    }
}

/// Require a finite, strictly positive sample time in seconds.
pub(crate) fn sample_time(value: f64, name: &'static str) -> Result<f64, LinalgError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(LinalgError::InvalidSampleTime { name, value })
    }
}

/// Fail with [`LinalgError::Overflow`] when a computed result is not finite.
pub(crate) fn finite_result(
    m: DMatrix<f64>,
    operation: &'static str,
    input_norm: f64,
) -> Result<DMatrix<f64>, LinalgError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(m)
    } else {
        Err(LinalgError::Overflow {
            operation,
            norm: input_norm,
        })
    }
}

/// The (induced) 1-norm: the largest absolute column sum.
pub(crate) fn norm1(m: &DMatrix<f64>) -> f64 {
    m.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// (m + m') / 2: removes rounding asymmetry from a matrix that is symmetric in exact
/// arithmetic.
pub(crate) fn symmetrize(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetry_is_judged_per_entry_and_scale_free() {
        // Rounding noise in a zero entry, measured against its diagonal: accepted.
        let noisy = DMatrix::from_row_slice(2, 2, &[1e12, 1e-6, -2e-6, 1e4]);
        assert!(symmetric(&noisy, "Q").is_ok());
        // A real asymmetry in a small entry of a badly scaled matrix: refused.
        let skew = DMatrix::from_row_slice(2, 2, &[1e12, 1.0, 2.0, 1e4]);
        assert!(matches!(
            symmetric(&skew, "Q"),
            Err(LinalgError::NotSymmetric { row: 0, col: 1, .. })
        ));
        let zero_diagonal = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 1.0 + 1e-12, 0.0]);
        assert!(symmetric(&zero_diagonal, "Q").is_ok());
    }
}
