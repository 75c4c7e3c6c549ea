//! The configuration: one TOML file describes the lathe, the controller and the daemon.
//!
//! Every key carries its unit in its name (`_hz`, `_m`, `_N`, `_kg` ...). Parsing is strict
//! (`deny_unknown_fields`): a misspelt key is an error, never silently ignored. After parsing,
//! `validate` checks physical sense (positive masses, stable force models, positive definite
//! weights ...) and every problem is reported with the file, line and column of the key.
//!
//! The shipped files are `configs/sim.toml` (the embedded default: the simulated lathe, physically
//! scaled) and `configs/el-sinawi-2011.toml` (the paper's numbers as published).

pub mod backend;
mod load;
mod schema;
pub mod template;
mod validate;

pub use load::{
    ConfigError, ConfigIdentity, EMBEDDED_DEFAULT_NAME, LoadedConfig, MAX_CONFIG_FILE_BYTES,
    Problem, ResolvedPath, embedded_default, load_file, load_str,
};
pub use schema::*;
pub use validate::{
    MAX_FORCE_LIMIT_N, MAX_FORCE_MODEL_STATES, MAX_RESONATORS, MAX_SAMPLES_PER_TOOL_PERIOD,
    MAX_TOOL_MASS_KG, MIN_SAMPLES_PER_PERIOD, MIN_TIME_CONSTANT_TICKS, MIN_TOOL_MASS_KG, Warning,
    WarningKind,
};

/// Logs `warnings` as `run` and `design` show them at start: implausible values as warnings,
/// ignored keys as information (each with its reason).
pub fn show_warnings(warnings: &[Warning]) {
    for w in warnings {
        match w.kind {
            WarningKind::Implausible | WarningKind::Chatter => tracing::warn!("{w}"),
            WarningKind::Ignored => tracing::info!("{w}"),
        }
    }
}
