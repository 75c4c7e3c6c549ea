//! The backend room: what each `hal.backend` value means to the app. One [`Backend`] per
//! value owns building its [`Hal`], its default actuation delay and where that figure comes
//! from, its words in `check`, the bus `plan` plans, its own rules on the configuration, the
//! resource only one daemon may drive, and what `commission` needs of it. Everything else asks
//! the room ([`of`]) and never matches on the backend's name.
//!
//! The built-in backends are `sim` (sim.rs) and `socketcan` (socketcan.rs); a backend from
//! outside the crate (a test's, a product's) joins with [`register`] and is then selected by its
//! name like them.
//!
//! The room is part of `config` because the configuration's validation asks it (the backends'
//! own rules are checked on load); it depends on nothing above `config`. What it needs of the
//! app above it (the simulated lathe's truth plant) it gets through [`Truth`].

mod sim;
mod socketcan;

use super::Config;
use lathe_hal::Hal;
use lathe_hal::sim::{ScheduledFault, SimPlantSpec};
use serde::Serialize;
use std::sync::RwLock;

pub use sim::SIM_DEFAULT_DELAY_S;

/// A delay and where it came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActuationDelay {
    /// The delay, s.
    pub delay_s: f64,
    /// Where the value came from, in words.
    pub source: String,
}

impl ActuationDelay {
    /// The delay in loop periods at `loop_rate_hz`.
    pub fn ticks(&self, loop_rate_hz: f64) -> f64 {
        self.delay_s * loop_rate_hz
    }
}

/// The simulated lathe's truth plant, as the app builds it from a configuration (`plant`
/// implements it): what a backend over the simulated lathe builds its `Hal` on.
pub trait Truth {
    /// The truth plant of `config` seeded with `seed`, the spindle cutting or stopped (the tool
    /// out of the cut, as commissioning has it).
    fn plant(
        &self,
        config: &Config,
        seed: u64,
        cutting: bool,
    ) -> Result<SimPlantSpec, Box<dyn std::error::Error + Send + Sync>>;
}

/// What a `Hal` is built for.
pub struct BuildRequest<'a> {
    /// The seed of the simulated lathe's random sources.
    pub seed: u64,
    /// The spindle cuts (`run`, a passive record) or stands (commissioning).
    pub cutting: bool,
    /// Faults the simulated devices show (testing).
    pub sim_faults: &'a [ScheduledFault],
    /// The simulated lathe's truth plant.
    pub truth: &'a dyn Truth,
}

impl BuildRequest<'_> {
    /// The truth plant of `config` this request asks for (seed, spindle).
    pub fn truth_plant(&self, config: &Config) -> Result<SimPlantSpec, BackendError> {
        self.truth
            .plant(config, self.seed, self.cutting)
            .map_err(BackendError::Truth)
    }
}

/// A resource only one daemon may drive (two masters on one bus both drive the amplifier).
pub struct Exclusive {
    /// What kind of resource ("can").
    pub kind: &'static str,
    /// Its name (the interface).
    pub name: String,
    /// Words for the error that names the other instance.
    pub what: String,
}

/// Why a backend could not give its `Hal`.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The simulated lathe's truth plant could not be built.
    #[error(transparent)]
    Truth(Box<dyn std::error::Error + Send + Sync>),
    /// The HAL failed to construct.
    #[error("HAL {backend}: {stage} failed: {source}")]
    Hal {
        /// Backend name.
        backend: &'static str,
        /// Lifecycle step.
        stage: &'static str,
        /// The error.
        source: lathe_hal::SetupError,
    },
    /// The backend cannot do what was asked of it.
    #[error("hal.backend = {0:?} is not available: {1}")]
    Unavailable(&'static str, &'static str),
    /// No backend of this name is registered.
    #[error("hal.backend = {0:?}: no such backend (known: {1})")]
    Unknown(String, String),
    /// A backend of this name is registered already.
    #[error("a backend named {0:?} is registered already")]
    Taken(&'static str),
}

/// One `hal.backend` value: everything the app needs to know of it.
pub trait Backend: Send + Sync {
    /// The `hal.backend` value that selects it.
    fn name(&self) -> &'static str;

    /// `check`'s words for the hardware it drives ("the simulated lathe", "SocketCAN on can0").
    fn describe(&self, config: &Config) -> String;

    /// The actuation delay the controller is designed for when the configuration sets none,
    /// with where the figure comes from.
    fn default_delay(&self, config: &Config) -> ActuationDelay;

    /// Its own rules on the configuration, as (key, problem); run when a configuration loads.
    fn validate(&self, _config: &Config) -> Vec<(String, String)> {
        Vec::new()
    }

    /// Whether `controller.actuation_delay_s = "measured"` means something on it (a delay a
    /// calibration run can measure).
    fn measures_delay(&self, _config: &Config) -> bool {
        false
    }

    /// The CAN bus whose loop rate `plan` plans; `None` when it drives none.
    fn planned_bus(&self, _config: &Config) -> Option<lathe_hal::can::CanConfig> {
        None
    }

    /// The resource only one daemon may drive at a time, if any.
    fn exclusive(&self, _config: &Config) -> Option<Exclusive> {
        None
    }

    /// Whether it runs the simulated lathe in lockstep with the loop: `check` builds the truth
    /// plant, `commission` runs in simulated time, needs no stopped spindle and can record a
    /// cut itself (`--passive-record SECONDS`).
    fn simulated(&self) -> bool;

    /// Its `Hal`, built but not configured.
    fn build(
        &self,
        config: &Config,
        request: &BuildRequest<'_>,
    ) -> Result<Box<dyn Hal + Send>, BackendError>;
}

/// The backends of this build.
const BUILT_IN: [&dyn Backend; 2] = [&sim::Sim, &socketcan::SocketCan];

/// The backends registered from outside the crate.
static REGISTERED: RwLock<Vec<&'static dyn Backend>> = RwLock::new(Vec::new());

/// Adds `backend` to the room: `hal.backend = "<its name>"` selects it from now on. Fails when
/// the name is taken (a built-in's or one registered before).
pub fn register(backend: &'static dyn Backend) -> Result<(), BackendError> {
    if find(backend.name()).is_some() {
        return Err(BackendError::Taken(backend.name()));
    }
    REGISTERED
        .write()
        .unwrap_or_else(|e| e.into_inner())
        .push(backend);
    Ok(())
}

/// The backend named `name`, if there is one.
pub fn find(name: &str) -> Option<&'static dyn Backend> {
    BUILT_IN.into_iter().find(|b| b.name() == name).or_else(|| {
        REGISTERED
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .copied()
            .find(|b| b.name() == name)
    })
}

/// The names of every backend, built-in ones first.
pub fn names() -> Vec<&'static str> {
    let registered = REGISTERED.read().unwrap_or_else(|e| e.into_inner());
    BUILT_IN
        .iter()
        .chain(registered.iter())
        .map(|b| b.name())
        .collect()
}

/// The backend `config` selects. A configuration that loaded names a known one (validation
/// checks it); for one built otherwise with an unknown name, a backend that refuses to build
/// and says why.
pub fn of(config: &Config) -> &'static dyn Backend {
    find(config.hal.backend.as_str()).unwrap_or(&Unregistered)
}

/// The problems of `config`'s backend choice: an unknown name, or the backend's own rules.
pub(super) fn validate(config: &Config) -> Vec<(String, String)> {
    match find(config.hal.backend.as_str()) {
        Some(backend) => backend.validate(config),
        None => vec![(
            "hal.backend".to_string(),
            format!(
                "unknown backend {:?}: expected one of {}",
                config.hal.backend.as_str(),
                names().join(", ")
            ),
        )],
    }
}

/// What [`of`] gives for a name no backend has.
struct Unregistered;

impl Backend for Unregistered {
    fn name(&self) -> &'static str {
        "unregistered"
    }
    fn describe(&self, config: &Config) -> String {
        format!("an unregistered backend {:?}", config.hal.backend.as_str())
    }
    fn default_delay(&self, _config: &Config) -> ActuationDelay {
        ActuationDelay {
            delay_s: 0.0,
            source: "an unregistered backend has no default".into(),
        }
    }
    fn simulated(&self) -> bool {
        false
    }
    fn build(
        &self,
        config: &Config,
        _request: &BuildRequest<'_>,
    ) -> Result<Box<dyn Hal + Send>, BackendError> {
        Err(BackendError::Unknown(
            config.hal.backend.as_str().to_string(),
            names().join(", "),
        ))
    }
}
