//! The app's side of telemetry: the `monitor` scope (ratatui), and the `[telemetry]` section
//! turned into the settings of `lathe-telemetry` (the transport itself).

pub mod scope;

use crate::config::TelemetryConfig;
use lathe_telemetry::{PublisherConfig, RingConfig};

/// The ring settings of `[telemetry]`.
pub fn ring_config(c: &TelemetryConfig) -> RingConfig {
    RingConfig {
        decimation: c.decimation,
        ring_capacity: c.ring_capacity,
    }
}

/// The publisher settings of `[telemetry]` (the default drain period).
pub fn publisher_config(c: &TelemetryConfig) -> PublisherConfig {
    PublisherConfig::new(&c.service_name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_defaults_agree_with_the_configuration_defaults() {
        assert_eq!(
            ring_config(&TelemetryConfig::default()),
            RingConfig::default()
        );
    }
}
