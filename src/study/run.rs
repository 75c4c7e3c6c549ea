//! Closed-loop runs on the simulated lathe, faster than real time: the daemon's own control
//! loop ([`ControlLoop`], supervisor included) over the simulated backend, driven cycle by
//! cycle on simulated time instead of the clock.

use crate::config::Config;
use crate::realtime::daemon::{period_ns, supervisor_for};
use lathe_control::Controller;
use lathe_control::log_ring::spawn_logger;
use lathe_control::{ControlLoop, Fault, LoopShared, NoTelemetry};
use lathe_hal::sim::{AxisTruth, SimHal, SimPlantSpec};
use lathe_hal::{AXES, Hal, SetupError};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Log events the loop may queue between drains of the logger thread.
const LOG_CAPACITY: usize = 1024;
/// Faults a run records at most.
const MAX_FAULTS: usize = 64;

/// Why a closed-loop run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulated backend refused a lifecycle call.
    #[error("simulated plant: {0}")]
    Hal(#[from] SetupError),
    /// The run's logger thread could not be started.
    #[error("starting the study's logger thread: {0}")]
    LoggerThread(#[source] std::io::Error),
}

/// Per-tick traces of one axis in one run.
#[derive(Debug, Clone, Default)]
pub struct AxisTrace {
    /// True displacement at the probe at the tick (the sampling instant), m.
    pub displacement_m: Vec<f64>,
    /// True displacement of the cutting edge at the tick, m.
    pub edge_m: Vec<f64>,
    /// The part of the tick's truth steps with the edge out of the cut.
    pub out_of_cut: Vec<f64>,
    /// Whether the holder sat on an actuator end stop during the tick.
    pub end_stop: Vec<bool>,
    /// Mean of the true displacement over the tick's truth steps, m.
    pub substep_mean_m: Vec<f64>,
    /// Mean square of the same, m^2.
    pub substep_mean_square_m2: Vec<f64>,
    /// The probe reading, m.
    pub measured_m: Vec<f64>,
    /// Actuator force applied (mean over the tick), N.
    pub force_applied_n: Vec<f64>,
    /// LQG part of the command, N.
    pub force_lqg_n: Vec<f64>,
    /// Proportional part of the command, N.
    pub force_p_n: Vec<f64>,
    /// True cutting force (mean over the tick), N.
    pub cutting_force_n: Vec<f64>,
    /// Base force from the machine structure, N.
    pub base_force_n: Vec<f64>,
    /// The controller's estimate of the dynamic cutting force, N.
    pub estimated_cutting_force_n: Vec<f64>,
    /// Ticks where the force limit or the stroke guard clipped the command.
    pub saturated_ticks: u64,
}

impl AxisTrace {
    fn with_capacity(n: usize) -> Self {
        let v = || Vec::with_capacity(n);
        Self {
            displacement_m: v(),
            edge_m: v(),
            out_of_cut: v(),
            end_stop: Vec::with_capacity(n),
            substep_mean_m: v(),
            substep_mean_square_m2: v(),
            measured_m: v(),
            force_applied_n: v(),
            force_lqg_n: v(),
            force_p_n: v(),
            cutting_force_n: v(),
            base_force_n: v(),
            estimated_cutting_force_n: v(),
            saturated_ticks: 0,
        }
    }
}

/// Both axes' traces of one run, and what the supervisor latched.
#[derive(Debug, Clone, Default)]
pub struct RunTrace {
    /// Radial, tangential.
    pub axes: [AxisTrace; AXES],
    /// Faults latched, with their cycle.
    pub faults: Vec<(u64, Fault)>,
}

/// Runs the plant `spec` for `ticks` ticks under the daemon's control loop with `controller`
/// and `config`'s supervisor. With `controlled` false the loop only observes (zero force, the
/// passive tool). `progress` is called now and then with the ticks done.
pub fn run(
    spec: SimPlantSpec,
    controller: Controller,
    config: &Config,
    controlled: bool,
    ticks: u64,
    progress: &mut dyn FnMut(u64),
) -> Result<RunTrace, RunError> {
    let n = usize::try_from(ticks).unwrap_or(usize::MAX);
    let mut trace = RunTrace {
        axes: std::array::from_fn(|_| AxisTrace::with_capacity(n)),
        faults: Vec::new(),
    };
    trace.faults = drive(
        spec,
        controller,
        config,
        controlled,
        ticks,
        progress,
        &mut |c| record(&mut trace, c, controlled),
    )?;
    Ok(trace)
}

/// [`run`] without the traces: `on_reading` gets each tick's probe readings (both axes, m),
/// for runs too long to keep (an hour is 3.6e7 ticks). Returns the faults latched.
pub fn run_observed(
    spec: SimPlantSpec,
    controller: Controller,
    config: &Config,
    controlled: bool,
    ticks: u64,
    on_reading: &mut dyn FnMut([f64; AXES]),
) -> Result<Vec<(u64, Fault)>, RunError> {
    drive(
        spec,
        controller,
        config,
        controlled,
        ticks,
        &mut |_| {},
        &mut |c| {
            let r = c.reading();
            on_reading(std::array::from_fn(|i| r.axes[i].displacement_m));
        },
    )
}

/// The loop over the simulated backend for `ticks` ticks, `on_tick` after each.
fn drive(
    spec: SimPlantSpec,
    controller: Controller,
    config: &Config,
    controlled: bool,
    ticks: u64,
    progress: &mut dyn FnMut(u64),
    on_tick: &mut dyn FnMut(&ControlLoop<SimHal, NoTelemetry>),
) -> Result<Vec<(u64, Fault)>, RunError> {
    let mut hal = SimHal::new(spec, Vec::new());
    hal.configure()?;
    hal.activate()?;
    let log_stop = Arc::new(AtomicBool::new(false));
    let (log, log_thread) =
        spawn_logger(LOG_CAPACITY, Arc::clone(&log_stop)).map_err(RunError::LoggerThread)?;
    let period = period_ns(config);
    let mut control = ControlLoop::new(
        hal,
        controller,
        supervisor_for(config),
        NoTelemetry,
        log,
        Arc::new(LoopShared::default()),
        period,
        MAX_FAULTS,
    );
    control.set_output_enabled(controlled);
    for k in 0..ticks {
        control.cycle(k.saturating_mul(period), 0);
        on_tick(&control);
        if k % 16_384 == 0 {
            progress(k);
        }
    }
    progress(ticks);
    let (mut hal, stats) = control.stop();
    hal.deactivate()?;
    log_stop.store(true, Ordering::Release);
    let _ = log_thread.join();
    Ok(stats.faults)
}

fn record(trace: &mut RunTrace, control: &ControlLoop<SimHal, NoTelemetry>, controlled: bool) {
    let truth: &[AxisTruth; AXES] = control.hal().plant().last_truth();
    let out = control.outputs();
    let reading = control.reading();
    for i in 0..AXES {
        let t = &mut trace.axes[i];
        t.displacement_m.push(truth[i].displacement_m);
        t.edge_m.push(truth[i].edge_displacement_m);
        t.out_of_cut.push(truth[i].out_of_cut_fraction);
        t.end_stop.push(truth[i].at_end_stop);
        t.substep_mean_m.push(truth[i].substep_mean_m);
        t.substep_mean_square_m2
            .push(truth[i].substep_mean_square_m2);
        t.measured_m.push(reading.axes[i].displacement_m);
        t.force_applied_n.push(truth[i].actuator_force_n);
        t.cutting_force_n.push(truth[i].cutting_force_n);
        t.base_force_n.push(truth[i].base_force_n);
        let (lqg, p, est) = if controlled {
            (
                out[i].force_lqg_n,
                out[i].force_p_n,
                out[i].estimated_cutting_force_n,
            )
        } else {
            (0.0, 0.0, 0.0)
        };
        t.force_lqg_n.push(lqg);
        t.force_p_n.push(p);
        t.estimated_cutting_force_n.push(est);
        if controlled && (out[i].force_saturated || out[i].stroke_limited) {
            t.saturated_ticks += 1;
        }
    }
}
