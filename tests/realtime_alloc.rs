//! The real-time path does not allocate: a counting global allocator around many control cycles
//! (HAL read, supervisor, both axes' P-LQG law, HAL write, logging, histograms), including
//! cycles that latch a fault.

mod common;

#[path = "../hal/tests/support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_in;
use lathe_control::ControllerState;
use lathe_hal::Axis;
use lathe_hal::sim::{ScheduledFault, SimFault};

/// Warms `control` up (first-touch work is allowed before the loop), then counts the
/// allocations of `cycles` cycles at `period_ns`, with varying wake latencies.
fn allocations_over<H: lathe_hal::Hal, T: lathe_control::TelemetrySink>(
    control: &mut lathe_control::ControlLoop<H, T>,
    period_ns: u64,
    cycles: u64,
) -> u64 {
    for _ in 0..100 {
        control.cycle(0, 1_000);
    }
    allocations_in(|| {
        for k in 0..cycles {
            control.cycle(k * period_ns, 1_000 + k % 7_000);
        }
    })
}

#[test]
fn counting_allocator_sees_allocations() {
    // The instrument works: a Vec allocates.
    let n = allocations_in(|| {
        let v: Vec<u64> = std::hint::black_box(vec![1, 2, 3]);
        drop(v);
    });
    assert!(n >= 2, "expected an alloc and a dealloc, counted {n}");
}

/// The daemon's sink: the chatter detector's tap around the telemetry sink, on real rings (no
/// thread drains them, so they fill and every later push takes the drop path too).
type DaemonSink = lathe_control::chatter_detector::ChatterTap<lathe_telemetry::LoopTelemetry>;

/// The loop with the daemon's sink, and the state it shares with the other threads.
fn loop_with_telemetry(
    config: &lathe_avc::config::LoadedConfig,
) -> (
    lathe_control::ControlLoop<Box<dyn lathe_hal::Hal + Send>, DaemonSink>,
    std::sync::Arc<lathe_control::LoopShared>,
) {
    use lathe_avc::realtime::daemon::{RunOptions, prepare};
    use lathe_control::chatter_detector::{ChatterShared, ChatterTap};
    use std::sync::Arc;
    let p = prepare(config, &RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let (producer, consumer) =
        lathe_telemetry::telemetry_channel(&config.config.telemetry.ring_config())
            .unwrap_or_else(|e| panic!("{e}"));
    std::mem::forget(consumer);
    let chatter = Arc::new(ChatterShared::new(2200.0));
    let sink =
        lathe_telemetry::LoopTelemetry::new(producer, [365.0, 365.0], 10_000.0).chatter(chatter);
    let (tap, feed) = ChatterTap::new(sink, 4096);
    std::mem::forget(feed);
    common::loop_with(p, tap)
}

#[test]
fn control_cycles_with_telemetry_do_not_allocate() {
    let config = common::default_config();
    let (mut control, _) = loop_with_telemetry(&config);
    // 16384-sample telemetry ring and 4096-sample chatter ring: the first pushes queue, the
    // rest are dropped.
    let n = allocations_over(&mut control, 100_000, 50_000);
    assert_eq!(control.state(), ControllerState::Running);
    assert_eq!(
        n, 0,
        "the control path with telemetry allocated {n} times in 50000 cycles"
    );
}

#[test]
fn a_chatter_fault_latches_without_allocating() {
    let config = common::default_config();
    let (mut control, shared) = loop_with_telemetry(&config);
    for _ in 0..100 {
        control.cycle(0, 1_000);
    }
    // The detector's thread asks for the tangential axis (1 + index 1).
    let n = allocations_in(|| {
        for k in 0..1_000u64 {
            if k == 500 {
                shared
                    .chatter_fault
                    .store(2, std::sync::atomic::Ordering::Release);
            }
            control.cycle(k * 100_000, 1_000);
        }
    });
    assert_eq!(control.state(), ControllerState::Faulted);
    assert_eq!(
        shared.fault_code.load(std::sync::atomic::Ordering::Acquire),
        221
    );
    assert_eq!(n, 0, "latching the chatter fault allocated {n} times");
}

#[test]
fn control_cycles_do_not_allocate() {
    let config = common::default_config();
    // A fault late in the run, so that latching, safe_stop and the log push are covered too.
    let faults = vec![ScheduledFault::from(
        150_000,
        SimFault::NotANumber(Axis::Tangential),
    )];
    let mut control = common::sim_loop(&config, faults);
    let n = allocations_over(&mut control, 100_000, 200_000);
    assert_eq!(
        control.state(),
        ControllerState::Faulted,
        "the injected fault should have latched"
    );
    assert_eq!(
        n, 0,
        "the control path allocated {n} times in 200000 cycles"
    );
}

#[test]
fn control_cycles_over_the_socketcan_backend_do_not_allocate() {
    // The backend's protocol path (SYNC, TPDO handling with counters and heartbeats, RPDO, a
    // bus fault latching) over the in-memory bus; the socket calls themselves are checked in
    // hal/tests/can_socket_io.rs.
    let config = common::shipped("lathe-can-sync.toml");
    let faults = lathe_hal::can::DeviceFaults {
        emcy_after: Some(150_000),
        ..Default::default()
    };
    let (mut control, _emulator) = common::can_loop(&config, 1, faults, false);
    let n = allocations_over(&mut control, 357_143, 200_000);
    assert_eq!(
        control.state(),
        ControllerState::Faulted,
        "the EMCY should have latched a fault"
    );
    assert_eq!(
        n, 0,
        "the control path over CAN allocated {n} times in 200000 cycles"
    );
}

#[test]
fn probe_timed_cycles_over_the_socketcan_backend_do_not_allocate() {
    // The probe-timed cycle: the wait for the probe's own TPDO, its window, the phase lock and
    // the drift measurement (several windows), and a clock loss latching at the end.
    let loaded = common::shipped("lathe-can-sync.toml");
    let config =
        lathe_avc::plan::config_at(&loaded.config, 3860.0, lathe_hal::can::CycleMode::Probe);
    let config = lathe_avc::config::LoadedConfig { config, ..loaded };
    let faults = lathe_hal::can::DeviceFaults {
        probe_clock_stop_after: Some(150_000),
        ..Default::default()
    };
    let (mut control, _emulator) = common::can_loop_drifting(&config, 1, faults, false, 200.0);
    let n = allocations_over(&mut control, 259_067, 200_000);
    assert_eq!(
        control.state(),
        ControllerState::Faulted,
        "the stopped probe clock should have latched a fault"
    );
    assert_eq!(
        n, 0,
        "the probe-timed control path allocated {n} times in 200000 cycles"
    );
}

#[test]
fn the_chatter_detector_does_not_allocate_per_sample() {
    // Built once (its revolution memory sized for the slowest speed), then fed: each update,
    // the period search's refinement and a speed set at run time allocate nothing.
    let config = common::default_config();
    let settings = config.config.chatter.settings(10_000.0);
    let mut d =
        lathe_control::ChatterDetector::new(settings, 2200.0).unwrap_or_else(|e| panic!("{e}"));
    let tone = |k: u64| {
        let t = k as f64 * 1e-4;
        1e-9 * (20.0 * t).exp() * (2.0 * std::f64::consts::PI * 821.0 * t).sin()
    };
    let n = allocations_in(|| {
        for k in 0..60_000u64 {
            let s = d.update([tone(k), 1e-9 * ((k % 17) as f64 - 8.0)]);
            std::hint::black_box(s);
            if k == 30_000 {
                d.set_spindle_speed_rpm(2090.0);
            }
        }
    });
    assert_eq!(n, 0, "the detector allocated {n} times in 60000 updates");
    // It was working, not idle: the growing tone was declared.
    assert!(d.status()[0].detected, "{:?}", d.status());
}
