//! The figures `commission` draws per axis: the Bode plot of the measured response against the
//! fitted and configured models with the residual of a single mode, the closed-loop
//! compliance against the model's prediction, the probe's noise and the disturbance modes.

use super::closed_loop::ClosedLoopAxis;
use super::{AxisCommissioning, Commissioning};
use crate::pipelines::disturbance_fit::plot_fit;
use lathe_design::chatter::{CompliancePoint, EdgeCompliance};
use lathe_plot::{Panel, PlotError, Series, write_figure};
use nalgebra::Complex;
use std::path::{Path, PathBuf};

type C64 = Complex<f64>;

/// The figures of one axis: `bode-<axis>`, `noise-<axis>`, `closed-loop-<axis>` with
/// `--closed-loop` and `disturbance-<axis>` with a passive record.
pub(super) fn figures(
    dir: &Path,
    c: &Commissioning,
    a: &AxisCommissioning,
) -> Result<Vec<PathBuf>, PlotError> {
    let axis = a.axis.name();
    let mut files = Vec::new();
    let (png, svg) = bode(dir, c, a)?;
    files.extend([png, svg]);
    if let Some(cl) = &a.closed_loop {
        let (png, svg) = closed_loop(dir, a, cl, 1.0 / c.excitation.rate_hz)?;
        files.extend([png, svg]);
    }
    if let Some(psd) = &a.noise.psd {
        let f: Vec<f64> = psd.frequency_hz.iter().skip(1).copied().collect();
        let db: Vec<f64> = psd.density.iter().skip(1).map(|d| db_nm2(*d)).collect();
        let white = db_nm2(a.noise.white_rms_m.powi(2) / (0.5 * c.excitation.rate_hz));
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

/// Magnitudes in dB re 1 (of the values' unit).
fn db(v: &[C64]) -> Vec<f64> {
    v.iter()
        .map(|h| 20.0 * h.norm().max(1e-300).log10())
        .collect()
}

/// Phases in degrees, unwrapped along the lines.
fn phase(v: &[C64]) -> Vec<f64> {
    unwrap_deg(v.iter().map(|h| h.arg()))
}

/// The responses of one axis's Bode plot, dB (re 1 m/N) and degrees: the measured, the
/// design model (eq. 25, the lag, the delay as fitted), the fit with its tool mode, the
/// configured model, and the measurement over the single-mode fit (the residual).
struct BodeCurves {
    measured_db: Vec<f64>,
    measured_deg: Vec<f64>,
    design_db: Vec<f64>,
    design_deg: Vec<f64>,
    full: Option<(Vec<f64>, Vec<f64>)>,
    configured_db: Vec<f64>,
    configured_deg: Vec<f64>,
    residual_db: Vec<f64>,
}

/// The curves of [`bode`]: the configured model is evaluated at the measured delay.
fn bode_curves(c: &Commissioning, a: &AxisCommissioning) -> BodeCurves {
    let f = &a.frf.frequency_hz;
    let tick_s = 1.0 / c.excitation.rate_hz;
    let (delay, _) = c.delay_s();
    let fit = &a.fit;
    let response = |s: &lathe_design::model::Structure, delay_s: f64| {
        super::fit::model_response(s, delay_s, tick_s, f).unwrap_or_default()
    };
    let design = response(&fit.design_structure(), fit.delay_s.value);
    let full = fit
        .tool_mode
        .map(|_| response(&fit.structure(), fit.delay_s.value));
    let configured = response(&a.configured, delay);
    let single = response(&fit.residual.model.structure(), fit.residual.model.delay_s);
    let ratio: Vec<C64> = a.frf.h1.iter().zip(&single).map(|(h, s)| h / s).collect();
    let design_deg = phase(&design);
    BodeCurves {
        measured_db: db(&a.frf.h1),
        // The measured phase is drawn on the model's branch: unwrapping it on its own jumps
        // by whole turns where the coherence is low.
        measured_deg: phase_near(&design_deg, &a.frf.h1),
        design_db: db(&design),
        full: full.map(|v| (db(&v), phase_near(&design_deg, &v))),
        design_deg,
        configured_db: db(&configured),
        configured_deg: phase(&configured),
        residual_db: db(&ratio),
    }
}

/// The legend of the models in [`bode`]: the configured, the fitted design model, the fit
/// with its tool mode (empty without one).
struct BodeLabels {
    configured: String,
    design: String,
    full: String,
}

fn bode_labels(a: &AxisCommissioning) -> BodeLabels {
    let fit = &a.fit;
    let lag = fit
        .bandwidth_hz()
        .map_or("no lag".to_string(), |b| format!("lag {:.0} Hz", b.value));
    BodeLabels {
        configured: format!(
            "configured: m {:.4} kg, k {:.4e} N/m (at the measured delay)",
            a.configured.tool.mass_kg, a.configured.tool.stiffness_n_per_m
        ),
        design: format!(
            "fitted: m {:.4} kg, k {:.4e} N/m, b {:.1} N s/m, delay {:.1} µs, {lag}",
            fit.mass_kg.value,
            fit.stiffness_N_per_m.value,
            fit.damping_N_s_per_m.value,
            fit.delay_s.value * 1e6
        ),
        full: fit.tool_mode.map_or(String::new(), |m| {
            format!(
                "with the tool mode: {:.1} Hz, damping {:.4}, {:.4} kg",
                m.frequency_hz.value, m.damping_ratio.value, m.mass_kg.value
            )
        }),
    }
}

/// The magnitude (`phase` false) or phase traces of [`bode`]: the models, then the measured
/// response on top of them.
fn bode_series<'a>(
    f: &'a [f64],
    labels: &'a BodeLabels,
    c: &'a BodeCurves,
    phase: bool,
) -> Vec<Series<'a>> {
    let pick = |db: &'a Vec<f64>, deg: &'a Vec<f64>| if phase { deg } else { db };
    let mut traces = vec![
        (
            labels.configured.as_str(),
            pick(&c.configured_db, &c.configured_deg),
        ),
        (labels.design.as_str(), pick(&c.design_db, &c.design_deg)),
    ];
    if let Some((db, deg)) = &c.full {
        traces.push((labels.full.as_str(), pick(db, deg)));
    }
    traces.push(("measured H1", pick(&c.measured_db, &c.measured_deg)));
    traces
        .into_iter()
        .map(|(label, y)| Series { label, x: f, y })
        .collect()
}

/// Measured H1 against the fitted and the configured model, the residual of a single mode,
/// and the coherence (the lines' uncertainty: near the resonance the excitation is small, as
/// the resonance could be anywhere in its band).
fn bode(
    dir: &Path,
    c: &Commissioning,
    a: &AxisCommissioning,
) -> Result<(PathBuf, PathBuf), PlotError> {
    let axis = a.axis.name();
    let f = &a.frf.frequency_hz;
    let curves = bode_curves(c, a);
    let labels = bode_labels(a);
    let r = &a.fit.residual;
    let residual_label = if r.significant {
        format!(
            "largest sustained departure: {:+.1} dB at {:.1} Hz",
            r.peak_db, r.peak_frequency_hz
        )
    } else {
        "no sustained departure".to_string()
    };
    let panels = [
        Panel {
            title: "frequency response, force command to probe: magnitude",
            x_label: "frequency [Hz]",
            y_label: "|H| [dB re 1 m/N]",
            series: bode_series(f, &labels, &curves, false),
            log_x: true,
            ..Panel::default()
        },
        Panel {
            title: "phase (the delay's is a straight line in f, the lag's bends away from it)",
            x_label: "frequency [Hz]",
            y_label: "arg H [deg]",
            series: bode_series(f, &labels, &curves, true),
            log_x: true,
            ..Panel::default()
        },
        Panel {
            title: "residual: measured over a single mode fitted alone (eq. 25, lag, delay)",
            x_label: "frequency [Hz]",
            y_label: "|H / model| [dB]",
            series: vec![Series {
                label: "measured / single mode",
                x: f,
                y: &curves.residual_db,
            }],
            hlines: vec![(0.0, "")],
            vlines: if r.significant {
                vec![(r.peak_frequency_hz, residual_label.as_str())]
            } else {
                Vec::new()
            },
            log_x: true,
            ..Panel::default()
        },
        coherence_panel(f, &a.frf.coherence),
    ];
    let title = format!(
        "commission, {axis} axis: {} lines over {} periods; {residual_label}",
        f.len(),
        a.frf.periods
    );
    write_figure(&dir.join(format!("bode-{axis}")), &title, &panels)
}

fn coherence_panel<'a>(f: &'a [f64], coherence: &'a [f64]) -> Panel<'a> {
    Panel {
        title: "coherence",
        x_label: "frequency [Hz]",
        y_label: "gamma^2 [-]",
        series: vec![Series {
            label: "coherence",
            x: f,
            y: coherence,
        }],
        hlines: vec![(1.0, "")],
        log_x: true,
        ..Panel::default()
    }
}

/// The controlled compliance measured with the loop closed against the design model's
/// prediction, with the passive compliance measured open loop, and the coherence.
fn closed_loop(
    dir: &Path,
    a: &AxisCommissioning,
    cl: &ClosedLoopAxis,
    tick_s: f64,
) -> Result<(PathBuf, PathBuf), PlotError> {
    let axis = a.axis.name();
    let f = &cl.frf.frequency_hz;
    let (measured, predicted) = (&cl.compliance, &cl.predicted);
    let passive_f = &a.frf.frequency_hz;
    let passive = &a.compliance;
    let predicted_deg = phase(predicted);
    let agreement = cl.agreement(predicted);
    // The measured passive phase on the fit's branch (unwrapped on its own it jumps by whole
    // turns where the coherence is low).
    let fitted_deg = EdgeCompliance::passive_at(&a.fit.structure(), tick_s, CompliancePoint::Probe)
        .map(|g| phase(&passive_f.iter().map(|&f| g.at(f)).collect::<Vec<_>>()))
        .unwrap_or_else(|_| phase(passive));
    let curves = [
        (db(passive), phase_near(&fitted_deg, passive)),
        (db(predicted), predicted_deg.clone()),
        (db(measured), phase_near(&predicted_deg, measured)),
    ];
    let labels = [
        "passive, measured open loop",
        "controlled, the design model's prediction",
        "controlled, measured with the loop closed",
    ];
    let xs = [passive_f, f, f];
    let series = |part: usize| -> Vec<Series<'_>> {
        (0..3)
            .map(|k| Series {
                label: labels[k],
                x: xs[k],
                y: if part == 0 {
                    &curves[k].0
                } else {
                    &curves[k].1
                },
            })
            .collect()
    };
    let panels = [
        Panel {
            title: "compliance at the probe: a force on the holder (per commanded N) to the probe",
            x_label: "frequency [Hz]",
            y_label: "|G| [dB re 1 m/N]",
            series: series(0),
            log_x: true,
            legend_lower_left: true,
            ..Panel::default()
        },
        Panel {
            title: "phase",
            x_label: "frequency [Hz]",
            y_label: "arg G [deg]",
            series: series(1),
            log_x: true,
            ..Panel::default()
        },
        coherence_panel(f, &cl.frf.coherence),
    ];
    let title = format!(
        "commission --closed-loop, {axis} axis: measured off the model by {:.1} % (median of {} coherent lines)",
        100.0 * agreement.median_error,
        agreement.lines,
    );
    write_figure(&dir.join(format!("closed-loop-{axis}")), &title, &panels)
}

/// The phase of each `h`, in degrees, on the branch nearest `reference_deg` (the same line's).
fn phase_near(reference_deg: &[f64], h: &[C64]) -> Vec<f64> {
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
