//! Records from a data-acquisition export: the CSV reader `identify`, `disturbance-fit` and
//! `commission --passive-record` share.
//!
//! Real exports are not tidy, so the reader takes (through the `csv` crate):
//! - comment lines starting with `#` anywhere, and blank lines;
//! - a comma, semicolon or tab as the delimiter (the header's decides);
//! - columns in any order, extra columns ignored, a UTF-8 byte-order mark;
//! - a unit in the column name, converted to SI: `time_s`, `time [ms]`, `Time (us)`,
//!   `displacement_um`, `force [kN]`; names are matched without case.
//!
//! What it cannot use it names: the file, the line (as an editor counts them), the column.
//! Reads are bounded ([`MAX_RECORD_BYTES`]).

use std::io::Read;
use std::path::{Path, PathBuf};

/// The largest record read, bytes (a 60 s record at 10 kHz in `monitor --csv` is about
/// 300 MB; a `simulate` trace about 100 MB).
pub const MAX_RECORD_BYTES: u64 = 1 << 30;

/// What a column measures, and so which units it may carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Time: s, ms, us (µs), ns.
    Time,
    /// Length: m, mm, um (µm), nm.
    Length,
    /// Force: N, kN, mN.
    Force,
}

impl Quantity {
    /// The SI unit and the units accepted, with their factor to it.
    fn units(self) -> (&'static str, &'static [(&'static str, f64)]) {
        match self {
            Quantity::Time => (
                "s",
                &[
                    ("s", 1.0),
                    ("ms", 1e-3),
                    ("us", 1e-6),
                    ("µs", 1e-6),
                    ("ns", 1e-9),
                ],
            ),
            Quantity::Length => (
                "m",
                &[
                    ("m", 1.0),
                    ("mm", 1e-3),
                    ("um", 1e-6),
                    ("µm", 1e-6),
                    ("nm", 1e-9),
                ],
            ),
            Quantity::Force => ("N", &[("N", 1.0), ("kN", 1e3), ("mN", 1e-3)]),
        }
    }

    /// The factor from `unit` to SI, if it is one of this quantity's (without case).
    fn factor(self, unit: &str) -> Option<f64> {
        let unit = unit.to_lowercase();
        self.units()
            .1
            .iter()
            .find(|(u, _)| u.to_lowercase() == unit)
            .map(|(_, f)| *f)
    }

    fn accepted(self) -> String {
        let (_, units) = self.units();
        units.iter().map(|(u, _)| *u).collect::<Vec<_>>().join(", ")
    }
}

/// A column a caller wants.
#[derive(Debug, Clone)]
pub struct Wanted {
    /// Names it may have, without a unit (matched without case), e.g. `["time", "t"]`.
    pub names: Vec<String>,
    /// What it measures.
    pub quantity: Quantity,
    /// Its name in messages, e.g. `time_s`.
    pub shown: String,
}

impl Wanted {
    /// A column named `name` (with its unit, e.g. `time_s`, or a bare base name) or any of
    /// `aliases`, measuring `quantity`.
    pub fn new(shown: &str, aliases: &[&str], quantity: Quantity) -> Self {
        let mut names: Vec<String> = aliases.iter().map(|a| a.to_lowercase()).collect();
        names.insert(0, split_unit(shown).0.to_lowercase());
        Self {
            names,
            quantity,
            shown: shown.to_string(),
        }
    }
}

/// Why a record could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordError {
    /// The file could not be read at all.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A wanted column is not in the header.
    #[error(
        "{path}: line {line}: no {shown} column (a name like {examples}); the header has: {found}"
    )]
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The header's line.
        line: u64,
        /// The column.
        shown: String,
        /// Names that would do.
        examples: String,
        /// The header's names.
        found: String,
    },
    /// Two columns answer to the same wanted one.
    #[error(
        "{path}: line {line}: both `{first}` and `{second}` could be the {shown} column: rename one"
    )]
    AmbiguousColumn {
        /// The file.
        path: PathBuf,
        /// The header's line.
        line: u64,
        /// The column.
        shown: String,
        /// One candidate.
        first: String,
        /// The other.
        second: String,
    },
    /// The column's unit is not one its quantity may have.
    #[error("{path}: line {line}: column `{name}`: unit `{unit}` is not one of {accepted}")]
    Unit {
        /// The file.
        path: PathBuf,
        /// The header's line.
        line: u64,
        /// The column as named.
        name: String,
        /// The unit found.
        unit: String,
        /// The units accepted.
        accepted: String,
    },
    /// A row has another number of fields than the header.
    #[error("{path}: line {line}: {found} fields where the header has {expected}")]
    FieldCount {
        /// The file.
        path: PathBuf,
        /// The row's line.
        line: u64,
        /// Fields in the row.
        found: usize,
        /// Fields in the header.
        expected: usize,
    },
    /// A field is not a number.
    #[error("{path}: line {line}, column `{column}`: `{value}` is not a number")]
    NotANumber {
        /// The file.
        path: PathBuf,
        /// The row's line.
        line: u64,
        /// The column as named in the file.
        column: String,
        /// The wanted column it is ([`Wanted::shown`]).
        wanted: String,
        /// The field.
        value: String,
    },
    /// The CSV itself is broken (quoting, encoding).
    #[error("{path}: line {line}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// The line.
        line: u64,
        /// The parser's message.
        message: String,
    },
}

/// The wanted columns, in SI units, with the line of each row.
#[derive(Debug, Clone, PartialEq)]
pub struct Columns {
    /// Per wanted column, in its order: the values (SI).
    pub values: Vec<Vec<f64>>,
    /// Per wanted column, its name in the file.
    pub names: Vec<String>,
    /// The file line of each row (1-based, as an editor counts).
    pub lines: Vec<u64>,
    /// The header's line.
    pub header_line: u64,
}

/// Reads the `wanted` columns of the CSV file at `path`.
pub fn read(path: &Path, wanted: &[Wanted]) -> Result<Columns, RecordError> {
    let text = read_bounded(path)?;
    parse(&text, path, wanted)
}

/// Reads `path` as UTF-8 text of at most [`MAX_RECORD_BYTES`].
pub fn read_bounded(path: &Path) -> Result<String, RecordError> {
    let err = |message: String| RecordError::File {
        path: path.to_path_buf(),
        message,
    };
    let meta = std::fs::metadata(path).map_err(|e| err(format!("cannot read it: {e}")))?;
    if !meta.is_file() {
        return Err(err("not a regular file".into()));
    }
    if meta.len() > MAX_RECORD_BYTES {
        return Err(err(format!(
            "{} bytes: more than the {MAX_RECORD_BYTES} a record may have",
            meta.len()
        )));
    }
    let file = std::fs::File::open(path).map_err(|e| err(format!("cannot read it: {e}")))?;
    let mut text = String::new();
    file.take(MAX_RECORD_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| err(format!("cannot read it as UTF-8 text: {e}")))?;
    Ok(text)
}

/// Parses CSV `text` (`path` for messages only) for the `wanted` columns.
pub fn parse(text: &str, path: &Path, wanted: &[Wanted]) -> Result<Columns, RecordError> {
    // The crate counts neither comment nor blank lines, so they are taken out here, each kept
    // line remembering its line in the file (as an editor counts).
    let (kept, file_line) = without_comments(text.trim_start_matches('\u{feff}'));
    let line_of = |p: Option<&csv::Position>| {
        p.and_then(|p| usize::try_from(p.line()).ok())
            .and_then(|l| file_line.get(l.saturating_sub(1)).copied())
            .unwrap_or(0)
    };
    let mut reader = csv::ReaderBuilder::new()
        .delimiter(delimiter_of(&kept))
        .trim(csv::Trim::All)
        .flexible(true)
        .has_headers(true)
        .from_reader(kept.as_bytes());
    let syntax = |e: csv::Error| RecordError::Syntax {
        path: path.to_path_buf(),
        line: line_of(e.position()),
        message: e.to_string(),
    };
    let header = reader.headers().map_err(syntax)?.clone();
    let header_line = line_of(header.position()).max(1);
    let mut picks = Vec::with_capacity(wanted.len());
    for w in wanted {
        picks.push(pick(&header, header_line, w, path)?);
    }
    let mut values = vec![Vec::new(); wanted.len()];
    let mut lines = Vec::new();
    let mut record = csv::StringRecord::new();
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => return Err(syntax(e)),
        }
        let line = line_of(record.position());
        if record.iter().all(str::is_empty) {
            continue;
        }
        if record.len() != header.len() {
            return Err(RecordError::FieldCount {
                path: path.to_path_buf(),
                line,
                found: record.len(),
                expected: header.len(),
            });
        }
        for (((index, factor), column), w) in picks.iter().zip(values.iter_mut()).zip(wanted) {
            let field = record.get(*index).unwrap_or("");
            let v: f64 = field.parse().map_err(|_| RecordError::NotANumber {
                path: path.to_path_buf(),
                line,
                column: header.get(*index).unwrap_or("").to_string(),
                wanted: w.shown.clone(),
                value: field.to_string(),
            })?;
            column.push(v * factor);
        }
        lines.push(line);
    }
    Ok(Columns {
        values,
        names: picks
            .iter()
            .map(|(i, _)| header.get(*i).unwrap_or("").to_string())
            .collect(),
        lines,
        header_line,
    })
}

/// `text` without its comment (`#`) and blank lines, and the file line of each line kept.
fn without_comments(text: &str) -> (String, Vec<u64>) {
    let mut kept = String::with_capacity(text.len());
    let mut lines = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        kept.push_str(line);
        kept.push('\n');
        lines.push(i as u64 + 1);
    }
    (kept, lines)
}

/// The header's delimiter: its most frequent of `,`, `;` and tab.
fn delimiter_of(text: &str) -> u8 {
    let header = text.lines().next().unwrap_or("");
    [b',', b';', b'\t']
        .into_iter()
        .max_by_key(|d| header.bytes().filter(|b| b == d).count())
        .filter(|d| header.as_bytes().contains(d))
        .unwrap_or(b',')
}

/// A column name split into its base and its unit: `time_s`, `time [s]`, `time (s)`,
/// `time/s` -> ("time", Some("s")); `time` -> ("time", None).
pub fn split_unit(name: &str) -> (&str, Option<&str>) {
    let name = name.trim();
    for (open, close) in [('[', ']'), ('(', ')')] {
        if let (Some(a), true) = (name.rfind(open), name.ends_with(close)) {
            return (name[..a].trim(), Some(name[a + 1..name.len() - 1].trim()));
        }
    }
    for sep in ['/', '_'] {
        if let Some(a) = name.rfind(sep) {
            return (name[..a].trim(), Some(name[a + 1..].trim()));
        }
    }
    (name, None)
}

/// The header column for `w` and its factor to SI.
fn pick(
    header: &csv::StringRecord,
    line: u64,
    w: &Wanted,
    path: &Path,
) -> Result<(usize, f64), RecordError> {
    let (si, _) = w.quantity.units();
    let mut found: Option<(usize, f64)> = None;
    for (i, name) in header.iter().enumerate() {
        let Some(factor) = match_column(name, w, line, path)? else {
            continue;
        };
        if let Some((j, _)) = found {
            return Err(RecordError::AmbiguousColumn {
                path: path.to_path_buf(),
                line,
                shown: w.shown.clone(),
                first: header.get(j).unwrap_or("").to_string(),
                second: name.to_string(),
            });
        }
        found = Some((i, factor));
    }
    found.ok_or_else(|| RecordError::MissingColumn {
        path: path.to_path_buf(),
        line,
        shown: w.shown.clone(),
        examples: format!("`{}_{si}`, `{} [{si}]`", w.names[0], w.names[0]),
        found: header.iter().collect::<Vec<_>>().join(", "),
    })
}

/// Whether the header column `name` is `w`: Some(factor to SI), None when it is another
/// column, an error when its base is `w`'s but its unit is not one of the quantity's.
fn match_column(
    name: &str,
    w: &Wanted,
    line: u64,
    path: &Path,
) -> Result<Option<f64>, RecordError> {
    let lower = name.to_lowercase();
    // The whole name without a unit ("time"): SI assumed.
    if w.names.contains(&lower) {
        return Ok(Some(1.0));
    }
    let (base, unit) = split_unit(name);
    let Some(unit) = unit else { return Ok(None) };
    if !w.names.contains(&base.to_lowercase()) {
        return Ok(None);
    }
    match w.quantity.factor(unit) {
        Some(f) => Ok(Some(f)),
        None => Err(RecordError::Unit {
            path: path.to_path_buf(),
            line,
            name: name.to_string(),
            unit: unit.to_string(),
            accepted: w.quantity.accepted(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wanted() -> Vec<Wanted> {
        vec![
            Wanted::new("time_s", &["t"], Quantity::Time),
            Wanted::new("displacement_m", &["x"], Quantity::Length),
            Wanted::new("force_N", &["f"], Quantity::Force),
        ]
    }

    fn parse_ok(text: &str) -> Columns {
        parse(text, Path::new("r.csv"), &wanted()).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn units_in_names_are_converted_to_si() {
        let c = parse_ok("Force [kN];Time (ms);extra;displacement_um\n0.02;1.5;x;3\n");
        assert_eq!(c.values, vec![vec![1.5e-3], vec![3e-6], vec![20.0]]);
        assert_eq!(c.names, vec!["Time (ms)", "displacement_um", "Force [kN]"]);
    }

    #[test]
    fn comments_blank_lines_and_a_bom_are_skipped_with_lines_counted() {
        let c = parse_ok(
            "\u{feff}# exported by DAQ 3.1\n# rate 10 kHz\ntime_s,displacement_m,force_N\n0,1e-6,3\n\n# pause\n1e-4,2e-6,4\n",
        );
        assert_eq!(c.header_line, 3);
        assert_eq!(c.lines, vec![4, 7]);
        assert_eq!(c.values[0], vec![0.0, 1e-4]);
    }

    #[test]
    fn a_tab_separated_export_reads() {
        let c = parse_ok("t\tx\tf\n0\t1\t2\n");
        assert_eq!(c.values, vec![vec![0.0], vec![1.0], vec![2.0]]);
    }

    #[test]
    fn what_cannot_be_used_is_named() {
        let err = |text: &str| {
            parse(text, Path::new("r.csv"), &wanted())
                .err()
                .map(|e| e.to_string())
        };
        let e = err("time_s,force_N\n0,1\n").unwrap_or_default();
        assert!(
            e.contains("line 1") && e.contains("displacement_m") && e.contains("time_s, force_N"),
            "{e}"
        );
        let e = err("time_h,displacement_m,force_N\n0,1,2\n").unwrap_or_default();
        assert!(
            e.contains("`time_h`") && e.contains("unit `h`") && e.contains("ms"),
            "{e}"
        );
        let e = err("time_s,displacement_m,force_N\n0,1,2\n# c\n1,x,2\n").unwrap_or_default();
        assert!(
            e.contains("line 4") && e.contains("`displacement_m`") && e.contains("`x`"),
            "{e}"
        );
        let e = err("time_s,displacement_m,force_N\n0,1\n").unwrap_or_default();
        assert!(
            e.contains("line 2") && e.contains("2 fields where the header has 3"),
            "{e}"
        );
        let e = err("time_s,t,displacement_m,force_N\n0,0,1,2\n").unwrap_or_default();
        assert!(e.contains("both `time_s` and `t`"), "{e}");
    }

    #[test]
    fn names_split_into_base_and_unit() {
        assert_eq!(split_unit("time_s"), ("time", Some("s")));
        assert_eq!(split_unit("Time [ms]"), ("Time", Some("ms")));
        assert_eq!(split_unit("force (kN)"), ("force", Some("kN")));
        assert_eq!(split_unit("x/um"), ("x", Some("um")));
        assert_eq!(
            split_unit("radial_measured_m"),
            ("radial_measured", Some("m"))
        );
        assert_eq!(split_unit("time"), ("time", None));
    }
}
