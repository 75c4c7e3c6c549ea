//! The last passive baseline per axis (the 10 s dynamic displacement RMS of a `run --passive`
//! window), kept in a small JSON file under the gateway's state directory so a restart keeps it.

use crate::GatewayError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One axis' baseline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisBaseline {
    /// Dynamic displacement RMS over the passive window, m.
    pub displacement_rms_m: f64,
    /// When it was measured: the sample's time, UTC, ns since the Unix epoch.
    pub measured_utc_ns: u64,
}

/// The baselines of both axes (radial, tangential).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Baseline {
    /// Radial.
    pub radial: Option<AxisBaseline>,
    /// Tangential.
    pub tangential: Option<AxisBaseline>,
}

impl Baseline {
    /// The baseline of axis `i` (0 radial, 1 tangential).
    pub fn axis(&self, i: usize) -> Option<AxisBaseline> {
        if i == 0 { self.radial } else { self.tangential }
    }

    /// Sets the baseline of axis `i`.
    pub fn set_axis(&mut self, i: usize, b: AxisBaseline) {
        if i == 0 {
            self.radial = Some(b);
        } else {
            self.tangential = Some(b);
        }
    }
}

/// The state file of a telemetry service: `<state_dir>/baseline-<service, '/' as '_'>.json`.
pub fn baseline_path(state_dir: &Path, service_name: &str) -> PathBuf {
    let safe: String = service_name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    state_dir.join(format!("baseline-{safe}.json"))
}

/// Reads the baseline; none when the file does not exist.
pub fn load_baseline(path: &Path) -> Result<Baseline, GatewayError> {
    match std::fs::read_to_string(path) {
        Ok(text) => serde_json::from_str(&text).map_err(|e| GatewayError::State {
            path: path.display().to_string(),
            reason: e.to_string(),
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Baseline::default()),
        Err(source) => Err(GatewayError::Io {
            context: format!("reading the baseline {}", path.display()),
            source,
        }),
    }
}

/// Writes the baseline (through a temporary file and a rename).
pub fn save_baseline(path: &Path, baseline: &Baseline) -> Result<(), GatewayError> {
    let io = |source| GatewayError::Io {
        context: format!("writing the baseline {}", path.display()),
        source,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let text = serde_json::to_string_pretty(baseline).map_err(|e| GatewayError::State {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text + "\n").map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baseline_survives_a_restart() {
        let dir = tempfile::tempdir().unwrap();
        let path = baseline_path(dir.path(), "lathe-avc/telemetry");
        assert!(path.ends_with("baseline-lathe-avc_telemetry.json"));
        assert_eq!(load_baseline(&path).unwrap(), Baseline::default());
        let mut b = Baseline::default();
        b.set_axis(
            1,
            AxisBaseline {
                displacement_rms_m: 1.25e-7,
                measured_utc_ns: 42,
            },
        );
        save_baseline(&path, &b).unwrap();
        assert_eq!(load_baseline(&path).unwrap(), b);
        std::fs::write(&path, "not json").unwrap();
        assert!(
            load_baseline(&path)
                .unwrap_err()
                .to_string()
                .contains("baseline")
        );
    }
}
