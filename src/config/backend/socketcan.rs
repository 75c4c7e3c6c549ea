//! `hal.backend = "socketcan"`: the actuator amplifiers and probes on a SocketCAN interface
//! (`lathe_hal::can`), with the `[can]` table.

use super::{ActuationDelay, Backend, BackendError, BuildRequest, Config, Exclusive};
use lathe_hal::Hal;
use lathe_hal::can::{AmplifierApply, CanConfig, SocketCanHal, bus_load};

/// The CAN bus.
pub(super) struct SocketCan;

impl Backend for SocketCan {
    fn name(&self) -> &'static str {
        "socketcan"
    }

    fn describe(&self, config: &Config) -> String {
        format!("SocketCAN on {}", config.can_config().interface)
    }

    fn default_delay(&self, config: &Config) -> ActuationDelay {
        can_delay(config)
    }

    /// The bus must carry the loop, and the RPDO must carry the force limit (the `[can]`
    /// table's own checks are the configuration's, for any backend).
    fn validate(&self, config: &Config) -> Vec<(String, String)> {
        let can = config.can_config();
        if can.validate().is_err() {
            return Vec::new();
        }
        let mut problems = Vec::new();
        if let Err(e) = bus_load::check_loop_rate(&can, config.controller.loop_rate_hz) {
            let key = match e {
                lathe_hal::can::BusLoadError::RpdoTimeout { .. } => "can.amplifier_rpdo_timeout_us",
                _ => "controller.loop_rate_hz",
            };
            problems.push((key.to_string(), e.to_string()));
        }
        force_limits_within_rpdo(config, &can, &mut problems);
        problems
    }

    fn measures_delay(&self, config: &Config) -> bool {
        config.can_config().amplifier_apply == AmplifierApply::Arrival
    }

    fn planned_bus(&self, config: &Config) -> Option<CanConfig> {
        Some(config.can_config())
    }

    fn exclusive(&self, config: &Config) -> Option<Exclusive> {
        let iface = config.can_config().interface;
        Some(Exclusive {
            kind: "can",
            what: format!(
                "CAN interface {iface:?} (two masters on one bus both drive the amplifier)"
            ),
            name: iface,
        })
    }

    fn simulated(&self) -> bool {
        false
    }

    fn build(
        &self,
        config: &Config,
        request: &BuildRequest<'_>,
    ) -> Result<Box<dyn Hal + Send>, BackendError> {
        if !request.sim_faults.is_empty() {
            return Err(BackendError::Unavailable(
                "socketcan",
                "--sim-fault applies to the simulated backend only (CAN faults: `lathe-avc can-device --silent-after N` and its other fault options)",
            ));
        }
        let can = config.can_config();
        tracing::info!(
            "SocketCAN backend on {} ({}), probe node {:#04x}, amplifier node {:#04x}",
            can.interface,
            if can.fd { "CAN FD" } else { "classic CAN" },
            can.probe_node_id,
            can.amplifier_node_id
        );
        let mut hal = SocketCanHal::new(&can).map_err(|source| BackendError::Hal {
            backend: "socketcan",
            stage: "construct",
            source,
        })?;
        hal.set_loop_rate_hz(config.controller.loop_rate_hz);
        Ok(Box::new(hal))
    }
}

/// A command above the RPDO's full scale is clipped on the wire: the amplifier would apply
/// less than the controller thinks, with the saturation logic none the wiser.
fn force_limits_within_rpdo(
    config: &Config,
    can: &CanConfig,
    problems: &mut Vec<(String, String)>,
) {
    let layout = can.rpdo_layout();
    let table = if can.fd { "rpdo_fd" } else { "rpdo_classic" };
    // Rounded for the message (32767 x 0.02 N prints as 655.34 N).
    let full_scale = (layout.full_scale_n() * 1e6).round() / 1e6;
    for (name, axis) in config.axes.iter() {
        let limit = axis.actuator.force_limit_n;
        if limit.is_finite() && limit > full_scale {
            problems.push((
                format!("axes.{name}.actuator.force_limit_N"),
                format!(
                    "{limit} N is above the RPDO's full scale of +/- {full_scale} N \
                     (can.{table}: {} byte(s) x force_lsb_n {} N): the amplifier could not \
                     be commanded up to the limit; lower it to at most {full_scale} N or \
                     widen the field (force_width_byte) or coarsen force_lsb_n",
                    layout.force_width_byte, layout.force_lsb_n
                ),
            ));
        }
    }
}

/// The delay of the CAN cycle (the documentation of `crate::actuation_delay`).
fn can_delay(config: &Config) -> ActuationDelay {
    let can = config.can_config();
    let period_s = 1.0 / config.controller.loop_rate_hz;
    let processing_s = f64::from(can.amplifier_processing_us) * 1e-6;
    match can.amplifier_apply {
        AmplifierApply::Sync => ActuationDelay {
            delay_s: period_s + processing_s,
            source: format!(
                "socketcan, can.amplifier_apply = \"sync\": one period ({:.1} us) + amplifier processing ({} us)",
                period_s * 1e6,
                can.amplifier_processing_us
            ),
        },
        AmplifierApply::Arrival => {
            let budget = bus_load::cycle_budget(&can);
            let compute_s = f64::from(can.compute_allowance_us) * 1e-6;
            ActuationDelay {
                delay_s: budget.tpdo_s() + compute_s + budget.rpdo_s() + processing_s,
                source: format!(
                    "socketcan, can.amplifier_apply = \"arrival\": TPDO {:.1} us + compute allowance {} us + RPDO {:.1} us + amplifier processing {} us",
                    budget.tpdo_s() * 1e6,
                    can.compute_allowance_us,
                    budget.rpdo_s() * 1e6,
                    can.amplifier_processing_us
                ),
            }
        }
    }
}
