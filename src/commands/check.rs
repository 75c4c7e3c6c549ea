//! `lathe-avc check`: everything `run` checks before it starts, without starting anything
//! (the configuration, the design and its mismatch screen, the controller's size, the
//! simulated plant, the telemetry service name, the real-time CPU), then what the
//! configuration describes, in words and units.

use super::design::{Assessed, assess, margins_line};
use crate::config::{Augmentation, LoadedConfig};
use crate::config_design::{AxisDesign, AxisRobustness};
use std::fmt::Write;

/// Why the check failed (each names what `run` would refuse).
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// The design, or its robustness, fails.
    #[error(transparent)]
    Design(#[from] crate::config_design::DesignError),
    /// The controller cannot take the design.
    #[error(transparent)]
    Control(#[from] lathe_control::ControlError),
    /// The simulated plant cannot be built.
    #[error(transparent)]
    Plant(#[from] crate::plant::PlantError),
    /// The telemetry service name is not usable.
    #[error("telemetry.service_name: {0}")]
    Telemetry(String),
    /// The real-time CPU does not exist here.
    #[error(
        "realtime.cpu = {cpu}: this machine lets the daemon run on CPUs {allowed:?} only (run would refuse to pin the control thread)"
    )]
    Cpu {
        /// The CPU asked for.
        cpu: usize,
        /// The CPUs there are.
        allowed: Vec<usize>,
    },
}

/// Checks `loaded` as `run` would; the summary to print, which lists the warnings. When a check
/// fails the warnings are logged first: an implausible value may be why.
pub fn run(loaded: &LoadedConfig) -> Result<String, CheckError> {
    checked(loaded).inspect_err(|_| crate::config::show_warnings(&loaded.warnings))
}

fn checked(loaded: &LoadedConfig) -> Result<String, CheckError> {
    let c = &loaded.config;
    let assessed = assess(loaded)?;
    assessed.robustness.require_stable()?;
    assessed.design.controller()?;
    if crate::config::backend::of(c).simulated() {
        crate::plant::sim_plant_spec(c, c.sim.seed)?;
    }
    if c.telemetry.enabled {
        lathe_telemetry::service::service_names(&c.telemetry.service_name)
            .map_err(|e| CheckError::Telemetry(e.to_string()))?;
    }
    if let Some(cpu) = c.realtime.cpu {
        let allowed = lathe_control::sched::allowed_cpus();
        if !allowed.is_empty() && !allowed.contains(&cpu) {
            return Err(CheckError::Cpu { cpu, allowed });
        }
    }
    Ok(summary(loaded, &assessed))
}

/// A description of a checked configuration, in words and units.
pub fn summary(loaded: &LoadedConfig, a: &Assessed) -> String {
    let c = &loaded.config;
    let d = &a.design;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: ok (everything `run` checks before starting passed)",
        loaded.source_name
    );
    if !a.warnings.is_empty() {
        let n = a.warnings.len();
        let _ = writeln!(
            s,
            "{n} warning{} (values that load but look wrong, keys this mode ignores):",
            if n == 1 { "" } else { "s" }
        );
        for w in &a.warnings {
            let _ = writeln!(s, "  {w}");
        }
    }
    let _ = writeln!(
        s,
        "loop: {} Hz (period {:.1} us), {}, backend: {}",
        c.controller.loop_rate_hz,
        1e6 / c.controller.loop_rate_hz,
        match c.controller.augmentation {
            Augmentation::Coupled => "coupled augmentation (the cutting force acts on the tool)",
            Augmentation::Literal => "literal augmentation (eq. 26 as printed)",
        },
        crate::config::backend::of(c).describe(c)
    );
    let _ = writeln!(
        s,
        "actuation delay: {:.1} us = {:.2} loop periods ({})",
        d.delay.delay_s * 1e6,
        d.delay.ticks(d.loop_rate_hz),
        d.delay.source
    );
    let k = &c.cutting;
    let _ = writeln!(
        s,
        "cutting: {}, workpiece diameter {} mm, feed {} mm/rev, depth of cut {} mm, {} rev/min",
        k.material,
        k.workpiece_diameter_mm,
        k.feed_mm_per_rev,
        k.depth_of_cut_mm,
        k.spindle_speed_rpm
    );
    for ((axis, r), l) in d.axes.iter().zip(&a.robustness.axes).zip(&a.lobes) {
        axis_summary(&mut s, axis, r);
        let _ = writeln!(s, "  {}", crate::chatter::ChatterSummary::of(l).line());
    }
    identity_summary(&mut s, loaded);
    if !loaded.sources.is_empty() {
        let _ = writeln!(
            s,
            "values not from {} (included files):",
            loaded.source_name
        );
        for (key, origin) in &loaded.sources {
            let _ = writeln!(s, "  {key}: {origin}");
        }
    }
    s
}

/// The identity of the configuration as loaded, and every path it names, resolved.
fn identity_summary(s: &mut String, loaded: &LoadedConfig) {
    let id = &loaded.identity;
    let _ = writeln!(
        s,
        "identity: sha256 {} of {} file{} as loaded ({})",
        id.sha256,
        id.files.len(),
        if id.files.len() == 1 { "" } else { "s" },
        id.files.join(", ")
    );
    let _ = writeln!(s, "paths (each relative to the file that names it):");
    for p in &loaded.paths {
        let from = p
            .named_in
            .as_ref()
            .map_or("default".to_string(), |f| format!("in {f}"));
        let _ = writeln!(
            s,
            "  {} = {} -> {} ({from})",
            p.key,
            p.written.display(),
            p.resolved.display()
        );
    }
}

fn axis_summary(s: &mut String, a: &AxisDesign, r: &AxisRobustness) {
    let stiffness = a
        .force
        .static_stiffness_n_per_m()
        .map_or("n/a".into(), |k| format!("{k:.3e} N/m"));
    let reduction = crate::config_design::force_reduction_text(a);
    let _ = writeln!(
        s,
        "{}: tool {:.1} Hz, damping ratio {:.4}; cutting-force model {} states, static stiffness {stiffness}{}; force limit {} N, stroke +/-{:.1} µm",
        a.name,
        a.tool().natural_frequency_hz(),
        a.tool().damping_ratio(),
        a.force.states(),
        a.force
            .resampled_from_hz
            .map_or(String::new(), |hz| format!(" (resampled from {hz} Hz)")),
        a.force_limit_n,
        a.stroke_limit_m * 1e6
    );
    if let Some(text) = reduction {
        let _ = writeln!(s, "  force model reduced to a minimal realization: {text}");
    }
    let dm = &a.disturbance;
    let resonators: Vec<String> = dm
        .resonators
        .iter()
        .map(|r| format!("{:.1} Hz", r.frequency_hz))
        .collect();
    let _ = writeln!(
        s,
        "  disturbance model: {}{}{}; {} controller states",
        if resonators.is_empty() {
            "no resonators".to_string()
        } else {
            format!("resonators at {}", resonators.join(", "))
        },
        dm.hardness.map_or(String::new(), |h| format!(
            ", hardness force {:.0} mN RMS",
            h.force_rms_n * 1e3
        )),
        if dm.bias_drift_n_per_sqrt_s.is_some() {
            ", bias"
        } else {
            ""
        },
        a.model.states()
    );
    let _ = writeln!(s, "  margins: {}", margins_line(&r.margins));
    let worst = worst_text(r.screen.worst());
    let _ = writeln!(
        s,
        "  predicted reduction {}; mismatch screen: all {} points stable, worst {worst}",
        r.screen
            .nominal()
            .map_or("n/a (no disturbance model)".into(), |p| format!(
                "{:.1} %",
                p.reduction_percent
            )),
        r.screen.results.len()
    );
    let unstable = r.screen.unstable_corners();
    let corner = worst_text(r.screen.worst_corner());
    let _ = writeln!(
        s,
        "  corners (k, m and delay at their extremes together, not gated on): {} of {} unstable, worst {corner}",
        unstable.len(),
        r.screen.corners.len()
    );
}

/// A screen result in words: its predicted reduction, or its spectral radius where there is
/// nothing to predict (or it is unstable), and its point.
fn worst_text(w: Option<&crate::config_design::ScreenResult>) -> String {
    w.map_or("n/a".into(), |w| {
        w.prediction.map_or(
            format!(
                "spectral radius {:.5} at {}",
                w.spectral_radius, w.point.label
            ),
            |p| format!("{:.1} % at {}", p.reduction_percent, w.point.label),
        )
    })
}
