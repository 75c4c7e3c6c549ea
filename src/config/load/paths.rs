//! The paths a configuration names, each resolved relative to the file that names it (the main
//! file, or the included file the key came from), and the configuration's identity: one
//! SHA-256 over every file read to build it, in order.

use super::*;

/// A path key of the configuration and where it points.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ResolvedPath {
    /// Dotted key, e.g. `axes.radial.force_model_file` or `include.0`.
    pub key: String,
    /// The path as written (the default's, when not set).
    pub written: PathBuf,
    /// Where it points: `written` joined to the directory of the file that named it (absolute
    /// paths and defaults unchanged).
    pub resolved: PathBuf,
    /// The file that named it; `None` for a default.
    pub named_in: Option<String>,
}

/// What identifies a configuration as loaded: the main file, every included file in order,
/// then the force-model files (radial, tangential) and the calibration summary it read.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConfigIdentity {
    /// SHA-256, hex, of the main file's text followed, for each further file, by a NUL, its
    /// role, a NUL, its length in bytes, a NUL and its text (TOML text holds no NUL, so the
    /// frames cannot be confused); a configuration of one file has the SHA-256 of its text.
    pub sha256: String,
    /// The files it covers, in order: `role: name` (`main`, `include`, `force_model_file
    /// (axis)`, `calibration_summary_file`).
    pub files: Vec<String>,
}

/// One file read while loading, for the identity.
pub(super) struct ReadFile {
    pub(super) role: String,
    pub(super) name: String,
    pub(super) text: String,
}

impl ConfigIdentity {
    /// The identity of `main` and the `further` files read after it.
    pub(super) fn of(main: &ReadFile, further: &[ReadFile]) -> Self {
        let mut bytes = main.text.as_bytes().to_vec();
        for f in further {
            bytes.extend_from_slice(format!("\0{}\0{}\0", f.role, f.text.len()).as_bytes());
            bytes.extend_from_slice(f.text.as_bytes());
        }
        Self {
            sha256: lathe_gateway::sha256_hex(&bytes),
            files: std::iter::once(main)
                .chain(further)
                .map(|f| format!("{}: {}", f.role, f.name))
                .collect(),
        }
    }
}

/// The file a key came from: its name and directory.
pub(super) struct Origin<'a> {
    pub(super) source_name: &'a str,
    pub(super) base_dir: &'a Path,
    pub(super) merged: Option<&'a Merged>,
}

impl Origin<'_> {
    /// The name and directory of the file that set `key`.
    fn file_of(&self, key: &str) -> (String, PathBuf) {
        match self.merged.and_then(|m| m.owner(key)) {
            Some(inc) => (inc.name.clone(), inc.dir.clone()),
            None => (self.source_name.to_string(), self.base_dir.to_path_buf()),
        }
    }

    /// `written` of `key`, resolved relative to the file that named it.
    fn resolve(&self, key: &str, written: &Path) -> ResolvedPath {
        let (name, dir) = self.file_of(key);
        ResolvedPath {
            key: key.to_string(),
            written: written.to_path_buf(),
            resolved: if written.is_absolute() {
                written.to_path_buf()
            } else {
                dir.join(written)
            },
            named_in: Some(name),
        }
    }
}

/// Resolves every path key of `config` in place (force-model files, the calibration summary,
/// the gateway's directories and users file) and lists them with the includes; `is_set(key)`
/// tells a key set in a file from a default.
pub(super) fn resolve_paths(
    config: &mut Config,
    origin: &Origin<'_>,
    is_set: &dyn Fn(&str) -> bool,
) -> Vec<ResolvedPath> {
    let mut out: Vec<ResolvedPath> = origin
        .merged
        .map(|m| m.included_paths())
        .unwrap_or_default();
    let mut one = |key: &str, path: &mut PathBuf, set: bool| {
        let r = if set {
            origin.resolve(key, path)
        } else {
            ResolvedPath {
                key: key.to_string(),
                written: path.clone(),
                resolved: path.clone(),
                named_in: None,
            }
        };
        path.clone_from(&r.resolved);
        out.push(r);
    };
    for (name, axis) in [
        ("radial", &mut config.axes.radial),
        ("tangential", &mut config.axes.tangential),
    ] {
        if let Some(p) = axis.force_model_file.as_mut() {
            one(&format!("axes.{name}.force_model_file"), p, true);
        }
    }
    if let Some(p) = config.controller.calibration_summary_file.as_mut() {
        one("controller.calibration_summary_file", p, true);
    }
    let g = &mut config.gateway;
    one("gateway.pki_dir", &mut g.pki_dir, is_set("gateway.pki_dir"));
    one(
        "gateway.state_dir",
        &mut g.state_dir,
        is_set("gateway.state_dir"),
    );
    if let Some(p) = g.users_file.as_mut() {
        one("gateway.users_file", p, true);
    }
    if let Some(p) = g.lobes_report.as_mut() {
        one("gateway.lobes_report", p, true);
    }
    out
}
