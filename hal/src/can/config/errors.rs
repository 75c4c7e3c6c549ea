//! What [`super::CanConfig::validate`] reports: each problem with the key it concerns.

use core::fmt;

pub(super) fn push(errors: &mut Vec<ConfigError>, key: impl Into<String>, problem: String) {
    errors.push(ConfigError {
        key: key.into(),
        problem,
    });
}

/// One problem in a [`CanConfig`](super::CanConfig), with the key (relative to the CAN table) it concerns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Key path inside the CAN config, e.g. `tpdo_classic.len_byte`.
    pub key: String,
    /// What is wrong with its value, and what would be right.
    pub problem: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}", self.key, self.problem)
    }
}

/// Every problem [`CanConfig::validate`](super::CanConfig::validate) found (never empty).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigErrors(pub Vec<ConfigError>);

impl ConfigErrors {
    /// Whether some error concerns `key` (exact match).
    pub fn names_key(&self, key: &str) -> bool {
        self.0.iter().any(|e| e.key == key)
    }
}

impl fmt::Display for ConfigErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid CAN config:")?;
        for error in &self.0 {
            write!(f, "\n  {error}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ConfigErrors {}
