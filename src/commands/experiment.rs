//! `lathe-avc experiment --out FILE.csv [--duration-s] [--sample-rate-hz] [--seed]
//! [--noise] [--amplitude-m] [--excitation multisine|noise] [--overlap MU] [cutting and tool
//! options]`: writes a virtual orthogonal-cutting record with a known truth (see
//! [`crate::identify::experiment`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::cli_args::{check_output_file, output_file, positive_seconds};
use crate::config::MAX_FORCE_MODEL_STATES;
use crate::identify::IdentifyError;
use crate::identify::experiment::{Excitation, ExperimentConfig, run_experiment};

/// The arguments of `lathe-avc experiment`. Defaults are the paper's cut (section 5):
/// Al 6061, depth 0.4 mm, feed 0.05 mm/rev, 2200 rev/min, the ETREMA tool-actuator, 10 kHz,
/// taken from [`ExperimentConfig::default`] so that they are stated once.
#[derive(Debug, Clone, clap::Args)]
pub struct ExperimentArgs {
    /// Where to write the record: CSV with the header `time_s,displacement_m,force_N`
    /// (displacement positive into the workpiece, force pushing the tool out of the cut). Its
    /// directory must exist (checked before the experiment runs).
    #[arg(long, value_name = "FILE.csv", value_parser = output_file)]
    pub out: PathBuf,
    /// Length of the record, s (finite and > 0).
    #[arg(long = "duration-s", visible_alias = "duration", value_name = "SECONDS",
          default_value_t = ExperimentConfig::default().duration_s,
          value_parser = positive_seconds, allow_negative_numbers = true)]
    pub duration_s: f64,
    /// Sampling rate of the record, Hz (use the controller's loop rate, so that the
    /// identified model needs no resampling).
    #[arg(long, value_name = "HZ", default_value_t = ExperimentConfig::default().sample_rate_hz)]
    pub sample_rate_hz: f64,
    /// Seed of the excitation phases (or noise) and of the measurement noise.
    #[arg(long, value_name = "N", default_value_t = ExperimentConfig::default().seed)]
    pub seed: u64,
    /// Measurement noise: standard deviation as a fraction of each signal's standard
    /// deviation (dimensionless; 0.01 = 1 %).
    #[arg(long, value_name = "FRACTION", default_value_t = ExperimentConfig::default().noise)]
    pub noise: f64,
    /// Displacement excitation: `multisine` (random-phase harmonics of 5 Hz in the band) or
    /// `noise` (band-limited white noise).
    #[arg(long, value_name = "KIND", default_value = "multisine")]
    pub excitation: Excitation,
    /// RMS of the actuator's displacement excitation, m.
    #[arg(long, value_name = "M", default_value_t = ExperimentConfig::default().amplitude_m)]
    pub amplitude_m: f64,
    /// Lower edge of the excitation band, Hz.
    #[arg(long, value_name = "HZ", default_value_t = ExperimentConfig::default().band_low_hz)]
    pub band_low_hz: f64,
    /// Upper edge of the excitation band, Hz (below Nyquist).
    #[arg(long, value_name = "HZ", default_value_t = ExperimentConfig::default().band_high_hz)]
    pub band_high_hz: f64,
    /// Spindle speed, rev/min (sets the spindle period T of the regenerative term).
    #[arg(long, value_name = "RPM", default_value_t = ExperimentConfig::default().spindle_rpm)]
    pub spindle_rpm: f64,
    /// Depth of cut = width of cut b, mm.
    #[arg(long, value_name = "MM", default_value_t = ExperimentConfig::default().depth_mm)]
    pub depth_mm: f64,
    /// Feed per revolution = nominal chip thickness h0, mm.
    #[arg(long, value_name = "MM", default_value_t = ExperimentConfig::default().feed_mm)]
    pub feed_mm: f64,
    /// Kienzle specific cutting force k_c1.1 at h = b = 1 mm, N/mm^2. The default is the main
    /// (tangential) cutting force's for Al 6061; for a radial-axis model use the thrust
    /// force's, about 0.3-0.5 of it.
    #[arg(long = "kc11-n-per-mm2", value_name = "N_PER_MM2", default_value_t = ExperimentConfig::default().kc11_n_per_mm2)]
    pub kc11_n_per_mm2: f64,
    /// Kienzle exponent m_c (dimensionless, in [0, 1)): F = k_c1.1 b h^(1 - m_c).
    #[arg(long, value_name = "MC", default_value_t = ExperimentConfig::default().mc)]
    pub mc: f64,
    /// Regenerative overlap factor mu (dimensionless, in [0, 1]) of the chip thickness
    /// h = h0 + x(t) - mu x(t - T), T the spindle period. 0 (default): no regeneration, the
    /// force law the paper identifies at orders 4/4; its model goes straight into `design`.
    /// 1: a full-overlap plunge or face cut; identifying it needs `identify --input-lags` at
    /// the spindle period (printed), and the resulting model has ~T x sample rate states,
    /// more than the controller takes (`identify --out` refuses it).
    #[arg(long, value_name = "MU", default_value_t = ExperimentConfig::default().overlap)]
    pub overlap: f64,
    /// Moving mass of the tool-actuator assembly, kg.
    #[arg(long, value_name = "KG", default_value_t = ExperimentConfig::default().mass_kg)]
    pub mass_kg: f64,
    /// Actuator stiffness k, N/m.
    #[arg(long = "stiffness-n-per-m", value_name = "N_PER_M", default_value_t = ExperimentConfig::default().stiffness_n_per_m)]
    pub stiffness_n_per_m: f64,
    /// Actuator damping b, kg/s (= N s/m).
    #[arg(long, value_name = "KG_PER_S", default_value_t = ExperimentConfig::default().damping_kg_per_s)]
    pub damping_kg_per_s: f64,
    /// Feed the cutting force back into the tool dynamics (with --overlap > 0 and the
    /// default damping this chatters).
    #[arg(long)]
    pub force_feedback: bool,
    /// Integration (RK4) steps per output sample.
    #[arg(long, value_name = "N", default_value_t = ExperimentConfig::default().oversample)]
    pub oversample: usize,
    /// Simulated time discarded before the record (transients), s.
    #[arg(long, value_name = "SECONDS", default_value_t = ExperimentConfig::default().warmup_s)]
    pub warmup_s: f64,
}

impl ExperimentArgs {
    /// The experiment the flags describe. [`ExperimentConfig`] is the numerics' own type (it
    /// knows nothing of a command line), so the flags are mapped onto it here, once.
    pub fn experiment_config(&self) -> ExperimentConfig {
        let c = self;
        ExperimentConfig {
            duration_s: c.duration_s,
            sample_rate_hz: c.sample_rate_hz,
            seed: c.seed,
            noise: c.noise,
            excitation: c.excitation,
            amplitude_m: c.amplitude_m,
            band_low_hz: c.band_low_hz,
            band_high_hz: c.band_high_hz,
            spindle_rpm: c.spindle_rpm,
            depth_mm: c.depth_mm,
            feed_mm: c.feed_mm,
            kc11_n_per_mm2: c.kc11_n_per_mm2,
            mc: c.mc,
            overlap: c.overlap,
            mass_kg: c.mass_kg,
            stiffness_n_per_m: c.stiffness_n_per_m,
            damping_kg_per_s: c.damping_kg_per_s,
            force_feedback: c.force_feedback,
            oversample: c.oversample,
            warmup_s: c.warmup_s,
        }
    }
}

/// Runs `lathe-avc experiment`; returns what to print.
pub fn run(args: &ExperimentArgs) -> Result<String, IdentifyError> {
    write_record(&args.out, &args.experiment_config())
}

/// Runs the experiment `c`, writes its record to `out` as CSV, returns a summary with the
/// ground truth. The output file is checked before the experiment runs.
pub fn write_record(out: &Path, c: &ExperimentConfig) -> Result<String, IdentifyError> {
    check_output_file(out).map_err(|e| IdentifyError::InvalidOption(format!("--out: {e}")))?;
    let record = run_experiment(c)?;
    std::fs::write(out, record.data.to_csv_string()).map_err(|source| IdentifyError::Io {
        what: "writing",
        path: out.to_path_buf(),
        source,
    })?;
    let t = &record.truth;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "wrote {} ({} samples at {} Hz, seed {})",
        out.display(),
        record.data.len(),
        c.sample_rate_hz,
        c.seed
    );
    let _ = writeln!(
        s,
        "ground truth: Kienzle F = {} N/mm^2 * {} mm * h^(1-{}), h = {} mm + x(t) - {} x(t - T)",
        c.kc11_n_per_mm2, c.depth_mm, c.mc, c.feed_mm, c.overlap
    );
    let _ = writeln!(
        s,
        "  static force {:.4} N, cutting stiffness dF/dh {:.6e} N/m, static stiffness (1 - mu) dF/dh {:.6e} N/m",
        t.static_force_n, t.cutting_stiffness_n_per_m, t.static_stiffness_n_per_m
    );
    let _ = writeln!(
        s,
        "  spindle period {:.6} s = {:.3} samples (regenerative lag); tool {:.1} Hz, zeta {:.5}",
        t.spindle_period_s, t.spindle_period_samples, t.natural_frequency_hz, t.damping_ratio
    );
    let _ = writeln!(
        s,
        "  out of cut {:.2} % of samples; force feedback {}",
        100.0 * t.out_of_cut_fraction,
        c.force_feedback
    );
    if c.overlap > 0.0 {
        let lag = t.spindle_period_samples.floor() as usize;
        let _ = writeln!(
            s,
            "hint: overlap {} makes the force depend on x(t - T): identify with --input-lags {}..{} to reach the \
             regenerative term; that model has {} states, more than the {MAX_FORCE_MODEL_STATES} the controller \
             supports, so it is for analysis only (identify --out refuses it)",
            c.overlap,
            lag.saturating_sub(1),
            lag + 2,
            lag + 2
        );
    }
    Ok(s)
}
