//! Publish-to-receive latency of the telemetry path at 10 kHz (custom harness: prints
//! percentiles, asserts nothing).
//!
//! A synthetic 10 kHz control loop pushes samples through the real producer, ring and
//! telemetry thread into iceoryx2; a subscriber thread in the same process (the same
//! shared-memory path a separate process uses) receives them and measures, per sample:
//! * transport: receive time - `publish_timestamp_ns` (iceoryx2 send to the subscriber having
//!   it, including the subscriber's poll interval);
//! * end to end: receive time - `timestamp_ns` (control cycle to the subscriber, including the
//!   wait in the ring for the next drain, ~half the drain period on average).
//!
//! It also times `TelemetryProducer::push` itself (the control thread's whole telemetry cost)
//! over a million calls while another thread drains the ring.
//!
//! `cargo bench --bench telemetry_latency`; environment: `TELEMETRY_BENCH_SECONDS` (default
//! 10), `TELEMETRY_BENCH_POLL_US` (subscriber poll interval, default 0 = spin with yield),
//! `TELEMETRY_BENCH_DRAIN_US` (telemetry drain period, default 1000).

use lathe_avc::report::error_chain;
use lathe_control::clock::{monotonic_ns, realtime_ns};
use lathe_telemetry::{
    GapTracker, Received, ReceiverConfig, RingConfig, SyntheticConfig, TelemetryReceiver,
    TelemetrySample, run_synthetic, telemetry_channel,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Latencies of the received samples, ns.
#[derive(Debug, Default)]
struct Latencies {
    transport_ns: Vec<u64>,
    end_to_end_ns: Vec<u64>,
    gaps: GapTracker,
}

fn subscribe(
    service: String,
    poll: Duration,
    attached: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
) -> Result<Latencies, String> {
    let mut config = ReceiverConfig::new(&service, "lathe-avc-bench-subscriber");
    config.retry_period_ns = 1_000_000;
    let mut rx = TelemetryReceiver::new(config).map_err(|e| error_chain(&e))?;
    let mut lat = Latencies::default();
    let mut sink = |r: Received| match r {
        Received::Attached => attached.store(true, Ordering::Release),
        Received::Sample(s) => {
            let now = monotonic_ns();
            lat.transport_ns
                .push(now.saturating_sub(s.publish_timestamp_ns));
            lat.end_to_end_ns.push(now.saturating_sub(s.timestamp_ns));
            lat.gaps.observe(&s);
        }
        Received::Event(_) => {}
    };
    while !stop.load(Ordering::Acquire) {
        rx.poll(&mut sink).map_err(|e| error_chain(&e))?;
        if poll.is_zero() {
            std::thread::yield_now();
        } else {
            std::thread::sleep(poll);
        }
    }
    std::thread::sleep(Duration::from_millis(20));
    rx.poll(&mut sink).map_err(|e| error_chain(&e))?;
    Ok(lat)
}

/// Prints percentiles of `values` (ns) in `unit` ("us" or "ns").
fn percentiles(label: &str, values: &mut [u64], unit: &str) {
    let scale = if unit == "us" { 1e3 } else { 1.0 };
    if values.is_empty() {
        println!("{label}: no samples");
        return;
    }
    values.sort_unstable();
    let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize] as f64 / scale;
    println!(
        "{label:<12} p50 {:>8.1} {unit}   p99 {:>8.1} {unit}   p99.9 {:>8.1} {unit}   max {:>9.1} {unit}",
        at(0.5),
        at(0.99),
        at(0.999),
        at(1.0)
    );
}

/// Times one million pushes (the consumer drains on another thread), ns per call.
fn push_cost_ns() -> Vec<u64> {
    let (mut producer, mut consumer) =
        telemetry_channel(&RingConfig::default()).expect("default telemetry config");
    let done = Arc::new(AtomicBool::new(false));
    let drainer = {
        let done = Arc::clone(&done);
        std::thread::spawn(move || {
            while !done.load(Ordering::Acquire) {
                while consumer.pop().is_some() {}
                std::thread::sleep(Duration::from_micros(200));
            }
        })
    };
    let mut sample = TelemetrySample::default();
    let mut cost = Vec::with_capacity(1_000_000);
    for cycle in 0..1_000_000u64 {
        sample.cycle = cycle;
        let t0 = monotonic_ns();
        std::hint::black_box(producer.push(std::hint::black_box(&sample)));
        cost.push(monotonic_ns() - t0);
    }
    done.store(true, Ordering::Release);
    let _ = drainer.join();
    cost
}

fn main() {
    let seconds = env_f64("TELEMETRY_BENCH_SECONDS", 10.0);
    let poll = Duration::from_micros(env_f64("TELEMETRY_BENCH_POLL_US", 0.0) as u64);
    let drain_us = env_f64("TELEMETRY_BENCH_DRAIN_US", 1000.0);
    let service = format!(
        "lathe-avc-bench/latency-{}-{}",
        std::process::id(),
        realtime_ns() % 1_000_000_000
    );
    let attached = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    let subscriber = {
        let (service, attached, stop) = (service.clone(), attached.clone(), stop.clone());
        std::thread::spawn(move || subscribe(service, poll, attached, stop))
    };
    let mut config = SyntheticConfig::new(&service);
    config.duration_s = Some(seconds);
    config.drain_period_ns = (drain_us * 1e3) as u64;
    // The subscriber attaches once the publisher created the service: latencies are measured
    // from its first sample on (no history), which is what a late subscriber sees too.
    let report = match run_synthetic(&config, &AtomicBool::new(false)) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: synthetic publisher: {}", error_chain(&e));
            std::process::exit(1);
        }
    };
    stop.store(true, Ordering::Release);
    let mut lat = match subscriber.join() {
        Ok(Ok(l)) => l,
        Ok(Err(e)) => {
            eprintln!("error: subscriber: {e}");
            std::process::exit(1);
        }
        Err(_) => {
            eprintln!("error: the subscriber thread panicked");
            std::process::exit(1);
        }
    };
    println!(
        "telemetry latency at 10 kHz for {seconds} s: drain period {drain_us} us, subscriber poll {} us (0 = spin)",
        poll.as_micros()
    );
    println!(
        "control loop: {} cycles, {} missed deadlines, max wake latency {:.1} us; ring: {} queued, {} dropped; published {}, send failures {}",
        report.cycles,
        report.missed_deadlines,
        report.max_wake_latency_ns as f64 / 1e3,
        report.queued,
        report.ring_dropped,
        report.publisher.published,
        report.publisher.send_failures
    );
    print!("subscriber: {}", lat.gaps.report());
    percentiles("transport", &mut lat.transport_ns, "us");
    percentiles("end to end", &mut lat.end_to_end_ns, "us");
    percentiles("push() cost", &mut push_cost_ns(), "ns");
}
