//! The OPC UA gateway of lathe-avc: a separate process, never on the real-time path, that reads
//! the daemon's iceoryx2 telemetry and events, aggregates them into windows at a fixed update
//! rate, and serves a small information model over OPC UA (async-opcua) for the shop's
//! MES/SCADA; operators may ask the daemon for a fault reset, a graceful stop or a new spindle
//! speed through the request service of the telemetry crate. Chatter episodes are events, and
//! a chatter-free spindle speed is recommended from the configuration's stability lobes. It
//! never opens the CAN bus or touches an actuator.
//!
//! ```text
//!  daemon ──iceoryx2 telemetry/events──► feed thread (TelemetryReceiver, Feed: windows, offline,
//!     ▲                                   events, baseline) ──snapshot every 100 ms──► tokio:
//!     └──iceoryx2 <service>/requests◄──── feed thread ◄──the operators' requests── OPC UA server
//! ```
#![warn(missing_docs)]

pub mod baseline;
pub mod feed;
mod model;
pub mod recommend;
mod server;
mod telemetry;
pub mod users;
pub mod window;

pub use model::{MACHINE_NAMESPACE_URI, UPDATE_PERIOD_S};
pub use recommend::{Recommendation, SpeedTable};
pub use server::run;

use std::path::PathBuf;

/// The design margins of one axis, as `lathe-avc design --json` reports them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMargins {
    /// Gain margin, dB.
    pub gain_margin_db: f64,
    /// Phase margin, deg.
    pub phase_margin_deg: f64,
    /// Delay margin, s.
    pub delay_margin_s: f64,
}

/// What identifies the machine's configuration, built by the app from the loaded config and its
/// design.
#[derive(Debug, Clone, PartialEq)]
pub struct MachineIdentity {
    /// The configuration file (as given, or the embedded default's name).
    pub config_file: String,
    /// SHA-256 of the configuration as loaded, hex: the main file and every file it pulls in
    /// (the app's `ConfigIdentity`, which `check` prints and the daemon's run summary carries).
    pub config_sha256: String,
    /// Control loop rate, Hz.
    pub loop_rate_hz: f64,
    /// Actuation delay the design models, s.
    pub actuation_delay_s: f64,
    /// Radial, tangential.
    pub margins: [AxisMargins; 2],
}

/// SHA-256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(bytes))
}

/// How the gateway runs (from `[gateway]` of the configuration and the command line).
#[derive(Debug, Clone, PartialEq)]
pub struct GatewaySettings {
    /// The daemon's iceoryx2 telemetry service (`[telemetry] service_name`).
    pub service_name: String,
    /// Where to listen, `opc.tcp://HOST:PORT`.
    pub endpoint_url: String,
    /// The OPC UA PKI directory (own certificate generated here on first start; client
    /// certificates trusted from `trusted/certs/`, unknown ones land in `rejected/certs/`).
    pub pki_dir: PathBuf,
    /// Where the passive baseline is kept.
    pub state_dir: PathBuf,
    /// The operators' file (`None`: nobody may call the methods).
    pub users_file: Option<PathBuf>,
    /// Also offer the `None` security policy (no signing, no encryption).
    pub allow_insecure_none: bool,
    /// Trust every client certificate (commissioning only).
    pub trust_all_client_certificates: bool,
    /// No telemetry sample for this long: offline, s.
    pub offline_timeout_s: f64,
}

/// Why the gateway could not run.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// A setting is unusable.
    #[error("{key}: {reason}")]
    Setting {
        /// The key or option.
        key: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The users file is unusable.
    #[error("users file {path}: {reason}")]
    Users {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The state file is unusable.
    #[error("the baseline state file {path}: {reason}")]
    State {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{context}")]
    Io {
        /// What was being done.
        context: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The telemetry side failed.
    #[error(transparent)]
    Telemetry(#[from] lathe_telemetry::TelemetryError),
    /// The OPC UA server failed.
    #[error("OPC UA server: {0}")]
    Server(String),
}
