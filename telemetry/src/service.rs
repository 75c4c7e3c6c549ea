//! The iceoryx2 side shared by the publisher and the subscribers: service names and settings,
//! node creation (signal handling off: ctrlc owns the signals), the bridge of iceoryx2's log
//! level to tracing, and the removal of resources left by processes that died (kill -9).
//!
//! # Service configuration (why these numbers)
//! * Publish-subscribe `<name>`, payload [`TelemetrySample`] (464 bytes), type name
//!   `lathe_avc_TelemetrySample_v2`:
//!   * `enable_safe_overflow(true)`: when a subscriber's buffer is full the oldest sample in
//!     *that* subscriber's buffer is overwritten. The publisher never waits and never fails
//!     because a subscriber is slow or dead; the slow subscriber sees a gap in `sequence`.
//!   * `subscriber_max_buffer_size` = [`SUBSCRIBER_BUFFER_SAMPLES`] (8192 = 0.82 s at 10 kHz):
//!     a subscriber that drains every millisecond loses nothing unless it is descheduled for
//!     most of a second (this machine's measured worst scheduling stall is ~65 ms).
//!   * `history_size` = 0: a late subscriber starts with the next sample instead of a burst of
//!     stale ones, so gap accounting starts clean.
//!   * `max_publishers` = 1: one daemon per service; a second daemon on the same name fails to
//!     create its publisher with a clear error instead of interleaving two sample streams.
//!   * `max_subscribers` = [`MAX_SUBSCRIBERS`] (8): an operator scope, a recorder, tests.
//!     Shared memory: the data segment is sized for 8 x 8192 samples of 464 B (a 30 MB file in
//!     /dev/shm, sparse: a few hundred kB are resident with one subscriber).
//!   * Publisher: `BackpressureStrategy::DiscardData` (only relevant if a future service were
//!     made without safe overflow: never retry, never block), 4 loaned samples at most.
//! * Event `<name>/events` (see [`event_id`]): state change, fault, publisher created, dropped
//!   and dead (the last three emitted by iceoryx2 itself when the notifier appears, leaves or is
//!   found dead during a dead-node cleanup).

use super::TelemetryError;
use super::sample::TelemetrySample;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use tracing::{info, warn};

/// Buffer of each subscriber, samples (0.82 s at 10 kHz).
pub const SUBSCRIBER_BUFFER_SAMPLES: usize = 8192;
/// Subscribers the service admits at once.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Samples the publisher may hold loaned at once (it loans and sends one at a time).
pub const PUBLISHER_MAX_LOANS: usize = 4;
/// Suffix of the event service name.
pub const EVENT_SERVICE_SUFFIX: &str = "/events";
/// Largest event id used on the event service.
const EVENT_ID_MAX: usize = 15;

/// Event ids on `<service>/events`.
pub mod event_id {
    /// The controller state or the fault code changed (read them from the next sample).
    pub const STATE_CHANGED: usize = 1;
    /// The fault code changed to a non-zero value.
    pub const FAULT: usize = 2;
    /// A publisher (daemon) started: its notifier was created.
    pub const PUBLISHER_STARTED: usize = 3;
    /// A publisher stopped cleanly: its notifier was dropped.
    pub const PUBLISHER_STOPPED: usize = 4;
    /// A publisher was found dead (killed) during a dead-node cleanup.
    pub const PUBLISHER_DEAD: usize = 5;

    /// Human-readable name of an event id.
    pub fn name(id: usize) -> &'static str {
        match id {
            STATE_CHANGED => "state changed",
            FAULT => "fault",
            PUBLISHER_STARTED => "publisher started",
            PUBLISHER_STOPPED => "publisher stopped",
            PUBLISHER_DEAD => "publisher dead",
            _ => "unknown event",
        }
    }
}

/// The iceoryx2 service flavour used (inter-process, ports bound to their creating thread).
pub type Ipc = ipc::Service;
/// The telemetry publish-subscribe service.
pub type TelemetryService = publish_subscribe::PortFactory<Ipc, TelemetrySample, ()>;
/// The telemetry event service.
pub type EventService = event::PortFactory<Ipc>;
/// A telemetry publisher port.
pub type TelemetryPublisherPort = Publisher<Ipc, TelemetrySample, ()>;
/// A telemetry subscriber port.
pub type TelemetrySubscriberPort = Subscriber<Ipc, TelemetrySample, ()>;

/// Wraps an iceoryx2 error with what we were doing.
pub(crate) fn iox_err<E>(context: impl Into<String>) -> impl FnOnce(E) -> TelemetryError
where
    E: std::error::Error + Send + Sync + 'static,
{
    move |e| TelemetryError::Iceoryx {
        context: context.into(),
        source: Box::new(e),
    }
}

/// Parses a service name; the event service is `<name>/events`.
pub fn service_names(name: &str) -> Result<(ServiceName, ServiceName), TelemetryError> {
    let parse = |n: &str| {
        ServiceName::new(n).map_err(|e| TelemetryError::ServiceName {
            name: n.to_string(),
            reason: format!("{e:?}"),
        })
    };
    Ok((
        parse(name)?,
        parse(&format!("{name}{EVENT_SERVICE_SUFFIX}"))?,
    ))
}

/// Routes iceoryx2's log level from `IOX2_LOG_LEVEL`, else from the most verbose level the
/// tracing subscriber enables, so `RUST_LOG` filters iceoryx2's lines like ours (they arrive
/// with the target `iceoryx2_bb_loggers::tracing`).
pub fn bridge_log_level() {
    use tracing::level_filters::LevelFilter;
    let from_tracing = match LevelFilter::current() {
        LevelFilter::TRACE => LogLevel::Trace,
        LevelFilter::DEBUG => LogLevel::Debug,
        LevelFilter::INFO => LogLevel::Info,
        LevelFilter::WARN => LogLevel::Warn,
        _ => LogLevel::Error,
    };
    set_log_level_from_env_or(from_tracing);
}

/// The iceoryx2 configuration every lathe-avc process uses: iceoryx2's built-in defaults
/// (files under /tmp/iceoryx2 and /dev/shm). Passing it explicitly, instead of iceoryx2's global
/// configuration, keeps the daemon and the monitor on the same settings and skips iceoryx2's
/// search for a configuration file (and its warning when there is none).
pub fn iox_config() -> &'static Config {
    static CONFIG: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    CONFIG.get_or_init(Config::default)
}

/// Creates a node with iceoryx2's own signal handling disabled (the daemon's ctrlc handler owns
/// SIGINT/SIGTERM).
pub fn create_node(name: &str) -> Result<Node<Ipc>, TelemetryError> {
    let node_name = NodeName::new(name).map_err(|e| TelemetryError::ServiceName {
        name: name.to_string(),
        reason: format!("not a valid node name: {e:?}"),
    })?;
    NodeBuilder::new()
        .config(iox_config())
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(iox_err(format!("creating iceoryx2 node {name:?}")))
}

/// Opens the telemetry service, or creates it with the settings described in the module docs.
pub fn open_or_create_telemetry(
    node: &Node<Ipc>,
    name: &ServiceName,
) -> Result<TelemetryService, TelemetryError> {
    node.service_builder(name)
        .publish_subscribe::<TelemetrySample>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER_SAMPLES)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(iox_err(format!(
            "opening or creating the telemetry service {:?}",
            name.as_str()
        )))
}

/// Opens the telemetry service as a subscriber would: it must exist (the daemon creates it).
/// `Ok(None)` when it does not exist yet.
pub fn open_telemetry(
    node: &Node<Ipc>,
    name: &ServiceName,
) -> Result<Option<TelemetryService>, TelemetryError> {
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError as E;
    match node
        .service_builder(name)
        .publish_subscribe::<TelemetrySample>()
        .open()
    {
        Ok(s) => Ok(Some(s)),
        Err(E::DoesNotExist) | Err(E::InternalFailure) | Err(E::ServiceInCorruptedState) => {
            Ok(None)
        }
        Err(e) => Err(iox_err(format!(
            "opening the telemetry service {:?}",
            name.as_str()
        ))(e)),
    }
}

/// Opens or creates the event service (`<name>/events`) with the ids of [`event_id`].
pub fn open_or_create_events(
    node: &Node<Ipc>,
    name: &ServiceName,
) -> Result<EventService, TelemetryError> {
    node.service_builder(name)
        .event()
        .event_id_max_value(EVENT_ID_MAX)
        .notifier_created_event(EventId::new(event_id::PUBLISHER_STARTED))
        .notifier_dropped_event(EventId::new(event_id::PUBLISHER_STOPPED))
        .notifier_dead_event(EventId::new(event_id::PUBLISHER_DEAD))
        .max_notifiers(1)
        .max_listeners(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(iox_err(format!(
            "opening or creating the event service {:?}",
            name.as_str()
        )))
}

/// Opens the event service as a listener would. `Ok(None)` when it does not exist yet.
pub fn open_events(
    node: &Node<Ipc>,
    name: &ServiceName,
) -> Result<Option<EventService>, TelemetryError> {
    use iceoryx2::service::builder::event::EventOpenError as E;
    match node.service_builder(name).event().open() {
        Ok(s) => Ok(Some(s)),
        Err(E::DoesNotExist) | Err(E::InternalFailure) | Err(E::ServiceInCorruptedState) => {
            Ok(None)
        }
        Err(e) => Err(iox_err(format!(
            "opening the event service {:?}",
            name.as_str()
        ))(e)),
    }
}

/// A dead node whose resources were (or could not be) removed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeadNode {
    /// iceoryx2 node id.
    pub id: String,
    /// Node name (empty when the details were unreadable).
    pub name: String,
    /// Process id of the dead owner (0 when unknown).
    pub pid: i32,
    /// Executable of the dead owner.
    pub executable: String,
}

impl std::fmt::Display for DeadNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "node {:?} (id {}) of process {} ({})",
            self.name, self.id, self.pid, self.executable
        )
    }
}

/// What [`remove_dead_nodes`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose shared memory, ports and service registrations were removed.
    pub removed: Vec<DeadNode>,
    /// Dead nodes that could not be removed, with the reason.
    pub failed: Vec<(DeadNode, String)>,
}

/// [`remove_dead_nodes`], but a failure to list the nodes is logged instead of returned: a
/// stale node must not keep telemetry from starting (iceoryx2 then also tries its own cleanup
/// when the node is created).
pub fn remove_dead_nodes_or_warn() -> CleanupReport {
    remove_dead_nodes().unwrap_or_else(|e| {
        warn!(
            "could not look for dead iceoryx2 nodes to clean up: {}",
            super::error_chain(&e)
        );
        CleanupReport::default()
    })
}

/// Finds the iceoryx2 nodes of processes that died without cleaning up (kill -9, crash) and
/// removes their resources (shared memory, ports, and their registration in the services they
/// used, so a dead publisher no longer occupies the service's publisher slot). Logs one line
/// per node: what was removed and whose it was.
pub fn remove_dead_nodes() -> Result<CleanupReport, TelemetryError> {
    let mut dead = Vec::new();
    Node::<Ipc>::list(iox_config(), |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(iox_err("listing iceoryx2 nodes to find dead ones"))?;
    let mut report = CleanupReport::default();
    for view in dead {
        let node = describe(&view);
        match view.try_remove_stale_resources() {
            Ok(()) => {
                info!(
                    "removed the stale iceoryx2 resources of dead {node} (shared memory, ports, service registrations)"
                );
                report.removed.push(node);
            }
            Err(e) => {
                warn!("could not remove the stale iceoryx2 resources of dead {node}: {e:?}");
                report.failed.push((node, format!("{e:?}")));
            }
        }
    }
    Ok(report)
}

fn describe(view: &impl NodeView) -> DeadNode {
    let id = view.id().to_string();
    match view.details() {
        Some(d) => DeadNode {
            id,
            name: d.name().as_str().to_string(),
            pid: d.process_id().value(),
            executable: d.executable().to_string(),
        },
        None => DeadNode {
            id,
            name: String::new(),
            pid: 0,
            executable: "unknown".into(),
        },
    }
}
