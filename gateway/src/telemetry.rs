//! The feed thread: the iceoryx2 side of the gateway (not `Send` ports, so all on this one
//! thread). It drains the telemetry every millisecond into the [`Feed`], sends one snapshot per
//! update period to the OPC UA side, and sends the operators' requests to the daemon.

use crate::GatewayError;
use crate::feed::{Feed, Snapshot};
use lathe_control::clock::monotonic_ns;
use lathe_telemetry::service::event_id;
use lathe_telemetry::{Received, ReceiverConfig, RequestKind, RequestSender, TelemetryReceiver};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use tracing::{debug, info, warn};

/// A request from an OPC UA method call.
pub(crate) struct Command {
    /// What to ask.
    pub kind: RequestKind,
    /// Its argument (SetSpindleSpeed's rev/min; 0 for the others).
    pub value: f64,
    /// Who asks.
    pub user: String,
    /// The number of daemons that got it, or why it could not be sent.
    pub reply: tokio::sync::oneshot::Sender<Result<usize, String>>,
}

/// CLOCK_REALTIME minus CLOCK_MONOTONIC, ns (read now; the daemon's sample times are monotonic
/// on the same host).
pub(crate) fn utc_offset_ns() -> i128 {
    let realtime = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i128);
    realtime - i128::from(monotonic_ns())
}

/// Starts the feed thread.
pub(crate) fn spawn_feed(
    service_name: String,
    mut feed: Feed,
    snapshots: tokio::sync::mpsc::UnboundedSender<Snapshot>,
    commands: std::sync::mpsc::Receiver<Command>,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<Result<(), GatewayError>>, GatewayError> {
    std::thread::Builder::new()
        .name("lathe-gateway-feed".into())
        .spawn(move || -> Result<(), GatewayError> {
            let node = format!("lathe-avc-gateway-{}", std::process::id());
            // Retry a missing service every 50 ms: the service keeps no history, so what the
            // daemon publishes before the subscriber attaches is not seen.
            let mut config = ReceiverConfig::new(&service_name, &node);
            config.retry_period_ns = 50_000_000;
            let mut receiver = TelemetryReceiver::new(config)?;
            // Opened up front so the daemon's subscriber is connected long before a request.
            let mut sender = open_requests(&service_name, &node)
                .map_err(|e| {
                    warn!("request service not open yet (retried at the first request): {e}")
                })
                .ok();
            let mut poll_errors = 0u64;
            while !stop.load(Ordering::Acquire) {
                let polled = receiver.poll(&mut |r| match r {
                    Received::Sample(s) => feed.on_sample(&s, monotonic_ns()),
                    Received::Attached => {
                        info!("attached to the telemetry service {service_name:?}")
                    }
                    Received::Event(id) => debug!("telemetry event: {}", event_id::name(id)),
                });
                if let Err(e) = polled {
                    poll_errors += 1;
                    if poll_errors.is_power_of_two() {
                        warn!("telemetry poll failed ({poll_errors} so far): {e}");
                    }
                }
                if let Some(snapshot) = feed.tick(monotonic_ns(), utc_offset_ns()) {
                    for e in feed.baseline_errors.drain(..) {
                        warn!("passive baseline not saved: {e}");
                    }
                    if snapshots.send(snapshot).is_err() {
                        break;
                    }
                }
                while let Ok(cmd) = commands.try_recv() {
                    let result = send_request(&mut sender, &service_name, &node, &cmd);
                    let _ = cmd.reply.send(result);
                }
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            Ok(())
        })
        .map_err(|source| GatewayError::Io {
            context: "starting the gateway's feed thread".into(),
            source,
        })
}

/// The gateway's end of the daemon's request service (its own iceoryx2 node).
fn open_requests(
    service_name: &str,
    node: &str,
) -> Result<RequestSender, lathe_telemetry::TelemetryError> {
    RequestSender::open(service_name, &format!("{node}-requests"))
}

fn send_request(
    sender: &mut Option<RequestSender>,
    service_name: &str,
    node: &str,
    cmd: &Command,
) -> Result<usize, String> {
    let s = match sender {
        Some(s) => s,
        None => sender.insert(open_requests(service_name, node).map_err(|e| e.to_string())?),
    };
    let reached = s
        .send_value(cmd.kind, cmd.value, &cmd.user)
        .map_err(|e| e.to_string())?;
    if cmd.kind == RequestKind::SetSpindleSpeed {
        info!(
            "{} {} rev/min requested by {:?}: sent to {reached} daemon(s)",
            cmd.kind.name(),
            cmd.value,
            cmd.user
        );
    } else {
        info!(
            "{} requested by {:?}: sent to {reached} daemon(s)",
            cmd.kind.name(),
            cmd.user
        );
    }
    Ok(reached)
}
