//! The one error type of the linear-algebra module.
//!
//! Every fallible function of [`crate::linalg`] returns `Result<_, LinalgError>`. Each
//! variant carries enough context (which matrix, which entry, the sizes, the measured
//! residual or spectral radius) for a caller to print an actionable message without
//! re-deriving anything.

use nalgebra::Complex;

/// Why a linear-algebra computation refused its input or failed.
///
/// Matrix names (`matrix` fields) are the names used by the caller's API, e.g. `"A"`, `"B"`,
/// `"Q"`, `"R"`, `"S"` for [`crate::linalg::solve_dare`] (the same as the keys of the
/// reference JSON files), `"A_c"`/`"B_c"` for continuous-time models, `"A_d"`/`"B_d"` for
/// discrete-time ones.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinalgError {
    /// A matrix has no rows or no columns where at least one of each is needed.
    #[error("matrix {matrix} is empty ({rows} x {cols}); at least 1 x 1 is required")]
    Empty {
        /// Name of the offending matrix.
        matrix: &'static str,
        /// Its number of rows.
        rows: usize,
        /// Its number of columns.
        cols: usize,
    },

    /// A matrix that must be square is not.
    #[error("matrix {matrix} must be square, got {rows} x {cols}")]
    NotSquare {
        /// Name of the offending matrix.
        matrix: &'static str,
        /// Its number of rows.
        rows: usize,
        /// Its number of columns.
        cols: usize,
    },

    /// A matrix does not have the shape its partners require.
    #[error(
        "shape mismatch: {matrix} is {rows} x {cols}, expected {expected_rows} x {expected_cols}"
    )]
    ShapeMismatch {
        /// Name of the offending matrix.
        matrix: &'static str,
        /// Its number of rows.
        rows: usize,
        /// Its number of columns.
        cols: usize,
        /// The number of rows it must have.
        expected_rows: usize,
        /// The number of columns it must have.
        expected_cols: usize,
    },

    /// An entry is NaN or infinite.
    #[error("matrix {matrix} has a non-finite entry {value} at row {row}, column {col} (0-based)")]
    NotFinite {
        /// Name of the offending matrix.
        matrix: &'static str,
        /// Row of the first non-finite entry (0-based, row-major search order).
        row: usize,
        /// Column of that entry (0-based).
        col: usize,
        /// The entry itself (NaN or +-inf).
        value: f64,
    },

    /// A matrix that must be symmetric is not, beyond rounding.
    #[error(
        "matrix {matrix} is not symmetric: entry ({row}, {col}) = {value:e} but ({col}, {row}) = {transposed:e}"
    )]
    NotSymmetric {
        /// Name of the offending matrix.
        matrix: &'static str,
        /// Row of the worst asymmetric pair (0-based).
        row: usize,
        /// Column of that pair (0-based).
        col: usize,
        /// The entry at (row, col).
        value: f64,
        /// The entry at (col, row).
        transposed: f64,
    },

    /// The input weight R of a Riccati equation is not symmetric positive definite.
    #[error(
        "R is not positive definite (Cholesky factorization failed; smallest eigenvalue {min_eigenvalue:e})"
    )]
    RNotPositiveDefinite {
        /// The smallest eigenvalue of the symmetric part of R (<= 0, or positive but too
        /// small for the factorization to succeed).
        min_eigenvalue: f64,
    },

    /// A matrix that must be positive semidefinite has a clearly negative eigenvalue.
    #[error(
        "matrix {matrix} is not positive semidefinite: smallest eigenvalue {min_eigenvalue:e} of its diagonally equilibrated form"
    )]
    NotPositiveSemidefinite {
        /// Name of the offending matrix.
        matrix: &'static str,
        /// Smallest eigenvalue of diag(m)^-1/2 m diag(m)^-1/2 (scale-free, 1 = identity).
        min_eigenvalue: f64,
    },

    /// No solution of the Riccati equation that makes the closed loop strictly stable was
    /// found, though the assumptions were checked and hold (the data are then too
    /// ill-conditioned for double precision, e.g. entries of X spanning more than ~1e12 as in
    /// long integrator chains) or cannot be checked (Q - S R^-1 S' indefinite). A failed
    /// assumption is reported as [`LinalgError::NotStabilizable`] or
    /// [`LinalgError::UnweightedUnitCircleMode`] instead.
    #[error(
        "no stabilizing solution found: the closed loop A - B K of the best iterate has spectral radius {} (needs to be < 1, with a margin the iteration can resolve){}",
        readable(*.spectral_radius), .assumptions.text()
    )]
    NoStabilizingSolution {
        /// Spectral radius of the closed loop of the best iterate (or of A when no gain
        /// could be formed).
        spectral_radius: f64,
        /// What is known of the equation's assumptions.
        assumptions: DareAssumptions,
    },

    /// No stabilizing solution exists: a mode of A on or outside the unit circle is out of
    /// the input's reach ((A, B) is not stabilizable). In a Kalman filter's dual equation
    /// (A', C', W, V) this reads: the measurement does not see the mode, (A, C) is not
    /// detectable.
    #[error(
        "no stabilizing solution exists: (A, B) is not stabilizable: the mode at z = {} (|z| = {}) is not inside the unit circle and the input does not reach it (smallest singular value of [A - zI, B] {:.1e} of the norm of [A, B]); in a Kalman filter's dual equation (A', C'): (A, C) is not detectable, the measurement does not see that mode",
        complex_text(*.eigenvalue), fixed(.eigenvalue.norm()), .pbh_residual
    )]
    NotStabilizable {
        /// The mode (an eigenvalue of A - B R^-1 S').
        eigenvalue: Complex<f64>,
        /// The PBH test's smallest singular value relative to the data's norm.
        pbh_residual: f64,
    },

    /// No stabilizing solution exists: a mode on the unit circle is unseen by the weight
    /// ((A, Q) has an unobservable mode on the unit circle), so the cost does not move it off
    /// the circle. In a Kalman filter's dual equation: the process noise does not excite it.
    #[error(
        "no stabilizing solution exists: the mode at z = {} on the unit circle (|z| = {:.9}) is not seen by the weight Q (smallest singular value of [A - zI; Q] {:.1e} of the norm of [A; Q]), so the optimal gain leaves it there; in a Kalman filter's dual equation (A', C', W, V): the process noise W does not excite that mode",
        complex_text(*.eigenvalue), .eigenvalue.norm(), .pbh_residual
    )]
    UnweightedUnitCircleMode {
        /// The mode (an eigenvalue of A - B R^-1 S').
        eigenvalue: Complex<f64>,
        /// The PBH test's smallest singular value relative to the data's norm.
        pbh_residual: f64,
    },

    /// An iteration stopped before meeting its accuracy target. For the Riccati solver a
    /// large residual (say > 1e-3) usually means no real solution exists at all.
    #[error(
        "{algorithm} did not converge after {iterations} iterations (relative residual {residual:e})"
    )]
    NotConverged {
        /// Which iteration (e.g. "SDA", "Newton", "Schur", "Denman-Beavers").
        algorithm: &'static str,
        /// How many iterations were run.
        iterations: usize,
        /// The last measured relative residual (definition documented by the algorithm; NaN
        /// when the algorithm has none to report, as nalgebra's QR iterations).
        residual: f64,
    },

    /// A linear system that must be solved is exactly singular.
    #[error("matrix {matrix} is singular in {operation}")]
    Singular {
        /// Name of the singular matrix (e.g. "I + G_k H_k", "R + B'XB").
        matrix: &'static str,
        /// What was being computed.
        operation: &'static str,
    },

    /// The Stein (discrete Lyapunov) equation X = A'XA + Q has no unique solution because
    /// two eigenvalues of A multiply to 1.
    #[error(
        "Stein equation X = A'XA + Q is singular: eigenvalues {lambda_i} and {lambda_j} of A have |1 - lambda_i lambda_j| = {distance:e}"
    )]
    SingularStein {
        /// One eigenvalue of the offending pair.
        lambda_i: Complex<f64>,
        /// The other eigenvalue of the pair.
        lambda_j: Complex<f64>,
        /// |1 - lambda_i * lambda_j|.
        distance: f64,
    },

    /// Smith doubling (used for n > 16) only converges for a Schur-stable A.
    #[error(
        "Stein equation of order {n} > 16 needs spectral radius < 1 for Smith doubling, got {spectral_radius}"
    )]
    SteinUnsupported {
        /// Order of A.
        n: usize,
        /// Its spectral radius.
        spectral_radius: f64,
    },

    /// No real principal logarithm: an eigenvalue is zero or on the closed negative real
    /// axis (or too close to either for a reliable answer).
    #[error(
        "matrix {matrix} has no real principal logarithm: eigenvalue {eigenvalue} is zero or on the closed negative real axis (or too close to it)"
    )]
    NoRealLogarithm {
        /// Name of the offending matrix.
        matrix: &'static str,
        /// The offending eigenvalue.
        eigenvalue: Complex<f64>,
    },

    /// A sample time is not a finite positive number of seconds.
    #[error("sample time {name} = {value} s must be finite and > 0")]
    InvalidSampleTime {
        /// Which sample time ("ts_s", "from_ts_s", "to_ts_s").
        name: &'static str,
        /// The value given (seconds).
        value: f64,
    },

    /// The result of a computation overflowed (its true value is not representable).
    #[error("{operation} overflowed: the result has a non-finite entry (input 1-norm {norm:e})")]
    Overflow {
        /// What was being computed.
        operation: &'static str,
        /// 1-norm of the input, to show how large it was.
        norm: f64,
    },
}

/// A number in plain notation when moderate (0.9999999 reads better than 9.999999e-1), in
/// exponent notation when huge (an overflowing closed loop has radius 5e199, not 200 digits).
fn readable(x: f64) -> String {
    if x.is_finite() && x.abs() >= 1e6 {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// z as `re` or `re +/- im i`, each with 6 decimals ([`fixed`]).
fn complex_text(z: Complex<f64>) -> String {
    if z.im == 0.0 {
        fixed(z.re)
    } else {
        format!("{} +/- {}i", fixed(z.re), fixed(z.im.abs()))
    }
}

/// 6 decimals when moderate, exponent notation when huge (as [`readable`]).
fn fixed(x: f64) -> String {
    if x.is_finite() && x.abs() >= 1e6 {
        format!("{x:.6e}")
    } else {
        format!("{x:.6}")
    }
}

/// What is known of a DARE's assumptions when no stabilizing solution was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DareAssumptions {
    /// Not checked yet (inside the solver only; every error it returns has them checked).
    Unchecked,
    /// (A, B) is stabilizable and Q sees every mode on the unit circle: a stabilizing
    /// solution exists, the iteration did not resolve it.
    Hold,
    /// (A, B) is stabilizable; Q - S R^-1 S' is indefinite, so the unit-circle condition does
    /// not decide existence.
    IndefiniteWeight,
}

impl DareAssumptions {
    fn text(self) -> &'static str {
        match self {
            DareAssumptions::Unchecked => "",
            DareAssumptions::Hold => {
                "; (A, B) is stabilizable and Q sees every mode on the unit circle, so one exists: the data are too ill-conditioned for the iteration in double precision"
            }
            DareAssumptions::IndefiniteWeight => {
                "; (A, B) is stabilizable, but Q - S R^-1 S' is indefinite, so a stabilizing solution need not exist"
            }
        }
    }
}
