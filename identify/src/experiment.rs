//! A virtual orthogonal-cutting experiment with a known ground truth.
//!
//! Sign convention: the product's (the probe, the controller and the simulated lathe):
//! the tool displacement `x` is positive INTO the workpiece (a deeper cut), and the cutting
//! force `F >= 0` pushes the tool out of the cut. So the identified force model has a
//! positive static stiffness, as `[axes.<name>.force_model]` expects.
//!
//! * Tool-actuator: `m x'' + b x' + k x = k u(t) [- F(t)]`, `u` the actuator's displacement
//!   excitation (multisine or band-limited noise). Defaults: the paper's `m = 0.53 kg`,
//!   `k = 14.6e6 N/m`, `b = 10 kg/s` (eq. 25, section 5).
//! * Cutting force (Kienzle): `F = k_c1.1 b h^(1 - m_c)` with width of cut `b` (mm) = depth
//!   of cut and chip thickness `h` (mm) `= h0 + x(t) - mu x(t - T)`, `h0` = feed per
//!   revolution; `F = 0` out of cut (`h <= 0`).
//! * Regeneration: `mu` in [0, 1] is the overlap factor, the part of the chip width cut over
//!   the surface left one spindle period `T` ago (`x(t - T)`; ~272.7 samples at 2200 rev/min
//!   and 10 kHz). Default `mu = 0`, no regeneration: the chip thickness is set by the feed
//!   and the current displacement only. That is the force law the paper's pipeline assumes
//!   (NARX with tau = mu = 4, eq. 22, linearized to the 4 states of eq. 28), so the default
//!   record identifies at the paper's orders and its model goes straight into `design`.
//!   `mu = 1` is a full-overlap cut (plunge or face turning, where each revolution cuts the
//!   whole previous surface). Its force depends on `x(t - T)`, which no low-order model
//!   reaches: the paper's orders then fit only ~30 %; identifying it needs input lags at the
//!   spindle period (`identify --input-lags 271..274`), and the linearized model then has
//!   ~274 states, far beyond the at most
//!   `MAX_FORCE_MODEL_STATES` (the app configuration's) force-model states the
//!   fixed-size controller takes, so it cannot be used without a model reduction (which this
//!   crate does not do; `identify --out` refuses it). In longitudinal turning with a feed
//!   per revolution smaller than the insert's edge, `mu` lies between.
//! * Measurement: `x` and `F` sampled at `sample_rate_hz` with additive Gaussian noise.
//!
//! Material defaults for Al 6061 (ISO group N): `k_c1.1 = 700 N/mm^2`, `m_c = 0.23`
//! (specific cutting force at h = b = 1 mm, 0 deg rake; the ISO-N/6061-T6 value tabulated in
//! machining-data references that cite Sandvik Coromant and Kennametal data; Sandvik
//! Coromant defines kc1 for a 0 deg rake, as the paper's tool has).
//!
//! The cutting force is NOT fed back into the tool dynamics by default, so that the
//! displacement is the excitation's alone whatever `mu` is: with `mu > 0` and the paper's
//! damping (zeta = 0.0018) the regenerative loop is unstable at these conditions (cutting
//! stiffness ~4.3e5 N/m against the chatter-free limit `2 k zeta (1 + zeta) / mu`
//! ~ 5.3e4 N/m / mu), so the closed loop chatters into the out-of-cut nonlinearity.
//! `force_feedback = true` turns it on (stable with `mu = 0`: the cut only stiffens the
//! tool). Everything is deterministic in `seed`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::data::IoData;
use super::error::IdentifyError;
use super::regress::mean_std;

/// Kind of displacement excitation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Excitation {
    /// Random-phase multisine, harmonics of 5 Hz in the band.
    Multisine,
    /// White noise band-limited by a 1st-order high-pass and a 2nd-order low-pass.
    FilteredNoise,
}

impl std::str::FromStr for Excitation {
    type Err = IdentifyError;
    /// `multisine` or `noise` (`filtered-noise`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "multisine" => Ok(Excitation::Multisine),
            "noise" | "filtered-noise" => Ok(Excitation::FilteredNoise),
            other => Err(IdentifyError::InvalidOption(format!(
                "unknown excitation `{other}` (expected multisine or noise)"
            ))),
        }
    }
}

/// Parameters of the virtual experiment (SI units unless the name says otherwise).
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentConfig {
    /// Length of the record (s).
    pub duration_s: f64,
    /// Sampling rate of the record (Hz).
    pub sample_rate_hz: f64,
    /// RNG seed (phases / noise excitation, measurement noise).
    pub seed: u64,
    /// Measurement noise std as a fraction of each signal's std.
    pub noise: f64,
    /// Excitation kind.
    pub excitation: Excitation,
    /// RMS of the displacement excitation `u` (m).
    pub amplitude_m: f64,
    /// Lower band edge of the excitation (Hz).
    pub band_low_hz: f64,
    /// Upper band edge of the excitation (Hz).
    pub band_high_hz: f64,
    /// Spindle speed (rev/min).
    pub spindle_rpm: f64,
    /// Depth of cut = width of cut `b` (mm).
    pub depth_mm: f64,
    /// Feed per revolution = nominal chip thickness `h0` (mm).
    pub feed_mm: f64,
    /// Kienzle specific cutting force at h = b = 1 mm (N/mm^2).
    pub kc11_n_per_mm2: f64,
    /// Kienzle exponent.
    pub mc: f64,
    /// Overlap factor `mu` of the regenerative chip thickness `h0 + x(t) - mu x(t - T)`
    /// (dimensionless, 0..=1; 0 = no regeneration, 1 = full overlap; see the module doc).
    pub overlap: f64,
    /// Moving mass (kg).
    pub mass_kg: f64,
    /// Actuator stiffness (N/m).
    pub stiffness_n_per_m: f64,
    /// Actuator damping (kg/s).
    pub damping_kg_per_s: f64,
    /// Feed the cutting force back into the tool dynamics.
    pub force_feedback: bool,
    /// Integration steps per output sample.
    pub oversample: usize,
    /// Simulated time discarded before the record (s).
    pub warmup_s: f64,
}

impl Default for ExperimentConfig {
    /// Section 5's cut: Al 6061, depth 0.4 mm, feed 0.05 mm/rev, 2200 rpm, 10 kHz.
    fn default() -> Self {
        Self {
            duration_s: 1.0,
            sample_rate_hz: 10_000.0,
            seed: 1,
            noise: 0.01,
            excitation: Excitation::Multisine,
            amplitude_m: 5e-6,
            band_low_hz: 10.0,
            band_high_hz: 400.0,
            spindle_rpm: 2200.0,
            depth_mm: 0.4,
            feed_mm: 0.05,
            kc11_n_per_mm2: 700.0,
            mc: 0.23,
            overlap: 0.0,
            mass_kg: 0.53,
            stiffness_n_per_m: 14.6e6,
            damping_kg_per_s: 10.0,
            force_feedback: false,
            oversample: 8,
            warmup_s: 0.5,
        }
    }
}

/// Analytic facts about the simulated process, to compare identified models against.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// Kienzle force at the nominal chip thickness (N).
    pub static_force_n: f64,
    /// `dF/dh` at `h0` (N/m): the force law's gain to `+x(t)` (and `-mu` times it to
    /// `x(t - T)`).
    pub cutting_stiffness_n_per_m: f64,
    /// The overlap factor `mu` of the record.
    pub overlap: f64,
    /// Force per metre of a steady displacement, `(1 - mu) dF/dh` (N/m): what an
    /// identified model's static gain (its `dc_gain`, the `check` command's "static
    /// stiffness") should come out as.
    pub static_stiffness_n_per_m: f64,
    /// Spindle period (s).
    pub spindle_period_s: f64,
    /// Spindle period in samples (not an integer in general).
    pub spindle_period_samples: f64,
    /// Tool natural frequency (Hz).
    pub natural_frequency_hz: f64,
    /// Tool damping ratio.
    pub damping_ratio: f64,
    /// Fraction of samples with the tool out of cut (h <= 0).
    pub out_of_cut_fraction: f64,
}

/// The record and its truth.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentRecord {
    /// Measured (noisy) displacement and force.
    pub data: IoData,
    /// The known truth.
    pub truth: GroundTruth,
}

impl ExperimentConfig {
    fn validate(&self) -> Result<(), IdentifyError> {
        let positive = [
            ("--duration-s", self.duration_s),
            ("--sample-rate-hz", self.sample_rate_hz),
            ("--spindle-rpm", self.spindle_rpm),
            ("--depth-mm", self.depth_mm),
            ("--feed-mm", self.feed_mm),
            ("--kc11-n-per-mm2", self.kc11_n_per_mm2),
            ("--mass-kg", self.mass_kg),
            ("--stiffness-n-per-m", self.stiffness_n_per_m),
            ("--band-high-hz", self.band_high_hz),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(IdentifyError::InvalidOption(format!(
                    "{name} must be > 0, got {v}"
                )));
            }
        }
        let checks = [
            (
                self.noise >= 0.0 && self.noise.is_finite(),
                "--noise must be >= 0 (a fraction of each signal's std)",
            ),
            (
                self.amplitude_m >= 0.0 && self.amplitude_m.is_finite(),
                "--amplitude-m must be >= 0 m",
            ),
            (self.mc >= 0.0 && self.mc < 1.0, "--mc must be in [0, 1)"),
            (
                (0.0..=1.0).contains(&self.overlap),
                "--overlap (mu) must be in [0, 1]: 0 = no regeneration, 1 = full overlap",
            ),
            (
                self.damping_kg_per_s >= 0.0 && self.damping_kg_per_s.is_finite(),
                "--damping-kg-per-s must be >= 0",
            ),
            (
                self.band_low_hz >= 0.0 && self.band_low_hz < self.band_high_hz,
                "need 0 <= --band-low-hz < --band-high-hz",
            ),
            (
                self.band_high_hz < 0.5 * self.sample_rate_hz,
                "--band-high-hz must be below Nyquist (half of --sample-rate-hz)",
            ),
            (self.oversample >= 1, "--oversample must be >= 1"),
            (
                self.warmup_s >= 0.0 && self.warmup_s.is_finite(),
                "--warmup-s must be >= 0 s",
            ),
        ];
        let rows = (self.duration_s * self.sample_rate_hz).round();
        if rows < super::data::MIN_ROWS as f64 {
            return Err(IdentifyError::InvalidOption(format!(
                "--duration-s x --sample-rate-hz gives {rows} samples, at least {} are needed",
                super::data::MIN_ROWS
            )));
        }
        for (ok, msg) in checks {
            if !ok {
                return Err(IdentifyError::InvalidOption(msg.into()));
            }
        }
        Ok(())
    }

    /// Kienzle force (N) for chip thickness `h_m` (m); 0 out of cut.
    pub fn kienzle_force_n(&self, h_m: f64) -> f64 {
        let h_mm = h_m * 1e3;
        if h_mm <= 0.0 {
            0.0
        } else {
            self.kc11_n_per_mm2 * self.depth_mm * h_mm.powf(1.0 - self.mc)
        }
    }

    /// The analytic truth (all but the out-of-cut fraction).
    pub fn truth(&self) -> GroundTruth {
        let static_force_n = self.kienzle_force_n(self.feed_mm * 1e-3);
        let stiffness = (1.0 - self.mc) * static_force_n / self.feed_mm * 1e3;
        let wn = (self.stiffness_n_per_m / self.mass_kg).sqrt();
        let period = 60.0 / self.spindle_rpm;
        GroundTruth {
            static_force_n,
            cutting_stiffness_n_per_m: stiffness,
            overlap: self.overlap,
            static_stiffness_n_per_m: (1.0 - self.overlap) * stiffness,
            spindle_period_s: period,
            spindle_period_samples: period * self.sample_rate_hz,
            natural_frequency_hz: wn / (2.0 * std::f64::consts::PI),
            damping_ratio: self.damping_kg_per_s
                / (2.0 * (self.stiffness_n_per_m * self.mass_kg).sqrt()),
            out_of_cut_fraction: 0.0,
        }
    }
}

/// The excitation `u(t)` (m), evaluable at any time of the simulation.
enum Signal {
    Multisine {
        amp: f64,
        freqs: Vec<f64>,
        phases: Vec<f64>,
    },
    Sampled {
        dt: f64,
        values: Vec<f64>,
    },
}

impl Signal {
    fn at(&self, t: f64) -> f64 {
        match self {
            Signal::Multisine { amp, freqs, phases } => {
                let w = 2.0 * std::f64::consts::PI * t;
                amp * freqs
                    .iter()
                    .zip(phases)
                    .map(|(f, p)| (w * f + p).sin())
                    .sum::<f64>()
            }
            Signal::Sampled { dt, values } => {
                let i = ((t / dt) as usize).min(values.len().saturating_sub(1));
                values.get(i).copied().unwrap_or(0.0)
            }
        }
    }
}

fn make_excitation(cfg: &ExperimentConfig, rng: &mut ChaCha8Rng, steps: usize, dt: f64) -> Signal {
    match cfg.excitation {
        Excitation::Multisine => {
            let f0 = 5.0;
            let k_lo = (cfg.band_low_hz / f0).ceil().max(1.0) as usize;
            let k_hi = (cfg.band_high_hz / f0).floor() as usize;
            let freqs: Vec<f64> = (k_lo..=k_hi.max(k_lo)).map(|k| k as f64 * f0).collect();
            let phases = freqs
                .iter()
                .map(|_| rng.random::<f64>() * 2.0 * std::f64::consts::PI)
                .collect();
            let amp = cfg.amplitude_m * (2.0 / freqs.len() as f64).sqrt();
            Signal::Multisine { amp, freqs, phases }
        }
        Excitation::FilteredNoise => {
            let raw: Vec<f64> = (0..steps).map(|_| rng.sample(StandardNormal)).collect();
            let values = band_limit(&raw, dt, cfg.band_low_hz, cfg.band_high_hz);
            let (_, sd) = mean_std(&values);
            let g = if sd > 0.0 { cfg.amplitude_m / sd } else { 0.0 };
            Signal::Sampled {
                dt,
                values: values.iter().map(|v| v * g).collect(),
            }
        }
    }
}

/// 1st-order high-pass at `lo` (skipped at 0) then two 1st-order low-passes at `hi`.
fn band_limit(x: &[f64], dt: f64, lo: f64, hi: f64) -> Vec<f64> {
    let lp = |x: &[f64]| -> Vec<f64> {
        let a = (-2.0 * std::f64::consts::PI * hi * dt).exp();
        let mut y = 0.0;
        x.iter()
            .map(|v| {
                y = a * y + (1.0 - a) * v;
                y
            })
            .collect()
    };
    let mut hp = x.to_vec();
    if lo > 0.0 {
        let a = (-2.0 * std::f64::consts::PI * lo * dt).exp();
        let mut low = 0.0;
        for v in hp.iter_mut() {
            low = a * low + (1.0 - a) * *v;
            *v -= low;
        }
    }
    lp(&lp(&hp))
}

/// Delayed-position history on the integration grid, for `x(t - T)`.
struct History {
    dt: f64,
    x: Vec<f64>,
}

impl History {
    /// `x` at time `t` by linear interpolation; 0 (the nominal surface) before the start.
    fn at(&self, t: f64) -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        let p = t / self.dt;
        let i = p.floor() as usize;
        let frac = p - i as f64;
        match (self.x.get(i), self.x.get(i + 1)) {
            (Some(a), Some(b)) => a + frac * (b - a),
            (Some(a), None) => *a,
            _ => self.x.last().copied().unwrap_or(0.0),
        }
    }
}

/// Runs the experiment.
pub fn run_experiment(cfg: &ExperimentConfig) -> Result<ExperimentRecord, IdentifyError> {
    cfg.validate()?;
    let mut truth = cfg.truth();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let dt = 1.0 / (cfg.sample_rate_hz * cfg.oversample as f64);
    let n_out = (cfg.duration_s * cfg.sample_rate_hz).round() as usize;
    let n_warm = (cfg.warmup_s * cfg.sample_rate_hz).round() as usize;
    let steps = (n_out + n_warm) * cfg.oversample;
    let u = make_excitation(cfg, &mut rng, steps + 1, dt);
    let (x, f) = integrate(cfg, &u, dt, steps, truth.spindle_period_s);
    let keep = |v: &[f64]| -> Vec<f64> {
        (n_warm..n_warm + n_out)
            .map(|i| v[i * cfg.oversample])
            .collect()
    };
    let (x, f) = (keep(&x), keep(&f));
    truth.out_of_cut_fraction =
        f.iter().filter(|v| **v <= 0.0).count() as f64 / n_out.max(1) as f64;
    let x = add_noise(&x, cfg.noise, &mut rng);
    let f = add_noise(&f, cfg.noise, &mut rng);
    let mut data = IoData::from_samples(x, f, cfg.sample_rate_hz);
    data.source = "virtual experiment".into();
    Ok(ExperimentRecord { data, truth })
}

/// RK4 integration of the tool dynamics (`x` positive into the workpiece, the cutting force
/// pushing it out); returns `x` and the true `F` on the grid.
fn integrate(
    cfg: &ExperimentConfig,
    u: &Signal,
    dt: f64,
    steps: usize,
    period_s: f64,
) -> (Vec<f64>, Vec<f64>) {
    let (m, b, k) = (cfg.mass_kg, cfg.damping_kg_per_s, cfg.stiffness_n_per_m);
    let h0 = cfg.feed_mm * 1e-3;
    let mut hist = History {
        dt,
        x: Vec::with_capacity(steps + 1),
    };
    let mut forces = Vec::with_capacity(steps + 1);
    let (mut x, mut v) = (0.0, 0.0);
    let mu = cfg.overlap;
    let force = |hist: &History, t: f64, x: f64| {
        let regenerative = if mu > 0.0 {
            mu * hist.at(t - period_s)
        } else {
            0.0
        };
        cfg.kienzle_force_n(h0 + x - regenerative)
    };
    for i in 0..=steps {
        let t = i as f64 * dt;
        hist.x.push(x);
        forces.push(force(&hist, t, x));
        let accel = |t: f64, x: f64, v: f64| -> f64 {
            let fc = if cfg.force_feedback {
                force(&hist, t, x)
            } else {
                0.0
            };
            (k * u.at(t) - fc - b * v - k * x) / m
        };
        let (k1x, k1v) = (v, accel(t, x, v));
        let (k2x, k2v) = (
            v + 0.5 * dt * k1v,
            accel(t + 0.5 * dt, x + 0.5 * dt * k1x, v + 0.5 * dt * k1v),
        );
        let (k3x, k3v) = (
            v + 0.5 * dt * k2v,
            accel(t + 0.5 * dt, x + 0.5 * dt * k2x, v + 0.5 * dt * k2v),
        );
        let (k4x, k4v) = (v + dt * k3v, accel(t + dt, x + dt * k3x, v + dt * k3v));
        x += dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
    (hist.x, forces)
}

fn add_noise(v: &[f64], level: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let (_, sd) = mean_std(v);
    v.iter()
        .map(|x| {
            let e: f64 = rng.sample(StandardNormal);
            x + level * sd * e
        })
        .collect()
}
