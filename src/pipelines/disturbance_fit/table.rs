//! The `[axes.<axis>.disturbance_model]` table written from a fit.

use crate::config::LoadedConfig;
use crate::identify::disturbance::DisturbanceFit;
use std::fmt::Write as _;

/// How [`model_table`] writes.
#[derive(Debug, Clone)]
pub struct ModelTableOptions {
    /// The table's `source`.
    pub source: String,
    /// The tag of the fitted values' comments ("fitted", "commissioned 2026-12-16").
    pub tag: String,
    /// The least resonator damping written.
    pub min_damping: f64,
    /// The bias state's drift intensity, N/sqrt(s).
    pub bias_drift_n_per_sqrt_s: f64,
}

/// The `[axes.<axis>.disturbance_model]` table of a fit: its resonators, the hardness state
/// from the configuration, the bias; every value with its unit and source.
pub fn model_table(
    loaded: &LoadedConfig,
    axis: &str,
    fit: &DisturbanceFit,
    o: &ModelTableOptions,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "[axes.{axis}.disturbance_model]");
    let _ = writeln!(s, "source = \"{}\"", o.source);
    if let Some((tau, rms, why)) = hardness(loaded, axis) {
        let _ = writeln!(
            s,
            "{:<38} # s [derived] {why}",
            format!("hardness_time_constant_s = {tau:.4e}")
        );
        let _ = writeln!(
            s,
            "{:<38} # N RMS [derived] static force x sigma_s / mu_a (section 2, eq. 17)",
            format!("hardness_force_rms_N = {rms:.4e}")
        );
    }
    let _ = writeln!(
        s,
        "{:<38} # N/sqrt(s) [assumption] drift of the mean force the bias state follows (--bias-drift-n-per-sqrt-s)",
        format!("bias_drift_N_per_sqrt_s = {:?}", o.bias_drift_n_per_sqrt_s)
    );
    let tag = &o.tag;
    for m in &fit.modes {
        let _ = writeln!(s);
        let _ = writeln!(s, "[[axes.{axis}.disturbance_model.resonator]]");
        let _ = writeln!(
            s,
            "{:<38} # Hz [{tag}] a peak {:.1} dB above the baseline, misfit {:.1} %",
            format!("frequency_hz = {:.3}", m.frequency_hz),
            m.prominence_db,
            100.0 * m.relative_misfit
        );
        let _ = writeln!(
            s,
            "{:<38} # [{tag} {:.4}, at least {} so that the filter tolerates a frequency error]",
            format!("damping_ratio = {:.4}", m.damping_ratio.max(o.min_damping)),
            m.damping_ratio,
            o.min_damping
        );
        let _ = writeln!(
            s,
            "{:<38} # N RMS [{tag}] {:.1} nm RMS of displacement through the tool's compliance",
            format!("force_rms_N = {:.4}", m.force_rms_N),
            m.displacement_rms_m * 1e9
        );
    }
    s
}

/// The hardness force of section 2: (time constant, RMS, how) from the configuration.
fn hardness(loaded: &LoadedConfig, axis: &str) -> Option<(f64, f64, String)> {
    let cut = crate::plant::Cut::configured(&loaded.config);
    let spec = crate::plant::microhardness_spec(&loaded.config, &cut).ok()?;
    let [(_, r), (_, t)] = loaded.config.axes.iter();
    let a = if axis == "radial" { r } else { t };
    let f0 = a.force_model()?.static_force_n;
    let rms = f0 * spec.sigma_s_hv / spec.mean_hv;
    (rms > 0.0).then(|| {
        (
            0.5 * spec.hold_s,
            rms,
            format!(
                "half the {:.1} us a microhardness sample is under the tool (a held value's correlation time)",
                spec.hold_s * 1e6
            ),
        )
    })
}
