//! The telemetry thread: drains the ring every drain period (1 ms by default), loans and sends
//! each sample over iceoryx2, and turns controller state changes into events.
//!
//! This thread is not real-time: it may allocate, log, and be descheduled. Whatever it does, the
//! control thread only ever sees a ring that is full (drops counted) or not.

use super::TelemetryError;
use super::ring::TelemetryConsumer;
use super::sample::state_name;
use super::service::{
    self, EventService, Ipc, PUBLISHER_MAX_LOANS, TelemetryPublisherPort, event_id, iox_err,
};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use lathe_control::clock::{monotonic_ns, sleep_until_ns};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use tracing::{info, warn};

/// Default drain period of the ring, ns (1 ms: 10 samples per batch at 10 kHz).
pub const DEFAULT_DRAIN_PERIOD_NS: u64 = 1_000_000;

/// Settings of the telemetry thread.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PublisherConfig {
    /// iceoryx2 service name (`telemetry.service_name`); events go to `<name>/events`.
    pub service_name: String,
    /// iceoryx2 node name of the publisher.
    pub node_name: String,
    /// Period of the drain loop, ns.
    pub drain_period_ns: u64,
}

impl PublisherConfig {
    /// Publishes on `service_name` (`telemetry.service_name`), with the default drain period.
    pub fn new(service_name: &str) -> Self {
        Self {
            service_name: service_name.to_string(),
            node_name: "lathe-avc-telemetry".into(),
            drain_period_ns: DEFAULT_DRAIN_PERIOD_NS,
        }
    }
}

/// What the telemetry thread did, returned when it ends.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct PublisherStats {
    /// Samples handed to iceoryx2.
    pub published: u64,
    /// Samples whose loan or send failed (counted, logged, not retried).
    pub send_failures: u64,
    /// Samples the control thread offered to the ring (after decimation).
    pub ring_offered: u64,
    /// Samples the ring dropped because it was full.
    pub ring_dropped: u64,
    /// Largest number of samples found queued in one drain.
    pub max_batch: usize,
    /// Events sent on the event service.
    pub events_sent: u64,
    /// Dead iceoryx2 nodes whose resources were removed at start.
    pub dead_nodes_removed: usize,
}

/// Starts the telemetry thread. It publishes until `shutdown` is set or the producer is dropped,
/// then drains what is left and returns its statistics.
///
/// The thread makes its own iceoryx2 node and ports (they are not `Send`). Before that, it removes
/// the resources of dead iceoryx2 nodes (a daemon killed with kill -9) and logs what it removed.
pub fn spawn_publisher(
    config: PublisherConfig,
    consumer: TelemetryConsumer,
    shutdown: Arc<AtomicBool>,
) -> Result<JoinHandle<Result<PublisherStats, TelemetryError>>, TelemetryError> {
    service::service_names(&config.service_name)?;
    // The ports are made on the thread that uses them (they are not Send); it reports whether
    // that worked before this returns, so a service already taken is refused at start.
    let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
    let handle = std::thread::Builder::new()
        .name("telemetry".into())
        .spawn(move || run(&config, consumer, &shutdown, ready_tx))
        .map_err(|source| TelemetryError::Thread {
            what: "the telemetry publisher",
            source,
        })?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(handle),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(e)
        }
        Err(_) => {
            let _ = handle.join();
            Err(TelemetryError::ThreadPanicked("the telemetry publisher"))
        }
    }
}

/// The publisher's ports, created on the thread that uses them.
struct Ports {
    publisher: TelemetryPublisherPort,
    notifier: Notifier<Ipc>,
    _events: EventService,
    _service: service::TelemetryService,
    _node: Node<Ipc>,
}

fn run(
    config: &PublisherConfig,
    mut consumer: TelemetryConsumer,
    shutdown: &AtomicBool,
    ready: std::sync::mpsc::SyncSender<Result<(), TelemetryError>>,
) -> Result<PublisherStats, TelemetryError> {
    service::bridge_log_level();
    let cleanup = service::remove_dead_nodes_or_warn();
    let ports = match open_ports(config) {
        Ok(ports) => {
            let _ = ready.send(Ok(()));
            ports
        }
        Err(e) => {
            // Reported through `ready`; spawn_publisher returns it.
            let _ = ready.send(Err(e));
            return Ok(PublisherStats::default());
        }
    };
    info!(
        "publishing telemetry on iceoryx2 service {:?} (events on {:?}), ring of {} samples, drained every {} us",
        config.service_name,
        format!("{}{}", config.service_name, service::EVENT_SERVICE_SUFFIX),
        consumer.capacity(),
        config.drain_period_ns / 1000
    );
    let mut stats = PublisherStats {
        dead_nodes_removed: cleanup.removed.len(),
        ..PublisherStats::default()
    };
    let mut forwarder = StateForwarder::default();
    let mut deadline_ns = monotonic_ns();
    loop {
        let stop = shutdown.load(Ordering::Acquire) || consumer.producer_gone();
        drain(&mut consumer, &ports.publisher, &mut stats);
        forwarder.forward(&consumer, &ports.notifier, &mut stats);
        if stop {
            break;
        }
        deadline_ns = next_deadline(deadline_ns, config.drain_period_ns);
        sleep_until_ns(deadline_ns);
    }
    stats.ring_offered = consumer.offered();
    stats.ring_dropped = consumer.dropped();
    info!(
        "telemetry publisher stopped: {} published, {} send failures, {} dropped in the ring",
        stats.published, stats.send_failures, stats.ring_dropped
    );
    Ok(stats)
}

/// The next drain time; skips ahead when the thread overslept instead of bursting.
fn next_deadline(previous_ns: u64, period_ns: u64) -> u64 {
    let next = previous_ns.saturating_add(period_ns);
    let now = monotonic_ns();
    if next < now { now + period_ns } else { next }
}

fn open_ports(config: &PublisherConfig) -> Result<Ports, TelemetryError> {
    let (data_name, event_name) = service::service_names(&config.service_name)?;
    let node = service::create_node(&config.node_name)?;
    let service = service::open_or_create_telemetry(&node, &data_name)?;
    let publisher = service
        .publisher_builder()
        .max_loaned_samples(PUBLISHER_MAX_LOANS)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| match e {
            iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                TelemetryError::ServiceTaken {
                    service: config.service_name.clone(),
                }
            }
            other => iox_err(format!(
                "creating the telemetry publisher on {:?}",
                config.service_name
            ))(other),
        })?;
    let events = service::open_or_create_events(&node, &event_name)?;
    let notifier = events
        .notifier_builder()
        .default_event_id(EventId::new(event_id::STATE_CHANGED))
        .create()
        .map_err(iox_err(format!(
            "creating the telemetry event notifier on {:?}",
            event_name.as_str()
        )))?;
    Ok(Ports {
        publisher,
        notifier,
        _events: events,
        _service: service,
        _node: node,
    })
}

/// Publishes what is queued now (a snapshot count, so a fast producer cannot starve the loop).
fn drain(
    consumer: &mut TelemetryConsumer,
    publisher: &TelemetryPublisherPort,
    stats: &mut PublisherStats,
) {
    let queued = consumer.queued();
    stats.max_batch = stats.max_batch.max(queued);
    for _ in 0..queued {
        let Some(mut sample) = consumer.pop() else {
            break;
        };
        sample.publish_timestamp_ns = monotonic_ns();
        match send(publisher, sample) {
            Ok(()) => stats.published += 1,
            Err(e) => {
                stats.send_failures += 1;
                if stats.send_failures.is_power_of_two() {
                    warn!(
                        "telemetry sample {} not sent ({} failures so far): {e}",
                        sample.sequence, stats.send_failures
                    );
                }
            }
        }
    }
}

fn send(
    publisher: &TelemetryPublisherPort,
    sample: super::TelemetrySample,
) -> Result<(), Box<dyn std::error::Error>> {
    let loaned = publisher.loan_uninit()?;
    loaned.write_payload(sample).send()?;
    Ok(())
}

/// Turns changes of the controller state cell into events.
#[derive(Debug, Default)]
struct StateForwarder {
    seen_changes: u64,
    last_fault: u32,
}

impl StateForwarder {
    fn forward(
        &mut self,
        consumer: &TelemetryConsumer,
        notifier: &Notifier<Ipc>,
        stats: &mut PublisherStats,
    ) {
        let report = consumer.state_report();
        if report.changes == self.seen_changes {
            return;
        }
        self.seen_changes = report.changes;
        info!(
            "controller state {}, fault code {}",
            state_name(report.state),
            report.fault_code
        );
        notify(notifier, event_id::STATE_CHANGED, stats);
        if report.fault_code != 0 && report.fault_code != self.last_fault {
            notify(notifier, event_id::FAULT, stats);
        }
        self.last_fault = report.fault_code;
    }
}

fn notify(notifier: &Notifier<Ipc>, id: usize, stats: &mut PublisherStats) {
    match notifier.notify_with_custom_event_id(EventId::new(id)) {
        Ok(_) => stats.events_sent += 1,
        Err(e) => warn!("telemetry event {:?} not sent: {e}", event_id::name(id)),
    }
}
