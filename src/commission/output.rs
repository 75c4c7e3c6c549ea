//! What `commission` writes: `plant.toml` (a configuration fragment to `include`, every value
//! with its unit, the date and its uncertainty), `report.json` (everything measured), and the
//! figures (measured against fitted response with coherence, the noise density, the
//! disturbance density with the modes found).

use super::{AxisCommissioning, Commissioning};
use crate::config::LoadedConfig;
use crate::pipelines::disturbance_fit::{ModelTableOptions, model_table, plot_fit};
use crate::plot::{Panel, PlotError, Series, write_figure};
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
        written.files.extend(figures(dir, c, a)?);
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
        "{:<40} # s [{tag}] sample to actuation, from the phase slope of {} (+/- {:.2} us, 95 %)",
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
        ("mass_kg", "kg", &f.mass_kg, a.configured.mass_kg),
        (
            "stiffness_N_per_m",
            "N/m",
            &f.stiffness_N_per_m,
            a.configured.stiffness_n_per_m,
        ),
        (
            "damping_N_s_per_m",
            "N s/m",
            &f.damping_N_s_per_m,
            a.configured.damping_n_s_per_m,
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
}

/// Everything measured, as JSON.
pub fn report(loaded: &LoadedConfig, c: &Commissioning, date: &str) -> serde_json::Value {
    let (delay, delay_ci) = c.delay_s();
    let plan = &c.plan;
    let axes: Vec<serde_json::Value> = c
        .axes
        .iter()
        .map(|a| {
            let i = a.axis.index();
            serde_json::json!({
                "axis": a.axis.name(),
                "configured": {
                    "mass_kg": a.configured.mass_kg,
                    "stiffness_N_per_m": a.configured.stiffness_n_per_m,
                    "damping_N_s_per_m": a.configured.damping_n_s_per_m,
                },
                "fit": a.fit,
                "noise": a.noise,
                "excitation": {
                    "lines": plan.lines[i].len(),
                    "peak_force_N": plan.peak_force_n[i],
                    "worst_displacement_m": plan.worst_displacement_m[i],
                },
                "frequency_response": {
                    "frequency_hz": a.frf.frequency_hz,
                    "magnitude_m_per_N": a.frf.h1.iter().map(|h| h.norm()).collect::<Vec<_>>(),
                    "phase_deg": a.frf.h1.iter().map(|h| h.arg().to_degrees()).collect::<Vec<_>>(),
                    "coherence": a.frf.coherence,
                    "sigma_m_per_N": a.frf.sigma,
                    "periods": a.frf.periods,
                },
                "disturbance_modes": a.disturbance.as_ref().map(|d| &d.modes),
            })
        })
        .collect();
    serde_json::json!({
        "date": date,
        "config": loaded.source_name,
        "backend": c.backend,
        "loop_rate_hz": plan.rate_hz,
        "machine_time_s": c.machine_time_s,
        "passive_record_s": c.passive_s,
        "excitation": {
            "period_samples": plan.period,
            "measured_periods": plan.measured_periods,
            "quiet_cycles": plan.quiet_cycles,
        },
        "actuation_delay_s": { "value": delay, "ci95": delay_ci },
        "axes": axes,
    })
}

/// The figures of one axis: `bode-<axis>`, `noise-<axis>`, and `disturbance-<axis>` with a
/// passive record.
fn figures(
    dir: &Path,
    c: &Commissioning,
    a: &AxisCommissioning,
) -> Result<Vec<PathBuf>, PlotError> {
    let axis = a.axis.name();
    let mut files = Vec::new();
    let (png, svg) = bode(dir, c, a)?;
    files.extend([png, svg]);
    if let Some(psd) = &a.noise.psd {
        let f: Vec<f64> = psd.frequency_hz.iter().skip(1).copied().collect();
        let db: Vec<f64> = psd.density.iter().skip(1).map(|d| db_nm2(*d)).collect();
        let white = db_nm2(a.noise.white_rms_m.powi(2) / (0.5 * c.plan.rate_hz));
        let label = format!(
            "white level: floor {:.2} nm RMS (+/- {:.2})",
            a.noise.floor_m * 1e9,
            a.noise.floor_ci95_m * 1e9
        );
        let panel = Panel {
            title: "probe reading with the amplifiers armed at zero force",
            x_label: "frequency [Hz]",
            y_label: "PSD [dB re 1 nm²/Hz]",
            series: vec![Series {
                label: "quiet record",
                x: &f,
                y: &db,
            }],
            hlines: vec![(white, label.as_str())],
            log_x: true,
            ..Panel::default()
        };
        let title = format!("commission, {axis} axis: the probe's noise");
        let (png, svg) = write_figure(&dir.join(format!("noise-{axis}")), &title, &[panel])?;
        files.extend([png, svg]);
    }
    if let Some(fit) = &a.disturbance {
        let stem = dir.join(format!("disturbance-{axis}"));
        let title = format!(
            "commission, {axis} axis: disturbance of a {:.1} s passive record",
            c.passive_s
        );
        files.extend(plot_fit(&stem, &title, fit)?);
    }
    Ok(files)
}

fn db_nm2(density_m2_per_hz: f64) -> f64 {
    10.0 * (density_m2_per_hz * 1e18).max(1e-30).log10()
}

/// The measured, fitted and configured responses of one axis, dB (re 1 m/N) and degrees.
struct BodeCurves {
    measured_db: Vec<f64>,
    measured_deg: Vec<f64>,
    fitted_db: Vec<f64>,
    fitted_deg: Vec<f64>,
    configured_db: Vec<f64>,
    configured_deg: Vec<f64>,
}

/// The curves of [`bode`]: the configured model is evaluated at the measured delay.
fn bode_curves(c: &Commissioning, a: &AxisCommissioning) -> BodeCurves {
    let f = &a.frf.frequency_hz;
    let tick_s = 1.0 / c.plan.rate_hz;
    let (delay, _) = c.delay_s();
    let db = |v: &[nalgebra::Complex<f64>]| {
        v.iter()
            .map(|h| 20.0 * h.norm().max(1e-300).log10())
            .collect::<Vec<_>>()
    };
    let fitted = super::fit::model_response(&a.fit.tool(), a.fit.delay_s.value, tick_s, f)
        .unwrap_or_default();
    let configured =
        super::fit::model_response(&a.configured, delay, tick_s, f).unwrap_or_default();
    let phase = |v: &[nalgebra::Complex<f64>]| unwrap_deg(v.iter().map(|h| h.arg()));
    let fitted_deg = phase(&fitted);
    BodeCurves {
        measured_db: db(&a.frf.h1),
        // The measured phase is drawn on the fitted one's branch: unwrapping it on its own
        // jumps by whole turns where the coherence is low.
        measured_deg: phase_near(&fitted_deg, &a.frf.h1),
        fitted_db: db(&fitted),
        fitted_deg,
        configured_db: db(&configured),
        configured_deg: phase(&configured),
    }
}

/// Measured H1 against the fitted and the configured model, and the coherence (the lines'
/// uncertainty: near the resonance the excitation is small, as the resonance could be
/// anywhere in its band).
fn bode(
    dir: &Path,
    c: &Commissioning,
    a: &AxisCommissioning,
) -> Result<(PathBuf, PathBuf), PlotError> {
    let axis = a.axis.name();
    let f = &a.frf.frequency_hz;
    let curves = bode_curves(c, a);
    let fit = &a.fit;
    let fitted_label = format!(
        "fitted: m {:.4} kg, k {:.4e} N/m, b {:.1} N s/m, delay {:.1} µs",
        fit.mass_kg.value,
        fit.stiffness_N_per_m.value,
        fit.damping_N_s_per_m.value,
        fit.delay_s.value * 1e6
    );
    let configured_label = format!(
        "configured: m {:.4} kg, k {:.4e} N/m (at the measured delay)",
        a.configured.mass_kg, a.configured.stiffness_n_per_m
    );
    // The measured response is drawn last, on top of the models.
    let series = |m: &'static str, mv, cv, fv| {
        vec![
            Series {
                label: &configured_label,
                x: f,
                y: cv,
            },
            Series {
                label: &fitted_label,
                x: f,
                y: fv,
            },
            Series {
                label: m,
                x: f,
                y: mv,
            },
        ]
    };
    let magnitude = series(
        "measured H1",
        &curves.measured_db,
        &curves.configured_db,
        &curves.fitted_db,
    );
    let panels = [
        Panel {
            title: "frequency response, force command to probe: magnitude",
            x_label: "frequency [Hz]",
            y_label: "|H| [dB re 1 m/N]",
            series: magnitude,
            log_x: true,
            ..Panel::default()
        },
        Panel {
            title: "phase (the delay is its slope at high frequency)",
            x_label: "frequency [Hz]",
            y_label: "arg H [deg]",
            series: series(
                "measured H1",
                &curves.measured_deg,
                &curves.configured_deg,
                &curves.fitted_deg,
            ),
            log_x: true,
            ..Panel::default()
        },
        Panel {
            title: "coherence",
            x_label: "frequency [Hz]",
            y_label: "gamma^2 [-]",
            series: vec![Series {
                label: "coherence",
                x: f,
                y: &a.frf.coherence,
            }],
            hlines: vec![(1.0, "")],
            log_x: true,
            ..Panel::default()
        },
    ];
    let title = format!(
        "commission, {axis} axis: {} lines over {} periods",
        f.len(),
        a.frf.periods
    );
    write_figure(&dir.join(format!("bode-{axis}")), &title, &panels)
}

/// The phase of each `h`, in degrees, on the branch nearest `reference_deg` (the same line's).
fn phase_near(reference_deg: &[f64], h: &[nalgebra::Complex<f64>]) -> Vec<f64> {
    h.iter()
        .zip(reference_deg)
        .map(|(h, r)| {
            let d = h.arg().to_degrees() - r;
            r + (d - 360.0 * (d / 360.0).round())
        })
        .collect()
}

/// Phase in degrees, unwrapped along the lines.
fn unwrap_deg(phases: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    let mut offset = 0.0;
    let mut last: Option<f64> = None;
    for p in phases {
        if let Some(prev) = last {
            let mut d = p - prev;
            while d > std::f64::consts::PI {
                offset -= 2.0 * std::f64::consts::PI;
                d -= 2.0 * std::f64::consts::PI;
            }
            while d < -std::f64::consts::PI {
                offset += 2.0 * std::f64::consts::PI;
                d += 2.0 * std::f64::consts::PI;
            }
        }
        last = Some(p);
        out.push((p + offset).to_degrees());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{phase_near, unwrap_deg};

    #[test]
    fn the_measured_phase_takes_the_reference_branch() {
        let h =
            [-10.0_f64, 170.0, -100.0].map(|d| nalgebra::Complex::from_polar(1.0, d.to_radians()));
        let p = phase_near(&[-370.0, -200.0, -460.0], &h);
        for (a, b) in p.iter().zip([-370.0, -190.0, -460.0]) {
            assert!((a - b).abs() < 1e-9, "{p:?}");
        }
    }

    #[test]
    fn unwrapping_follows_a_falling_phase_through_minus_180() {
        let wrapped = [-170.0_f64, 175.0, 160.0, -178.0]
            .iter()
            .map(|d| d.to_radians())
            .collect::<Vec<_>>();
        let u = unwrap_deg(wrapped.into_iter());
        for (a, b) in u.iter().zip([-170.0, -185.0, -200.0]) {
            assert!((a - b).abs() < 1e-9, "{u:?}");
        }
        // -178 after -200 is a step of +22 deg, not a wrap.
        assert!((u[3] - -178.0).abs() < 1e-9, "{u:?}");
    }
}
