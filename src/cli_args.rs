//! The arguments shared by subcommands (`--config`) and the value parsers shared by every
//! subcommand, so that a bad argument is refused while the command line is parsed, before any
//! work: a duration, and the files and directories a command will write (checked to be
//! creatable up front, so that an hour of simulation does not end in "No such file or
//! directory").
//!
//! The commands take their arguments from here, never from [`crate::cli`], so that the
//! dependency goes one way: `cli` -> `commands` -> `cli_args`.
//!
//! Flags carry their unit in their name (`--duration-s`, `--timeout-s`); see the guide's (docs/src/commands.md)
//! command table.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use crate::config::{ConfigError, LoadedConfig};

/// `--config FILE` (default: the embedded `configs/sim.toml`).
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArg {
    /// Configuration file (TOML). Without it, the embedded default (the simulated lathe,
    /// configs/sim.toml) is used.
    #[arg(long, short = 'c', value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl ConfigArg {
    /// Loads and validates the configuration.
    pub fn load(&self) -> Result<LoadedConfig, ConfigError> {
        match &self.config {
            Some(path) => crate::config::load_file(path),
            None => crate::config::embedded_default(),
        }
    }
}

/// A duration in seconds, finite and > 0 (`--duration-s`, `--timeout-s`).
pub fn positive_seconds(text: &str) -> Result<f64, String> {
    seconds(text, "> 0", |v| v > 0.0)
}

/// A duration in seconds, finite and >= 0 (`--lead-in-s`).
pub fn nonnegative_seconds(text: &str) -> Result<f64, String> {
    seconds(text, ">= 0", |v| v >= 0.0)
}

/// A finite number of seconds that `allowed` accepts (`bound` says which, for the message).
fn seconds(text: &str, bound: &str, allowed: fn(f64) -> bool) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a number of seconds"))?;
    if value.is_finite() && allowed(value) {
        Ok(value)
    } else {
        Err(format!(
            "the duration must be finite and {bound} s, got {value}"
        ))
    }
}

/// A file the command will create or overwrite: its directory must exist, and the file must be
/// creatable there (or, when it exists, be writable and not a directory). Nothing is left behind
/// by the check.
pub fn output_file(text: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(text);
    check_output_file(&path)?;
    Ok(path)
}

/// A directory the command will write files into, created when missing (with its parents): it
/// must be a directory when it exists, else its nearest existing ancestor must be a writable
/// directory.
pub fn output_dir(text: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(text);
    check_output_dir(&path)?;
    Ok(path)
}

/// The stem of files `STEM.png` and `STEM.svg` (a figure), whose directory is created when
/// missing.
pub fn output_stem(text: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(text);
    check_output_stem(&path)?;
    Ok(path)
}

/// [`output_file`] on a path.
pub fn check_output_file(path: &Path) -> Result<(), String> {
    if path.as_os_str().is_empty() {
        return Err("expected a file name, got an empty one".into());
    }
    let shown = path.display();
    match std::fs::metadata(path) {
        Ok(meta) if meta.is_dir() => {
            return Err(format!("{shown} is a directory, not a file"));
        }
        Ok(_) => {
            // Opened for writing without truncating: the check changes nothing.
            return std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map(drop)
                .map_err(|e| format!("{shown} exists and cannot be written: {e}"));
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(format!("{shown}: {e}")),
    }
    let dir = parent_dir(path);
    match std::fs::metadata(&dir) {
        Ok(meta) if meta.is_dir() => {}
        Ok(_) => return Err(format!("{} is not a directory", dir.display())),
        Err(_) => {
            return Err(format!(
                "the directory {} does not exist (create it first)",
                dir.display()
            ));
        }
    }
    probe_create(path)
}

/// [`output_dir`] on a path.
pub fn check_output_dir(path: &Path) -> Result<(), String> {
    if path.as_os_str().is_empty() {
        return Err("expected a directory name, got an empty one".into());
    }
    let mut existing = path.to_path_buf();
    loop {
        match std::fs::metadata(&existing) {
            Ok(meta) if meta.is_dir() => break,
            Ok(_) => {
                return Err(if existing == path {
                    format!("{} exists and is not a directory", path.display())
                } else {
                    format!(
                        "{} cannot be created: {} is not a directory",
                        path.display(),
                        existing.display()
                    )
                });
            }
            Err(_) => {
                existing = match existing.parent() {
                    Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                    _ => PathBuf::from("."),
                };
            }
        }
    }
    probe_create(&existing.join(probe_name())).map_err(|e| {
        if existing == path {
            e
        } else {
            format!("{} cannot be created: {e}", path.display())
        }
    })
}

/// [`output_stem`] on a path.
pub fn check_output_stem(stem: &Path) -> Result<(), String> {
    if stem.file_name().is_none() {
        return Err(format!(
            "{}: expected a file name stem (STEM.png and STEM.svg are written)",
            stem.display()
        ));
    }
    check_output_dir(&parent_dir(stem))?;
    for ext in ["png", "svg"] {
        let file = with_suffix(stem, &format!(".{ext}"));
        if file.is_dir() {
            return Err(format!("{} is a directory, not a file", file.display()));
        }
    }
    Ok(())
}

/// `path` with `suffix` appended to its file name (`fig` + `.png`: `fig.png`; a stem that
/// already has a dot keeps it).
pub fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut name: OsString = path.file_name().map(OsString::from).unwrap_or_default();
    name.push(suffix);
    path.with_file_name(name)
}

/// The directory a file goes into (`.` for a bare file name).
fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn probe_name() -> String {
    format!(".lathe-avc-write-check-{}", std::process::id())
}

/// Creates `path` (which does not exist) and removes it again.
fn probe_create(path: &Path) -> Result<(), String> {
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(file) => {
            drop(file);
            let _ = std::fs::remove_file(path);
            Ok(())
        }
        Err(e) => Err(format!(
            "cannot create files in {}: {e}",
            parent_dir(path).display()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_must_be_finite_and_positive() {
        assert_eq!(positive_seconds("2.5"), Ok(2.5));
        for bad in ["0", "-1", "nan", "inf", "ten", ""] {
            assert!(positive_seconds(bad).is_err(), "{bad} accepted");
        }
        assert!(positive_seconds("-1").unwrap_err().contains("> 0 s"));
    }

    #[test]
    fn output_paths_are_checked_without_leaving_anything() {
        let dir = tempfile::tempdir().expect("temp dir");
        let d = dir.path();
        let file = d.join("a.csv");
        assert!(output_file(&file.display().to_string()).is_ok());
        assert!(!file.exists(), "the check left a file behind");
        let missing = d.join("nope/a.csv");
        let e = output_file(&missing.display().to_string()).unwrap_err();
        assert!(e.contains("does not exist"), "{e}");
        let e = output_file(&d.display().to_string()).unwrap_err();
        assert!(e.contains("is a directory"), "{e}");
        std::fs::write(&file, "keep").expect("write");
        assert!(output_file(&file.display().to_string()).is_ok());
        assert_eq!(std::fs::read_to_string(&file).expect("read"), "keep");
        // A directory path through a regular file cannot be created.
        let e = output_dir(&file.join("sub").display().to_string()).unwrap_err();
        assert!(e.contains("is not a directory"), "{e}");
        let e = output_dir(&file.display().to_string()).unwrap_err();
        assert!(e.contains("is not a directory"), "{e}");
        let new_dir = d.join("x/y");
        assert!(output_dir(&new_dir.display().to_string()).is_ok());
        assert!(!d.join("x").exists(), "the check created a directory");
        assert!(output_stem(&d.join("fig/compare").display().to_string()).is_ok());
        assert_eq!(
            with_suffix(Path::new("a/b.c"), ".png"),
            Path::new("a/b.c.png")
        );
    }
}
