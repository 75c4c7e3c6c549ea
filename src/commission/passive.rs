//! The passive record commissioning fits the disturbance model from: a simulated cut with the
//! controller off, or a record from the machine read from a file.

use super::recording::RecordingLoop;
use super::{CommissionError, CommissionOptions, Passive};
use crate::config::LoadedConfig;
use crate::config::backend::{self, BuildRequest};
use crate::realtime::daemon::period_ns;
use lathe_control::Controller;
use lathe_hal::AXES;

/// A passive record: the probe per axis, m, at `rate_hz`.
pub(super) struct PassiveRecord {
    pub(super) y: [Vec<f64>; AXES],
    pub(super) rate_hz: f64,
}

/// The passive record per axis, and its rate: recorded now (simulated backend: the cut with
/// the controller off) or read from a file.
pub(super) fn passive(
    loaded: &LoadedConfig,
    controller: Controller,
    options: &CommissionOptions,
) -> Result<Option<PassiveRecord>, CommissionError> {
    let config = &loaded.config;
    match &options.passive {
        None => Ok(None),
        Some(Passive::Seconds(s)) => {
            let backend = backend::of(config);
            if !backend.simulated() {
                return Err(CommissionError::Passive(
                    "--passive-record SECONDS records a cut with the controller off, which needs the spindle running: on the machine run `lathe-avc run --passive` during a cut, record it with `lathe-avc monitor --csv FILE`, and give the FILE to --passive-record".into(),
                ));
            }
            let rate = config.controller.loop_rate_hz;
            let cycles = (s * rate).round() as u64;
            let request = BuildRequest {
                seed: config.sim.seed.wrapping_add(1),
                cutting: true,
                sim_faults: &[],
                truth: &crate::plant::TruthPlants,
            };
            let hal = backend.build(config, &request)?;
            let mut recording = RecordingLoop::start(loaded, controller, hal, cycles as usize)?;
            recording.control.set_output_enabled(false);
            let recorded = recording.run_simulated(period_ns(config), &mut |_, _| {});
            let y = recorded.record.y.map(|v| {
                v.into_iter()
                    .map(|x| if x.is_finite() { x } else { 0.0 })
                    .collect()
            });
            Ok(Some(PassiveRecord { y, rate_hz: rate }))
        }
        Some(Passive::File(path)) => {
            use crate::pipelines::disturbance_fit::{
                DisturbanceFitError, read_record, record_from_text,
            };
            // A monitor record holds both axes (read once); a simulate trace one, named
            // after its axis.
            let text = crate::record_csv::read_bounded(path).map_err(DisturbanceFitError::from)?;
            let radial = record_from_text(&text, path, None, "radial")?;
            let tangential = if radial.column == "measured_open_m" {
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().replace("radial", "tangential"))
                    .unwrap_or_default();
                read_record(&path.with_file_name(name), None, "tangential")?
            } else {
                record_from_text(&text, path, None, "tangential")?
            };
            Ok(Some(PassiveRecord {
                y: [radial.values, tangential.values],
                rate_hz: radial.rate_hz,
            }))
        }
    }
}
