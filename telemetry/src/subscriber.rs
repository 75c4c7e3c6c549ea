//! A reconnecting telemetry subscriber for `lathe-avc monitor`, tests and benchmarks.
//!
//! It works whether started before or after the daemon: until the service exists, each
//! [`TelemetryReceiver::poll`] retries opening it (at most once per retry period). While the
//! receiver is attached, its node keeps the service alive, so a daemon that restarts (even after
//! kill -9: it removes its dead predecessor's node at start) opens the same service and the
//! receiver's subscriber connects to the new publisher by itself; the new run shows up as a new
//! `run_id` with `sequence` back at 0 (see [`super::GapTracker`]).
//!
//! Like all iceoryx2 ports, a receiver is not `Send`: create it on the thread that polls it.

use super::TelemetryError;
use super::sample::TelemetrySample;
use super::service::{
    self, EventService, Ipc, SUBSCRIBER_BUFFER_SAMPLES, TelemetryService, TelemetrySubscriberPort,
    iox_err,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use lathe_control::clock::monotonic_ns;
use tracing::{debug, warn};

/// Settings of a [`TelemetryReceiver`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReceiverConfig {
    /// iceoryx2 service name; events are read from `<name>/events`.
    pub service_name: String,
    /// iceoryx2 node name.
    pub node_name: String,
    /// How often to retry opening a missing service, ns.
    pub retry_period_ns: u64,
    /// Subscriber buffer, samples (at most [`SUBSCRIBER_BUFFER_SAMPLES`]).
    pub buffer_samples: usize,
}

impl ReceiverConfig {
    /// Defaults for a service name: full buffer, retry every 200 ms.
    pub fn new(service_name: &str, node_name: &str) -> Self {
        Self {
            service_name: service_name.to_string(),
            node_name: node_name.to_string(),
            retry_period_ns: 200_000_000,
            buffer_samples: SUBSCRIBER_BUFFER_SAMPLES,
        }
    }
}

/// Something a poll found. Samples travel by value (464 bytes, no allocation per sample).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Received {
    /// The receiver attached to the telemetry service.
    Attached,
    /// A telemetry sample.
    Sample(TelemetrySample),
    /// An event id from `<name>/events` (see [`service::event_id`]).
    Event(usize),
}

struct Attachment {
    subscriber: TelemetrySubscriberPort,
    service: TelemetryService,
    listener: Option<(Listener<Ipc>, EventService)>,
}

/// A subscriber that attaches when the service appears.
pub struct TelemetryReceiver {
    config: ReceiverConfig,
    data_name: ServiceName,
    event_name: ServiceName,
    attachment: Option<Attachment>,
    last_attempt_ns: Option<u64>,
    receive_errors: u64,
    node: Node<Ipc>,
}

impl std::fmt::Debug for TelemetryReceiver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TelemetryReceiver")
            .field("config", &self.config)
            .field("attached", &self.is_attached())
            .finish()
    }
}

impl TelemetryReceiver {
    /// Creates the node (removing dead nodes' resources first, logged) without attaching yet.
    pub fn new(config: ReceiverConfig) -> Result<Self, TelemetryError> {
        service::bridge_log_level();
        let (data_name, event_name) = service::service_names(&config.service_name)?;
        service::remove_dead_nodes_or_warn();
        let node = service::create_node(&config.node_name)?;
        Ok(Self {
            config,
            data_name,
            event_name,
            attachment: None,
            last_attempt_ns: None,
            receive_errors: 0,
            node,
        })
    }

    /// True once attached to the telemetry service.
    pub fn is_attached(&self) -> bool {
        self.attachment.is_some()
    }

    /// Publishers currently on the service (0 when not attached or the daemon is gone).
    pub fn publishers(&self) -> usize {
        self.attachment
            .as_ref()
            .map_or(0, |a| a.service.dynamic_config().number_of_publishers())
    }

    /// Receive errors so far (counted, logged, not fatal).
    pub fn receive_errors(&self) -> u64 {
        self.receive_errors
    }

    /// Attaches if needed, then hands every waiting sample and event to `sink`. Returns the
    /// number of samples received.
    pub fn poll(&mut self, sink: &mut impl FnMut(Received)) -> Result<usize, TelemetryError> {
        let incomplete = self
            .attachment
            .as_ref()
            .is_none_or(|a| a.listener.is_none());
        if incomplete && self.retry_due() {
            if self.attachment.is_none() && self.try_attach()? {
                sink(Received::Attached);
            }
            self.try_attach_events()?;
        }
        let Some(attachment) = &self.attachment else {
            return Ok(0);
        };
        if let Some((listener, _)) = &attachment.listener {
            let _ = listener.try_wait(|e| sink(Received::Event(e.id.as_value())));
        }
        Ok(drain(attachment, &mut self.receive_errors, sink))
    }

    fn retry_due(&mut self) -> bool {
        let now = monotonic_ns();
        let due = self
            .last_attempt_ns
            .is_none_or(|t| now.saturating_sub(t) >= self.config.retry_period_ns);
        if due {
            self.last_attempt_ns = Some(now);
        }
        due
    }

    fn try_attach(&mut self) -> Result<bool, TelemetryError> {
        let Some(service) = service::open_telemetry(&self.node, &self.data_name)? else {
            debug!(
                "telemetry service {:?} not there yet",
                self.config.service_name
            );
            return Ok(false);
        };
        let subscriber = service
            .subscriber_builder()
            .buffer_size(self.config.buffer_samples)
            .create()
            .map_err(iox_err(format!(
                "creating a subscriber on {:?}",
                self.config.service_name
            )))?;
        // Debug only: the caller hears of it as `Received::Attached` (the monitor prints it).
        debug!(
            "attached to telemetry service {:?} ({} publisher(s))",
            self.config.service_name,
            service.dynamic_config().number_of_publishers()
        );
        self.attachment = Some(Attachment {
            subscriber,
            service,
            listener: None,
        });
        Ok(true)
    }

    fn try_attach_events(&mut self) -> Result<(), TelemetryError> {
        let Some(attachment) = &mut self.attachment else {
            return Ok(());
        };
        if attachment.listener.is_some() {
            return Ok(());
        }
        let Some(events) = service::open_events(&self.node, &self.event_name)? else {
            return Ok(());
        };
        let listener = events.listener_builder().create().map_err(iox_err(format!(
            "creating a listener on {:?}",
            self.event_name.as_str()
        )))?;
        attachment.listener = Some((listener, events));
        Ok(())
    }
}

fn drain(attachment: &Attachment, errors: &mut u64, sink: &mut impl FnMut(Received)) -> usize {
    let mut n = 0;
    loop {
        match attachment.subscriber.receive() {
            Ok(Some(sample)) => {
                n += 1;
                sink(Received::Sample(*sample.payload()));
            }
            Ok(None) => return n,
            Err(e) => {
                *errors += 1;
                if errors.is_power_of_two() {
                    warn!("telemetry receive failed ({} so far): {e}", *errors);
                }
                return n;
            }
        }
    }
}
