//! `commission --closed-loop` on the simulated lathe of configs/sim.toml as shipped: the
//! truth differs from the design model by the 3 kHz tool mode and the actuator's hysteresis
//! (the model has neither). The controlled compliance measured with the law running must be
//! the truth's prediction (the compliance `lobes --truth` computes, taken at the probe) where
//! the coherence is high, and unlike the design model's; the run keeps the open-loop run's
//! safety rules.

use crate::common;

use lathe_avc::chatter::{LobeSource, compliances};
use lathe_avc::commission::closed_loop::{COHERENT, ClosedLoopAxis};
use lathe_avc::commission::{CommissionError, CommissionOptions, Commissioning, commission};
use lathe_avc::config::LoadedConfig;
use lathe_design::chatter::CompliancePoint;
use lathe_hal::Axis;
use lathe_hal::sim::{ScheduledFault, SimFault};
use nalgebra::Complex;
use std::sync::OnceLock;

/// The median of the coherent lines' relative error may be at most this...
const MEDIAN_TOLERANCE: f64 = 0.03;
/// ... and 95 % of them within this.
const P95_TOLERANCE: f64 = 0.10;

struct ClosedLoop {
    config: LoadedConfig,
    result: Commissioning,
}

fn closed_loop() -> &'static ClosedLoop {
    static RUN: OnceLock<ClosedLoop> = OnceLock::new();
    RUN.get_or_init(|| {
        let config = common::default_config();
        let options = CommissionOptions {
            closed_loop: true,
            ..CommissionOptions::default()
        };
        let result = commission(&config, &options, &mut |_, _| {})
            .unwrap_or_else(|e| panic!("commission --closed-loop: {e}"));
        ClosedLoop { config, result }
    })
}

/// The truth's controlled compliance at the probe at `cl`'s lines, per commanded N: the
/// compliance per N of force times the actuator's small-signal gain 1 - h (the hysteresis;
/// commissioning's forces are commanded ones).
fn truth_prediction(c: &ClosedLoop, axis: Axis, cl: &ClosedLoopAxis) -> Vec<Complex<f64>> {
    let config = &c.config.config;
    let design = lathe_avc::design::design(config).unwrap_or_else(|e| panic!("design: {e}"));
    let [(_, r), (_, t)] = config.axes.iter();
    let cfg = [r, t][axis.index()];
    let (_, controlled) = compliances(
        config,
        &design,
        cfg,
        &design.axes[axis.index()],
        LobeSource::Truth,
        CompliancePoint::Probe,
    )
    .unwrap_or_else(|e| panic!("the truth's compliance: {e}"));
    let gain = 1.0 - cfg.actuator.hysteresis_fraction;
    cl.frf
        .frequency_hz
        .iter()
        .map(|&f| controlled.at(f) * gain)
        .collect()
}

/// The relative errors of `measured` against `predicted` on the lines of coherence at least
/// [`COHERENT`], sorted.
fn errors(cl: &ClosedLoopAxis, predicted: &[Complex<f64>]) -> Vec<f64> {
    let mut e: Vec<f64> = (0..predicted.len())
        .filter(|&j| cl.frf.coherence[j] >= COHERENT)
        .map(|j| (cl.compliance[j] / predicted[j] - 1.0).norm())
        .collect();
    e.sort_by(f64::total_cmp);
    e
}

#[test]
fn the_controlled_compliance_measured_is_the_truths_prediction() {
    let c = closed_loop();
    for a in &c.result.axes {
        let name = a.axis.name();
        let cl = a
            .closed_loop
            .as_ref()
            .unwrap_or_else(|| panic!("{name}: no closed-loop result"));
        let e = errors(cl, &truth_prediction(c, a.axis, cl));
        assert!(
            e.len() > cl.frf.frequency_hz.len() * 9 / 10,
            "{name}: only {} of {} lines coherent",
            e.len(),
            cl.frf.frequency_hz.len()
        );
        let (median, p95) = (e[e.len() / 2], e[e.len() * 95 / 100]);
        eprintln!(
            "{name}: measured against the truth on {} lines: median {:.2} %, 95 % within {:.2} %, largest {:.1} %",
            e.len(),
            100.0 * median,
            100.0 * p95,
            100.0 * e[e.len() - 1]
        );
        assert!(
            median < MEDIAN_TOLERANCE && p95 < P95_TOLERANCE,
            "{name}: median {median}, 95th percentile {p95}"
        );
    }
}

#[test]
fn the_design_models_prediction_is_not_what_the_loop_does_on_this_machine() {
    // The model has no tool mode and no hysteresis: what the measurement adds.
    let c = closed_loop();
    for a in &c.result.axes {
        let cl = a
            .closed_loop
            .as_ref()
            .unwrap_or_else(|| panic!("no result"));
        let e = errors(cl, &cl.predicted);
        let median = e[e.len() / 2];
        eprintln!(
            "{}: the model's prediction off by {:.1} % (median)",
            a.axis.name(),
            100.0 * median
        );
        assert!(
            median > 3.0 * MEDIAN_TOLERANCE,
            "{}: {median}",
            a.axis.name()
        );
    }
}

#[test]
fn the_closed_loop_run_stays_within_its_bounds_and_counts_its_machine_time() {
    let c = closed_loop();
    let (plan, limited) = c
        .result
        .closed_loop
        .as_ref()
        .unwrap_or_else(|| panic!("no closed-loop plan"));
    let limit = c.config.config.supervisor.vibration_limit_m;
    for i in 0..2 {
        let rms_bound =
            plan.worst_displacement_m[i] / lathe_avc::commission::excitation::DISPLACEMENT_CREST;
        assert!(
            rms_bound <= 0.5 * limit * (1.0 + 1e-9),
            "axis {i}: {rms_bound} m RMS planned"
        );
    }
    assert_eq!(*limited, 0, "the force limit or stroke guard cut the sum");
    let rate = c.config.config.controller.loop_rate_hz;
    let cycles = c.result.plan.cycles() + plan.cycles();
    assert!((c.result.machine_time_s - cycles as f64 / rate).abs() < 1e-9);
}

#[test]
fn on_socketcan_the_closed_loop_run_needs_the_spindle_stopped() {
    let cfg = common::shipped("lathe-can-sync.toml");
    let options = CommissionOptions {
        closed_loop: true,
        ..CommissionOptions::default()
    };
    let err = commission(&cfg, &options, &mut |_, _| {})
        .err()
        .unwrap_or_else(|| panic!("socketcan commissioning ran without --spindle-stopped"));
    assert!(matches!(err, CommissionError::SpindleRunning), "{err}");
}

#[test]
fn a_fault_in_the_closed_loop_run_aborts_it_with_zero_force() {
    // The open-loop run takes 200224 cycles; the tangential probe goes stale 30000 cycles
    // into the closed-loop run.
    let cfg = common::default_config();
    let open_loop_cycles = 200_224;
    let fault_cycle = open_loop_cycles + 30_000;
    let options = CommissionOptions {
        closed_loop: true,
        sim_faults: vec![ScheduledFault::from(
            fault_cycle,
            SimFault::Dropout(Axis::Tangential),
        )],
        ..CommissionOptions::default()
    };
    let err = commission(&cfg, &options, &mut |_, _| {})
        .err()
        .unwrap_or_else(|| panic!("a probe dropout did not abort the closed-loop run"));
    let CommissionError::Aborted {
        run,
        cycle,
        partial,
        reason,
    } = err
    else {
        panic!("expected an abort, got {err}");
    };
    assert_eq!(run, "closed-loop", "{reason}");
    let within = fault_cycle - open_loop_cycles;
    assert!(
        cycle >= within && cycle < within + 20,
        "fault latched at {cycle} of the closed-loop run"
    );
    assert!(reason.contains("tangential"), "{reason}");
    // Before the fault the law drove; from the fault on the command is zero.
    assert!(
        partial.u[1][..cycle as usize].iter().any(|u| u.abs() > 0.1),
        "the law did not drive before the fault"
    );
    for (i, u) in partial.u.iter().enumerate() {
        let after = &u[cycle as usize..];
        assert!(
            after.iter().all(|f| *f == 0.0),
            "axis {i}: nonzero command after the fault"
        );
    }
}
