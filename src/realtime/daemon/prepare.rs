//! Everything before the loop: the design and its robustness screen, the supervisor's limits,
//! the instance locks, the backend built and configured (the control thread activates it, after
//! its real-time set-up: [`lathe_control::ControlLoop::activate`]).

use super::{DaemonError, RunOptions};
use crate::config::LoadedConfig;
use crate::config::backend::{self, BackendError, BuildRequest, Truth};
use crate::config_design::design;
use lathe_control::{AxisLimits, Controller, Supervisor, SupervisorSettings};
use lathe_hal::Hal;

/// Everything the control loop needs, built and configured.
pub struct Prepared {
    /// The configured backend, inactive: its devices are not started yet.
    pub hal: Box<dyn Hal + Send>,
    /// Both axes' laws.
    pub controller: Controller,
    /// The safety supervisor.
    pub supervisor: Supervisor,
    /// The loop period, ns.
    pub period_ns: u64,
}

/// Designs the controller, builds the backend and configures it (opens its devices; starts
/// none).
pub fn prepare(loaded: &LoadedConfig, options: &RunOptions) -> Result<Prepared, DaemonError> {
    prepare_with(loaded, build_hal(loaded, options)?)
}

/// [`prepare`] with a backend built elsewhere (tests: the SocketCAN backend over an in-memory
/// bus); it is configured here.
pub fn prepare_with(
    loaded: &LoadedConfig,
    mut hal: Box<dyn Hal + Send>,
) -> Result<Prepared, DaemonError> {
    let config = &loaded.config;
    let controller = robust_controller(config)?;
    let backend = hal.name();
    hal.configure().map_err(|source| DaemonError::Hal {
        backend,
        stage: "configure",
        source,
    })?;
    Ok(Prepared {
        hal,
        controller,
        supervisor: supervisor_for(config),
        period_ns: period_ns(config),
    })
}

/// The controller the daemon runs: the design of `config`, refused when some point of its
/// mismatch screen is unstable ([`crate::config_design::Robustness`]).
pub fn robust_controller(config: &crate::config::Config) -> Result<Controller, DaemonError> {
    let d = design(config)?;
    for axis in &d.axes {
        if let Some(text) = crate::config_design::force_reduction_text(axis) {
            tracing::info!(
                "{}: force model reduced to a minimal realization: {text}",
                axis.name
            );
        }
    }
    crate::config_design::Robustness::assess(&d, config)?.require_stable()?;
    match crate::chatter::lobes(config, &d, &crate::chatter::LobeOptions::DEFAULT) {
        Ok(lobes) => crate::config::show_warnings(&crate::chatter::chatter_warnings(&lobes)),
        Err(e) => tracing::warn!("the configured cut against the lobes could not be checked: {e}"),
    }
    Ok(d.controller()?)
}

/// The safety supervisor of `config`.
pub fn supervisor_for(config: &crate::config::Config) -> Supervisor {
    let limits = |a: &crate::config::AxisConfig| AxisLimits {
        probe_range_m: a.probe.range_m,
    };
    let limits = [limits(&config.axes.radial), limits(&config.axes.tangential)];
    Supervisor::new(supervisor_settings(&config.supervisor), limits)
}

/// The supervisor's thresholds from `[supervisor]`.
pub(super) fn supervisor_settings(c: &crate::config::SupervisorConfig) -> SupervisorSettings {
    SupervisorSettings {
        probe_stale_cycles: c.probe_stale_cycles,
        probe_stuck_cycles: c.probe_stuck_cycles,
        limit_exceeded_cycles: c.limit_exceeded_cycles,
        missed_deadline_streak: c.missed_deadline_streak,
        vibration_limit_m: c.vibration_limit_m,
        vibration_window_cycles: c.vibration_window_cycles,
    }
}

/// The loop period of `config`, ns.
pub fn period_ns(config: &crate::config::Config) -> u64 {
    (1e9 / config.controller.loop_rate_hz).round() as u64
}

/// The single-instance guards of `config`: its CAN interface (SocketCAN backend) and its
/// telemetry service (when enabled); the error names the other instance.
pub(super) fn guards_of(
    config: &crate::config::Config,
) -> Result<Vec<crate::realtime::instance::InstanceLock>, String> {
    let mut guards = Vec::new();
    if let Some(x) = backend::of(config).exclusive(config) {
        guards.push(crate::realtime::instance::acquire(
            x.kind, &x.name, &x.what,
        )?);
    }
    if config.telemetry.enabled {
        let service = &config.telemetry.service_name;
        let what = format!("telemetry service {service:?}");
        guards.push(crate::realtime::instance::acquire(
            "telemetry",
            service,
            &what,
        )?);
    }
    Ok(guards)
}

/// The simulated lathe cutting a depth ramp over the run (`run --depth-ramp-mm`): the truth
/// a simulated backend builds on instead of the configured cut.
struct RampTruth {
    ramp: crate::plant::DepthRampMm,
    duration_s: f64,
}

impl Truth for RampTruth {
    fn plant(
        &self,
        config: &crate::config::Config,
        seed: u64,
        _cutting: bool,
    ) -> Result<lathe_hal::sim::SimPlantSpec, Box<dyn std::error::Error + Send + Sync>> {
        let cut = crate::plant::Cut::configured(config);
        Ok(crate::plant::sim_plant_spec_ramped(
            config,
            seed,
            &cut,
            &self.ramp,
            self.duration_s,
        )?)
    }
}

/// The backend `loaded` names (the room's: the simulated lathe with `options.sim_faults` and
/// `options.depth_ramp`, or SocketCAN, or a registered one), built but not configured.
pub fn build_hal(
    loaded: &LoadedConfig,
    options: &RunOptions,
) -> Result<Box<dyn Hal + Send>, DaemonError> {
    let config = &loaded.config;
    let backend = backend::of(config);
    if options.depth_ramp.is_some() && !backend.simulated() {
        return Err(BackendError::Unavailable(
            backend.name(),
            "--depth-ramp-mm applies to the simulated backend only (on a machine, the CNC program ramps the depth)",
        )
        .into());
    }
    let ramp = match (options.depth_ramp, options.duration_s) {
        (Some(ramp), Some(duration_s)) => Some(RampTruth { ramp, duration_s }),
        _ => None,
    };
    let truth: &dyn Truth = match &ramp {
        Some(ramp) => ramp,
        None => &crate::plant::TruthPlants,
    };
    let request = BuildRequest {
        seed: config.sim.seed,
        cutting: true,
        sim_faults: &options.sim_faults,
        truth,
    };
    Ok(backend.build(config, &request)?)
}
