//! The bus load of a configuration's control cycle: its frames ([`cycle_budget`]), the load
//! at a loop rate, and whether the bus carries that rate with the timeouts the config sets
//! ([`check_loop_rate`]). The frame lengths and the budget's arithmetic are [`super::wire`]'s
//! (re-exported here).

use thiserror::Error;

pub use super::wire::{
    BitRates, CycleBudget, CycleMode, FrameBits, classic_frame_bits, fd_frame_bits, frame_bits,
};

use super::config::{CanConfig, MAX_RPDO_TIMEOUT_US};

/// The frames of one cycle as `config` lays them out (every frame FD when `fd`).
pub fn cycle_budget(config: &CanConfig) -> CycleBudget {
    config.cycle_budget()
}

/// Bus load of the control cycle (of `config.cycle`) at `loop_rate_hz`, heartbeats included.
pub fn bus_load_fraction(config: &CanConfig, loop_rate_hz: f64) -> f64 {
    cycle_budget(config).load_fraction_in(config.cycle, loop_rate_hz)
}

/// The highest loop rate the bus carries within `max_load_fraction` (cycles of `config.cycle`).
pub fn max_loop_rate_hz(config: &CanConfig, max_load_fraction: f64) -> f64 {
    cycle_budget(config).max_loop_rate_hz_in(config.cycle, max_load_fraction)
}

/// A loop rate the bus cannot carry.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum BusLoadError {
    /// The cycle's frames need more of the bus than `max_bus_load_fraction`.
    #[error(
        "the bus at {rates} carries at most {max_hz} Hz at {max_percent} % load; loop_rate_hz = {loop_rate_hz} needs {needed_percent:.1} % load",
        max_hz = max_loop_rate_hz.floor(),
        max_percent = max_load_fraction * 100.0,
        needed_percent = needed_load_fraction * 100.0
    )]
    Overloaded {
        /// The bus's bit rates.
        rates: BitRates,
        /// Highest loop rate within `max_load_fraction`.
        max_loop_rate_hz: f64,
        /// The config's `max_bus_load_fraction`.
        max_load_fraction: f64,
        /// The loop rate asked for.
        loop_rate_hz: f64,
        /// The load it would take.
        needed_load_fraction: f64,
    },
    /// The TPDO timeout does not fit in one loop period.
    #[error(
        "tpdo_timeout_us = {tpdo_timeout_us} does not fit in the loop period of {period_us:.1} us at loop_rate_hz = {loop_rate_hz}"
    )]
    TpdoTimeoutExceedsPeriod {
        /// The config's TPDO timeout.
        tpdo_timeout_us: u32,
        /// One loop period.
        period_us: f64,
        /// The loop rate asked for.
        loop_rate_hz: f64,
    },
    /// The amplifier's RPDO timeout is shorter than two loop periods (one late cycle would trip
    /// it) or, on a real bus, longer than [`super::config::MAX_RPDO_TIMEOUT_US`].
    #[error(
        "amplifier_rpdo_timeout_us = {rpdo_timeout_us} must lie between two loop periods ({min_us:.0} us at loop_rate_hz = {loop_rate_hz}) and {max_us} us"
    )]
    RpdoTimeout {
        /// The config's RPDO timeout.
        rpdo_timeout_us: u32,
        /// Two loop periods.
        min_us: f64,
        /// The longest accepted.
        max_us: u32,
        /// The loop rate asked for.
        loop_rate_hz: f64,
    },
    /// The loop rate is not a positive finite number.
    #[error("loop_rate_hz = {loop_rate_hz} is not a positive finite rate")]
    InvalidLoopRate {
        /// The loop rate asked for.
        loop_rate_hz: f64,
    },
}

/// Checks that the bus carries `loop_rate_hz` within the config's
/// `max_bus_load_fraction`, that the TPDO timeout fits in a period (unless the bus is
/// `emulated_bus`, where timing means nothing), and that the amplifier's RPDO timeout spans
/// at least two periods (and at most 100 ms on a real bus); returns the load.
pub fn check_loop_rate(config: &CanConfig, loop_rate_hz: f64) -> Result<f64, BusLoadError> {
    if !(loop_rate_hz.is_finite() && loop_rate_hz > 0.0) {
        return Err(BusLoadError::InvalidLoopRate { loop_rate_hz });
    }
    let budget = cycle_budget(config);
    let load = budget.load_fraction_in(config.cycle, loop_rate_hz);
    let max_load_fraction = config.max_bus_load_fraction;
    if load > max_load_fraction {
        return Err(BusLoadError::Overloaded {
            rates: budget.rates,
            max_loop_rate_hz: budget.max_loop_rate_hz_in(config.cycle, max_load_fraction),
            max_load_fraction,
            loop_rate_hz,
            needed_load_fraction: load,
        });
    }
    let period_us = 1e6 / loop_rate_hz;
    if config.cycle == CycleMode::Sync
        && f64::from(config.tpdo_timeout_us) >= period_us
        && !config.emulated_bus
    {
        return Err(BusLoadError::TpdoTimeoutExceedsPeriod {
            tpdo_timeout_us: config.tpdo_timeout_us,
            period_us,
            loop_rate_hz,
        });
    }
    let rpdo_timeout_us = config.amplifier_rpdo_timeout_us;
    let max_us = if config.emulated_bus {
        u32::MAX
    } else {
        MAX_RPDO_TIMEOUT_US
    };
    if f64::from(rpdo_timeout_us) < 2.0 * period_us || rpdo_timeout_us > max_us {
        return Err(BusLoadError::RpdoTimeout {
            rpdo_timeout_us,
            min_us: 2.0 * period_us,
            max_us,
            loop_rate_hz,
        });
    }
    Ok(load)
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rpdo_timeout_spans_two_periods_and_at_most_100_ms() {
        let mut config = CanConfig::default();
        assert!(check_loop_rate(&config, 1000.0).is_ok(), "2 ms at 1 kHz");
        config.amplifier_rpdo_timeout_us = 900;
        let e = check_loop_rate(&config, 1000.0).expect_err("900 us < 2 ms");
        assert!(
            e.to_string().contains("amplifier_rpdo_timeout_us = 900"),
            "{e}"
        );
        config.amplifier_rpdo_timeout_us = 2_000_000;
        assert!(
            check_loop_rate(&config, 1000.0).is_err(),
            "2 s on a real bus"
        );
        config.emulated_bus = true;
        assert!(
            check_loop_rate(&config, 1000.0).is_ok(),
            "2 s on an emulated bus"
        );
    }

    #[test]
    fn a_probe_timed_cycle_spends_the_sync_frame_less() {
        let config = CanConfig {
            fd: true,
            ..CanConfig::default()
        };
        let b = cycle_budget(&config);
        let sync = b.duration_s(b.sync);
        assert!(sync > 0.0);
        let saved = b.cycle_time_in_s(CycleMode::Sync) - b.cycle_time_in_s(CycleMode::Probe);
        assert!((saved - sync).abs() < 1e-15, "{saved} vs {sync}");
        // SYNC without data on FD 1/5 Mbit/s: 34 nominal bits + 33 data bits = 40.6 us.
        assert!((sync - (34e-6 + 33.0 / 5e6)).abs() < 1e-12, "{sync}");
        let (s, p) = (
            b.max_loop_rate_hz_in(CycleMode::Sync, 0.5),
            b.max_loop_rate_hz_in(CycleMode::Probe, 0.5),
        );
        assert!(p > s, "{p} <= {s}");
        assert!((b.load_fraction_in(CycleMode::Probe, p) - 0.5).abs() < 1e-12);
    }
}
