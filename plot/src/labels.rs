//! Legend text with numbers in it.

/// A legend entry with an RMS value, e.g. `passive, RMS 1.23 µm` (three significant
/// digits; `unit` as it should read, e.g. `µm`, `N`).
pub fn rms_label(name: &str, rms: f64, unit: &str) -> String {
    format!("{name}, RMS {} {unit}", significant(rms, 3))
}

/// `v` with `digits` significant digits in plain notation (`0.0123`, `1.23`, `1230`); very
/// large or small magnitudes in exponent notation.
pub fn significant(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".to_owned();
    }
    let magnitude = v.abs().log10().floor() as i32;
    if !(-4..6).contains(&magnitude) {
        return format!("{v:.*e}", digits.saturating_sub(1));
    }
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    format!("{v:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_labels_read_with_three_significant_digits() {
        assert_eq!(rms_label("passive", 1.2345, "µm"), "passive, RMS 1.23 µm");
        assert_eq!(
            rms_label("controlled", 0.008807, "µm"),
            "controlled, RMS 0.00881 µm"
        );
        assert_eq!(rms_label("force", 16.39, "N"), "force, RMS 16.4 N");
        assert_eq!(significant(1234.0, 3), "1234");
        assert_eq!(significant(0.0, 3), "0");
        assert_eq!(significant(1.5e-9, 3), "1.50e-9");
    }
}
