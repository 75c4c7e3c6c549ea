//! `lathe-avc dare --input FILE.json [--json]`: solve one discrete algebraic Riccati equation.
//!
//! The input is one case in the format of `tests/reference/dare_cases.json`: a JSON
//! object with keys `A`, `B`, `Q`, `R` and optionally `S`, each a matrix as a list of rows
//! (`[[1, 0], [0, 1]]`). Other keys (`name`, `source`, `X_expected`, ...) are ignored. The
//! output gives `X`, `K`, `closed_loop_eigenvalues` (as `[re, im]` pairs) and `residual` (the
//! componentwise relative residual of [`DareSolution::relative_residual`]).

use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use serde_json::{Map, Value, json};

use lathe_design::linalg::{DareSolution, LinalgError, solve_dare};

/// The matrix keys of an input file; the solver names its matrices by the same letters.
const KEYS: [&str; 5] = ["A", "B", "Q", "R", "S"];

/// Why `lathe-avc dare` could not produce a solution. Every message starts with the file.
#[derive(Debug, thiserror::Error)]
pub enum DareCommandError {
    /// The file could not be read.
    #[error("{}: cannot read", .path.display())]
    Read {
        /// The input file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },

    /// The file is not valid JSON (or holds a number outside the f64 range).
    #[error("{}: invalid JSON at line {line}, column {column}: {message}", .path.display())]
    Json {
        /// The input file.
        path: PathBuf,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// What the parser expected.
        message: String,
    },

    /// The top level is not a JSON object.
    #[error(
        "{}: the top level must be a JSON object with keys \"A\", \"B\", \"Q\", \"R\" (and optionally \"S\"), got {found}",
        .path.display()
    )]
    NotAnObject {
        /// The input file.
        path: PathBuf,
        /// The JSON type found instead.
        found: &'static str,
    },

    /// A required matrix is missing.
    #[error("{}: missing key \"{key}\" (a matrix given as a list of rows, e.g. [[1, 0], [0, 1]])", .path.display())]
    MissingKey {
        /// The input file.
        path: PathBuf,
        /// The missing key.
        key: &'static str,
    },

    /// A matrix is malformed: not a list of rows, ragged, empty, or with a non-number.
    #[error("{}: key \"{key}\": {problem}", .path.display())]
    BadMatrix {
        /// The input file.
        path: PathBuf,
        /// The key holding the malformed matrix.
        key: &'static str,
        /// What is wrong, with row/column (0-based) where it applies.
        problem: String,
    },

    /// The matrices are well-formed JSON but the equation cannot be solved as given.
    #[error("{}: {}{source}", .path.display(), key_prefix(*.key))]
    Solve {
        /// The input file.
        path: PathBuf,
        /// The key of the matrix the error is about, when it is about one.
        key: Option<&'static str>,
        /// The solver's error.
        source: LinalgError,
    },
}

/// `key "R": ` for errors about one matrix, nothing otherwise.
fn key_prefix(key: Option<&'static str>) -> String {
    key.map(|k| format!("key \"{k}\": ")).unwrap_or_default()
}

/// Solve the DARE in `input` and return the text to print: JSON when `json`, else a
/// readable report.
pub fn run(input: &Path, json: bool) -> Result<String, DareCommandError> {
    let object = read_object(input)?;
    let matrix = |key: &'static str| parse_matrix(input, &object, key);
    let (a, b, q, r) = (matrix("A")?, matrix("B")?, matrix("Q")?, matrix("R")?);
    let s = match object.get("S") {
        Some(_) => Some(matrix("S")?),
        None => None,
    };
    let solution =
        solve_dare(&a, &b, &q, &r, s.as_ref()).map_err(|source| DareCommandError::Solve {
            path: input.to_path_buf(),
            key: key_of(&source),
            source,
        })?;
    Ok(if json {
        to_json(&solution)
    } else {
        to_text(input, &solution)
    })
}

/// Read the file and parse its top-level JSON object.
fn read_object(path: &Path) -> Result<Map<String, Value>, DareCommandError> {
    let text = std::fs::read_to_string(path).map_err(|source| DareCommandError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let value: Value = serde_json::from_str(&text).map_err(|e| DareCommandError::Json {
        path: path.to_path_buf(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    match value {
        Value::Object(map) => Ok(map),
        other => Err(DareCommandError::NotAnObject {
            path: path.to_path_buf(),
            found: json_type(&other),
        }),
    }
}

/// The JSON type of a value, for messages.
fn json_type(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

/// Parse `object[key]` as a non-empty rectangular matrix of numbers given as a list of rows.
fn parse_matrix(
    path: &Path,
    object: &Map<String, Value>,
    key: &'static str,
) -> Result<DMatrix<f64>, DareCommandError> {
    let bad = |problem: String| DareCommandError::BadMatrix {
        path: path.to_path_buf(),
        key,
        problem,
    };
    let value = object
        .get(key)
        .ok_or_else(|| DareCommandError::MissingKey {
            path: path.to_path_buf(),
            key,
        })?;
    let rows = value.as_array().ok_or_else(|| {
        bad(format!(
            "must be a list of rows (e.g. [[1, 0], [0, 1]]), got {}",
            json_type(value)
        ))
    })?;
    let ncols = match rows.first() {
        None => return Err(bad("is empty: at least one row is needed".into())),
        Some(first) => first.as_array().map_or(0, Vec::len),
    };
    let mut entries = Vec::with_capacity(rows.len() * ncols);
    for (i, row) in rows.iter().enumerate() {
        let row = row.as_array().ok_or_else(|| {
            bad(format!(
                "row {i} must be a list of numbers, got {}",
                json_type(row)
            ))
        })?;
        if row.is_empty() || row.len() != ncols {
            return Err(bad(format!(
                "row {i} has {} entries but row 0 has {ncols} (rows must be non-empty and of equal length)",
                row.len()
            )));
        }
        for (j, entry) in row.iter().enumerate() {
            let x = entry.as_f64().ok_or_else(|| {
                bad(format!(
                    "row {i}, column {j} is {}, not a number",
                    json_type(entry)
                ))
            })?;
            entries.push(x);
        }
    }
    Ok(DMatrix::from_row_slice(rows.len(), ncols, &entries))
}

/// The input key a solver error is about, if any (the solver names matrices by these keys).
fn key_of(err: &LinalgError) -> Option<&'static str> {
    let matrix = match err {
        LinalgError::Empty { matrix, .. }
        | LinalgError::NotSquare { matrix, .. }
        | LinalgError::ShapeMismatch { matrix, .. }
        | LinalgError::NotFinite { matrix, .. }
        | LinalgError::NotSymmetric { matrix, .. } => *matrix,
        LinalgError::RNotPositiveDefinite { .. } => "R",
        _ => return None,
    };
    KEYS.into_iter().find(|k| *k == matrix)
}

/// A matrix as a JSON list of rows.
fn rows_json(m: &DMatrix<f64>) -> Value {
    Value::Array(
        m.row_iter()
            .map(|row| row.iter().map(|&x| json!(x)).collect())
            .collect(),
    )
}

/// The `--json` output.
fn to_json(sol: &DareSolution) -> String {
    let eigs: Vec<Value> = sol
        .closed_loop_eigenvalues
        .iter()
        .map(|l| json!([l.re, l.im]))
        .collect();
    let out = json!({
        "X": rows_json(&sol.x),
        "K": rows_json(&sol.k),
        "closed_loop_eigenvalues": eigs,
        "residual": sol.relative_residual,
        "iterations": sol.iterations,
    });
    // A tree of plain numbers, strings and lists always serializes.
    serde_json::to_string(&out).unwrap_or_default() + "\n"
}

/// One matrix as aligned rows at full precision.
fn rows_text(m: &DMatrix<f64>) -> String {
    m.row_iter()
        .map(|row| {
            let cells: Vec<String> = row.iter().map(|x| format!("{x:>24.16e}")).collect();
            format!("  [{} ]\n", cells.join(""))
        })
        .collect()
}

/// The readable output.
fn to_text(input: &Path, sol: &DareSolution) -> String {
    let (m, n) = sol.k.shape();
    let mut out = format!(
        "DARE solution for {} (n = {n} states, m = {m} inputs)\n\nX (stabilizing solution) =\n{}\nK (u = -K x) =\n{}\nclosed-loop eigenvalues of A - BK:\n",
        input.display(),
        rows_text(&sol.x),
        rows_text(&sol.k),
    );
    for l in &sol.closed_loop_eigenvalues {
        out += &format!(
            "  {:>24.16e} {:+.16e}i   |z| = {:.6}\n",
            l.re,
            l.im,
            l.norm()
        );
    }
    out += &format!(
        "\nresidual (componentwise relative): {:.3e}\niterations (SDA + Newton): {}\n",
        sol.relative_residual, sol.iterations
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A fresh file in the temp directory holding `content`; removed when dropped.
    struct TempInput(PathBuf);

    impl TempInput {
        fn new(content: &str) -> Self {
            static COUNTER: AtomicUsize = AtomicUsize::new(0);
            let name = format!(
                "lathe-avc-dare-{}-{}.json",
                std::process::id(),
                COUNTER.fetch_add(1, Ordering::Relaxed)
            );
            let path = std::env::temp_dir().join(name);
            std::fs::write(&path, content).expect("temp file writable");
            Self(path)
        }
    }

    impl Drop for TempInput {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    /// MATLAB's dare documentation example, with extra keys that must be ignored.
    const MATLAB_EXAMPLE: &str = r#"{"name": "matlab", "source": "doc",
        "A": [[-0.9, -0.3], [0.7, 0.1]], "B": [[1.0], [1.0]],
        "Q": [[1.0, 0.0], [0.0, 3.0]], "R": [[0.1]], "X_expected": [[0]]}"#;

    fn error_of(content: &str) -> String {
        let input = TempInput::new(content);
        let err = run(&input.0, true).expect_err("must fail");
        let text = err.to_string();
        assert!(text.starts_with(&input.0.display().to_string()), "{text}");
        text
    }

    #[test]
    fn json_output_has_the_documented_keys_and_values() {
        let input = TempInput::new(MATLAB_EXAMPLE);
        let out: Value = serde_json::from_str(&run(&input.0, true).unwrap()).unwrap();
        let x00 = out["X"][0][0].as_f64().unwrap();
        assert!((x00 - 4.768663094705024).abs() < 1e-12, "{out}");
        let k01 = out["K"][0][1].as_f64().unwrap();
        assert!((k01 + 0.12965469586296816).abs() < 1e-12, "{out}");
        let eigs = out["closed_loop_eigenvalues"].as_array().unwrap();
        assert_eq!(eigs.len(), 2);
        assert!(eigs.iter().all(|p| p.as_array().unwrap().len() == 2));
        assert!(out["residual"].as_f64().unwrap() < 1e-12);
    }

    #[test]
    fn text_output_is_readable() {
        let input = TempInput::new(MATLAB_EXAMPLE);
        let out = run(&input.0, false).unwrap();
        for part in [
            "X (stabilizing solution)",
            "K (u = -K x)",
            "closed-loop",
            "residual",
        ] {
            assert!(out.contains(part), "{out}");
        }
        assert!(out.contains("4.7686630947050"), "{out}");
    }

    #[test]
    fn cross_term_is_read() {
        let with_zero_s = MATLAB_EXAMPLE.replace("\"R\"", "\"S\": [[0.0], [0.0]], \"R\"");
        let input = TempInput::new(&with_zero_s);
        assert!(run(&input.0, true).is_ok());
        let text = error_of(&MATLAB_EXAMPLE.replace("\"R\"", "\"S\": [[0.0, 1.0]], \"R\""));
        assert!(
            text.contains("key \"S\"") && text.contains("shape mismatch"),
            "{text}"
        );
    }

    #[test]
    fn bad_json_reports_line_and_column() {
        let text = error_of("{\n  \"A\": [[1.0,]]\n}");
        assert!(text.contains("line 2, column"), "{text}");
        let text = error_of(&MATLAB_EXAMPLE.replace("0.1]]", "1e999]]"));
        assert!(
            text.contains("invalid JSON") && text.contains("line"),
            "{text}"
        );
        let text = error_of("[1, 2]");
        assert!(text.contains("top level must be a JSON object"), "{text}");
    }

    #[test]
    fn malformed_matrices_name_key_row_and_column() {
        let text = error_of(&MATLAB_EXAMPLE.replace("\"Q\": [[1.0, 0.0]", "\"Q\": [[1.0, null]"));
        assert!(
            text.contains("key \"Q\": row 0, column 1 is null"),
            "{text}"
        );
        let text = error_of(&MATLAB_EXAMPLE.replace("[[1.0], [1.0]]", "[[1.0], [1.0, 2.0]]"));
        assert!(text.contains("key \"B\": row 1 has 2 entries"), "{text}");
        let text = error_of(&MATLAB_EXAMPLE.replace("\"R\": [[0.1]]", "\"R\": 0.1"));
        assert!(text.contains("key \"R\": must be a list of rows"), "{text}");
        let text = error_of(&MATLAB_EXAMPLE.replace("\"R\": [[0.1]]", "\"R\": []"));
        assert!(text.contains("key \"R\": is empty"), "{text}");
        let text = error_of(&MATLAB_EXAMPLE.replace("\"R\": [[0.1]]", "\"r\": [[0.1]]"));
        assert!(text.contains("missing key \"R\""), "{text}");
    }

    #[test]
    fn solver_errors_name_the_key() {
        let text = error_of(&MATLAB_EXAMPLE.replace("[[1.0], [1.0]]", "[[1.0], [1.0], [1.0]]"));
        assert!(
            text.contains("key \"B\"") && text.contains("3 x 1, expected 2 x 1"),
            "{text}"
        );
        let text = error_of(&MATLAB_EXAMPLE.replace("\"R\": [[0.1]]", "\"R\": [[0.0]]"));
        assert!(
            text.contains("key \"R\": R is not positive definite"),
            "{text}"
        );
        let text = error_of(r#"{"A": [[2.0]], "B": [[0.0]], "Q": [[1.0]], "R": [[1.0]]}"#);
        assert!(
            text.contains("no stabilizing solution exists")
                && text.contains("(A, B) is not stabilizable: the mode at z = 2.000000"),
            "{text}"
        );
    }

    #[test]
    fn missing_file_is_reported() {
        let path = std::env::temp_dir().join("lathe-avc-dare-does-not-exist.json");
        let text = run(&path, false).unwrap_err().to_string();
        assert!(text.contains("cannot read"), "{text}");
    }
}
