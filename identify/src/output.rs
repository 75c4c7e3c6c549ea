//! The cutting-force model file: the `[force model]` keys the controller config reads.
//!
//! Top-level keys: `sample_rate_hz`, `a`, `b`, `c`, `d`, `output_scale`, plus the
//! operating point `static_force_N` and `mean_displacement_m` (the model is the DYNAMIC
//! force in deviation variables: `f - static_force_N = output_scale (C X + D (x -
//! mean_displacement_m))`). Comments say how the model was identified.

use std::fmt::Write as _;

use super::error::IdentifyError;
use super::linear::LinearModel;

/// Provenance written as comments at the top of the model file.
#[derive(Debug, Clone)]
pub struct Provenance {
    /// Model kind and orders (one line).
    pub description: String,
    /// The data file.
    pub data_file: String,
    /// Fit (%) on the validation part, simulated output.
    pub fit_percent: f64,
    /// Sampling rate of the data (Hz).
    pub sample_rate_hz: f64,
    /// Mean force of the estimation data (N).
    pub static_force_n: f64,
    /// Mean displacement of the estimation data (m).
    pub mean_displacement_m: f64,
}

/// The model file text (TOML).
pub fn model_toml(model: &LinearModel, prov: &Provenance) -> Result<String, IdentifyError> {
    let all_finite = model
        .a
        .iter()
        .chain(model.b.iter())
        .chain(model.c.iter())
        .all(|v| v.is_finite())
        && model.d.is_finite();
    if !all_finite {
        return Err(IdentifyError::Fit {
            model: "linearization",
            message: "the linearized model has non-finite entries".into(),
        });
    }
    let mut s = String::new();
    header_comments(&mut s, model, prov);
    let _ = writeln!(s, "sample_rate_hz = {:?}", prov.sample_rate_hz);
    let _ = writeln!(
        s,
        "a = {}",
        matrix(model.a.row_iter().map(|r| r.iter().copied().collect()))
    );
    let _ = writeln!(s, "b = {}", matrix(model.b.iter().map(|v| vec![*v])));
    let _ = writeln!(
        s,
        "c = {}",
        matrix(std::iter::once(model.c.iter().copied().collect()))
    );
    let _ = writeln!(s, "d = [[{:?}]]", model.d);
    let _ = writeln!(s, "output_scale = {:?}", model.output_scale);
    let _ = writeln!(
        s,
        "# operating point (extra keys): the model above is about it"
    );
    let _ = writeln!(s, "static_force_N = {:?}", prov.static_force_n);
    let _ = writeln!(s, "mean_displacement_m = {:?}", prov.mean_displacement_m);
    Ok(s)
}

fn header_comments(s: &mut String, model: &LinearModel, prov: &Provenance) {
    let _ = writeln!(
        s,
        "# Cutting-force model identified by `lathe-avc identify` on {}",
        today_utc()
    );
    let _ = writeln!(s, "# model: {}", prov.description);
    let _ = writeln!(s, "# data: {}", prov.data_file);
    let _ = writeln!(
        s,
        "# fit on held-out data (simulated output, MATLAB compare): {:.2} %",
        prov.fit_percent
    );
    let _ = writeln!(
        s,
        "# linearized at the operating point (mean regressor), {} states,",
        model.order()
    );
    let _ = writeln!(
        s,
        "# discrete time, one step = 1/sample_rate_hz, scaled companion form (eq. 28):"
    );
    let _ = writeln!(
        s,
        "#   X(t+1) = a X(t) + b x(t),  f(t) = output_scale * (c X(t) + d x(t))"
    );
    let _ = writeln!(
        s,
        "# units: input x = tool displacement deviation (m), output f = dynamic"
    );
    let _ = writeln!(
        s,
        "# cutting force deviation (N); d in N/m. Deviation variables: the static"
    );
    let _ = writeln!(
        s,
        "# force static_force_N and the mean displacement mean_displacement_m are removed."
    );
}

fn matrix(rows: impl Iterator<Item = Vec<f64>>) -> String {
    let rows: Vec<String> = rows
        .map(|r| {
            // `+ 0.0` turns -0.0 (from negated zero coefficients) into 0.0.
            let cells: Vec<String> = r.iter().map(|v| format!("{:?}", v + 0.0)).collect();
            format!("[{}]", cells.join(", "))
        })
        .collect();
    if rows.len() <= 1 {
        format!("[{}]", rows.join(", "))
    } else {
        format!("[\n  {},\n]", rows.join(",\n  "))
    }
}

/// Today's date (UTC) as `YYYY-MM-DD`, from the system clock (civil-from-days).
pub fn today_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}
