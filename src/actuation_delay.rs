//! The delay model: the sample-to-actuation delay the controller is designed for, and the one
//! the simulated lathe applies, each with where it came from.
//!
//! The delay is the time from the probe's sampling instant to the force taking effect
//! (docs/src/tuning.md, "How the loop is made robust"). Unless `controller.actuation_delay_s` sets it, it is
//! derived from the backend:
//!
//! - **sim**: [`SIM_DEFAULT_DELAY_S`], a local ADC and DAC at 10 kHz (10 to 30 us: conversion,
//!   wake-up, the law, the DAC and the amplifier's input stage), taken at its upper end;
//! - **socketcan**, `can.amplifier_apply = "sync"` (a cyclic synchronous drive latches the
//!   command and applies it at the next SYNC): one loop period plus the amplifier's processing
//!   time;
//! - **socketcan**, `"arrival"`: the TPDO on the wire (the probe samples at the SYNC), the
//!   daemon's compute allowance (kernel delivery, wake, the law), the RPDO on the wire and the
//!   amplifier's processing time, all worst case (`lathe_hal::can::bus_load`).

use crate::config::{Config, DelayKeyword, DelaySetting};
use lathe_hal::can::bus_load;

pub use crate::config::backend::{ActuationDelay, SIM_DEFAULT_DELAY_S};

/// The delay the controller is designed for.
pub fn controller_delay(config: &Config) -> ActuationDelay {
    match config.controller.actuation_delay_s {
        Some(DelaySetting::Seconds(delay_s)) => ActuationDelay {
            delay_s,
            source: "configured: controller.actuation_delay_s".into(),
        },
        Some(DelaySetting::Keyword(DelayKeyword::Measured)) => measured_delay(config),
        None => backend_delay(config),
    }
}

/// `actuation_delay_s = "measured"`: the calibration run's p99 from sample to RPDO sent, plus
/// the RPDO on the wire and the amplifier's processing time (it applies on arrival).
fn measured_delay(config: &Config) -> ActuationDelay {
    let Some((p99_s, from)) = config.controller.measured_sample_to_command.clone() else {
        let mut d = backend_delay(config);
        d.source = format!(
            "actuation_delay_s = \"measured\" without a loaded calibration summary: {}",
            d.source
        );
        return d;
    };
    let can = config.can_config();
    let rpdo_s = bus_load::cycle_budget(&can).rpdo_s();
    let processing_s = f64::from(can.amplifier_processing_us) * 1e-6;
    ActuationDelay {
        delay_s: p99_s + rpdo_s + processing_s,
        source: format!(
            "measured: p99 of sample_to_command_us {:.1} us ({from}) + RPDO {:.1} us + amplifier processing {} us",
            p99_s * 1e6,
            rpdo_s * 1e6,
            can.amplifier_processing_us
        ),
    }
}

/// The delay the simulated lathe (the `sim` backend, `simulate`, the CAN device emulator's
/// plant) applies: `sim.actuation_delay_s`, or the controller's.
pub fn truth_delay(config: &Config) -> ActuationDelay {
    match config.sim.actuation_delay_s {
        Some(delay_s) => ActuationDelay {
            delay_s,
            source: "configured: sim.actuation_delay_s".into(),
        },
        None => {
            let c = controller_delay(config);
            ActuationDelay {
                delay_s: c.delay_s,
                source: format!("the controller's ({})", c.source),
            }
        }
    }
}

/// The backend's default (module documentation).
fn backend_delay(config: &Config) -> ActuationDelay {
    crate::config::backend::of(config).default_delay(config)
}
