//! The telemetry publisher thread, started and stopped around the run.

use super::DaemonError;
use super::summary::TelemetrySummary;
use lathe_control::{NoTelemetry, TelemetrySink};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The telemetry thread, when it runs: its handle and its stop flag.
pub(super) type Publisher = Option<(
    std::thread::JoinHandle<
        Result<lathe_telemetry::PublisherStats, lathe_telemetry::TelemetryError>,
    >,
    Arc<AtomicBool>,
)>;

/// The control thread's telemetry sink and the publisher thread behind it.
pub(super) type TelemetryStart = (Box<dyn TelemetrySink + Send>, Publisher);

/// Starts the iceoryx2 publisher thread when `telemetry.enabled`, and returns the control
/// thread's sink. Telemetry is for watching: when it cannot start the daemon says so and runs
/// without it, except when another daemon already publishes on the service (refused).
/// `passive`: the run's samples carry `FLAG_PASSIVE` (a baseline for the gateway).
pub(super) fn start_telemetry(
    config: &crate::config::Config,
    passive: bool,
    chatter: &Arc<lathe_control::chatter_detector::ChatterShared>,
) -> Result<TelemetryStart, DaemonError> {
    use lathe_telemetry::{LoopTelemetry, TelemetryError, spawn_publisher, telemetry_channel};
    if !config.telemetry.enabled {
        return Ok((Box::new(NoTelemetry), None));
    }
    let started =
        telemetry_channel(&config.telemetry.ring_config()).and_then(|(producer, consumer)| {
            let stop = Arc::new(AtomicBool::new(false));
            let handle = spawn_publisher(
                config.telemetry.publisher_config(),
                consumer,
                Arc::clone(&stop),
            )?;
            Ok((producer, handle, stop))
        });
    match started {
        Ok((producer, handle, stop)) => {
            let limits = [
                config.axes.radial.actuator.force_limit_n,
                config.axes.tangential.actuator.force_limit_n,
            ];
            let sink = LoopTelemetry::new(producer, limits, config.controller.loop_rate_hz)
                .passive(passive)
                .chatter(Arc::clone(chatter));
            Ok((Box::new(sink), Some((handle, stop))))
        }
        Err(e @ TelemetryError::ServiceTaken { .. }) => {
            Err(DaemonError::AlreadyRunning(e.to_string()))
        }
        Err(e) => {
            tracing::error!(
                "telemetry not started, running without it: {}",
                crate::report::error_chain(&e)
            );
            Ok((Box::new(NoTelemetry), None))
        }
    }
}

/// Stops the publisher after it has sent what the loop left in the ring; its figures.
pub(super) fn stop_telemetry(publisher: Publisher) -> Option<TelemetrySummary> {
    let (handle, stop) = publisher?;
    stop.store(true, Ordering::Release);
    match handle.join() {
        Ok(Ok(s)) => {
            tracing::info!(
                "telemetry: {} samples published, {} dropped (ring full), {} send failures",
                s.published,
                s.ring_dropped,
                s.send_failures
            );
            Some(TelemetrySummary {
                published: s.published,
                ring_dropped: s.ring_dropped,
                send_failures: s.send_failures,
            })
        }
        Ok(Err(e)) => {
            tracing::error!(
                "telemetry stopped with an error: {}",
                crate::report::error_chain(&e)
            );
            None
        }
        Err(_) => {
            tracing::error!("the telemetry thread panicked");
            None
        }
    }
}

/// The supervisor's end of `<service_name>/requests` (the gateway's ResetFault and
/// RequestStop), when telemetry is on. Requests are a convenience: when the service cannot be
/// opened the daemon says so and runs without them (SIGUSR1 and SIGTERM still work).
pub(super) fn open_requests(
    config: &crate::config::Config,
) -> Option<lathe_telemetry::RequestReceiver> {
    if !config.telemetry.enabled {
        return None;
    }
    let node = format!("lathe-avc-requests-{}", std::process::id());
    match lathe_telemetry::RequestReceiver::open(&config.telemetry.service_name, &node) {
        Ok(r) => Some(r),
        Err(e) => {
            tracing::error!(
                "control requests (ResetFault, RequestStop) not available: {}",
                crate::report::error_chain(&e)
            );
            None
        }
    }
}
