//! The daemon's control loop over the SocketCAN backend, on an in-memory bus to the device
//! emulator (no AF_CAN needed): the closed loop over CAN is the simulated closed loop, tick
//! for tick (the SYNC/TPDO lockstep), and every device fault ends in a latched fault with
//! zero force on the wire. The same over a real kernel CAN stack is tests/can_vm.rs.

use crate::common;

use lathe_avc::study::{StudyOptions, dynamic_rms, run_study};
use lathe_control::{ControllerState, Fault};
use lathe_hal::AXES;
use lathe_hal::can::DeviceFaults;

const SEED: u64 = 1;

#[test]
fn the_closed_loop_over_can_is_the_simulated_one() {
    let config = common::shipped("lathe-can-sync.toml");
    let (mut control, emulator) = common::can_loop(&config, SEED, DeviceFaults::default(), true);
    let cycles = 5_601_u64;
    for k in 0..cycles {
        control.cycle(k, 0);
    }
    assert_eq!(
        control.state(),
        ControllerState::Running,
        "faults: {:?}",
        control.stats().faults
    );
    let device = emulator.lock().unwrap_or_else(|e| e.into_inner());
    let report = device.report();
    assert_eq!(report.plant_steps, cycles - 1);
    assert_eq!(report.rpdo_counter_errors, 0);
    assert_eq!(report.ticks_without_new_rpdo, 0);
    let trace = device.trace().unwrap_or(&[]).to_vec();
    drop(device);

    let rate = config.config.controller.loop_rate_hz;
    let ticks = trace.len();
    let study = run_study(
        &config,
        StudyOptions {
            duration_s: ticks as f64 / rate,
            seed: SEED,
            cut: None,
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("study: {e}"));
    let skip = (study.summary.settle_s * rate) as usize;
    for axis in 0..AXES {
        let sim = &study.closed.axes[axis].displacement_m;
        assert_eq!(sim.len(), ticks);
        let can: Vec<f64> = trace.iter().map(|x| x[axis]).collect();
        let diff: Vec<f64> = can.iter().zip(sim).map(|(a, b)| a - b).collect();
        let diff_rms = (diff.iter().map(|d| d * d).sum::<f64>() / ticks as f64).sqrt();
        let rms_can = dynamic_rms(&can[skip..]);
        let rms_sim = study.summary.axes[axis].dynamic_displacement_rms_closed_m;
        let rms_open = study.summary.axes[axis].dynamic_displacement_rms_open_m;
        eprintln!(
            "axis {axis}: closed RMS over CAN {:.4} nm, simulated {:.4} nm, passive {:.1} nm; RMS of the tick-by-tick difference {:.3} nm",
            rms_can * 1e9,
            rms_sim * 1e9,
            rms_open * 1e9,
            diff_rms * 1e9
        );
        // Same seed, same law, same plant, one tick per SYNC: the runs differ only by the wire
        // format's quantization (the RPDO's 1 mN; the TPDO's 1 nm equals the probe's resolution,
        // but a state that differs by picometres flips a 1 nm reading now and then, and the
        // loop answers each flip). Without any quantization (probe resolution 0, TPDO 1 pm,
        // RPDO 1 uN) the two traces agree tick for tick; with it, the difference is a noise of
        // about 1 nm RMS that leaves the RMS within 0.1 %. A lockstep slip of one tick would
        // add a period of delay at the 835 Hz mode and change the closed loop entirely.
        assert!(
            (rms_can - rms_sim).abs() <= 1e-3 * rms_sim,
            "axis {axis}: {rms_can:e} m over CAN vs {rms_sim:e} m simulated"
        );
        assert!(
            diff_rms <= 0.05 * rms_sim,
            "axis {axis}: the traces differ by {diff_rms:e} m RMS"
        );
    }
}

/// Runs the loop until the fault latches; checks the zero command, and that it reached the
/// amplifier when the device still listens; returns the code and the reason.
fn fault_reason(faults: DeviceFaults, listening: bool, max_cycles: u64) -> (u32, String) {
    let config = common::shipped("lathe-can-sync.toml");
    fault_reason_on(&config, faults, listening, max_cycles, 0.0)
}

/// [`fault_reason`] on `config`, the probe's clock `drift_ppm` off (probe-timed cycle).
fn fault_reason_on(
    config: &lathe_avc::config::LoadedConfig,
    faults: DeviceFaults,
    listening: bool,
    max_cycles: u64,
    drift_ppm: f64,
) -> (u32, String) {
    let (mut control, emulator) = common::can_loop_drifting(config, SEED, faults, false, drift_ppm);
    for k in 0..max_cycles {
        control.cycle(k, 0);
        if control.state() == ControllerState::Faulted {
            let write_failed = matches!(control.stats().faults[0].1, Fault::HalWrite(_));
            let cmd = control.stats().last_command;
            // A failed write leaves the command it tried as the cycle's last; the next cycle's is zero.
            if !write_failed {
                assert_eq!(
                    (cmd.force_n, cmd.enable),
                    ([0.0; AXES], false),
                    "zero command in the faulting cycle"
                );
            }
            for j in 0..50 {
                control.cycle(k + 1 + j, 0);
                let cmd = control.stats().last_command;
                assert_eq!(
                    (cmd.force_n, cmd.enable),
                    ([0.0; AXES], false),
                    "zero command after the fault"
                );
            }
            assert_eq!(control.state(), ControllerState::Faulted, "latched");
            let device = emulator.lock().unwrap_or_else(|e| e.into_inner()).report();
            if listening {
                assert!(
                    !device.last_command_enabled,
                    "the amplifier's last command is disabled"
                );
                assert_eq!(device.last_command_force_N, [0.0; AXES]);
            }
            let fault = &control.stats().faults[0].1;
            return (fault.code(), fault.to_string());
        }
    }
    panic!("{faults:?}: no fault in {max_cycles} cycles");
}

#[test]
fn each_device_fault_latches_with_zero_force() {
    let none = DeviceFaults::default();
    let cases = [
        // (faults, whether the nodes still listen afterwards, what the fault must say)
        (
            DeviceFaults {
                silent_after: Some(500),
                ..none
            },
            false,
            "no probe reading within 250 us",
        ),
        (
            DeviceFaults {
                stale_counter_after: Some(500),
                ..none
            },
            true,
            "probe counter",
        ),
        (
            DeviceFaults {
                heartbeat_loss_after: Some(500),
                ..none
            },
            true,
            "heartbeat of node 0x20 lost",
        ),
        (
            DeviceFaults {
                emcy_after: Some(500),
                ..none
            },
            true,
            "EMCY from node 0x20: error code 0x2310",
        ),
        (
            DeviceFaults {
                bus_off_after: Some(500),
                ..none
            },
            false,
            "CAN bus error: bus off",
        ),
        // A second producer of the probe's TPDO: its forgery came first and was taken, the
        // real answer is then outside any window (dropping it, as before, let the forgery
        // through and disarmed the counter check).
        (
            DeviceFaults {
                spoof_tpdo_after: Some(500),
                ..none
            },
            true,
            "outside its window",
        ),
        // Another master: a second SYNC source, a third party's NMT reset of the amplifier
        // (which also drops the amplifier's last command).
        (
            DeviceFaults {
                foreign_sync_after: Some(500),
                ..none
            },
            true,
            "a SYNC (COB-ID 0x080) on the bus that this daemon did not send",
        ),
        (
            DeviceFaults {
                nmt_reset_amplifier_after: Some(500),
                ..none
            },
            true,
            "an NMT command (COB-ID 0x000) on the bus that this daemon did not send",
        ),
        // The blocked queue keeps every later frame from the amplifier.
        (
            DeviceFaults {
                block_transmit_after: Some(500),
                ..none
            },
            false,
            "transmit queue full",
        ),
    ];
    for (faults, listening, expected) in cases {
        let (_, reason) = fault_reason(faults, listening, 5_000);
        assert!(
            reason.contains(expected),
            "{faults:?}: reason {reason:?} should say {expected:?}"
        );
    }
}

/// The shipped probe-timed CAN configuration at `rate_hz` (as the planner makes it; the shipped
/// rate is 3860 Hz).
fn probe_timed(rate_hz: f64) -> lathe_avc::config::LoadedConfig {
    let loaded = common::shipped("lathe-can.toml");
    let config =
        lathe_avc::plan::config_at(&loaded.config, rate_hz, lathe_hal::can::CycleMode::Probe);
    lathe_avc::config::LoadedConfig { config, ..loaded }
}

#[test]
fn the_probe_timed_closed_loop_over_can_is_the_simulated_one() {
    // The emulated probe samples on its own clock; the loop follows it, the amplifier applies
    // on arrival: the delay the design models, so the run is the simulated one.
    let config = probe_timed(3860.0);
    let (mut control, emulator) = common::can_loop(&config, SEED, DeviceFaults::default(), true);
    let cycles = 7_721_u64;
    for k in 0..cycles {
        control.cycle(k, 0);
    }
    assert_eq!(
        control.state(),
        ControllerState::Running,
        "faults: {:?}",
        control.stats().faults
    );
    // Sample to RPDO, measured every cycle from the TPDO's receive time: its wire time (64.6
    // us) and the emulated daemon's compute time (the 50 us allowance).
    let s2c = control.stats().sample_to_command.percentiles_us();
    eprintln!("sample_to_command_us: {s2c:?}");
    assert_eq!(s2c.count, cycles);
    assert!((s2c.p50 - 114.6).abs() < 2.0 && s2c.max < 116.0, "{s2c:?}");
    let device = emulator.lock().unwrap_or_else(|e| e.into_inner());
    let report = device.report();
    assert_eq!(report.syncs, 0, "no SYNC on the bus");
    assert_eq!(report.probe_samples, cycles);
    assert_eq!(report.rpdo_counter_errors, 0);
    assert_eq!(report.ticks_without_new_rpdo, 0);
    let trace = device.trace().unwrap_or(&[]).to_vec();
    drop(device);
    let rate = config.config.controller.loop_rate_hz;
    let study = run_study(
        &config,
        StudyOptions {
            duration_s: trace.len() as f64 / rate,
            seed: SEED,
            cut: None,
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("study: {e}"));
    let skip = (study.summary.settle_s * rate) as usize;
    for axis in 0..AXES {
        let can: Vec<f64> = trace.iter().map(|x| x[axis]).collect();
        let rms_can = dynamic_rms(&can[skip..]);
        let s = &study.summary.axes[axis];
        let reduction = 100.0 * (1.0 - rms_can / s.dynamic_displacement_rms_open_m);
        eprintln!(
            "axis {axis}: probe-timed at {rate} Hz, closed RMS over CAN {:.3} nm, simulated {:.3} nm, passive {:.1} nm: reduction {reduction:.1} % over CAN, {:.1} % simulated",
            rms_can * 1e9,
            s.dynamic_displacement_rms_closed_m * 1e9,
            s.dynamic_displacement_rms_open_m * 1e9,
            s.reduction_percent
        );
        assert!(
            (rms_can - s.dynamic_displacement_rms_closed_m).abs()
                <= 0.01 * s.dynamic_displacement_rms_closed_m,
            "axis {axis}: {rms_can:e} m over CAN vs {:e} m simulated",
            s.dynamic_displacement_rms_closed_m
        );
    }
}

#[test]
fn each_probe_clock_fault_latches_with_zero_force() {
    let config = probe_timed(3860.0);
    let none = DeviceFaults::default();
    let cases = [
        (
            DeviceFaults {
                probe_clock_stop_after: Some(500),
                ..none
            },
            0.0,
            "probe clock lost: no TPDO within its window for 3 cycles",
            411,
        ),
        // The drift reads about 2 % low over the first window (the phase lock's lag grows
        // into it): 4 9xx ppm.
        (none, 5_000.0, "probe clock drift 49", 411),
        (none, -5_000.0, "probe clock drift -49", 411),
        (
            DeviceFaults {
                duplicate_tpdo_after: Some(500),
                ..none
            },
            0.0,
            "came twice",
            410,
        ),
        (
            DeviceFaults {
                early_tpdo_after: Some(500),
                ..none
            },
            0.0,
            "before it was due",
            410,
        ),
    ];
    // 4xx: a read failure, 400 + the error's kind (11 clock, 10 bus intruder).
    for (faults, drift_ppm, expected, expected_code) in cases {
        let (code, reason) = fault_reason_on(&config, faults, true, 5_000, drift_ppm);
        assert_eq!(code, expected_code, "{reason}");
        assert!(
            reason.contains(expected),
            "{faults:?}, {drift_ppm} ppm: reason {reason:?} should say {expected:?}"
        );
    }
}

#[test]
fn the_probes_sensor_fault_has_its_own_code_naming_both_axes() {
    let faults = DeviceFaults {
        sensor_fault_after: Some(500),
        ..DeviceFaults::default()
    };
    let (code, reason) = fault_reason(faults, true, 5_000);
    assert_eq!(code, 140, "{reason}");
    assert!(
        reason.contains("radial") && reason.contains("tangential"),
        "{reason}"
    );
}

/// The conformance kit over the in-memory bus against the emulator with `faults`.
fn conformance(faults: DeviceFaults) -> Vec<lathe_hal::can::conformance::CheckResult> {
    use lathe_avc::commands::can_conformance::machine;
    use lathe_hal::can::conformance::{check_device, receive_ids};
    use lathe_hal::can::{BusTiming, Codec, DeviceEmulator, EmulatedBus};
    let config = common::shipped("lathe-can-sync.toml");
    let can = config.config.can_config();
    let spec = lathe_avc::plant::sim_plant_spec(&config.config, SEED)
        .unwrap_or_else(|e| panic!("plant: {e}"));
    let device =
        DeviceEmulator::new(&can, spec, faults, false).unwrap_or_else(|e| panic!("device: {e}"));
    let codec = Codec::new(&can).unwrap_or_else(|e| panic!("codec: {e}"));
    let period_ns = (1e9 / config.config.controller.loop_rate_hz).round() as u64;
    let bus = EmulatedBus::new(
        device,
        &can,
        Some(&receive_ids(&codec)),
        BusTiming::of(&can, period_ns),
    );
    check_device(bus, &machine(&config.config), &can).unwrap_or_else(|e| panic!("kit: {e}"))
}

#[test]
fn the_emulator_passes_the_conformance_kit() {
    let checks = conformance(DeviceFaults::default());
    for c in &checks {
        eprintln!(
            "{} {:?} {}: {}",
            if c.pass { "pass" } else { "FAIL" },
            c.level,
            c.id,
            c.detail
        );
    }
    assert!(checks.len() >= 20, "{} checks", checks.len());
    let failed: Vec<_> = checks.iter().filter(|c| !c.pass).map(|c| c.id).collect();
    assert!(failed.is_empty(), "failed: {failed:?}");
}

#[test]
fn the_conformance_kit_fails_a_device_that_breaks_the_spec() {
    let checks = conformance(DeviceFaults {
        stale_counter_after: Some(100),
        ..DeviceFaults::default()
    });
    let failed: Vec<_> = checks.iter().filter(|c| !c.pass).map(|c| c.id).collect();
    assert!(failed.contains(&"tpdo.counter"), "failed: {failed:?}");
}

/// A sink that runs the daemon's chatter detector on each cycle's readings (in the loop's own
/// thread: the test has no other), and remembers the first cycle it declared each axis at.
struct Detecting {
    detector: lathe_control::ChatterDetector,
    held_m: [f64; AXES],
    first: [Option<u64>; AXES],
    frequency_hz: [f64; AXES],
}

impl lathe_control::TelemetrySink for Detecting {
    fn push(&mut self, r: &lathe_control::CycleRecord<'_>) {
        for (held, out) in self.held_m.iter_mut().zip(r.outputs) {
            if out.measured_m.is_finite() {
                *held = out.measured_m;
            }
        }
        let status = self.detector.update(self.held_m);
        for (i, s) in status.iter().enumerate() {
            if s.detected && self.first[i].is_none() {
                self.first[i] = Some(r.cycle);
                self.frequency_hz[i] = s.frequency_hz;
            }
        }
    }
}

#[test]
fn chatter_over_can_is_declared_past_the_limit() {
    // The production CAN configuration (SYNC at 2800 Hz: a chatter band of 500-1100 Hz), the
    // emulated devices cutting a depth ramp from 0.5 to 1.5 times the tangential controlled
    // limit over 20 s: the readings that reach the detector came over the bus (quantized to
    // the TPDO's resolution, late by the SYNC cycle).
    let mut config = common::shipped("lathe-can-sync.toml");
    config.config.supervisor.vibration_limit_m = 0.0;
    let rate_hz = config.config.controller.loop_rate_hz;
    let speed_rpm = config.config.cutting.spindle_speed_rpm;
    let limits =
        lathe_avc::study::ramp::truth_limits(&config, speed_rpm).unwrap_or_else(|e| panic!("{e}"));
    let limit_mm = limits[1][1].depth_limit_mm;
    let ramp = lathe_avc::plant::DepthRampMm {
        start_mm: 0.5 * limit_mm,
        end_mm: 1.5 * limit_mm,
        lead_in_s: 0.0,
    };
    let duration_s = 20.0;
    let cut = lathe_avc::plant::Cut::configured(&config.config);
    let spec =
        lathe_avc::plant::sim_plant_spec_ramped(&config.config, SEED, &cut, &ramp, duration_s)
            .unwrap_or_else(|e| panic!("plant: {e}"));
    let (hal, _emulator) = common::can_hal_on(&config, spec, DeviceFaults::default(), false, 0.0);
    let p = lathe_avc::realtime::daemon::prepare_with(&config, Box::new(hal))
        .unwrap_or_else(|e| panic!("prepare: {e}"));
    let detector =
        lathe_control::ChatterDetector::new(config.config.chatter.settings(rate_hz), speed_rpm)
            .unwrap_or_else(|e| panic!("{e}"));
    let sink = Detecting {
        detector,
        held_m: [0.0; AXES],
        first: [None; AXES],
        frequency_hz: [0.0; AXES],
    };
    let (mut control, _) = common::loop_with(p, sink);
    let cycles = (duration_s * rate_hz) as u64;
    for k in 0..cycles {
        control.cycle(k, 0);
    }
    assert_eq!(
        control.state(),
        ControllerState::Running,
        "faults: {:?}",
        control.stats().faults
    );
    let ((_, sink), _) = control.stop_with_sink();
    let cycle = sink.first[1].unwrap_or_else(|| panic!("no tangential chatter declared"));
    let depth = ramp.depth_at_mm(cycle as f64 / rate_hz, duration_s);
    eprintln!(
        "over CAN: declared at cycle {cycle}, {depth:.4} mm = {:.3} x the limit {limit_mm:.4} mm, {:.0} Hz",
        depth / limit_mm,
        sink.frequency_hz[1]
    );
    assert!(
        depth >= limit_mm && depth <= 1.25 * limit_mm,
        "declared at {depth} mm against the limit {limit_mm} mm"
    );
    assert!(
        (500.0..1100.0).contains(&sink.frequency_hz[1]),
        "{} Hz",
        sink.frequency_hz[1]
    );
}
