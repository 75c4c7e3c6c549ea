//! `lathe-avc design`: per axis the discrete augmented model (with the disturbance model and the
//! actuation delay), K_R, M, the poles, the margins, the mismatch screen and the reduction the
//! loop should reach; `--json` gives the law exactly as the daemon runs it.

use crate::actuation_delay::ActuationDelay;
use crate::config::LoadedConfig;
use crate::config_design::{
    AxisDesign, AxisRobustness, Design, DesignError, Margins, Robustness, ScreenResult, design,
};
use nalgebra::{Complex, DMatrix};
use serde::Serialize;
use std::fmt::Write;

/// The law every axis runs, in words (the same text `design --json` carries).
pub const LAW: &str = "per tick: x_f = x_pred + M (y - C x_pred); u = -K_R x_f - P y (then the force \
                       limit and the stroke guard); x_pred' = A x_f + B u_applied. y is the probe \
                       reading (m) at the sampling instant, u the force command (N), which acts \
                       actuation_delay_s after that instant; the delay's past commands are states \
                       of A, B, C.";

/// The JSON document `design --json` prints.
#[derive(Debug, Serialize)]
#[allow(non_snake_case)]
pub struct DesignReport {
    /// The configuration file.
    pub config: String,
    /// Loop rate, Hz.
    pub loop_rate_hz: f64,
    /// The sample-to-actuation delay the design models, s.
    pub actuation_delay_s: f64,
    /// The same in loop periods.
    pub actuation_delay_ticks: f64,
    /// Where the delay came from.
    pub actuation_delay_source: String,
    /// The law, in words ([`LAW`]).
    pub law: &'static str,
    /// Per axis.
    pub axes: Vec<AxisReport>,
    /// The configuration's warnings: implausible values and ignored keys, each with its reason
    /// (docs/src/configuration.md).
    pub warnings: Vec<crate::config::Warning>,
}

/// One axis of [`DesignReport`].
#[derive(Debug, Serialize)]
#[allow(non_snake_case)]
pub struct AxisReport {
    /// "radial" or "tangential".
    pub name: &'static str,
    /// The chatter-free depths of the design model at the configured cut (`lathe-avc lobes`).
    pub chatter: crate::chatter::ChatterSummary,
    /// "coupled" or "literal".
    pub augmentation: String,
    /// State names with units, in order.
    pub states: Vec<String>,
    /// The model's A (n x n).
    pub A: Vec<Vec<f64>>,
    /// The model's B (n x 1), the force command (N).
    pub B: Vec<Vec<f64>>,
    /// The measurement row C (1 x n): the displacement the probe reads, m.
    pub C: Vec<Vec<f64>>,
    /// The dynamic cutting-force row (1 x n, N): the estimate telemetry reports.
    pub cutting_force_row: Vec<Vec<f64>>,
    /// The modelled disturbance force row (1 x n, N).
    pub disturbance_row: Vec<Vec<f64>>,
    /// K_R (1 x n).
    pub regulator_gain: Vec<Vec<f64>>,
    /// M = P C' (C P C' + V)^-1 (n x 1), the filter gain the law uses.
    pub filter_gain: Vec<Vec<f64>>,
    /// L_e = A M (n x 1), the predictor gain of eq. 27 (not used by the law).
    pub estimator_gain: Vec<Vec<f64>>,
    /// P of figure 7, N/m.
    pub proportional_gain_N_per_m: f64,
    /// The force limit the law clips to, N.
    pub force_limit_N: f64,
    /// The stroke guard's half stroke, m.
    pub stroke_limit_m: f64,
    /// eig(A_p - B_p K_p) on the physical plant, [re, im].
    pub regulator_poles: Vec<[f64; 2]>,
    /// eig(A - L_e C), [re, im].
    pub estimator_poles: Vec<[f64; 2]>,
    /// The loop of the physical plant and the controller, [re, im].
    pub closed_loop_poles: Vec<[f64; 2]>,
    /// Largest closed-loop pole modulus.
    pub closed_loop_spectral_radius: f64,
    /// Margins at the plant input.
    pub margins: Margins,
    /// Predicted displacement RMS (passive, controlled) and reduction against the disturbance
    /// model's forces, from the loop's covariance.
    pub predicted: Option<crate::config_design::Prediction>,
    /// The mismatch screen, the nominal point first.
    pub screen: Vec<ScreenResult>,
    /// The corners of the tool's factors (stiffness, mass, delay at their extremes together):
    /// reported, not gated on.
    pub screen_corners: Vec<ScreenResult>,
    /// Relative residuals of the two Riccati equations.
    pub riccati_residuals: [f64; 2],
    /// Tool-actuator natural frequency, Hz.
    pub tool_natural_frequency_hz: f64,
    /// Tool-actuator damping ratio.
    pub tool_damping_ratio: f64,
    /// Static stiffness of the cutting-force model, N/m.
    pub force_model_static_stiffness_N_per_m: Option<f64>,
    /// Poles of the force model at the loop rate, [re, im].
    pub force_model_poles: Vec<[f64; 2]>,
    /// The rate the force model was resampled from, when it was.
    pub force_model_resampled_from_hz: Option<f64>,
    /// States of the force model as given (at the loop rate).
    pub force_model_states_given: usize,
    /// States of the force model the design uses: its minimal realization (docs/src/commands.md, `design`).
    pub force_model_states_used: usize,
    /// The given model's Hankel singular values, largest first, N/m.
    pub force_model_hankel_singular_values_N_per_m: Vec<f64>,
    /// The bound on how much the reduction changed the force model's frequency response, N/m
    /// (0 when nothing was removed).
    pub force_model_reduction_error_bound_N_per_m: f64,
}

/// A design, its robustness and the report of both.
pub struct Assessed {
    /// The design.
    pub design: Design,
    /// Its margins and screen.
    pub robustness: Robustness,
    /// The warnings `check` lists and `design --json` carries: the configuration's, then any
    /// that need the design (a check of the designed loop pushes its own here, in [`assess`];
    /// the daemon's start shows the configuration's, and such a check's in
    /// `realtime::daemon::prepare::robust_controller`).
    pub warnings: Vec<crate::config::Warning>,
    /// The stability lobes of the design model at the configured cut, per axis.
    pub lobes: Vec<crate::chatter::AxisLobes>,
}

/// Designs and assesses `loaded`.
pub fn assess(loaded: &LoadedConfig) -> Result<Assessed, DesignError> {
    let design = design(&loaded.config)?;
    let robustness = Robustness::assess(&design, &loaded.config)?;
    let lobes = crate::chatter::lobes(
        &loaded.config,
        &design,
        &crate::chatter::LobeOptions::DEFAULT,
    )
    .map_err(|e| DesignError::Model {
        axis: e.axis,
        source: e.source,
    })?;
    let mut warnings = loaded.warnings.clone();
    warnings.extend(crate::chatter::chatter_warnings(&lobes));
    Ok(Assessed {
        design,
        robustness,
        warnings,
        lobes,
    })
}

/// Runs the design and renders it as JSON or text. With `allow_fragile` false, a design that
/// is unstable at some screen point is an error (after the report, which says where).
pub fn run(
    loaded: &LoadedConfig,
    json: bool,
    allow_fragile: bool,
    plot_dir: Option<&std::path::Path>,
) -> Result<String, DesignError> {
    crate::config::show_warnings(&loaded.warnings);
    let a = assess(loaded)?;
    // The design's own (the configured cut against the lobes).
    crate::config::show_warnings(&a.warnings[loaded.warnings.len()..]);
    if let Some(dir) = plot_dir {
        let files = plot(&a, dir).map_err(|message| DesignError::Plot { message })?;
        for f in files {
            tracing::info!("wrote {}", f.display());
        }
    }
    let report = report(loaded, &a);
    let text = if json {
        serde_json::to_string_pretty(&report).unwrap_or_default()
    } else {
        render_text(&report, &a.design.delay)
    };
    if !allow_fragile && let Err(e) = a.robustness.require_stable() {
        println!("{text}");
        return Err(e);
    }
    Ok(text)
}

/// Builds the report of an assessed design.
pub fn report(loaded: &LoadedConfig, a: &Assessed) -> DesignReport {
    let d = &a.design;
    DesignReport {
        config: loaded.source_name.clone(),
        loop_rate_hz: d.loop_rate_hz,
        actuation_delay_s: d.delay.delay_s,
        actuation_delay_ticks: d.delay.ticks(d.loop_rate_hz),
        actuation_delay_source: d.delay.source.clone(),
        law: LAW,
        axes: d
            .axes
            .iter()
            .zip(a.robustness.axes.iter())
            .zip(&a.lobes)
            .map(|((axis, r), l)| axis_report(axis, r, l))
            .collect(),
        warnings: a.warnings.clone(),
    }
}

fn axis_report(
    a: &AxisDesign,
    r: &AxisRobustness,
    lobes: &crate::chatter::AxisLobes,
) -> AxisReport {
    let realization = a.force.realization.as_ref();
    AxisReport {
        chatter: crate::chatter::ChatterSummary::of(lobes),
        name: a.name,
        augmentation: format!("{:?}", a.model.augmentation).to_lowercase(),
        states: a.model.state_names.clone(),
        A: rows(&a.model.ss.a),
        B: rows(&a.model.ss.b),
        C: rows(&a.model.measurement_row()),
        cutting_force_row: rows(&a.model.cutting_force_row()),
        disturbance_row: rows(&a.model.disturbance_output),
        regulator_gain: rows(&a.regulator_gain),
        filter_gain: rows(&a.filter_gain),
        estimator_gain: rows(&a.predictor_gain),
        proportional_gain_N_per_m: a.proportional_gain_n_per_m,
        force_limit_N: a.force_limit_n,
        stroke_limit_m: a.stroke_limit_m,
        regulator_poles: pairs(&a.regulator_poles),
        estimator_poles: pairs(&a.estimator_poles),
        closed_loop_poles: pairs(&a.closed_loop_poles),
        closed_loop_spectral_radius: a.spectral_radius(),
        margins: r.margins,
        predicted: r.screen.nominal(),
        screen: r.screen.results.clone(),
        screen_corners: r.screen.corners.clone(),
        riccati_residuals: [a.regulator_residual, a.estimator_residual],
        tool_natural_frequency_hz: a.tool().natural_frequency_hz(),
        tool_damping_ratio: a.tool().damping_ratio(),
        force_model_static_stiffness_N_per_m: a.force.static_stiffness_n_per_m(),
        force_model_poles: a.force.ss.poles().map(|p| pairs(&p)).unwrap_or_default(),
        force_model_resampled_from_hz: a.force.resampled_from_hz,
        force_model_states_given: realization.map_or(a.force.states(), |r| r.states_given),
        force_model_states_used: a.force.states(),
        force_model_hankel_singular_values_N_per_m: realization
            .map(|r| r.hankel_singular_values.clone())
            .unwrap_or_default(),
        force_model_reduction_error_bound_N_per_m: realization
            .map_or(0.0, |r| r.error_bound_n_per_m),
    }
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

fn pairs(v: &[Complex<f64>]) -> Vec<[f64; 2]> {
    v.iter().map(|z| [z.re, z.im]).collect()
}

fn render_text(r: &DesignReport, delay: &ActuationDelay) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "design of {} at {} Hz", r.config, r.loop_rate_hz);
    let _ = writeln!(
        s,
        "actuation delay {:.1} us = {:.3} loop periods ({})",
        delay.delay_s * 1e6,
        r.actuation_delay_ticks,
        delay.source
    );
    let _ = writeln!(s, "law: {}", r.law);
    for a in &r.axes {
        axis_text(&mut s, a);
    }
    s
}

/// One axis's part of [`render_text`].
fn axis_text(s: &mut String, a: &AxisReport) {
    let _ = writeln!(
        s,
        "\n== {} ({} augmentation, {} states: {})",
        a.name,
        a.augmentation,
        a.states.len(),
        a.states.join(", ")
    );
    let _ = writeln!(
        s,
        "tool-actuator: f_n = {:.1} Hz, zeta = {:.5}",
        a.tool_natural_frequency_hz, a.tool_damping_ratio
    );
    if let Some(k) = a.force_model_static_stiffness_N_per_m {
        let _ = writeln!(
            s,
            "force model: static stiffness {k:.4e} N/m, pole moduli {}",
            moduli(&a.force_model_poles)
        );
    }
    if let Some(text) = crate::config_design::reduction_text(
        a.force_model_states_given,
        a.force_model_states_used,
        a.force_model_reduction_error_bound_N_per_m,
    ) {
        let _ = writeln!(s, "force model reduced to a minimal realization: {text}");
    }
    let _ = writeln!(s, "K_R  = {}", vector(&a.regulator_gain.concat()));
    let _ = writeln!(s, "M    = {}", vector(&a.filter_gain.concat()));
    let _ = writeln!(s, "P    = {:.4e} N/m", a.proportional_gain_N_per_m);
    let _ = writeln!(
        s,
        "pole moduli: regulator {}, estimator {}, closed loop {:.6}",
        moduli(&a.regulator_poles),
        moduli(&a.estimator_poles),
        a.closed_loop_spectral_radius
    );
    let _ = writeln!(
        s,
        "margins at the plant input: {}",
        margins_line(&a.margins)
    );
    let _ = writeln!(s, "{}", a.chatter.line());
    if let Some(p) = a.predicted {
        let _ = writeln!(
            s,
            "predicted against the disturbance model: RMS {} passive -> {:.1} nm controlled, reduction {:.1} %",
            p.passive_rms_m
                .map_or("unstable".into(), |r| format!("{:.1} nm", r * 1e9)),
            p.closed_rms_m * 1e9,
            p.reduction_percent
        );
    }
    let _ = writeln!(s, "mismatch screen (each factor alone):");
    for p in &a.screen {
        let _ = writeln!(s, "  {:<26} {}", p.point.label, screen_line(p));
    }
    let _ = writeln!(
        s,
        "corners (the three tool factors at once; reported, not gated on):"
    );
    for p in &a.screen_corners {
        let _ = writeln!(s, "  {:<28} {}", p.point.label, screen_line(p));
    }
    let _ = writeln!(
        s,
        "Riccati relative residuals: regulator {:.2e}, estimator {:.2e}",
        a.riccati_residuals[0], a.riccati_residuals[1]
    );
}

/// One line of margins: gain, phase, delay, modulus.
pub fn margins_line(m: &Margins) -> String {
    format!(
        "gain {} at {}, phase {} at {}, delay {} ({}), modulus {:.3} (|S| peak {:.1} dB at {:.0} Hz)",
        opt(m.gain_margin_db, "dB"),
        opt(m.gain_margin_hz, "Hz"),
        opt(m.phase_margin_deg, "deg"),
        opt(m.phase_margin_hz, "Hz"),
        opt(m.delay_margin_s.map(|s| s * 1e6), "us"),
        opt(m.delay_margin_ticks, "ticks"),
        m.modulus_margin,
        m.sensitivity_peak_db,
        m.modulus_margin_hz
    )
}

fn screen_line(p: &ScreenResult) -> String {
    match p.prediction {
        Some(pred) if p.stable => format!(
            "spectral radius {:.5}, RMS {:.1} nm, reduction {:.1} %{}",
            p.spectral_radius,
            pred.closed_rms_m * 1e9,
            pred.reduction_percent,
            if pred.passive_rms_m.is_none() {
                " (the passive tool chatters here: against the nominal passive RMS)"
            } else {
                ""
            }
        ),
        _ if p.stable => format!(
            "spectral radius {:.5} (no disturbance model to predict a reduction against)",
            p.spectral_radius
        ),
        _ => format!("spectral radius {:.5}: UNSTABLE", p.spectral_radius),
    }
}

fn vector(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:.4e}")).collect();
    format!("[{}]", items.join(", "))
}

fn moduli(p: &[[f64; 2]]) -> String {
    let max = p.iter().map(|[re, im]| re.hypot(*im)).fold(0.0, f64::max);
    format!("max {max:.5}")
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or("none".to_string(), |x| format!("{x:.2} {unit}"))
}

/// `design --plot DIR`: per axis, the loop's Bode plot, |S| and |T| (`loop-<axis>`) and its
/// Nyquist plot near -1 (`nyquist-<axis>`), with the margins marked. Returns the files.
pub fn plot(a: &Assessed, dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>, String> {
    let mut files = Vec::new();
    for (axis, r) in a.design.axes.iter().zip(&a.robustness.axes) {
        let resp = crate::config_design::LoopGain::new(axis).response();
        files.extend(plot_loop(axis, &resp, &r.margins, dir)?);
        files.extend(plot_nyquist(axis, &resp, &r.margins, dir)?);
    }
    Ok(files)
}

/// The magnitudes of `v`, dB.
fn magnitude_db(v: &[nalgebra::Complex<f64>]) -> Vec<f64> {
    v.iter().map(|z| 20.0 * z.norm().log10()).collect()
}

/// The labels of the loop figure's marks: the gain crossover, the phase crossover, the |S|
/// peak.
fn crossover_labels(m: &crate::config_design::Margins) -> [String; 3] {
    [
        format!(
            "gain crossover: phase margin {:.1} deg, delay margin {:.0} us",
            m.phase_margin_deg.unwrap_or(f64::NAN),
            m.delay_margin_s.unwrap_or(f64::NAN) * 1e6
        ),
        format!(
            "phase crossover: gain margin {:.1} dB",
            m.gain_margin_db.unwrap_or(f64::NAN)
        ),
        format!("|S| peak {:.1} dB", m.sensitivity_peak_db),
    ]
}

/// The loop figure's |S| and |T| panel, the marks at `vlines`.
fn sensitivity_panel<'a>(
    f: &'a [f64],
    (s_db, t_db): (&'a [f64], &'a [f64]),
    vlines: Vec<(f64, &'a str)>,
) -> lathe_plot::Panel<'a> {
    use lathe_plot::{Panel, Series};
    Panel {
        title: "sensitivity S = 1/(1+L) and complementary sensitivity T = L/(1+L)",
        x_label: "frequency [Hz]",
        y_label: "[dB]",
        series: vec![
            Series {
                label: "|S|",
                x: f,
                y: s_db,
            },
            Series {
                label: "|T|",
                x: f,
                y: t_db,
            },
        ],
        hlines: vec![(0.0, "")],
        vlines,
        log_x: true,
        ..Panel::default()
    }
}

/// `loop-<axis>`: |L| and arg L with the crossovers marked, and |S|, |T|.
fn plot_loop(
    axis: &AxisDesign,
    resp: &crate::config_design::LoopResponse,
    m: &crate::config_design::Margins,
    dir: &std::path::Path,
) -> Result<[std::path::PathBuf; 2], String> {
    use lathe_plot::{Panel, Series, write_figure};
    let f = &resp.frequency_hz;
    let l_db = magnitude_db(&resp.loop_gain);
    let phase: Vec<f64> = resp
        .loop_gain
        .iter()
        .map(|z| z.arg().to_degrees())
        .collect();
    let s_db = magnitude_db(&resp.sensitivity());
    let t_db = magnitude_db(&resp.complementary());
    let [pm_label, gm_label, s_label] = crossover_labels(m);
    let crossovers = |with_s: bool| {
        let mut v = vec![
            (m.phase_margin_hz.unwrap_or(f64::NAN), pm_label.as_str()),
            (m.gain_margin_hz.unwrap_or(f64::NAN), gm_label.as_str()),
        ];
        if with_s {
            v.push((m.modulus_margin_hz, s_label.as_str()));
        }
        v
    };
    let panels = [
        Panel {
            title: "loop gain L = -K(z) G(z) at the plant input: magnitude",
            x_label: "frequency [Hz]",
            y_label: "|L| [dB]",
            series: vec![Series {
                label: "|L|",
                x: f,
                y: &l_db,
            }],
            hlines: vec![(0.0, "")],
            vlines: crossovers(false),
            log_x: true,
            ..Panel::default()
        },
        Panel {
            title: "loop gain: phase",
            x_label: "frequency [Hz]",
            y_label: "arg L [deg]",
            series: vec![Series {
                label: "arg L",
                x: f,
                y: &phase,
            }],
            hlines: vec![(-180.0, ""), (180.0, "")],
            vlines: crossovers(false),
            log_x: true,
            ..Panel::default()
        },
        sensitivity_panel(f, (&s_db, &t_db), crossovers(true)),
    ];
    let title = format!(
        "{} axis: loop with the modelled {:.1} µs delay",
        axis.name,
        axis.delay().delay_s * 1e6
    );
    let (png, svg) = write_figure(&dir.join(format!("loop-{}", axis.name)), &title, &panels)
        .map_err(|e| e.to_string())?;
    Ok([png, svg])
}

/// `nyquist-<axis>`: L near -1 with the modulus-margin circle.
fn plot_nyquist(
    axis: &AxisDesign,
    resp: &crate::config_design::LoopResponse,
    m: &crate::config_design::Margins,
    dir: &std::path::Path,
) -> Result<[std::path::PathBuf; 2], String> {
    use lathe_plot::{Panel, Series, write_figure};
    // Nyquist near -1: points with |L| > 4 are left out (the low-frequency gain is huge).
    let near = |z: &nalgebra::Complex<f64>| z.norm() <= 4.0;
    let re: Vec<f64> = resp
        .loop_gain
        .iter()
        .map(|z| if near(z) { z.re } else { f64::NAN })
        .collect();
    let im: Vec<f64> = resp
        .loop_gain
        .iter()
        .map(|z| if near(z) { z.im } else { f64::NAN })
        .collect();
    let circle = |radius: f64| -> (Vec<f64>, Vec<f64>) {
        (0..=360)
            .map(|d| {
                let t = f64::from(d).to_radians();
                (-1.0 + radius * t.cos(), radius * t.sin())
            })
            .unzip()
    };
    let (mx, my) = circle(m.modulus_margin);
    let (ux, uy) = circle(0.02);
    let mm_label = format!("modulus margin {:.3} around -1", m.modulus_margin);
    let panel = Panel {
        title: "Nyquist plot of L (|L| <= 4)",
        x_label: "Re L",
        y_label: "Im L",
        series: vec![
            Series {
                label: "L(e^{j w T}), 0.1 Hz to Nyquist",
                x: &re,
                y: &im,
            },
            Series {
                label: &mm_label,
                x: &mx,
                y: &my,
            },
            Series {
                label: "-1",
                x: &ux,
                y: &uy,
            },
        ],
        hlines: vec![(0.0, "")],
        vlines: vec![(0.0, "")],
        log_x: false,
        ..Panel::default()
    };
    let (png, svg) = write_figure(
        &dir.join(format!("nyquist-{}", axis.name)),
        &format!("{} axis: Nyquist plot", axis.name),
        &[panel],
    )
    .map_err(|e| e.to_string())?;
    Ok([png, svg])
}
