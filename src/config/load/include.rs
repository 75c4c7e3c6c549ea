//! `include = [...]`: the included files, merged over the main file, and the notes they carry.

use super::*;

/// Most files a configuration may include.
pub(super) const MAX_INCLUDES: usize = 8;

/// An included file, parsed.
pub(super) struct Included {
    /// The path as shown (the name joined to the main file's directory).
    pub(super) name: String,
    /// As the main file's `include` writes it.
    written: String,
    /// Its directory: the paths it names are relative to it.
    pub(super) dir: PathBuf,
    pub(super) text: String,
    table: toml::Table,
    /// `[commissioned.values]`: per dotted key, the note on where the value came from.
    notes: toml::Table,
}

/// The main file with its includes merged over it (an included value replaces the file's).
pub(super) struct Merged {
    pub(super) table: toml::Table,
    includes: Vec<Included>,
}

impl Merged {
    /// The include that set `key` last (a leaf key, or a key under a table it set).
    pub(super) fn owner(&self, key: &str) -> Option<&Included> {
        self.includes
            .iter()
            .rev()
            .find(|inc| lookup(&inc.table, key).is_some())
    }

    /// The included files, as `include.N` paths named by the main file.
    pub(super) fn included_paths(&self) -> Vec<ResolvedPath> {
        self.includes
            .iter()
            .enumerate()
            .map(|(i, inc)| ResolvedPath {
                key: format!("include.{i}"),
                written: PathBuf::from(&inc.written),
                resolved: PathBuf::from(&inc.name),
                named_in: None,
            })
            .collect()
    }

    /// The included files' texts in order, for the identity.
    pub(super) fn read_files(&self) -> Vec<ReadFile> {
        self.includes
            .iter()
            .map(|inc| ReadFile {
                role: "include".into(),
                name: inc.name.clone(),
                text: inc.text.clone(),
            })
            .collect()
    }

    /// Every leaf an include set, with its origin.
    pub(super) fn sources(&self) -> Vec<(String, String)> {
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
pub(super) fn lookup<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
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
pub(super) fn leaf_keys(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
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
pub(super) fn merge_into(base: &mut toml::Table, over: &toml::Table) {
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
pub(super) fn merge_includes(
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
    let names = include_names(list, &problem)?;
    let mut includes = Vec::new();
    for name in names {
        let included = read_include(name, base_dir, &problem)?;
        merge_into(&mut table, &included.table);
        includes.push(included);
    }
    Ok(Some(Merged { table, includes }))
}

/// The file names of `include = [...]`, at most [`MAX_INCLUDES`].
fn include_names(
    list: toml::Value,
    problem: &dyn Fn(String) -> ConfigError,
) -> Result<Vec<String>, ConfigError> {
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
    Ok(names)
}

/// The included file `name` (relative to `base_dir`), read and parsed, its `[commissioned]`
/// notes taken out.
fn read_include(
    name: String,
    base_dir: &Path,
    problem: &dyn Fn(String) -> ConfigError,
) -> Result<Included, ConfigError> {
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
    Ok(Included {
        name: shown,
        written: name,
        dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        text: inc_text,
        table: inc_table,
        notes,
    })
}
