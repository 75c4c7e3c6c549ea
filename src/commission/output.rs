//! What `commission` writes: `plant.toml` (a configuration fragment to `include`, every value
//! with its unit, the date and its uncertainty), `report.json` (everything measured; the
//! responses in [`ReportAxis`]'s form, which `lobes --frf` reads back), and the figures
//! (`super::figures`).

use super::closed_loop::Agreement;
use super::fit::PlantFit;
use super::{AxisCommissioning, Commissioning};
use crate::config::LoadedConfig;
use crate::pipelines::disturbance_fit::{ModelTableOptions, model_table};
use lathe_plot::PlotError;
use nalgebra::Complex;
use serde::{Deserialize, Serialize};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The least damping ratio a commissioned resonator is written with when the configuration
/// has none to keep (the filter then tolerates a small frequency error; the shipped configs'
/// choice).
const MIN_RESONATOR_DAMPING: f64 = 0.02;
/// The bias state's drift written when the configuration has none, N/sqrt(s) (the shipped
/// configs' choice).
const BIAS_DRIFT_N_PER_SQRT_S: f64 = 2.0;

/// Why the output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// The files written.
#[derive(Debug, Clone, Default)]
pub struct Written {
    /// Every file, in the order written.
    pub files: Vec<PathBuf>,
}

/// Writes `plant.toml`, `report.json` and the figures of `c` into `dir` (created when
/// missing), dated `date` (YYYY-MM-DD).
pub fn write_all(
    dir: &Path,
    loaded: &LoadedConfig,
    c: &Commissioning,
    date: &str,
) -> Result<Written, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut written = Written::default();
    let mut write = |name: &str, text: String| -> Result<(), OutputError> {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|source| OutputError::Write {
            path: path.clone(),
            source,
        })?;
        written.files.push(path);
        Ok(())
    };
    write("plant.toml", fragment(loaded, c, date))?;
    let report = serde_json::to_string_pretty(&report(loaded, c, date)).unwrap_or_default();
    write("report.json", report + "\n")?;
    for a in &c.axes {
        written.files.extend(super::figures::figures(dir, c, a)?);
    }
    Ok(written)
}

/// The configuration fragment: the tool, the delay, the probe's floor and (with a passive
/// record) the disturbance model, each noted in `[commissioned.values]` for `check`.
pub fn fragment(loaded: &LoadedConfig, c: &Commissioning, date: &str) -> String {
    let tag = format!("commissioned {date}");
    let mut notes: Vec<(String, String)> = Vec::new();
    let mut body = String::new();
    let (delay, delay_ci) = c.delay_s();
    let _ = writeln!(body, "[controller]");
    let _ = writeln!(
        body,
        "{:<40} # s [{tag}] sample to actuation, the pure delay of {} beside the amplifier's lag (+/- {:.2} us, 95 %)",
        format!("actuation_delay_s = {delay:.6e}"),
        axes_named(c),
        delay_ci * 1e6
    );
    notes.push((
        "controller.actuation_delay_s".into(),
        format!("{tag}: +/- {:.2} us (95 %)", delay_ci * 1e6),
    ));
    for a in &c.axes {
        tool_table(&mut body, &mut notes, a, &tag);
        if let Some(fit) = &a.disturbance {
            let (min_damping, bias_drift) = tuning_kept(loaded, a.axis);
            let _ = writeln!(body);
            let table = model_table(
                loaded,
                a.axis.name(),
                fit,
                &ModelTableOptions {
                    source: format!(
                        "{tag}: {:.1} s passive record, {} modes",
                        c.passive_s,
                        fit.modes.len()
                    ),
                    tag: tag.clone(),
                    min_damping,
                    bias_drift_n_per_sqrt_s: bias_drift,
                },
            );
            body.push_str(&table);
            notes.push((
                format!("axes.{}.disturbance_model", a.axis.name()),
                format!("{tag}: {} modes from the passive record", fit.modes.len()),
            ));
        }
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Commissioned by `lathe-avc commission` on {date} from {} (backend {}), {:.1} s of machine time.",
        loaded.source_name, c.backend, c.machine_time_s
    );
    let _ = writeln!(
        s,
        "# Use it from the configuration: include = [\"plant.toml\"] (a path relative to that file);"
    );
    let _ = writeln!(
        s,
        "# its values replace the configuration's, and `lathe-avc check` lists where each came from."
    );
    let _ = writeln!(s, "[commissioned]");
    let _ = writeln!(s, "date = \"{date}\"");
    let _ = writeln!(s, "config = {:?}", loaded.source_name);
    let _ = writeln!(s, "backend = \"{}\"", c.backend);
    let _ = writeln!(s);
    let _ = writeln!(s, "[commissioned.values]");
    for (key, note) in &notes {
        let _ = writeln!(s, "{key:?} = {note:?}");
    }
    let _ = writeln!(s);
    s.push_str(&body);
    s
}

/// The tuning choices of the configured disturbance model that commissioning keeps: the least
/// resonator damping and the bias drift (the defaults above when it has none).
fn tuning_kept(loaded: &LoadedConfig, axis: lathe_hal::Axis) -> (f64, f64) {
    let [(_, r), (_, t)] = loaded.config.axes.iter();
    let model = if axis.index() == 0 { r } else { t }
        .disturbance_model
        .as_ref();
    let min_damping = model
        .and_then(|m| {
            m.resonators
                .iter()
                .map(|r| r.damping_ratio)
                .min_by(f64::total_cmp)
        })
        .unwrap_or(MIN_RESONATOR_DAMPING);
    let bias = model
        .and_then(|m| m.bias_drift_n_per_sqrt_s)
        .unwrap_or(BIAS_DRIFT_N_PER_SQRT_S);
    (min_damping, bias)
}

fn axes_named(c: &Commissioning) -> String {
    let names: Vec<&str> = c.axes.iter().map(|a| a.axis.name()).collect();
    names.join(" and ")
}

fn tool_table(
    body: &mut String,
    notes: &mut Vec<(String, String)>,
    a: &AxisCommissioning,
    tag: &str,
) {
    let axis = a.axis.name();
    let f = &a.fit;
    let rel = |e: &super::fit::Estimate| 100.0 * e.ci95 / e.value.abs().max(f64::MIN_POSITIVE);
    let _ = writeln!(body);
    let _ = writeln!(body, "[axes.{axis}.tool]");
    for (key, unit, e, configured) in [
        ("mass_kg", "kg", &f.mass_kg, a.configured.tool.mass_kg),
        (
            "stiffness_N_per_m",
            "N/m",
            &f.stiffness_N_per_m,
            a.configured.tool.stiffness_n_per_m,
        ),
        (
            "damping_N_s_per_m",
            "N s/m",
            &f.damping_N_s_per_m,
            a.configured.tool.damping_n_s_per_m,
        ),
    ] {
        let _ = writeln!(
            body,
            "{:<40} # {unit} [{tag}] +/- {:.2} % (95 %); configured {configured:.6e}",
            format!("{key} = {:.6e}", e.value),
            rel(e)
        );
        notes.push((
            format!("axes.{axis}.tool.{key}"),
            format!("{tag}: +/- {:.2} % (95 %)", rel(e)),
        ));
    }
    actuator_table(body, notes, a, tag);
    let n = &a.noise;
    let _ = writeln!(body);
    let _ = writeln!(body, "[axes.{axis}.probe]");
    let _ = writeln!(
        body,
        "{:<40} # m RMS [{tag}] quiet record, +/- {:.2} nm (95 %)",
        format!("noise_floor_m = {:.4e}", n.floor_m),
        n.floor_ci95_m * 1e9
    );
    notes.push((
        format!("axes.{axis}.probe.noise_floor_m"),
        format!("{tag}: +/- {:.2} nm (95 %)", n.floor_ci95_m * 1e9),
    ));
    tool_mode_table(body, notes, a, tag);
}

/// `[axes.<axis>.actuator] bandwidth_hz`, when the fit resolved a lag (else a comment: an
/// include cannot remove the configured value).
fn actuator_table(
    body: &mut String,
    notes: &mut Vec<(String, String)>,
    a: &AxisCommissioning,
    tag: &str,
) {
    let axis = a.axis.name();
    let configured = a
        .configured
        .actuator_bandwidth_hz
        .map_or("none".to_string(), |b| format!("{b:.6e}"));
    let _ = writeln!(body);
    let _ = writeln!(body, "[axes.{axis}.actuator]");
    match a.fit.bandwidth_hz() {
        Some(b) => {
            let rel = 100.0 * b.ci95 / b.value;
            let _ = writeln!(
                body,
                "{:<40} # Hz [{tag}] the amplifier's first-order lag (-3 dB), from the magnitude's roll-off, +/- {rel:.2} % (95 %); configured {configured}",
                format!("bandwidth_hz = {:.6e}", b.value)
            );
            notes.push((
                format!("axes.{axis}.actuator.bandwidth_hz"),
                format!("{tag}: +/- {rel:.2} % (95 %)"),
            ));
        }
        None => {
            let _ = writeln!(
                body,
                "# [{tag}] no amplifier lag resolved (none fits as well); configured bandwidth_hz: {configured}"
            );
        }
    }
}

/// `[[axes.<axis>.tool_mode]]`, when the fit found one (it replaces the configured ones: the
/// screen checks the design against it).
fn tool_mode_table(
    body: &mut String,
    notes: &mut Vec<(String, String)>,
    a: &AxisCommissioning,
    tag: &str,
) {
    let (axis, Some(m)) = (a.axis.name(), &a.fit.tool_mode) else {
        return;
    };
    let r = &a.fit.residual;
    let rel = |e: &super::fit::Estimate| 100.0 * e.ci95 / e.value.abs().max(f64::MIN_POSITIVE);
    let _ = writeln!(body);
    let _ = writeln!(
        body,
        "[[axes.{axis}.tool_mode]]   # [{tag}] what a single mode left unexplained: {:+.1} dB at {:.1} Hz",
        r.peak_db, r.peak_frequency_hz
    );
    for (key, unit_and_tag, e, what) in [
        (
            "frequency_hz",
            format!("Hz [{tag}]"),
            &m.frequency_hz,
            " with the holder held still,",
        ),
        ("damping_ratio", format!("[{tag}]"), &m.damping_ratio, ""),
        (
            "mass_kg",
            format!("kg [{tag}]"),
            &m.mass_kg,
            " per commanded N, as the tool's mass,",
        ),
    ] {
        let _ = writeln!(
            body,
            "{:<40} # {unit_and_tag}{what} +/- {:.2} % (95 %)",
            format!("{key} = {:.6e}", e.value),
            rel(e)
        );
    }
    let _ = writeln!(
        body,
        "{:<40} # [assumption] the probe on the holder: commissioning sees the mode only there",
        "probe_fraction = 0.0"
    );
    notes.push((
        format!("axes.{axis}.tool_mode"),
        format!("{tag}: the residual of a single mode"),
    ));
}

/// A complex response at the lines, as report.json carries it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct ReportLines {
    /// The lines, Hz.
    pub frequency_hz: Vec<f64>,
    /// Real part, m/N.
    pub real_m_per_N: Vec<f64>,
    /// Imaginary part, m/N.
    pub imaginary_m_per_N: Vec<f64>,
    /// The coherence of the measurement each comes from.
    pub coherence: Vec<f64>,
}

impl ReportLines {
    fn new(f: &[f64], v: &[Complex<f64>], coherence: &[f64]) -> Self {
        Self {
            frequency_hz: f.to_vec(),
            real_m_per_N: v.iter().map(|h| h.re).collect(),
            imaginary_m_per_N: v.iter().map(|h| h.im).collect(),
            coherence: coherence.to_vec(),
        }
    }

    /// The values, m/N.
    pub fn values(&self) -> Vec<Complex<f64>> {
        self.real_m_per_N
            .iter()
            .zip(&self.imaginary_m_per_N)
            .map(|(re, im)| Complex::new(*re, *im))
            .collect()
    }
}

/// The closed-loop run of one axis in report.json.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct ReportClosedLoop {
    /// The probe's response to the excitation added to the command (H1).
    pub frequency_response: ReportLines,
    /// The law K at the lines: real part, N/m.
    pub law_real_N_per_m: Vec<f64>,
    /// Imaginary part, N/m.
    pub law_imaginary_N_per_m: Vec<f64>,
    /// The holder's compliance with the loop closed, measured (per commanded N).
    pub compliance: ReportLines,
    /// The design model's prediction of it.
    pub predicted: ReportLines,
    /// Measured against predicted (not read back).
    #[serde(skip_deserializing)]
    pub agreement: Option<Agreement>,
}

impl ReportClosedLoop {
    /// The law, N/m.
    pub fn law(&self) -> Vec<Complex<f64>> {
        self.law_real_N_per_m
            .iter()
            .zip(&self.law_imaginary_N_per_m)
            .map(|(re, im)| Complex::new(*re, *im))
            .collect()
    }
}

/// What `lobes --frf` reads of an axis in report.json.
#[derive(Debug, Clone, Deserialize)]
pub struct ReportAxis {
    /// "radial" or "tangential".
    pub axis: String,
    /// The fit.
    pub fit: PlantFit,
    /// H1 of the open-loop run (the command to the probe).
    pub frequency_response: ReportLines,
    /// The holder's passive compliance at the lines (per commanded N).
    pub compliance: ReportLines,
    /// The closed-loop run, when there was one.
    pub closed_loop: Option<ReportClosedLoop>,
}

/// What `lobes --frf` reads of report.json.
#[derive(Debug, Clone, Deserialize)]
pub struct Report {
    /// The configuration commissioned.
    pub config: String,
    /// The loop rate of the runs, Hz.
    pub loop_rate_hz: f64,
    /// Per axis commissioned.
    pub axes: Vec<ReportAxis>,
}

fn closed_loop_report(a: &AxisCommissioning) -> Option<ReportClosedLoop> {
    let cl = a.closed_loop.as_ref()?;
    let (f, coherence) = (&cl.frf.frequency_hz, &cl.frf.coherence);
    Some(ReportClosedLoop {
        frequency_response: ReportLines::new(f, &cl.frf.h1, coherence),
        law_real_N_per_m: cl.law.iter().map(|k| k.re).collect(),
        law_imaginary_N_per_m: cl.law.iter().map(|k| k.im).collect(),
        compliance: ReportLines::new(f, &cl.compliance, coherence),
        predicted: ReportLines::new(f, &cl.predicted, coherence),
        agreement: Some(cl.agreement(&cl.predicted)),
    })
}

/// Everything measured, as JSON.
pub fn report(loaded: &LoadedConfig, c: &Commissioning, date: &str) -> serde_json::Value {
    let (delay, delay_ci) = c.delay_s();
    let excitation = &c.excitation;
    let axes: Vec<serde_json::Value> = c
        .axes
        .iter()
        .map(|a| {
            let i = a.axis.index();
            let (f, h, coherence) = (&a.frf.frequency_hz, &a.frf.h1, &a.frf.coherence);
            let mut response =
                serde_json::to_value(ReportLines::new(f, h, coherence)).unwrap_or_default();
            response["magnitude_m_per_N"] = h.iter().map(|h| h.norm()).collect();
            response["phase_deg"] = h.iter().map(|h| h.arg().to_degrees()).collect();
            response["sigma_m_per_N"] = a.frf.sigma.iter().copied().collect();
            response["periods"] = a.frf.periods.into();
            serde_json::json!({
                "axis": a.axis.name(),
                "configured": {
                    "mass_kg": a.configured.tool.mass_kg,
                    "stiffness_N_per_m": a.configured.tool.stiffness_n_per_m,
                    "damping_N_s_per_m": a.configured.tool.damping_n_s_per_m,
                    "bandwidth_hz": a.configured.actuator_bandwidth_hz,
                },
                "fit": a.fit,
                "bandwidth_hz": a.fit.bandwidth_hz(),
                "noise": a.noise,
                "excitation": {
                    "lines": excitation.lines[i].len(),
                    "peak_force_N": excitation.peak_force_n[i],
                    "worst_displacement_m": excitation.worst_displacement_m[i],
                },
                "frequency_response": response,
                "compliance": ReportLines::new(f, &a.compliance, coherence),
                "closed_loop": closed_loop_report(a),
                "disturbance_modes": a.disturbance.as_ref().map(|d| &d.modes),
            })
        })
        .collect();
    serde_json::json!({
        "date": date,
        "config": loaded.source_name,
        "backend": c.backend,
        "loop_rate_hz": excitation.rate_hz,
        "machine_time_s": c.machine_time_s,
        "passive_record_s": c.passive_s,
        "excitation": {
            "period_samples": excitation.period,
            "measured_periods": excitation.measured_periods,
            "quiet_cycles": excitation.quiet_cycles,
        },
        "closed_loop_excitation": c.closed_loop.as_ref().map(|(p, limited)| serde_json::json!({
            "peak_force_N": p.peak_force_n,
            "worst_displacement_m": p.worst_displacement_m,
            "cycles_limited": limited,
        })),
        "actuation_delay_s": { "value": delay, "ci95": delay_ci },
        "axes": axes,
    })
}
