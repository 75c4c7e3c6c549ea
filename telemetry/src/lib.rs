//! Live telemetry over iceoryx2 shared memory, without disturbing the control loop.
//!
//! ```text
//!  control thread (10 kHz, RT)        telemetry thread (non-RT)            other processes
//!  producer.push(&sample) ──► SPSC ring ──► drain every 1 ms ──► iceoryx2 "lathe-avc/telemetry"
//!  producer.notify_state(s, f) ─► atomic ─► on change ──────────► iceoryx2 "lathe-avc/telemetry/events"
//! ```
//!
//! What the daemon does:
//! 1. Before the loop: `let (producer, consumer) = telemetry_channel(&ring_config)?;` then
//!    `let handle = spawn_publisher(PublisherConfig::new(service_name), consumer,
//!    shutdown.clone())?;` (when `telemetry.enabled`).
//! 2. Control thread, every cycle: fill a [`TelemetrySample`] (leave `sequence`,
//!    `dropped_samples`, `run_id`, `version`, `decimation`, `publish_timestamp_ns` alone: the
//!    producer and publisher set them) and call [`TelemetryProducer::push`]; on a state or fault
//!    change call [`TelemetryProducer::notify_state`] (calling it every cycle is fine too). Both
//!    are lock-free and allocation-free; decimation happens inside `push`.
//! 3. At shutdown: drop the producer (or set `shutdown`) and join the handle for the
//!    [`PublisherStats`]. A start failure of the telemetry thread (say, shared memory denied)
//!    is its `Err`; it never affects the control thread.
//!
//! Subscribers use [`TelemetryReceiver`] (reconnecting) and [`GapTracker`]; `lathe-avc monitor`
//! is built on them. [`run_synthetic`] runs a fake loop through the real path for tests/demos.
#![warn(missing_docs)]

pub mod gaps;
pub mod layout;
pub mod publisher;
pub mod record;
pub mod request;
pub mod ring;
pub mod sample;
pub mod service;
pub mod sink;
pub mod subscriber;
pub mod synthetic;

pub use gaps::{GapRange, GapTracker, Observation};
pub use publisher::{PublisherConfig, PublisherStats, spawn_publisher};
pub use request::{ControlRequest, RequestKind, RequestReceiver, RequestSender};
pub use ring::{
    PushOutcome, RingConfig, StateReport, TelemetryConsumer, TelemetryProducer, telemetry_channel,
};
pub use sample::{
    AxisTelemetry, ControllerState, TELEMETRY_AXES, TELEMETRY_MAX_STATES, TELEMETRY_SAMPLE_VERSION,
    TELEMETRY_TYPE_NAME, TelemetrySample,
};
pub use service::{CleanupReport, DeadNode, remove_dead_nodes};
pub use sink::LoopTelemetry;
pub use subscriber::{Received, ReceiverConfig, TelemetryReceiver};
pub use synthetic::{SyntheticConfig, SyntheticReport, run_synthetic};

/// Errors of the telemetry path, with what was being done.
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    /// A configuration value is unusable.
    #[error("{key}: {reason}")]
    Config {
        /// The config key.
        key: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A service or node name iceoryx2 does not accept.
    #[error("invalid iceoryx2 name {name:?}: {reason}")]
    ServiceName {
        /// The name.
        name: String,
        /// Why iceoryx2 refused it.
        reason: String,
    },
    /// An iceoryx2 call failed.
    #[error("{context}")]
    Iceoryx {
        /// What was being done.
        context: String,
        /// The iceoryx2 error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The service already has its publisher: another daemon publishes there.
    #[error(
        "iceoryx2 service {service:?} already has a publisher: another lathe-avc daemon publishes there (telemetry.service_name must differ per daemon)"
    )]
    ServiceTaken {
        /// The service name.
        service: String,
    },
    /// A thread could not be started.
    #[error("cannot start {what} thread")]
    Thread {
        /// Which thread.
        what: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A thread panicked.
    #[error("{0} thread panicked")]
    ThreadPanicked(&'static str),
    /// Reading or writing a file or the terminal failed.
    #[error("{context}")]
    Io {
        /// What was being done.
        context: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// The lines that report `e`: its message first, then each cause not already contained in a
/// line before it (some messages embed their cause's text, others only give their context and
/// expose the cause as `source()`), so that every cause appears exactly once.
pub fn error_lines(e: &(dyn std::error::Error + 'static)) -> Vec<String> {
    let mut lines = vec![e.to_string()];
    let mut source = e.source();
    while let Some(s) = source {
        let text = s.to_string();
        if !text.is_empty() && !lines.iter().any(|l| l.contains(&text)) {
            lines.push(text);
        }
        source = s.source();
    }
    lines
}

/// [`error_lines`] joined on one line, `outer: cause: ...` (for log lines: the errors above
/// display only their own context, so a log line prints the chain).
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    error_lines(e).join(": ")
}
