//! `lathe-avc plan`: the loop rates the configuration's CAN bus carries in both cycle modes,
//! with the bus load, the sample-to-actuation delay and the reduction the design predicts at
//! each, and the best of them ([`crate::plan`] does the work).

use crate::config::LoadedConfig;
use crate::plan::{Candidate, Plan, PlanError, plan};
use std::fmt::Write;

/// Plans `loaded`'s loop rate; JSON or text.
pub fn run(loaded: &LoadedConfig, json: bool, step_hz: f64) -> Result<String, PlanError> {
    let p = plan(&loaded.config, step_hz)?;
    Ok(if json {
        serde_json::to_string_pretty(&p).unwrap_or_default()
    } else {
        render(
            &loaded.source_name,
            loaded.config.controller.loop_rate_hz,
            &p,
        )
    })
}

fn pct(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |x| format!("{x:.1}"))
}

/// The plan as text: the budget per mode, then one row per candidate.
pub fn render(source: &str, configured_hz: f64, p: &Plan) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "rate plan of {source} (configured {configured_hz} Hz): {} bus {}, within max_bus_load_fraction = {}; the tool mode needs >= {:.0} Hz",
        if p.fd { "CAN FD" } else { "classic CAN" },
        p.bus,
        p.max_bus_load_fraction,
        p.min_loop_rate_hz
    );
    for m in &p.modes {
        let _ = writeln!(
            s,
            "  {:<5} {:<18} {:>6.1} us per cycle, at most {:.0} Hz, the amplifier applies a command {}",
            m.cycle.as_str(),
            m.frames,
            m.cycle_time_s * 1e6,
            m.max_loop_rate_hz,
            m.amplifier_apply
        );
    }
    let _ = writeln!(
        s,
        "\n{:<5} {:>8} {:>6} {:>9} {:>6}  {:>16}  {:>16}  {:>7}  {:>7}  worst points",
        "cycle",
        "rate Hz",
        "load %",
        "delay us",
        "ticks",
        "radial % (worst)",
        "tang. % (worst)",
        "robust",
        "corners"
    );
    for (i, c) in p.candidates.iter().enumerate() {
        let mark = if p.best == Some(i) { "  <- best" } else { "" };
        candidate_row(&mut s, c, mark);
    }
    best_line(&mut s, p);
    let _ = writeln!(
        s,
        "(the design at each rate uses the configuration's weights; percentages are the RMS reduction the loop's covariance predicts against the disturbance model, in parentheses the mismatch screen's worst point; corners: unstable corners of the screen per axis (k, m and delay at their extremes together), reported, not part of the pick)"
    );
    s
}

/// One candidate's row of the table (`mark` flags the pick).
fn candidate_row(s: &mut String, c: &Candidate, mark: &str) {
    // The columns every row has: cycle, rate, bus load, delay in us and in ticks.
    let _ = write!(
        s,
        "{:<5} {:>8.0} {:>6.1} {:>9.1} {:>6.3}  ",
        c.cycle.as_str(),
        c.loop_rate_hz,
        100.0 * c.bus_load_fraction,
        c.actuation_delay_s * 1e6,
        c.actuation_delay_ticks
    );
    if let Some(e) = &c.error {
        let _ = writeln!(s, "design failed: {e}");
        return;
    }
    let axis = |i: usize| {
        c.axes.get(i).map_or("n/a".to_string(), |a| {
            format!(
                "{} ({})",
                pct(a.predicted_reduction_percent),
                pct(a.worst_reduction_percent)
            )
        })
    };
    let worst: Vec<String> = c.axes.iter().map(|a| a.worst_point.clone()).collect();
    let corners: Vec<String> = c
        .axes
        .iter()
        .map(|a| format!("{}/8", a.unstable_corners))
        .collect();
    let _ = writeln!(
        s,
        "{:>16}  {:>16}  {:>7}  {:>7}  {}{mark}",
        axis(0),
        axis(1),
        if c.robust { "yes" } else { "NO" },
        corners.join(","),
        worst.join(", ")
    );
}

/// The pick, or why there is none.
fn best_line(s: &mut String, p: &Plan) {
    match p.best() {
        Some(b) => {
            let _ = writeln!(
                s,
                "\nbest: can.cycle = \"{}\" at loop_rate_hz = {:.0} ({:.1} % bus load, {:.1} us delay = {}): predicted {} % radial, {} % tangential; screen worst {} % / {} %",
                b.cycle.as_str(),
                b.loop_rate_hz,
                100.0 * b.bus_load_fraction,
                b.actuation_delay_s * 1e6,
                b.actuation_delay_source,
                pct(b.axes.first().and_then(|a| a.predicted_reduction_percent)),
                pct(b.axes.get(1).and_then(|a| a.predicted_reduction_percent)),
                pct(b.axes.first().and_then(|a| a.worst_reduction_percent)),
                pct(b.axes.get(1).and_then(|a| a.worst_reduction_percent)),
            );
        }
        None => {
            let _ = writeln!(
                s,
                "\nno candidate is stable on the whole mismatch screen with a prediction: retune the weights (docs/src/tuning.md)"
            );
        }
    }
}
