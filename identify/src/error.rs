//! Errors of the identification pipeline.
//!
//! Data errors name the file and the 1-based row (the header is row 1) so that a user
//! can open the CSV at the offending line; fitting errors say which model and why.

use std::path::PathBuf;

/// Everything that can go wrong between reading a CSV and writing a model.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// The file could not be read or written (the cause is the `source`).
    #[error("{what} {path}")]
    Io {
        /// `reading` or `writing`.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The record cannot be used: a column missing or ambiguous, a unit not its quantity's, a
    /// CSV syntax error, a file that cannot be read.
    #[error(transparent)]
    Record(#[from] crate::record_csv::RecordError),
    /// A data row has another number of fields than the header.
    #[error("{path}: row {row}: {found} fields where the header has {expected}")]
    ColumnCount {
        /// The file.
        path: PathBuf,
        /// 1-based row, header = row 1.
        row: usize,
        /// How many fields the row has.
        found: usize,
        /// How many the header has.
        expected: usize,
    },
    /// A field is not a number.
    #[error("{path}: row {row}, column {column}: `{value}` is not a number")]
    NotANumber {
        /// The file.
        path: PathBuf,
        /// 1-based row, header = row 1.
        row: usize,
        /// Column name.
        column: &'static str,
        /// The offending text.
        value: String,
    },
    /// A field is NaN or infinite.
    #[error("{path}: row {row}, column {column}: `{value}` is not finite")]
    NotFinite {
        /// The file.
        path: PathBuf,
        /// 1-based row, header = row 1.
        row: usize,
        /// Column name.
        column: &'static str,
        /// The offending text.
        value: String,
    },
    /// The time column is not uniformly sampled.
    #[error(
        "{path}: non-uniform sampling: the step before row {row} is {step_s:e} s but the mean \
         period is {period_s:e} s (relative jitter above {tolerance:e}); offending rows: {rows}"
    )]
    NonUniformSampling {
        /// The file.
        path: PathBuf,
        /// First offending row (1-based, header = row 1): the step from the previous row.
        row: usize,
        /// That step.
        step_s: f64,
        /// The mean sampling period.
        period_s: f64,
        /// The allowed relative jitter.
        tolerance: f64,
        /// Offending rows, listed (at most 10, then "...").
        rows: String,
    },
    /// Too few data rows to identify anything.
    #[error("{path}: row {row}: only {found} data rows, at least {needed} are needed")]
    TooFewRows {
        /// The file.
        path: PathBuf,
        /// The last row read (1-based, header = row 1).
        row: usize,
        /// Data rows found.
        found: usize,
        /// Data rows needed.
        needed: usize,
    },
    /// An option is out of range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// A fit failed numerically (singular regression, unstable model...).
    #[error("{model}: {message}")]
    Fit {
        /// The model kind.
        model: &'static str,
        /// What went wrong.
        message: String,
    },
    /// `--out` was asked for a model with more states than the fixed-size controller
    /// supports: the configuration check would refuse the file, so it is not written.
    #[error(
        "{model}: the linearized model has {states} states, but the controller supports at most \
         {limit} force-model states (`check` and `design` refuse more), so no model file is \
         written; {hint}"
    )]
    TooManyStates {
        /// The model and its orders (one line).
        model: String,
        /// States of its linearization (eq. 28 form).
        states: usize,
        /// The controller's limit.
        limit: usize,
        /// What to change.
        hint: String,
    },
    /// `--out` was asked for a model whose linearization is not a stable discrete-time
    /// model (a pole on or outside the unit circle): the configuration check would refuse it.
    #[error(
        "{model}: the linearized model is not stable as a discrete-time model (largest pole \
         modulus {pole_modulus:.6}, must be < 1), so no model file is written; try other \
         orders or another --model"
    )]
    UnstableModel {
        /// The model and its orders (one line).
        model: String,
        /// Largest pole modulus.
        pole_modulus: f64,
    },
    /// The model file text does not read back as a `[force_model]` table (a bug: the
    /// writer and `ForceModelConfig` disagree).
    #[error("model file {path}: does not read back as a force model: {message}")]
    ModelFile {
        /// The file that was to be written.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// An output the caller writes (the app's comparison figure) could not be written; the
    /// error names the file.
    #[error(transparent)]
    Output(Box<dyn std::error::Error + Send + Sync>),
}
