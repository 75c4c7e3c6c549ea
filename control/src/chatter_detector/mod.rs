//! Online chatter detection from the probe: what is periodic with the spindle is taken out, and
//! the energy left near the tool's modes is compared with that of the stable cut.
//!
//! The method is the chatter energy ratio of the field's detectors (Altintas' group at MAL:
//! the signal split into its periodic part, the spindle's harmonics, and the rest, chatter
//! declared when the rest's energy passes a threshold, with hysteresis; Caliskan, Kilic,
//! Altintas, "On-line energy-based milling chatter detection", J. Manuf. Sci. Eng. 140 (2018)
//! 111012), with the periodic part removed as Schmitz's once-per-revolution view has it (what
//! repeats every revolution is forced, not chatter: Schmitz, Medicus, Dutterer, "Exploring
//! once-per-revolution audio signal variance as a chatter indicator", Mach. Sci. Technol. 6
//! (2002)). Per axis, each probe reading goes through:
//!
//! 1. a band-pass around the tool's modes (`band_low_hz`..`band_high_hz`: above the machine's
//!    structural modes and the static deflection, below the sample rate's limit);
//! 2. a synchronous average, the comb that learns the periodic part: p(n) = p(n - T) +
//!    `SYNC_GAIN` (b(n) - p(n - T)), T the spindle period at a fractional delay; the residual
//!    b - p has every spindle harmonic notched out (runout, forced vibration) and passes every
//!    other frequency at unit gain, so a chatter tone passes whatever speed the detector holds;
//! 3. the residual's mean square over `window_s` (the chatter energy) against a baseline of
//!    the quiet cut: the larger of its mean squares over `baseline_s` and over
//!    `long_baseline_s`, learned while the cut is quiet, bounded to
//!    [`floor_rms_m`, `ceiling_rms_m`] (probe noise is not chatter, and a cut that starts
//!    chattering cannot teach the baseline its chatter). The short mean follows a cut whose
//!    response grows slowly towards its limit; the long one keeps the baseline from dipping with
//!    a quiet stretch of a lightly damped response, whose envelope changes over seconds (over
//!    ten minutes of one, a 5 s mean of its power dips to 0.41 of the true one, the larger of
//!    it and a 30 s mean to 0.72: the tests). The severity is the RMS ratio; chatter is
//!    declared at `enter_ratio` and ends below `exit_ratio`;
//! 4. the frequency: the residual's dominant one, from the phase of its lag-one
//!    autocorrelation (the pulse-pair estimator).
//!
//! The spindle speed: the one set (configured, or at run time with
//! [`ChatterDetector::set_spindle_speed_rpm`]), refined from the signal's own harmonics: the
//! low band's normalized autocorrelation at lags within `speed_tolerance` of the set period;
//! its peak becomes the period when it reaches `harmonic_min_correlation` (a signal periodic
//! with the spindle correlates with itself one revolution back; random vibration does not).
//!
//! Built once, with every buffer sized for the slowest speed ([`MIN_SPINDLE_SPEED_RPM`]);
//! [`ChatterDetector::update`] never allocates.

mod filters;
mod tap;

use filters::{Biquad, DelayLine, PeriodSearch};
use lathe_hal::AXES;
pub use tap::{ChatterFeed, ChatterShared, ChatterTap, ProbeSample, PublishedStatus};

/// The slowest spindle speed the detector's revolution memory holds, rev/min; below it the
/// periodic part is not removed.
pub const MIN_SPINDLE_SPEED_RPM: f64 = 250.0;
/// The synchronous average's gain per revolution: the periodic part learned over ~5
/// revolutions (so a period held within 1e-4 still notches the 30th harmonic by 8x), its
/// notches a few percent of the spindle frequency wide.
const SYNC_GAIN: f64 = 0.2;
/// How much better than at the set period the signal must repeat at another lag for the
/// harmonics to move the speed.
const NOMINAL_MARGIN: f64 = 0.02;
/// The period search's averaging, in revolutions, and at least this long, s: at a high speed
/// the low band holds only the first orders, whose correlation peak is as wide as their period,
/// and its vertex wanders with the random vibration (by 0.5 % over 20 revolutions at 6000
/// rev/min on the simulated lathe) unless averaged over seconds.
const SEARCH_REVOLUTIONS: f64 = 20.0;
const SEARCH_MIN_S: f64 = 2.0;
/// Once the harmonics set the speed, they keep it while their correlation stays this far
/// under `harmonic_min_correlation` (a correlation near the threshold would otherwise flip the
/// speed between the refined and the set one, each flip a relearning).
const LOCK_HYSTERESIS: f64 = 0.1;
/// Refinements (256 samples apart: 4.1 s at 10 kHz) the harmonics must stay below that before
/// the set speed is taken back: the passive tool near its limit rings for seconds, and its
/// bursts leak into the low band (at 6000 rev/min, released at once, the speed changed source
/// 342 times in an hour).
const UNLOCK_AFTER_REFINEMENTS: u32 = 160;
/// The baseline's plain mean counts after this long (or half of `baseline_s` when shorter),
/// s: the verdicts start then, while a longer baseline goes on learning.
const ARM_AFTER_S: f64 = 2.5;
/// The smoothing of the search's peak from one refinement to the next: the peak jitters by
/// about 1e-4 of the period (up to 3e-4) on a clean spindle rich in harmonics, by 0.3 % when
/// the low band holds only the first orders.
const ESTIMATE_GAIN: f64 = 0.25;
/// A peak this far (a fraction) from the smoothed one, [`JUMP_CONFIRM`] refinements running,
/// is a new speed (one the CNC did not tell), taken at once.
const ESTIMATE_JUMP: f64 = 0.01;
/// Refinements running (each 256 samples apart) a far peak must persist before it is taken.
const JUMP_CONFIRM: u32 = 4;
/// The comb's period is held while the smoothed peak stays this close (a fraction): within it
/// the comb is nearly as good (the 30th harmonic still notched by 8x).
const PERIOD_HOLD: f64 = 1e-4;

/// The detector's thresholds (configuration `[chatter]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChatterSettings {
    /// The probe's sample rate, Hz.
    pub sample_rate_hz: f64,
    /// The chatter band's lower edge, Hz.
    pub band_low_hz: f64,
    /// The chatter band's upper edge, Hz.
    pub band_high_hz: f64,
    /// Time constant of the chatter energy, s.
    pub window_s: f64,
    /// Time constant of the stable cut's baseline, s.
    pub baseline_s: f64,
    /// Time constant of the stable cut's long baseline, s (>= `baseline_s`): the severity is
    /// taken over the larger of the two.
    pub long_baseline_s: f64,
    /// Severity (RMS over the baseline's) at which chatter is declared.
    pub enter_ratio: f64,
    /// Severity below which an episode ends.
    pub exit_ratio: f64,
    /// The least baseline RMS, m.
    pub floor_rms_m: f64,
    /// The largest baseline RMS, m.
    pub ceiling_rms_m: f64,
    /// How far (a fraction) the refined speed may lie from the set one; 0: the set speed is
    /// used as it is.
    pub speed_tolerance: f64,
    /// The correlation one revolution back at which the signal's harmonics set the speed.
    pub harmonic_min_correlation: f64,
}

/// Why the detector could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("chatter detector: {0}")]
pub struct ChatterSettingsError(pub String);

impl ChatterSettings {
    /// Checks the values against each other and the sample rate.
    pub fn check(&self) -> Result<(), ChatterSettingsError> {
        let s = self;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let fail = |what: String| Err(ChatterSettingsError(what));
        if !positive(s.sample_rate_hz) {
            return fail(format!("sample rate {} Hz: expected > 0", s.sample_rate_hz));
        }
        if !(positive(s.band_low_hz) && s.band_low_hz < s.band_high_hz)
            || s.band_high_hz >= 0.45 * s.sample_rate_hz
        {
            return fail(format!(
                "band {}..{} Hz: expected 0 < low < high < 0.45 x the sample rate {} Hz",
                s.band_low_hz, s.band_high_hz, s.sample_rate_hz
            ));
        }
        if !(positive(s.window_s)
            && s.window_s < s.baseline_s
            && s.baseline_s <= s.long_baseline_s
            && s.long_baseline_s.is_finite())
        {
            return fail(format!(
                "window {} s, baseline {} s, long baseline {} s: expected 0 < window < baseline \
                 <= long baseline",
                s.window_s, s.baseline_s, s.long_baseline_s
            ));
        }
        if !(positive(s.exit_ratio) && s.exit_ratio < s.enter_ratio && s.enter_ratio.is_finite()) {
            return fail(format!(
                "exit ratio {}, enter ratio {}: expected 0 < exit < enter",
                s.exit_ratio, s.enter_ratio
            ));
        }
        if !(positive(s.floor_rms_m) && s.floor_rms_m <= s.ceiling_rms_m) {
            return fail(format!(
                "floor {} m, ceiling {} m: expected 0 < floor <= ceiling",
                s.floor_rms_m, s.ceiling_rms_m
            ));
        }
        if !((0.0..0.5).contains(&s.speed_tolerance)
            && (0.0..=1.0).contains(&s.harmonic_min_correlation))
        {
            return fail(format!(
                "speed tolerance {}, harmonic correlation {}: expected [0, 0.5) and [0, 1]",
                s.speed_tolerance, s.harmonic_min_correlation
            ));
        }
        Ok(())
    }
}

/// One axis's verdict, after the last sample.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ChatterStatus {
    /// Whether the axis chatters now.
    pub detected: bool,
    /// The residual's dominant frequency (the chatter frequency while `detected`), Hz.
    pub frequency_hz: f64,
    /// The residual's RMS over the baseline's.
    pub severity: f64,
    /// When the current episode began, s on the detector's clock (samples / rate).
    pub since_s: Option<f64>,
}

#[derive(Debug, Clone)]
struct AxisDetector {
    band: [Biquad; 3],
    periodic: DelayLine,
    search: PeriodSearch,
    energy_m2: f64,
    /// Running mean of r(n-1) (r(n) + r(n-2)): twice cos(w) times the next, for one tone.
    lag1_m2: f64,
    /// Running mean of r(n-1)^2.
    power1_m2: f64,
    /// r(n-2).
    previous2_m: f64,
    /// The chatter energy's mean over `baseline_s` while the cut is quiet, m^2.
    baseline_m2: f64,
    /// The same over `long_baseline_s`, m^2.
    long_baseline_m2: f64,
    /// Samples the synchronous average has learned since it was cleared.
    periodic_samples: f64,
    /// Samples the baselines have learned since the last speed change (each a plain mean until
    /// it spans its time constant, then the running one).
    baseline_samples: f64,
    previous_m: f64,
    status: ChatterStatus,
}

/// Where the detector is after a speed change: the band-pass and the comb settle, then the
/// baseline learns, then the verdicts count.
#[derive(Debug, Clone, Copy)]
struct Phase {
    learning: bool,
    armed: bool,
}

/// The detector of both axes (module documentation).
#[derive(Debug, Clone)]
pub struct ChatterDetector {
    settings: ChatterSettings,
    axes: [AxisDetector; AXES],
    set_rpm: f64,
    period_samples: f64,
    /// The search's peak, smoothed over refinements, samples (0: none yet).
    estimate_samples: f64,
    /// Refinements running whose peak lay [`ESTIMATE_JUMP`] or more from the estimate.
    far_peaks: u32,
    /// Refinements running whose harmonics were too weak to keep a refined speed.
    weak_refinements: u32,
    refined: bool,
    samples: u64,
    /// Samples from the last speed change on before the baseline learns.
    settle_samples: u64,
    /// Samples from the last speed change on before the verdicts count.
    arm_samples: u64,
    since_speed_change: u64,
}

impl ChatterDetector {
    /// A detector with `settings`, the spindle at `spindle_speed_rpm`.
    pub fn new(
        settings: ChatterSettings,
        spindle_speed_rpm: f64,
    ) -> Result<Self, ChatterSettingsError> {
        settings.check()?;
        let fs = settings.sample_rate_hz;
        let max_period = fs * 60.0 / MIN_SPINDLE_SPEED_RPM * (1.0 + settings.speed_tolerance);
        let len = max_period.ceil() as usize + 4;
        let axis = AxisDetector {
            band: [
                Biquad::butterworth(settings.band_low_hz, fs, true),
                Biquad::butterworth(settings.band_low_hz, fs, true),
                Biquad::butterworth(settings.band_high_hz, fs, false),
            ],
            periodic: DelayLine::new(len),
            search: PeriodSearch::new(len, settings.band_low_hz / 2.0, fs, 1.0),
            energy_m2: 0.0,
            lag1_m2: 0.0,
            power1_m2: 0.0,
            previous2_m: 0.0,
            baseline_m2: 0.0,
            long_baseline_m2: 0.0,
            baseline_samples: 0.0,
            periodic_samples: 0.0,
            previous_m: 0.0,
            status: ChatterStatus::default(),
        };
        let mut d = Self {
            settings,
            axes: [axis.clone(), axis],
            set_rpm: 0.0,
            period_samples: 0.0,
            estimate_samples: 0.0,
            far_peaks: 0,
            weak_refinements: 0,
            refined: false,
            samples: 0,
            settle_samples: 0,
            arm_samples: 0,
            since_speed_change: 0,
        };
        d.set_spindle_speed_rpm(spindle_speed_rpm);
        Ok(d)
    }

    /// The spindle now turns at `rpm` (the CNC's or the gateway's word): the periodic part and
    /// the baseline are learned anew. Speeds under [`MIN_SPINDLE_SPEED_RPM`] (or not finite)
    /// leave the periodic part in.
    pub fn set_spindle_speed_rpm(&mut self, rpm: f64) {
        let fs = self.settings.sample_rate_hz;
        self.set_rpm = if rpm.is_finite() { rpm.max(0.0) } else { 0.0 };
        self.period_samples = if self.set_rpm >= MIN_SPINDLE_SPEED_RPM {
            fs * 60.0 / self.set_rpm
        } else {
            0.0
        };
        self.refined = false;
        self.estimate_samples = 0.0;
        self.far_peaks = 0;
        self.weak_refinements = 0;
        let averaging = (SEARCH_REVOLUTIONS * self.period_samples).max(SEARCH_MIN_S * fs);
        for a in &mut self.axes {
            a.search.restart(averaging);
            a.search
                .centre(self.period_samples, self.settings.speed_tolerance);
        }
        self.relearn();
    }

    /// The tool's dynamics changed (the loop started or stopped driving the actuators: a fault
    /// zeroes the force in one cycle, a step the band-pass would read as a burst): the periodic
    /// part and the baseline are learned anew and the verdicts wait for them; an episode in
    /// progress ends.
    pub fn restart(&mut self) {
        self.relearn();
        for a in &mut self.axes {
            a.status = ChatterStatus::default();
        }
    }

    /// Forgets the periodic part and the baseline (the period they were learned at changed)
    /// and waits for them to settle again before the verdicts count.
    fn relearn(&mut self) {
        let fs = self.settings.sample_rate_hz;
        for a in &mut self.axes {
            a.periodic.clear();
            a.periodic_samples = 0.0;
            a.baseline_m2 = 0.0;
            a.long_baseline_m2 = 0.0;
            a.baseline_samples = 0.0;
        }
        // A revolution for the comb and five windows for the band-pass and the energy, then as
        // long again for the baseline (at least half its time constant) before the verdicts.
        let revolution = self.period_samples.max(fs * 0.01);
        let settle = revolution + 5.0 * self.settings.window_s * fs;
        let learn = settle.max(ARM_AFTER_S.min(0.5 * self.settings.baseline_s) * fs);
        self.settle_samples = settle as u64;
        self.arm_samples = (settle + learn) as u64;
        self.since_speed_change = 0;
    }

    /// The speed the periodic part is taken out at (the set one, or the refined one), rev/min;
    /// 0 when it is not.
    pub fn spindle_speed_rpm(&self) -> f64 {
        if self.period_samples > 0.0 {
            60.0 * self.settings.sample_rate_hz / self.period_samples
        } else {
            0.0
        }
    }

    /// Whether the speed in use came from the signal's harmonics.
    pub fn speed_refined(&self) -> bool {
        self.refined
    }

    /// The settings.
    pub fn settings(&self) -> &ChatterSettings {
        &self.settings
    }

    /// Per axis, the verdict after the last sample.
    pub fn status(&self) -> [ChatterStatus; AXES] {
        [self.axes[0].status, self.axes[1].status]
    }

    /// One probe reading per axis, m; returns the verdicts.
    pub fn update(&mut self, displacement_m: [f64; AXES]) -> [ChatterStatus; AXES] {
        self.samples += 1;
        self.since_speed_change += 1;
        let now_s = self.samples as f64 / self.settings.sample_rate_hz;
        let phase = Phase {
            learning: self.since_speed_change > self.settle_samples,
            armed: self.since_speed_change > self.arm_samples,
        };
        for (a, x) in self.axes.iter_mut().zip(displacement_m) {
            let x = if x.is_finite() { x } else { 0.0 };
            a.step(&self.settings, self.period_samples, x, phase, now_s);
        }
        // The speed is held while the residual is above the quiet cut's exit level, so through
        // every episode too (one lasts while the severity is at or above it): a growing chatter
        // tone leaks into the low band and pulls its correlation peak (a 0.6 % error when it
        // moved with a tone on the way to the entry level), and a relearning must not end an
        // episode.
        let exit = self.settings.exit_ratio;
        let quiet = self.axes.iter().all(|a| a.status.severity < exit);
        // A tolerance of 0: the speed told is the spindle's (its encoder's), used as it is.
        let searching = self.settings.speed_tolerance > 0.0;
        if searching && quiet && self.period_samples > 0.0 && self.samples.is_multiple_of(256) {
            self.refine();
        }
        self.status()
    }

    /// Takes the period from the harmonics when either axis's low band repeats with it.
    fn refine(&mut self) {
        let best = self
            .axes
            .iter()
            .filter_map(|a| a.search.best())
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let nominal = self.settings.sample_rate_hz * 60.0 / self.set_rpm.max(1.0);
        // The set speed stands when the signal repeats with it about as well as with the best
        // lag: a refinement is only as sharp as the low band, the speed told may be exact.
        let at_nominal = self
            .axes
            .iter()
            .filter_map(|a| a.search.at(nominal))
            .fold(f64::NEG_INFINITY, f64::max);
        let min = self.settings.harmonic_min_correlation;
        // Taken at the threshold with a margin over the set speed, kept down to the
        // hysteresis below it.
        let keeps = |rho: f64| {
            if self.refined {
                rho >= min - LOCK_HYSTERESIS
            } else {
                rho >= min && rho > at_nominal + NOMINAL_MARGIN
            }
        };
        let (lag, refined) = match best {
            Some((lag, rho)) if keeps(rho) => (lag, true),
            // A refined speed whose harmonics fade (a burst of the tool's own vibration leaking
            // into the low band) is held as it is until they have been gone for a while.
            _ if self.refined && self.weak_refinements < UNLOCK_AFTER_REFINEMENTS => {
                self.weak_refinements += 1;
                return;
            }
            _ => (nominal, false),
        };
        self.weak_refinements = 0;
        // The estimate jumps when the speed's source changes (the harmonics take it or give it
        // back) or when a far peak persists (the spindle's speed changed); otherwise it follows
        // the peak smoothly and its small moves leave the comb's memory as it is (a move of
        // 0.25 % shifts the 8th harmonic by 0.13 rad, forgotten within a few revolutions).
        let e = self.estimate_samples;
        let far = e <= 0.0 || (lag / e - 1.0).abs() >= ESTIMATE_JUMP;
        self.far_peaks = if far { self.far_peaks + 1 } else { 0 };
        let jump = e <= 0.0 || refined != self.refined || self.far_peaks >= JUMP_CONFIRM;
        if jump {
            self.estimate_samples = lag;
            self.far_peaks = 0;
        } else if !far {
            self.estimate_samples = e + ESTIMATE_GAIN * (lag - e);
        }
        self.refined = refined;
        if (self.estimate_samples / self.period_samples - 1.0).abs() < PERIOD_HOLD {
            return;
        }
        self.period_samples = self.estimate_samples;
        // A jump's comb memory was learned at another speed: it learns again, the baseline
        // stays.
        if jump {
            for a in &mut self.axes {
                a.periodic.clear();
                a.periodic_samples = 0.0;
            }
            let fs = self.settings.sample_rate_hz;
            let settle = self.period_samples + 5.0 * self.settings.window_s * fs;
            let learned = self.since_speed_change > self.arm_samples;
            self.settle_samples = settle as u64;
            if learned {
                self.arm_samples = self.settle_samples;
            }
            self.since_speed_change = 0;
        }
    }
}

impl AxisDetector {
    /// What the chatter energy is compared with: the quiet cut's mean square, the larger of
    /// the short and the long baseline's, within the floor and the ceiling, m^2.
    fn reference_m2(&self, s: &ChatterSettings) -> f64 {
        let (floor, ceiling) = (s.floor_rms_m.powi(2), s.ceiling_rms_m.powi(2));
        self.baseline_m2
            .max(self.long_baseline_m2)
            .clamp(floor, ceiling)
    }

    fn step(&mut self, s: &ChatterSettings, period: f64, x_m: f64, phase: Phase, now_s: f64) {
        let armed = phase.armed;
        self.search.push(x_m);
        let b = self.band.iter_mut().fold(x_m, |v, f| f.step(v));
        let residual = if period > 0.0 {
            // The plain mean of the revolutions seen until there are 1 / SYNC_GAIN of them,
            // then the running one: the periodic part is learned in a revolution or two.
            let revolutions = (self.periodic_samples / period).floor();
            self.periodic_samples += 1.0;
            let gain = (1.0 / (revolutions + 1.0)).max(SYNC_GAIN);
            let past = self.periodic.at(period);
            self.periodic.push(past + gain * (b - past));
            b - past
        } else {
            b
        };
        let fs = s.sample_rate_hz;
        let a = 1.0 / (s.window_s * fs);
        self.energy_m2 += a * (residual * residual - self.energy_m2);
        let (r1, r2) = (self.previous_m, self.previous2_m);
        self.lag1_m2 += a * (r1 * (residual + r2) - self.lag1_m2);
        self.power1_m2 += a * (r1 * r1 - self.power1_m2);
        self.previous2_m = r1;
        self.previous_m = residual;
        let severity = (self.energy_m2 / self.reference_m2(s)).sqrt();
        // The baselines learn the quiet cut only: frozen once the residual rises above the exit
        // level, so that a slowly growing chatter cannot teach them its own growth.
        if phase.learning && (!armed || severity < s.exit_ratio) {
            self.baseline_samples += 1.0;
            let short = self.baseline_samples.min(s.baseline_s * fs);
            let long = self.baseline_samples.min(s.long_baseline_s * fs);
            self.baseline_m2 += (self.energy_m2 - self.baseline_m2) / short;
            self.long_baseline_m2 += (self.energy_m2 - self.long_baseline_m2) / long;
        }
        let st = &mut self.status;
        st.severity = if armed { severity } else { 0.0 };
        st.frequency_hz = tone_hz(self.lag1_m2, self.power1_m2, fs);
        if !armed {
            st.detected = false;
            st.since_s = None;
        } else if !st.detected && severity >= s.enter_ratio {
            st.detected = true;
            st.since_s = Some(now_s);
        } else if st.detected && severity < s.exit_ratio {
            st.detected = false;
            st.since_s = None;
        }
    }
}

/// The dominant frequency of a signal at `fs`, Hz: a tone satisfies r(n) + r(n-2) =
/// 2 cos(w) r(n-1) exactly, so cos(w) is the ratio of the running means `cross` of
/// r(n-1) (r(n) + r(n-2)) and twice `power` of r(n-1)^2, with no ripple at twice the tone's
/// frequency (as the lag-one pulse-pair estimate has over a short window).
fn tone_hz(cross: f64, power: f64, fs: f64) -> f64 {
    if power > 0.0 {
        (cross / (2.0 * power)).clamp(-1.0, 1.0).acos() * fs / (2.0 * std::f64::consts::PI)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests;
