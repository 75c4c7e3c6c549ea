//! Reading a configuration file: parse, resolve `force_model_file`, validate, and turn every
//! problem into a message that names the file, the line and column, and the key.

use super::schema::{Config, DelayKeyword, DelaySetting};
use super::validate::validate;
use std::fmt;
use std::path::{Path, PathBuf};
use toml::de::{DeTable, DeValue};

/// The name under which the embedded default configuration is reported.
pub const EMBEDDED_DEFAULT_NAME: &str = "<embedded configs/sim.toml>";

const EMBEDDED_DEFAULT: &str = include_str!("../../configs/sim.toml");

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

/// Parses and validates configuration text; `base_dir` resolves relative `force_model_file`s.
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
    resolve_force_model_files(&mut config, text, source_name, base_dir)?;
    resolve_calibration(&mut config, text, source_name, base_dir)?;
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
        Ok(LoadedConfig {
            config,
            source_name: source_name.to_string(),
            text: text.to_string(),
            sources,
        })
    } else {
        Err(ConfigError {
            source_name: source_name.to_string(),
            problems,
        })
    }
}

/// Most files a configuration may include.
const MAX_INCLUDES: usize = 8;

/// An included file, parsed.
struct Included {
    name: String,
    text: String,
    table: toml::Table,
    /// `[commissioned.values]`: per dotted key, the note on where the value came from.
    notes: toml::Table,
}

/// The main file with its includes merged over it (an included value replaces the file's).
struct Merged {
    table: toml::Table,
    includes: Vec<Included>,
}

impl Merged {
    /// The include that set `key` last (a leaf key, or a key under a table it set).
    fn owner(&self, key: &str) -> Option<&Included> {
        self.includes
            .iter()
            .rev()
            .find(|inc| lookup(&inc.table, key).is_some())
    }

    /// Every leaf an include set, with its origin.
    fn sources(&self) -> Vec<(String, String)> {
        let mut out: Vec<(String, String)> = Vec::new();
        for inc in &self.includes {
            let mut leaves = Vec::new();
            leaf_keys(&inc.table, "", &mut leaves);
            for key in leaves {
                let origin = match inc.notes.get(&key).and_then(toml::Value::as_str) {
                    Some(note) => format!("{} ({note})", inc.name),
                    None => inc.name.clone(),
                };
                out.retain(|(k, _)| *k != key);
                out.push((key, origin));
            }
        }
        out
    }
}

/// The value at dotted `key` in `table` (array elements by index).
fn lookup<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.');
    let mut value = table.get(parts.next()?)?;
    for part in parts {
        value = match value {
            toml::Value::Table(t) => t.get(part)?,
            toml::Value::Array(a) => a.get(part.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    Some(value)
}

/// The dotted keys of every leaf of `table` (an array of tables counts as one leaf).
fn leaf_keys(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => leaf_keys(t, &key, out),
            _ => out.push(key),
        }
    }
}

/// Deep merge: tables merge key by key, anything else in `over` replaces `base`'s.
fn merge_into(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_into(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// Reads the files named by the top-level `include = [...]` (relative to `base_dir`) and merges
/// them over `text`; `None` when there is no `include`.
fn merge_includes(
    text: &str,
    source_name: &str,
    base_dir: &Path,
) -> Result<Option<Merged>, ConfigError> {
    // Only look when the key can be there (a file without includes keeps exact locations).
    let Ok(mut table) = text.parse::<toml::Table>() else {
        return Ok(None);
    };
    let Some(list) = table.remove("include") else {
        return Ok(None);
    };
    let problem = |message: String| {
        ConfigError::single(
            source_name,
            Problem {
                key: "include".into(),
                location: locate_key(text, "include"),
                message,
            },
        )
    };
    let names: Vec<String> = match list {
        toml::Value::Array(items) => items
            .into_iter()
            .map(|v| match v {
                toml::Value::String(s) => Ok(s),
                other => Err(problem(format!("expected file names, got {other}"))),
            })
            .collect::<Result<_, _>>()?,
        other => {
            return Err(problem(format!(
                "expected a list of file names, got {other}"
            )));
        }
    };
    if names.len() > MAX_INCLUDES {
        return Err(problem(format!(
            "{} files: at most {MAX_INCLUDES} may be included",
            names.len()
        )));
    }
    let mut includes = Vec::new();
    for name in names {
        let path = if Path::new(&name).is_absolute() {
            PathBuf::from(&name)
        } else {
            base_dir.join(&name)
        };
        let shown = path.display().to_string();
        let inc_text = read_bounded(&path)
            .map_err(|why| problem(format!("cannot read the included file {shown}: {why}")))?;
        let mut inc_table: toml::Table = inc_text.parse().map_err(|e: toml::de::Error| {
            ConfigError::single(
                &shown,
                Problem {
                    key: String::new(),
                    location: e.span().map(|s| line_col(&inc_text, s.start)),
                    message: e.message().trim().to_string(),
                },
            )
        })?;
        if inc_table.contains_key("include") {
            return Err(problem(format!(
                "{shown} includes files itself: includes do not nest"
            )));
        }
        let notes = match inc_table.remove("commissioned") {
            Some(toml::Value::Table(mut t)) => match t.remove("values") {
                Some(toml::Value::Table(v)) => v,
                _ => toml::Table::new(),
            },
            _ => toml::Table::new(),
        };
        merge_into(&mut table, &inc_table);
        includes.push(Included {
            name: shown,
            text: inc_text,
            table: inc_table,
            notes,
        });
    }
    Ok(Some(Merged { table, includes }))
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

/// `controller.actuation_delay_s = "measured"`: reads the p99 of `sample_to_command_us` from
/// the calibration run's summary named by `calibration_summary_file`.
fn resolve_calibration(
    config: &mut Config,
    text: &str,
    source_name: &str,
    base_dir: &Path,
) -> Result<(), ConfigError> {
    let measured = Some(DelaySetting::Keyword(DelayKeyword::Measured));
    if config.controller.actuation_delay_s != measured {
        return Ok(());
    }
    // A missing file key is reported by validation, with the other problems.
    let Some(file) = config.controller.calibration_summary_file.clone() else {
        return Ok(());
    };
    let path = if file.is_absolute() {
        file
    } else {
        base_dir.join(file)
    };
    let key = "controller.calibration_summary_file";
    let fail = |message: String| {
        ConfigError::single(
            source_name,
            Problem {
                location: locate_key(text, key),
                key: key.to_string(),
                message,
            },
        )
    };
    let summary = read_bounded(&path).map_err(|why| {
        fail(format!(
            "cannot read the calibration summary {}: {why}",
            path.display()
        ))
    })?;
    let json: serde_json::Value = serde_json::from_str(&summary).map_err(|e| {
        fail(format!(
            "the calibration summary {} is not JSON: {e}",
            path.display()
        ))
    })?;
    let p99_us = json["sample_to_command_us"]["p99"].as_f64().ok_or_else(|| {
        fail(format!(
            "the calibration summary {} has no sample_to_command_us.p99: write it with `lathe-avc run --summary FILE` on this bus",
            path.display()
        ))
    })?;
    let count = json["sample_to_command_us"]["count"].as_u64().unwrap_or(0);
    if !(p99_us.is_finite() && p99_us > 0.0) || count == 0 {
        return Err(fail(format!(
            "the calibration summary {} has sample_to_command_us.p99 = {p99_us} us over {count} cycles: expected a measured delay > 0",
            path.display()
        )));
    }
    config.controller.measured_sample_to_command =
        Some((p99_us * 1e-6, format!("{}, {count} cycles", path.display())));
    Ok(())
}

fn resolve_force_model_files(
    config: &mut Config,
    text: &str,
    source_name: &str,
    base_dir: &Path,
) -> Result<(), ConfigError> {
    for (name, axis) in [
        ("radial", &mut config.axes.radial),
        ("tangential", &mut config.axes.tangential),
    ] {
        let key = format!("axes.{name}");
        match (&axis.force_model, &axis.force_model_file) {
            (Some(_), Some(_)) => {
                return Err(ConfigError::single(
                    source_name,
                    Problem {
                        location: locate_key(text, &format!("{key}.force_model_file")),
                        key: format!("{key}.force_model_file"),
                        message: "give either [force_model] or force_model_file, not both".into(),
                    },
                ));
            }
            (None, None) => {
                return Err(ConfigError::single(source_name, Problem {
                    location: locate_key(text, &key),
                    key: format!("{key}.force_model"),
                    message: "missing: a [force_model] table or a force_model_file (the cutting-force model, eq. 23)".into(),
                }));
            }
            (None, Some(file)) => {
                let path: PathBuf = if file.is_absolute() {
                    file.clone()
                } else {
                    base_dir.join(file)
                };
                let file_key = format!("{key}.force_model_file");
                let pointer = || Problem {
                    location: locate_key(text, &file_key),
                    key: file_key.clone(),
                    message: String::new(),
                };
                let model_text = read_bounded(&path).map_err(|why| {
                    let mut p = pointer();
                    p.message =
                        format!("cannot read the force-model file {}: {why}", path.display());
                    ConfigError::single(source_name, p)
                })?;
                let model = parse_toml(&model_text, &path.display().to_string()).map_err(
                    |mut e: ConfigError| {
                        // Name the line that pointed at the file, too.
                        let p = pointer();
                        let at = match p.location {
                            Some((line, col)) => format!("{source_name}:{line}:{col}"),
                            None => source_name.to_string(),
                        };
                        for problem in &mut e.problems {
                            problem.message = format!(
                                "{} (in the force-model file named by `{}` at {at})",
                                problem.message, p.key
                            );
                        }
                        e
                    },
                )?;
                axis.force_model = Some(model);
            }
            (Some(_), None) => {}
        }
    }
    Ok(())
}

/// The largest file the loader reads (a configuration or a force-model file), bytes. The
/// shipped configurations are about 12 KiB and a force model of the largest order (9 states)
/// under 2 KiB; 1 MiB leaves room for any comments while a device file such as /dev/zero, or a
/// wrong path to a large data file, is refused instead of read until memory runs out.
pub const MAX_CONFIG_FILE_BYTES: u64 = 1 << 20;

/// Reads `path` as text; the error names the file and says which file it was meant to be.
fn read_text(path: &Path, what: &str) -> Result<String, ConfigError> {
    read_bounded(path).map_err(|why| {
        let problem = Problem {
            key: String::new(),
            location: None,
            message: format!("cannot read {what}: {why}"),
        };
        ConfigError::single(&path.display().to_string(), problem)
    })
}

/// Reads a regular file of at most [`MAX_CONFIG_FILE_BYTES`] as UTF-8 text. Anything else (a
/// directory, a device, a FIFO, a socket) is refused without reading from it: it is opened
/// non-blocking (a FIFO without a writer would block the open) and checked with fstat.
fn read_bounded(path: &Path) -> Result<String, String> {
    use std::io::Read;
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| e.to_string())?;
    let meta = file.metadata().map_err(|e| e.to_string())?;
    let kind = meta.file_type();
    if !kind.is_file() {
        let what = if kind.is_dir() {
            "a directory"
        } else if kind.is_char_device() {
            "a character device"
        } else if kind.is_block_device() {
            "a block device"
        } else if kind.is_fifo() {
            "a FIFO"
        } else if kind.is_socket() {
            "a socket"
        } else {
            "something other than a file"
        };
        return Err(format!("it is {what}, not a regular file"));
    }
    let too_big = || {
        format!(
            "larger than the {} KiB limit for configuration files",
            MAX_CONFIG_FILE_BYTES / 1024
        )
    };
    if meta.len() > MAX_CONFIG_FILE_BYTES {
        return Err(too_big());
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // One byte more than the limit tells a file that grew since the fstat.
    file.take(MAX_CONFIG_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > MAX_CONFIG_FILE_BYTES {
        return Err(too_big());
    }
    String::from_utf8(bytes).map_err(|e| format!("not UTF-8 text: {e}"))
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
