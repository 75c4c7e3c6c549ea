//! `lathe-avc check`: validate a configuration and say what it describes.

use crate::config::LoadedConfig;
use crate::model::{ForceModel, ToolActuator};
use std::fmt::Write;

/// A short description of a validated configuration.
pub fn summary(loaded: &LoadedConfig) -> String {
    let c = &loaded.config;
    let mut s = String::new();
    let _ = writeln!(s, "{}: ok", loaded.source_name);
    let _ = writeln!(
        s,
        "loop {} Hz, {:?} augmentation, backend {:?}",
        c.controller.loop_rate_hz, c.controller.augmentation, c.hal.backend
    );
    let k = &c.cutting;
    let _ = writeln!(
        s,
        "cutting {}: D = {} mm, feed {} mm/rev, depth {} mm, {} rev/min",
        k.material,
        k.workpiece_diameter_mm,
        k.feed_mm_per_rev,
        k.depth_of_cut_mm,
        k.spindle_speed_rpm
    );
    for (name, axis) in c.axes.iter() {
        let tool = ToolActuator::from_config(&axis.tool);
        let _ = write!(
            s,
            "{name}: tool f_n {:.1} Hz, zeta {:.4}",
            tool.natural_frequency_hz(),
            tool.damping_ratio()
        );
        if let Some(fm) = axis.force_model() {
            match ForceModel::from_config(fm, c.controller.loop_rate_hz) {
                Ok(f) => {
                    let stiffness = f
                        .static_stiffness_n_per_m()
                        .map_or("n/a".into(), |k| format!("{k:.3e} N/m"));
                    let _ = write!(
                        s,
                        ", force model {} states, static stiffness {stiffness}",
                        f.states()
                    );
                    if let Some(hz) = f.resampled_from_hz {
                        let _ = write!(s, " (resampled from {hz} Hz)");
                    }
                }
                Err(e) => {
                    let _ = write!(s, ", force model: {e}");
                }
            }
        }
        let _ = writeln!(
            s,
            ", force limit {} N, stroke +/-{} m",
            axis.actuator.force_limit_n,
            axis.actuator.stroke_limit_m()
        );
    }
    s
}
