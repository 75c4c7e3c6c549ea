//! `lathe-avc microhardness`: the sample mean variance of eq. 17 for one set of cutting
//! parameters, and the cutting-force scatter it causes.
//!
//! Inputs are in workshop units (mm, µm, HV, N, rev/min); the output names carry SI units.
//! The flags ([`MicrohardnessArgs`]) are optional overrides of the configuration; resolved
//! against it they give the [`MicrohardnessInputs`] the computation takes.

use serde::Serialize;

use crate::cli_args::ConfigArg;
use crate::config::{ConfigError, CorrelationKind};
use lathe_design::microhardness::{
    self, Correlation, MicrohardnessError, SampleGeometry, force_sigma_n, sample_hold_time_s,
    sample_sigma_hv, variance_ratio,
};

/// `microhardness` arguments (workshop units). The cutting conditions and the hardness
/// statistics come from the `[cutting]` and `[microhardness]` tables of `--config` (default: the
/// embedded configs/sim.toml); each flag overrides its key.
#[derive(Debug, Clone, clap::Args)]
pub struct MicrohardnessArgs {
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// Workpiece diameter D, mm (default: cutting.workpiece_diameter_mm).
    #[arg(long, value_name = "MM")]
    pub diameter_mm: Option<f64>,
    /// Feed f, mm per revolution (default: cutting.feed_mm_per_rev).
    #[arg(long, value_name = "MM")]
    pub feed_mm: Option<f64>,
    /// Depth of cut d, mm (default: cutting.depth_of_cut_mm).
    #[arg(long, value_name = "MM")]
    pub depth_mm: Option<f64>,
    /// Samples per revolution n_s (default: microhardness.samples_per_rev).
    #[arg(long, value_name = "N")]
    pub samples_per_rev: Option<u32>,
    /// Correlation coefficient function rho(r): exponential or gaussian (default:
    /// microhardness.correlation).
    #[arg(long)]
    pub correlation: Option<Correlation>,
    /// Correlation length L, µm (default: microhardness.correlation_length_um).
    #[arg(long, value_name = "UM")]
    pub correlation_length_um: Option<f64>,
    /// Population standard deviation sigma_a, HV (gives sigma_s in HV; default:
    /// microhardness.sigma_hv).
    #[arg(long, value_name = "HV")]
    pub sigma_hv: Option<f64>,
    /// Population mean mu_a, HV (with sigma_a: the relative force variation; default:
    /// microhardness.mean_hv).
    #[arg(long, value_name = "HV")]
    pub mean_hv: Option<f64>,
    /// Static cutting force, N (gives the force standard deviation in N; no default: the
    /// configuration has one per axis).
    #[arg(long = "static-force-n", value_name = "N")]
    pub static_force_n: Option<f64>,
    /// Spindle speed, rev/min (gives the time one sample is under the tool; default:
    /// cutting.spindle_speed_rpm).
    #[arg(long, value_name = "RPM")]
    pub spindle_rpm: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

impl MicrohardnessArgs {
    /// The inputs of the computation: the configuration's values, overridden by the flags
    /// given.
    pub fn resolve(&self) -> Result<MicrohardnessInputs, ConfigError> {
        let loaded = self.config.load()?;
        let (c, m) = (&loaded.config.cutting, &loaded.config.microhardness);
        let correlation = match m.correlation {
            CorrelationKind::Exponential => Correlation::Exponential,
            CorrelationKind::Gaussian => Correlation::Gaussian,
        };
        Ok(MicrohardnessInputs {
            diameter_mm: self.diameter_mm.unwrap_or(c.workpiece_diameter_mm),
            feed_mm: self.feed_mm.unwrap_or(c.feed_mm_per_rev),
            depth_mm: self.depth_mm.unwrap_or(c.depth_of_cut_mm),
            samples_per_rev: self.samples_per_rev.unwrap_or(m.samples_per_rev),
            correlation: self.correlation.unwrap_or(correlation),
            correlation_length_um: self
                .correlation_length_um
                .unwrap_or(m.correlation_length_um),
            sigma_hv: Some(self.sigma_hv.unwrap_or(m.sigma_hv)),
            mean_hv: Some(self.mean_hv.unwrap_or(m.mean_hv)),
            static_force_n: self.static_force_n,
            spindle_rpm: Some(self.spindle_rpm.unwrap_or(c.spindle_speed_rpm)),
        })
    }
}

/// The cutting conditions and hardness statistics the report is computed from (the flags
/// resolved against the configuration).
#[derive(Debug, Clone, PartialEq)]
pub struct MicrohardnessInputs {
    /// Workpiece diameter `D` (mm).
    pub diameter_mm: f64,
    /// Feed per revolution `f` (mm).
    pub feed_mm: f64,
    /// Depth of cut `d` (mm).
    pub depth_mm: f64,
    /// Samples per revolution `n_s`.
    pub samples_per_rev: u32,
    /// Correlation coefficient function of the hardness field.
    pub correlation: Correlation,
    /// Correlation length `L` (um).
    pub correlation_length_um: f64,
    /// Point-to-point hardness standard deviation `sigma_a` (HV).
    pub sigma_hv: Option<f64>,
    /// Mean hardness `mu_a` (HV).
    pub mean_hv: Option<f64>,
    /// Static cutting force (N); with `sigma_hv` and `mean_hv` gives the force scatter in N.
    pub static_force_n: Option<f64>,
    /// Spindle speed (rev/min); gives the time the tool spends in one sample.
    pub spindle_rpm: Option<f64>,
}

/// What the command computes; absent values are `null` in JSON and left out of the text.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MicrohardnessReport {
    /// Correlation function used.
    pub correlation: Correlation,
    /// Correlation length (m).
    pub correlation_length_m: f64,
    /// Samples per revolution.
    pub samples_per_rev: u32,
    /// Circumferential sample length `pi D / n_s` (m).
    pub sample_length_m: f64,
    /// Sample volume `pi D f d / n_s` (m^3).
    pub sample_volume_m3: f64,
    /// `sigma_s^2 / sigma_a^2` (eq. 16).
    pub variance_ratio: f64,
    /// Standard deviation of the sample mean hardness (HV).
    pub sigma_s_hv: Option<f64>,
    /// `100 sigma_s / mu_a`: relative standard deviation of the cutting force (%).
    pub force_variation_percent: Option<f64>,
    /// Standard deviation of the cutting force (N).
    #[serde(rename = "force_sigma_N")]
    pub force_sigma_n: Option<f64>,
    /// Time the tool spends in one sample, `60 / (rpm n_s)` (s).
    pub hold_time_s: Option<f64>,
}

/// Runs the command: returns the text (or JSON) to print.
pub fn run(args: &MicrohardnessArgs) -> Result<String, Box<dyn std::error::Error>> {
    Ok(report(&args.resolve()?, args.json)?)
}

/// The report on `inputs` as text, or as JSON when `json`.
pub fn report(inputs: &MicrohardnessInputs, json: bool) -> Result<String, MicrohardnessError> {
    let report = compute(inputs)?;
    if json {
        // Serialising plain numbers and options cannot fail; fall back to text if it did.
        if let Ok(text) = serde_json::to_string_pretty(&report) {
            return Ok(text + "\n");
        }
    }
    Ok(render_text(&report))
}

/// Computes the report from the arguments, validating them first.
pub fn compute(args: &MicrohardnessInputs) -> Result<MicrohardnessReport, MicrohardnessError> {
    check_companions(args)?;
    let geom = SampleGeometry::from_cutting(
        mm_to_m("diameter_mm", args.diameter_mm)?,
        mm_to_m("feed_mm", args.feed_mm)?,
        mm_to_m("depth_mm", args.depth_mm)?,
        args.samples_per_rev,
    )?;
    let l_m =
        microhardness::positive("correlation_length_um", "µm", args.correlation_length_um)? / 1e6;
    let ratio = variance_ratio(&geom, args.correlation, l_m)?;
    let sigma_s_hv = args
        .sigma_hv
        .map(|s| {
            microhardness::non_negative("sigma_hv", "HV", s).and_then(|s| sample_sigma_hv(s, ratio))
        })
        .transpose()?;
    if let Some(m) = args.mean_hv {
        microhardness::positive("mean_hv", "HV", m)?;
    }
    if let Some(f) = args.static_force_n {
        microhardness::non_negative("static_force_n", "N", f)?;
    }
    let force_variation_percent = match (sigma_s_hv, args.mean_hv) {
        (Some(s), Some(m)) => Some(100.0 * force_sigma_n(1.0, s, m)?),
        _ => None,
    };
    let force_sigma_n = match (sigma_s_hv, args.mean_hv, args.static_force_n) {
        (Some(s), Some(m), Some(f)) => Some(force_sigma_n(f, s, m)?),
        _ => None,
    };
    let hold_time_s = args
        .spindle_rpm
        .map(|rpm| sample_hold_time_s(rpm, args.samples_per_rev))
        .transpose()?;
    Ok(MicrohardnessReport {
        correlation: args.correlation,
        correlation_length_m: l_m,
        samples_per_rev: args.samples_per_rev,
        sample_length_m: geom.length_m,
        sample_volume_m3: geom.volume_m3(),
        variance_ratio: ratio,
        sigma_s_hv,
        force_variation_percent,
        force_sigma_n,
        hold_time_s,
    })
}

/// Refuses options that would otherwise be silently ignored.
fn check_companions(args: &MicrohardnessInputs) -> Result<(), MicrohardnessError> {
    if args.mean_hv.is_some() && args.sigma_hv.is_none() {
        return Err(MicrohardnessError::MissingCompanion {
            name: "mean_hv",
            requires: "sigma_hv",
        });
    }
    if args.static_force_n.is_some() && (args.sigma_hv.is_none() || args.mean_hv.is_none()) {
        return Err(MicrohardnessError::MissingCompanion {
            name: "static_force_n",
            requires: "sigma_hv and mean_hv",
        });
    }
    Ok(())
}

/// Converts a positive length in mm to m, naming the parameter if it is not positive.
fn mm_to_m(name: &'static str, value_mm: f64) -> Result<f64, MicrohardnessError> {
    Ok(microhardness::positive(name, "mm", value_mm)? / 1e3)
}

/// `key = value` lines, one per computed quantity.
fn render_text(r: &MicrohardnessReport) -> String {
    let mut lines = vec![
        format!(
            "correlation = {} (L = {:.4e} m)",
            r.correlation, r.correlation_length_m
        ),
        format!("samples_per_rev = {}", r.samples_per_rev),
        format!("sample_length_m = {:.6e}", r.sample_length_m),
        format!("sample_volume_m3 = {:.6e}", r.sample_volume_m3),
        format!("variance_ratio = {:.6e}", r.variance_ratio),
    ];
    let optional = [
        ("sigma_s_hv", r.sigma_s_hv),
        ("force_variation_percent", r.force_variation_percent),
        ("force_sigma_N", r.force_sigma_n),
        ("hold_time_s", r.hold_time_s),
    ];
    for (key, value) in optional {
        if let Some(v) = value {
            lines.push(format!("{key} = {v:.6e}"));
        }
    }
    lines.join("\n") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_inputs() -> MicrohardnessInputs {
        MicrohardnessInputs {
            diameter_mm: 50.0,
            feed_mm: 0.05,
            depth_mm: 0.4,
            samples_per_rev: 60,
            correlation: Correlation::Exponential,
            correlation_length_um: 50.0,
            sigma_hv: Some(5.0),
            mean_hv: Some(107.0),
            static_force_n: Some(100.0),
            spindle_rpm: Some(2200.0),
        }
    }

    #[test]
    fn text_names_every_given_quantity() {
        let text = report(&paper_inputs(), false).expect("valid arguments");
        for key in [
            "variance_ratio = ",
            "sigma_s_hv = ",
            "force_variation_percent = ",
            "force_sigma_N = ",
            "hold_time_s = ",
        ] {
            assert!(text.contains(key), "{key} missing from\n{text}");
        }
    }

    #[test]
    fn json_has_unit_keys_and_consistent_values() {
        let text = report(&paper_inputs(), true).expect("valid arguments");
        let v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        let ratio = v["variance_ratio"].as_f64().expect("ratio");
        let sigma_s = v["sigma_s_hv"].as_f64().expect("sigma_s");
        assert!((sigma_s - 5.0 * ratio.sqrt()).abs() < 1e-12);
        let pct = v["force_variation_percent"].as_f64().expect("percent");
        assert!((pct - 100.0 * sigma_s / 107.0).abs() < 1e-12);
        let f = v["force_sigma_N"].as_f64().expect("force");
        assert!((f - 100.0 * sigma_s / 107.0).abs() < 1e-12);
        let hold = v["hold_time_s"].as_f64().expect("hold");
        assert!((hold - 60.0 / (2200.0 * 60.0)).abs() < 1e-15);
        let len = v["sample_length_m"].as_f64().expect("length");
        assert!((len - std::f64::consts::PI * 0.05 / 60.0).abs() < 1e-15);
        assert!(v["sample_volume_m3"].as_f64().is_some());
    }

    #[test]
    fn absent_options_are_null_in_json_and_absent_in_text() {
        let inputs = MicrohardnessInputs {
            sigma_hv: None,
            mean_hv: None,
            static_force_n: None,
            spindle_rpm: None,
            ..paper_inputs()
        };
        let text = report(&inputs, false).expect("valid");
        assert!(!text.contains("sigma_s_hv"));
        let json = report(&inputs, true).expect("valid");
        let v: serde_json::Value = serde_json::from_str(&json).expect("json");
        assert!(v["sigma_s_hv"].is_null() && v["force_sigma_N"].is_null());
    }

    #[test]
    fn bad_inputs_name_parameter_and_unit() {
        let err = report(
            &MicrohardnessInputs {
                feed_mm: -1.0,
                ..paper_inputs()
            },
            false,
        )
        .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("feed_mm") && msg.contains("mm"), "{msg}");
        let err = report(
            &MicrohardnessInputs {
                correlation_length_um: f64::NAN,
                ..paper_inputs()
            },
            false,
        )
        .unwrap_err();
        assert!(err.to_string().contains("correlation_length_um"), "{err}");
        let err = report(
            &MicrohardnessInputs {
                samples_per_rev: 0,
                ..paper_inputs()
            },
            false,
        )
        .unwrap_err();
        assert!(err.to_string().contains("samples_per_rev"), "{err}");
        let err = report(
            &MicrohardnessInputs {
                spindle_rpm: Some(0.0),
                ..paper_inputs()
            },
            false,
        )
        .unwrap_err();
        assert!(err.to_string().contains("rev/min"), "{err}");
    }

    #[test]
    fn lone_options_are_refused_not_ignored() {
        let err = report(
            &MicrohardnessInputs {
                sigma_hv: None,
                ..paper_inputs()
            },
            false,
        )
        .unwrap_err();
        assert!(matches!(
            err,
            MicrohardnessError::MissingCompanion {
                name: "mean_hv",
                ..
            }
        ));
        let err = report(
            &MicrohardnessInputs {
                mean_hv: None,
                ..paper_inputs()
            },
            false,
        )
        .unwrap_err();
        assert!(matches!(
            err,
            MicrohardnessError::MissingCompanion {
                name: "static_force_n",
                ..
            }
        ));
    }
}
