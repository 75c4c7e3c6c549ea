//! The identification's report, as text or JSON.

use std::fmt::Write as _;

use super::checks::lag_groups;
use super::{Identification, IdentifyArgs};
use crate::identify::{ForceModel, LinearArx, LinearModel, verify_linearization};

/// The report as JSON: the chosen model's coefficients (eq. 19 signs), every fit, the
/// operating point and the linearized model.
pub fn json(id: &Identification) -> serde_json::Value {
    let chosen = id.models[0].as_ref();
    let fit = id.series.traces[0].fit_percent;
    let mut v = chosen.to_json();
    if let Some(obj) = v.as_object_mut() {
        obj.insert("model".into(), chosen.kind().name().into());
        obj.insert("fit_percent".into(), fit.into());
        let fits: serde_json::Map<String, serde_json::Value> = id
            .series
            .traces
            .iter()
            .map(|t| (t.kind.name().to_string(), t.fit_percent.into()))
            .collect();
        obj.insert("fit_percent_all".into(), fits.into());
        obj.insert(
            "static_force_N".into(),
            chosen.scaling().mean_force_n.into(),
        );
        obj.insert(
            "mean_displacement_m".into(),
            chosen.scaling().mean_displacement_m.into(),
        );
        obj.insert(
            "linearized_dc_gain_N_per_m".into(),
            id.linear.dc_gain().into(),
        );
        let poles: Vec<[f64; 2]> = id
            .linear_arx
            .ar_poles()
            .iter()
            .map(|p| [p.re, p.im])
            .collect();
        obj.insert("linearized_poles".into(), serde_json::json!(poles));
        let delays = id.linear.order().saturating_sub(poles.len());
        obj.insert("linearized_poles_at_zero".into(), delays.into());
        obj.insert("linearized_states".into(), id.linear.order().into());
    }
    v
}

/// The report as text: the fits, the chosen model, its linearization and what was written.
pub fn text(args: &IdentifyArgs, id: &Identification) -> String {
    let chosen = id.models[0].as_ref();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "data {}: {} estimation + {} validation samples at {:.1} Hz",
        args.data.display(),
        id.estimation.len(),
        id.validation.len(),
        id.estimation.sample_rate_hz
    );
    let _ = writeln!(
        s,
        "fit on validation data (simulated output, first {} samples are initial conditions):",
        id.series.skip
    );
    for t in &id.series.traces {
        let mark = if t.kind == chosen.kind() {
            " <- chosen"
        } else {
            ""
        };
        let _ = writeln!(s, "  {:<5} {:8.2} %{mark}", t.kind.name(), t.fit_percent);
    }
    let _ = writeln!(s, "chosen: {}", chosen.describe());
    let sc = chosen.scaling();
    let _ = writeln!(
        s,
        "operating point: static force {:.4} N, mean displacement {:.4e} m",
        sc.mean_force_n, sc.mean_displacement_m
    );
    linear_summary(&mut s, chosen, &id.linear_arx, &id.linear);
    if let Some(out) = &args.out {
        let _ = writeln!(s, "model written to {}", out.display());
    }
    if let Some(p) = args.compare_csv_path() {
        let _ = writeln!(s, "comparison traces written to {}", p.display());
    }
    if let Some(p) = args.plot_stem() {
        let _ = writeln!(s, "comparison plot written to {}.png and .svg", p.display());
    }
    s
}

fn linear_summary(s: &mut String, chosen: &dyn ForceModel, arx: &LinearArx, lin: &LinearModel) {
    let _ = writeln!(
        s,
        "linearized model: {} states, D = {:.6e} N/m, DC gain {:.6e} N/m",
        lin.order(),
        lin.d,
        lin.dc_gain()
    );
    let mut poles = arx.ar_poles();
    poles.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    let shown: Vec<String> = poles
        .iter()
        .map(|p| format!("{:.5}{:+.5}i (|p| {:.5})", p.re, p.im, p.norm()))
        .collect();
    let _ = writeln!(
        s,
        "  poles: {}; plus {} at z = 0 (input delays)",
        shown.join(", "),
        lin.order().saturating_sub(poles.len())
    );
    let lags: Vec<usize> = arx.b.iter().map(|(l, _)| *l).collect();
    let a_at_1 = 1.0 + arx.a.iter().sum::<f64>();
    for group in lag_groups(&lags) {
        let g = arx.input_gain_n_per_m(group.clone());
        let _ = writeln!(
            s,
            "  input coefficients at lags {}..={}: sum {:.6e} N/m, static gain of that path {:.6e} N/m",
            group.start(),
            group.end(),
            g,
            g / a_at_1
        );
    }
    check_summary(s, chosen, lin);
}

/// The small-signal verification lines.
fn check_summary(s: &mut String, chosen: &dyn ForceModel, lin: &LinearModel) {
    let len = (4 * chosen.warmup()).max(2000);
    let check = verify_linearization(chosen, lin, len);
    let _ = writeln!(
        s,
        "  small-signal check ({:.2e} m): step-response difference {:.3e} of peak (final gain nonlinear {:.6e} N/m); baseline drift {:.3e} N",
        check.step_m,
        check.step_relative_error,
        check.nonlinear_final_gain_n_per_m,
        check.baseline_drift_n
    );
    let freq: Vec<String> = check
        .frequency_relative_errors
        .iter()
        .map(|(w, e)| format!("{w} rad/sample: {e:.3e}"))
        .collect();
    let _ = writeln!(s, "  frequency-response difference: {}", freq.join(", "));
}
