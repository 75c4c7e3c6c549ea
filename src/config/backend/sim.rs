//! `hal.backend = "sim"`: the simulated lathe, advanced one control tick per `write`.

use super::{ActuationDelay, Backend, BackendError, BuildRequest, Config};
use lathe_hal::Hal;

/// The simulated backend's default delay, s: the upper end of a local ADC/DAC loop's
/// 10-30 us (loop-timing notes).
pub const SIM_DEFAULT_DELAY_S: f64 = 30e-6;

/// The simulated lathe.
pub(super) struct Sim;

impl Backend for Sim {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn describe(&self, _config: &Config) -> String {
        "the simulated lathe".to_string()
    }

    fn default_delay(&self, _config: &Config) -> ActuationDelay {
        ActuationDelay {
            delay_s: SIM_DEFAULT_DELAY_S,
            source: format!(
                "sim backend default: a local ADC/DAC loop takes 10-30 us, the upper end ({:.0} us)",
                SIM_DEFAULT_DELAY_S * 1e6
            ),
        }
    }

    fn simulated(&self) -> bool {
        true
    }

    fn build(
        &self,
        config: &Config,
        request: &BuildRequest<'_>,
    ) -> Result<Box<dyn Hal + Send>, BackendError> {
        let spec = request.truth_plant(config)?;
        Ok(Box::new(lathe_hal::sim::SimHal::new(
            spec,
            request.sim_faults.to_vec(),
        )))
    }
}
