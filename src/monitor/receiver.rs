//! The receive thread: it owns the iceoryx2 ports (they are not `Send`) and drains the
//! subscriber every millisecond into the channel, so that a slow output side never fills the
//! subscriber's shared-memory buffer.

use super::Message;
use lathe_control::clock::{monotonic_ns, sleep_until_ns};
use lathe_telemetry::{ReceiverConfig, TelemetryError, TelemetryReceiver};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::thread::JoinHandle;

/// How often the receive thread drains the subscriber, ns.
const RECEIVE_PERIOD_NS: u64 = 1_000_000;
/// How often the receive thread reports the link status, ns.
const LINK_REPORT_PERIOD_NS: u64 = 100_000_000;
/// The receive thread: makes the receiver on itself, polls every millisecond until `stop`.
pub(super) fn spawn_receiver(
    service: String,
    tx: Sender<Message>,
    stop: Arc<AtomicBool>,
) -> Result<JoinHandle<Result<(), TelemetryError>>, TelemetryError> {
    std::thread::Builder::new()
        .name("monitor-rx".into())
        .spawn(move || {
            let config = ReceiverConfig::new(&service, "lathe-avc-monitor");
            let result = TelemetryReceiver::new(config)
                .and_then(|mut receiver| receive_loop(&mut receiver, &tx, &stop));
            if let Err(e) = &result {
                let _ = tx.send(Message::Log(format!(
                    "the receive thread stopped: {}",
                    crate::report::error_chain(e)
                )));
            }
            result
        })
        .map_err(|source| TelemetryError::Thread {
            what: "the monitor receive",
            source,
        })
}

fn receive_loop(
    receiver: &mut TelemetryReceiver,
    tx: &Sender<Message>,
    stop: &AtomicBool,
) -> Result<(), TelemetryError> {
    let mut deadline_ns = monotonic_ns();
    let mut next_link_ns = deadline_ns;
    while !stop.load(Ordering::Acquire) {
        let mut gone = false;
        receiver.poll(&mut |r| gone |= tx.send(Message::Received(r)).is_err())?;
        if deadline_ns >= next_link_ns {
            next_link_ns = deadline_ns + LINK_REPORT_PERIOD_NS;
            let link = Message::Link {
                attached: receiver.is_attached(),
                publishers: receiver.publishers(),
            };
            gone |= tx.send(link).is_err();
        }
        if gone {
            break;
        }
        deadline_ns = (deadline_ns + RECEIVE_PERIOD_NS).max(monotonic_ns());
        sleep_until_ns(deadline_ns);
    }
    Ok(())
}
