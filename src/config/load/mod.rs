//! Reading a configuration file: parse, resolve `force_model_file`, validate, and turn every
//! problem into a message that names the file, the line and column, and the key.

use super::schema::{Config, DelayKeyword, DelaySetting};
use super::validate::{Warning, validate, warnings};
use std::fmt;
use std::path::{Path, PathBuf};
use toml::de::{DeTable, DeValue};

mod files;
mod include;
mod paths;

pub use files::MAX_CONFIG_FILE_BYTES;
use files::*;
use include::*;
pub use paths::{ConfigIdentity, ResolvedPath};
use paths::{Origin, ReadFile, resolve_paths};

/// The name under which the embedded default configuration is reported.
pub const EMBEDDED_DEFAULT_NAME: &str = "<embedded configs/sim.toml>";

const EMBEDDED_DEFAULT: &str = include_str!("../../../configs/sim.toml");

/// A configuration that parsed and passed validation.
#[derive(Debug, Clone)]
pub struct LoadedConfig {
    /// The validated configuration; every axis has its force model inline.
    pub config: Config,
    /// Where it came from (a path, or [`EMBEDDED_DEFAULT_NAME`]).
    pub source_name: String,
    /// The TOML text as read (reported with runs, for reproducibility).
    pub text: String,
    /// Where the values that did not come from this file came from: per dotted key, the
    /// included file and, for a commissioned value, its note (`[commissioned.values]`).
    pub sources: Vec<(String, String)>,
    /// Values that load but look wrong, and keys the configured mode ignores (shown by
    /// `check`, `design` and `run` at start; the guide, docs/src/configuration.md).
    pub warnings: Vec<Warning>,
    /// Every path the configuration names (and the gateway's defaults), each resolved
    /// relative to the file that names it; `config` holds the resolved ones.
    pub paths: Vec<ResolvedPath>,
    /// The configuration as loaded, every file read: what `check` prints, the daemon's run
    /// summary carries and the gateway serves as `Configuration.Hash`.
    pub identity: ConfigIdentity,
}

/// One problem found in a configuration file.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Dotted key path, e.g. `axes.radial.tool.mass_kg` (empty when the file does not parse).
    pub key: String,
    /// 1-based line and column of the key, when it is in the file.
    pub location: Option<(usize, usize)>,
    /// What is wrong and what was expected, with units.
    pub message: String,
}

/// Why a configuration was refused: every problem found, none of it started.
#[derive(Debug, Clone)]
pub struct ConfigError {
    /// The file (or embedded name) the problems are in.
    pub source_name: String,
    /// At least one problem.
    pub problems: Vec<Problem>,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.problems.len();
        write!(
            f,
            "configuration {} has {n} problem{}:",
            self.source_name,
            if n == 1 { "" } else { "s" }
        )?;
        for p in &self.problems {
            write!(f, "\n  {}", self.source_name)?;
            if let Some((line, col)) = p.location {
                write!(f, ":{line}:{col}")?;
            }
            if p.key.is_empty() {
                write!(f, ": {}", p.message)?;
            } else {
                write!(f, ": `{}`: {}", p.key, p.message)?;
            }
        }
        Ok(())
    }
}

impl std::error::Error for ConfigError {}

impl ConfigError {
    fn single(source_name: &str, problem: Problem) -> Self {
        Self {
            source_name: source_name.to_string(),
            problems: vec![problem],
        }
    }
}

/// The embedded default: `configs/sim.toml` as compiled into the binary.
pub fn embedded_default() -> Result<LoadedConfig, ConfigError> {
    load_str(
        EMBEDDED_DEFAULT,
        EMBEDDED_DEFAULT_NAME,
        Path::new("configs"),
    )
}

/// Reads, parses and validates a configuration file.
pub fn load_file(path: &Path) -> Result<LoadedConfig, ConfigError> {
    let name = path.display().to_string();
    let text = read_text(path, "the file")?;
    let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    load_str(&text, &name, &base_dir)
}

/// Parses and validates configuration text; `base_dir` is the directory of the file it is
/// (the paths it names are relative to it, those of an included file to that file's).
pub fn load_str(
    text: &str,
    source_name: &str,
    base_dir: &Path,
) -> Result<LoadedConfig, ConfigError> {
    let merged = merge_includes(text, source_name, base_dir)?;
    let (mut config, sources): (Config, Vec<(String, String)>) = match &merged {
        None => (parse_toml(text, source_name)?, Vec::new()),
        Some(m) => (parse_merged(m, text, source_name)?, m.sources()),
    };
    let own_table = text.parse::<toml::Table>().unwrap_or_default();
    let table = merged.as_ref().map_or(&own_table, |m| &m.table);
    let origin = Origin {
        source_name,
        base_dir,
        merged: merged.as_ref(),
    };
    let paths = resolve_paths(&mut config, &origin, &|key| lookup(table, key).is_some());
    let mut read = merged.as_ref().map(Merged::read_files).unwrap_or_default();
    resolve_force_model_files(&mut config, text, source_name, &mut read)?;
    resolve_calibration(&mut config, text, source_name, &mut read)?;
    let problems: Vec<Problem> = validate(&config)
        .into_iter()
        .map(
            |(key, message)| match merged.as_ref().and_then(|m| m.owner(&key)) {
                // A value from an included file: say so, with its place there.
                Some(inc) => Problem {
                    location: None,
                    message: format!(
                        "{message} (the value comes from {}{})",
                        inc.name,
                        locate_key(&inc.text, &key)
                            .map_or(String::new(), |(l, c)| format!(":{l}:{c}"))
                    ),
                    key,
                },
                None => Problem {
                    location: locate_key(text, &key),
                    key,
                    message,
                },
            },
        )
        .collect();
    if problems.is_empty() {
        let warnings = located_warnings(&config, merged.as_ref(), table, text, source_name);
        let main = ReadFile {
            role: "main".into(),
            name: source_name.to_string(),
            text: text.to_string(),
        };
        Ok(LoadedConfig {
            config,
            source_name: source_name.to_string(),
            text: text.to_string(),
            sources,
            warnings,
            paths,
            identity: ConfigIdentity::of(&main, &read),
        })
    } else {
        Err(ConfigError {
            source_name: source_name.to_string(),
            problems,
        })
    }
}

/// The warnings of a validated configuration, each located in the file its key came from.
fn located_warnings(
    config: &Config,
    merged: Option<&Merged>,
    table: &toml::Table,
    text: &str,
    source_name: &str,
) -> Vec<Warning> {
    let mut list = warnings(config, &|key| lookup(table, key).is_some());
    for w in &mut list {
        w.location = match merged.and_then(|m| m.owner(&w.key)) {
            Some(inc) => {
                locate_key(&inc.text, &w.key).map(|(l, c)| format!("{}:{l}:{c}", inc.name))
            }
            None => locate_key(text, &w.key).map(|(l, c)| format!("{source_name}:{l}:{c}")),
        };
    }
    list
}

/// Deserializes the merged table; a problem is located in the file its key came from.
fn parse_merged(m: &Merged, text: &str, source_name: &str) -> Result<Config, ConfigError> {
    let merged_text = toml::to_string(&m.table).map_err(|e| {
        ConfigError::single(
            source_name,
            Problem {
                key: "include".into(),
                location: locate_key(text, "include"),
                message: format!("the included files do not merge: {e}"),
            },
        )
    })?;
    parse_toml::<Config>(&merged_text, source_name).map_err(|mut e| {
        for p in &mut e.problems {
            match m.owner(&p.key) {
                Some(inc) => {
                    p.message = format!(
                        "{} (the value comes from {}{})",
                        p.message,
                        inc.name,
                        locate_key(&inc.text, &p.key)
                            .map_or(String::new(), |(l, c)| format!(":{l}:{c}"))
                    );
                    p.location = None;
                }
                None => p.location = locate_key(text, &p.key),
            }
        }
        e
    })
}

/// Deserializes TOML into `T`, turning a syntax or type error into a located [`Problem`]. The
/// key is the deserializer's own path to the value (serde_path_to_error), so a missing table is
/// named where it is missing; the line and column are those of the value or table the
/// deserializer was in, else of the deepest part of the key that is in the file.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    source_name: &str,
) -> Result<T, ConfigError> {
    let located = |e: &toml::de::Error, key: String| {
        let location = e
            .span()
            .map(|s| line_col(text, s.start))
            .or_else(|| locate_key(text, &key));
        ConfigError::single(
            source_name,
            Problem {
                key,
                location,
                message: e.message().trim().to_string(),
            },
        )
    };
    let deserializer = toml::Deserializer::parse(text).map_err(|e| located(&e, String::new()))?;
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let mut key = dotted_path(e.path());
        let inner = e.inner();
        // "missing field `radial`" at `axes`: the missing key is `axes.radial`.
        if let Some(field) = missing_field(inner.message()) {
            key = if key.is_empty() {
                field.to_string()
            } else {
                format!("{key}.{field}")
            };
        }
        located(inner, key)
    })
}

/// A serde path as the dotted keys of the configuration reference (array elements as numeric
/// parts, as [`locate_key`] takes them).
fn dotted_path(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    path.iter()
        .filter_map(|segment| match segment {
            Segment::Seq { index } => Some(index.to_string()),
            Segment::Map { key } => Some(key.clone()),
            Segment::Enum { variant } => Some(variant.clone()),
            Segment::Unknown => None,
        })
        .collect::<Vec<_>>()
        .join(".")
}

/// The field of serde's "missing field `x`" message.
fn missing_field(message: &str) -> Option<&str> {
    message
        .trim()
        .strip_prefix("missing field `")?
        .split('`')
        .next()
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// 1-based line and column of the deepest part of a dotted key path that is in the file
/// (array-of-tables elements as numeric parts: `axes.radial.machine_mode.0.frequency_hz`).
pub(crate) fn locate_key(text: &str, key: &str) -> Option<(usize, usize)> {
    let doc = DeTable::parse(text).ok()?;
    let mut table: &DeTable<'_> = doc.get_ref();
    let mut best: Option<usize> = None;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        let (k, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part)?;
        best = Some(k.span().start);
        let mut value = v.get_ref();
        // Step into an array element when the next part is an index.
        if let DeValue::Array(arr) = value
            && let Some(idx) = parts.peek().and_then(|p| p.parse::<usize>().ok())
        {
            parts.next();
            let elem = arr.get(idx)?;
            best = Some(elem.span().start);
            value = elem.get_ref();
        }
        match value {
            DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    best.map(|o| line_col(text, o))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        assert_eq!(line_col("a = 1\nbb = 2\n", 6), (2, 1));
        assert_eq!(line_col("a = 1\nbb = 2\n", 8), (2, 3));
    }

    #[test]
    fn locate_key_finds_nested_and_array_keys() {
        let text = "[x]\ny = 1\n[x.z]\nw = 2\n[[x.m]]\nf = 1\n[[x.m]]\nf = 2\n";
        assert_eq!(locate_key(text, "x.y"), Some((2, 1)));
        assert_eq!(locate_key(text, "x.z.w"), Some((4, 1)));
        assert_eq!(locate_key(text, "x.m.1.f"), Some((8, 1)));
        assert_eq!(locate_key(text, "nope"), None);
    }
}
