//! Random microhardness of the workpiece and the cutting-force scatter it causes
//! (paper section 2, eqs. 1-18; Zhang and Kapoor's use of Tucker's sample mean variance theory).
//!
//! The tool cuts the workpiece as a sequence of samples: parallelepipeds `pi D / n_s` long
//! (circumferential), `feed` wide and `depth of cut` deep. Each sample has its own mean
//! hardness `mu_s`, drawn from a normal distribution with mean `mu_a` (eq. 18) and variance
//! `sigma_s^2 = sigma_a^2 * (4 pi / V) * int_0^inf rho(r) r^2 W(r) dr` (eq. 16/17), where
//! `sigma_a^2` is the point-to-point hardness variance of the material, `rho(r)` its
//! correlation coefficient function and `W(r)` the sample shape function (eq. 15).
//!
//! # How `W(r)` is computed
//!
//! `W(r)` is the volume-averaged fraction of a spherical shell of radius `r` that lies inside
//! the box. Equivalently `W(r) = V p(r) / (4 pi r^2)`, with `p` the density of `|X - X'|` for
//! `X`, `X'` independent and uniform in the box. The difference `Z = X - X'` has the product
//! density `prod_i (a_i - |z_i|)_+ / a_i^2`, so
//!
//! ```text
//! W(r) = 1 / (4 pi V) * int_{S^2} prod_i (a_i - r |w_i|)_+ dw
//!      = 2 / (pi V) * int_{theta0}^{pi/2} (c - r cos t) G(r sin t) sin t dt,
//! G(s) = int_0^{pi/2} (a - s cos p)_+ (b - s sin p)_+ dp        (closed form, see below)
//! ```
//!
//! with the longest side `c` as the polar axis. The azimuthal integral `G` is done exactly
//! (a polynomial in `sin`, `cos` between the angles where a factor vanishes); the polar
//! integral is done by adaptive Gauss-Kronrod quadrature split at the angles where `G` has a
//! kink (`r sin t = a`, `b`, `sqrt(a^2 + b^2)`). Putting the longest side on the pole keeps
//! the tiny cone of directions that fit an elongated box (e.g. 50 um x 400 um x 3 mm at
//! `r` = 1 mm) inside one well-resolved piece, so accuracy does not degrade with aspect ratio.
//!
//! `variance_ratio` then integrates `rho(r) 4 pi r^2 W(r) / V` over `r`, split at the box's
//! kinks (each side, each face diagonal, the space diagonal) and at powers of two of the
//! correlation length, with relative tolerance [`VARIANCE_RATIO_REL_TOL`].

use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Relative tolerance to which [`variance_ratio`] integrates eq. 16.
pub const VARIANCE_RATIO_REL_TOL: f64 = 1e-9;

/// Absolute tolerance of the inner (direction) quadrature of [`shape_function`]; `W <= 1`.
const SHAPE_ABS_TOL: f64 = 1e-13;

/// Most subintervals one adaptive quadrature may use before it reports non-convergence.
const MAX_INTERVALS: usize = 400;

/// Errors of the microhardness model; each names the bad parameter and its unit.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MicrohardnessError {
    /// A parameter that must be a positive finite number was not.
    #[error("{name} must be a positive finite number (in {unit}), got {value}")]
    NotPositive {
        /// Parameter name as the caller knows it.
        name: &'static str,
        /// Unit the parameter is given in.
        unit: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A parameter that must be a non-negative finite number was not.
    #[error("{name} must be a non-negative finite number (in {unit}), got {value}")]
    Negative {
        /// Parameter name as the caller knows it.
        name: &'static str,
        /// Unit the parameter is given in.
        unit: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A parameter that is only meaningful together with others was given alone.
    #[error("{name} needs {requires} to be given as well")]
    MissingCompanion {
        /// The parameter that was given.
        name: &'static str,
        /// What it needs.
        requires: &'static str,
    },
    /// An unknown correlation function name.
    #[error("unknown correlation function {0:?}: expected `exponential` or `gaussian`")]
    UnknownCorrelation(String),
    /// The adaptive quadrature did not reach its tolerance.
    #[error(
        "quadrature of {what} did not converge: error estimate {error_estimate:e} above tolerance {tolerance:e}"
    )]
    NoConvergence {
        /// What was being integrated.
        what: &'static str,
        /// The estimated absolute error reached.
        error_estimate: f64,
        /// The absolute tolerance asked for.
        tolerance: f64,
    },
}

/// Checks that `value` is positive and finite.
pub fn positive(
    name: &'static str,
    unit: &'static str,
    value: f64,
) -> Result<f64, MicrohardnessError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(MicrohardnessError::NotPositive { name, unit, value })
    }
}

/// Checks that `value` is non-negative and finite.
pub fn non_negative(
    name: &'static str,
    unit: &'static str,
    value: f64,
) -> Result<f64, MicrohardnessError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(MicrohardnessError::Negative { name, unit, value })
    }
}

/// The correlation coefficient function `rho(r)` of the hardness field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Correlation {
    /// `rho(r) = exp(-r / L)`.
    Exponential,
    /// `rho(r) = exp(-(r / L)^2)`.
    Gaussian,
}

impl Correlation {
    /// `rho(r)` for correlation length `correlation_length_m` (both in metres).
    pub fn rho(self, r_m: f64, correlation_length_m: f64) -> f64 {
        let x = r_m / correlation_length_m;
        match self {
            Correlation::Exponential => (-x).exp(),
            Correlation::Gaussian => (-x * x).exp(),
        }
    }

    /// Distance beyond which `rho` is below ~1e-17 and its contribution to eq. 16 is negligible
    /// (relative tail below 1e-14).
    fn cutoff_m(self, correlation_length_m: f64) -> f64 {
        match self {
            Correlation::Exponential => 45.0 * correlation_length_m,
            Correlation::Gaussian => 7.0 * correlation_length_m,
        }
    }

    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Correlation::Exponential => "exponential",
            Correlation::Gaussian => "gaussian",
        }
    }
}

impl fmt::Display for Correlation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Correlation {
    type Err = MicrohardnessError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "exponential" | "exp" => Ok(Correlation::Exponential),
            "gaussian" | "gauss" => Ok(Correlation::Gaussian),
            _ => Err(MicrohardnessError::UnknownCorrelation(s.to_owned())),
        }
    }
}

/// The box-shaped sample of eq. 17: `length_m` along the cut (circumferential),
/// `feed_m` wide and `depth_m` deep. All in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampleGeometry {
    /// Circumferential length `pi D / n_s` (m).
    pub length_m: f64,
    /// Feed per revolution (m).
    pub feed_m: f64,
    /// Depth of cut (m).
    pub depth_m: f64,
}

impl SampleGeometry {
    /// The sample of a turning cut: workpiece diameter, feed per revolution and depth of cut
    /// (all metres), cut into `samples_per_rev` samples per revolution.
    pub fn from_cutting(
        diameter_m: f64,
        feed_m: f64,
        depth_m: f64,
        samples_per_rev: u32,
    ) -> Result<Self, MicrohardnessError> {
        let diameter_m = positive("diameter_m", "m", diameter_m)?;
        let n_s = positive(
            "samples_per_rev",
            "samples per revolution",
            f64::from(samples_per_rev),
        )?;
        let geom = SampleGeometry {
            length_m: PI * diameter_m / n_s,
            feed_m,
            depth_m,
        };
        geom.validate()
    }

    /// Returns the geometry if every side is positive and finite.
    pub fn validate(self) -> Result<Self, MicrohardnessError> {
        positive("length_m", "m", self.length_m)?;
        positive("feed_m", "m", self.feed_m)?;
        positive("depth_m", "m", self.depth_m)?;
        // Sides of 1e-200 m or 1e200 m would under/overflow the volume.
        positive("sample volume", "m^3", self.volume_m3())?;
        Ok(self)
    }

    /// Sample volume `V` (m^3).
    pub fn volume_m3(&self) -> f64 {
        self.length_m * self.feed_m * self.depth_m
    }

    /// Sample surface area `S` (m^2).
    pub fn surface_m2(&self) -> f64 {
        2.0 * (self.length_m * self.feed_m
            + self.feed_m * self.depth_m
            + self.depth_m * self.length_m)
    }

    /// Space diagonal (m): the largest distance inside the sample, beyond which `W = 0`.
    pub fn diagonal_m(&self) -> f64 {
        (self.length_m.powi(2) + self.feed_m.powi(2) + self.depth_m.powi(2)).sqrt()
    }

    /// Sides sorted ascending: `(a, b, c)` with `c` the longest, used as the polar axis.
    fn sorted_sides(&self) -> (f64, f64, f64) {
        let mut s = [self.length_m, self.feed_m, self.depth_m];
        s.sort_by(f64::total_cmp);
        (s[0], s[1], s[2])
    }

    fn is_valid(&self) -> bool {
        self.validate().is_ok()
    }
}

/// The sample shape function `W(r)` of eq. 15: the fraction of a spherical shell of radius
/// `r_m` (m) that lies inside the sample, averaged over the shell's centre in the sample.
///
/// `W(0) = 1`, `W` is non-increasing and `W(r) = 0` beyond the space diagonal. Returns NaN for
/// an invalid geometry (see [`SampleGeometry::validate`]) or a negative or NaN radius, so that
/// it never panics; [`variance_ratio`] validates its inputs and reports errors instead.
/// Accurate to about 1e-13 absolute.
pub fn shape_function(geom: &SampleGeometry, r_m: f64) -> f64 {
    if !geom.is_valid() || r_m.is_nan() || r_m < 0.0 {
        return f64::NAN;
    }
    let (a, b, c) = geom.sorted_sides();
    shape_function_sorted(a, b, c, r_m)
}

/// `W(r)` for sides `a <= b <= c` (any order of `a`, `b` works; `c` is the polar axis).
fn shape_function_sorted(a: f64, b: f64, c: f64, r: f64) -> f64 {
    if r == 0.0 {
        return 1.0;
    }
    let cross_diag = a.hypot(b);
    if r >= cross_diag.hypot(c) {
        return 0.0;
    }
    // Polar angle range in which a direction can fit: r cos t < c and r sin t < cross_diag.
    let t_lo = if r > c { (c / r).acos() } else { 0.0 };
    let t_hi = if r > cross_diag {
        (cross_diag / r).asin()
    } else {
        FRAC_PI_2
    };
    if t_hi <= t_lo {
        return 0.0;
    }
    let mut cuts = vec![t_lo];
    for side in [a, b] {
        if r > side {
            cuts.push((side / r).asin());
        }
    }
    cuts.push(t_hi);
    let integrand = |t: f64| {
        let (sin_t, cos_t) = t.sin_cos();
        (c - r * cos_t).max(0.0) * cross_section_integral(a, b, r * sin_t) * sin_t
    };
    let scale = 2.0 / (PI * a * b * c);
    let tol = SHAPE_ABS_TOL / scale;
    let result = integrate_pieces(&integrand, &cuts, tol, 0.0);
    (scale * result.value).clamp(0.0, 1.0)
}

/// `G(s) = int_0^{pi/2} (a - s cos p)_+ (b - s sin p)_+ dp`, in closed form.
///
/// Both factors are positive for `acos(a/s) < p < asin(b/s)` (each bound only when `s`
/// exceeds that side); there the product has the antiderivative
/// `a b p + a s cos p - b s sin p + (s^2 / 2) sin^2 p`.
fn cross_section_integral(a: f64, b: f64, s: f64) -> f64 {
    let p_lo = if s > a { (a / s).acos() } else { 0.0 };
    let p_hi = if s > b { (b / s).asin() } else { FRAC_PI_2 };
    if p_hi <= p_lo {
        return 0.0;
    }
    let antiderivative = |p: f64| {
        let (sin_p, cos_p) = p.sin_cos();
        a * b * p + a * s * cos_p - b * s * sin_p + 0.5 * s * s * sin_p * sin_p
    };
    (antiderivative(p_hi) - antiderivative(p_lo)).max(0.0)
}

/// The variance ratio `sigma_s^2 / sigma_a^2 = (4 pi / V) int_0^inf rho(r) r^2 W(r) dr`
/// (eq. 16), i.e. `E[rho(|X - X'|)]` for `X`, `X'` uniform in the sample.
///
/// Integrated by adaptive Gauss-Kronrod quadrature to relative tolerance
/// [`VARIANCE_RATIO_REL_TOL`]. It lies in `(0, 1]`, tends to 0 as the correlation length goes
/// to 0 and to 1 as it goes to infinity.
pub fn variance_ratio(
    geom: &SampleGeometry,
    corr: Correlation,
    correlation_length_m: f64,
) -> Result<f64, MicrohardnessError> {
    let geom = geom.validate()?;
    let l = positive("correlation_length_m", "m", correlation_length_m)?;
    let (a, b, c) = geom.sorted_sides();
    let r_max = geom.diagonal_m().min(corr.cutoff_m(l));
    let cuts = radial_cuts(&[a, b, c], l, r_max);
    let integrand = |r: f64| corr.rho(r, l) * r * r * shape_function_sorted(a, b, c, r);
    let scale = 4.0 * PI / geom.volume_m3();
    let fine = integrate_pieces(&integrand, &cuts, 0.0, VARIANCE_RATIO_REL_TOL);
    let tol = VARIANCE_RATIO_REL_TOL * fine.value.abs();
    let converged = fine.value.is_finite() && fine.error.is_finite() && fine.error <= tol;
    if !converged {
        return Err(MicrohardnessError::NoConvergence {
            what: "the variance ratio (eq. 16)",
            error_estimate: scale * fine.error,
            tolerance: scale * tol,
        });
    }
    Ok((scale * fine.value).clamp(0.0, 1.0))
}

/// Breakpoints in `[0, r_max]` for eq. 16: where `W` has kinks (the sides, face diagonals,
/// space diagonal) and powers of two of the correlation length `l`.
fn radial_cuts(sides: &[f64; 3], l: f64, r_max: f64) -> Vec<f64> {
    let [a, b, c] = *sides;
    let mut cuts = vec![
        0.0,
        a,
        b,
        c,
        a.hypot(b),
        a.hypot(c),
        b.hypot(c),
        a.hypot(b).hypot(c),
        r_max,
    ];
    let mut x = l / 64.0;
    while x < r_max {
        cuts.push(x);
        x *= 2.0;
    }
    cuts.retain(|&x| x <= r_max);
    cuts.sort_by(f64::total_cmp);
    cuts.dedup_by(|x, y| (*x - *y).abs() <= 1e-12 * r_max);
    cuts
}

/// Standard deviation of the sample mean hardness, `sigma_s = sigma_a sqrt(ratio)` (HV).
pub fn sample_sigma_hv(sigma_a_hv: f64, variance_ratio: f64) -> Result<f64, MicrohardnessError> {
    let sigma_a_hv = non_negative("sigma_a_hv", "HV", sigma_a_hv)?;
    let ratio = non_negative("variance_ratio", "1", variance_ratio)?;
    Ok(sigma_a_hv * ratio.sqrt())
}

/// Standard deviation of the cutting force caused by the sample-to-sample hardness scatter:
/// the force is proportional to hardness (`dF / F = dH / H`), so
/// `sigma_F = F_static * sigma_s / mu_a` (N).
pub fn force_sigma_n(
    static_force_n: f64,
    sigma_s_hv: f64,
    mean_hv: f64,
) -> Result<f64, MicrohardnessError> {
    let f = non_negative("static_force_n", "N", static_force_n)?;
    let sigma_s_hv = non_negative("sigma_s_hv", "HV", sigma_s_hv)?;
    let mean_hv = positive("mean_hv", "HV", mean_hv)?;
    Ok(f * sigma_s_hv / mean_hv)
}

/// How long the tool stays in one sample: `60 / (rpm n_s)` seconds.
pub fn sample_hold_time_s(
    spindle_rpm: f64,
    samples_per_rev: u32,
) -> Result<f64, MicrohardnessError> {
    let rpm = positive("spindle_rpm", "rev/min", spindle_rpm)?;
    let n_s = positive(
        "samples_per_rev",
        "samples per revolution",
        f64::from(samples_per_rev),
    )?;
    Ok(60.0 / (rpm * n_s))
}

/// Result of an adaptive quadrature: the estimate and its estimated absolute error.
#[derive(Debug, Clone, Copy)]
struct Quadrature {
    value: f64,
    error: f64,
}

/// Integrates `f` over consecutive pieces `[cuts[i], cuts[i+1]]` (with the smoothing
/// substitution of [`smoothed`] on each) until the summed error estimate is below
/// `max(abs_tol, rel_tol * |value|)` or [`MAX_INTERVALS`] subintervals are used.
///
/// Global adaptive bisection of the worst subinterval (as QUADPACK's QAG) with the 10/21-point
/// Gauss-Kronrod pair.
fn integrate_pieces(
    f: &dyn Fn(f64) -> f64,
    cuts: &[f64],
    abs_tol: f64,
    rel_tol: f64,
) -> Quadrature {
    let mut intervals: Vec<(f64, f64, f64, f64, usize)> = Vec::new();
    for (piece, w) in cuts.windows(2).enumerate() {
        if w[1] > w[0] {
            let (v, e) = gauss_kronrod_21(&|x| smoothed(f, w[0], w[1], x), 0.0, 1.0);
            intervals.push((0.0, 1.0, v, e, piece));
        }
    }
    loop {
        let value: f64 = intervals.iter().map(|iv| iv.2).sum();
        let error: f64 = intervals.iter().map(|iv| iv.3).sum();
        let tol = abs_tol.max(rel_tol * value.abs());
        if error <= tol || intervals.len() >= MAX_INTERVALS || !error.is_finite() {
            return Quadrature { value, error };
        }
        let Some(worst) =
            (0..intervals.len()).max_by(|&i, &j| intervals[i].3.total_cmp(&intervals[j].3))
        else {
            return Quadrature { value, error };
        };
        let (lo, hi, _, _, piece) = intervals.swap_remove(worst);
        let (p0, p1) = (cuts[piece], cuts[piece + 1]);
        let mid = 0.5 * (lo + hi);
        for (x0, x1) in [(lo, mid), (mid, hi)] {
            let (v, e) = gauss_kronrod_21(&|x| smoothed(f, p0, p1, x), x0, x1);
            intervals.push((x0, x1, v, e, piece));
        }
    }
}

/// `f(t(x)) t'(x)` for `t = t0 + (t1 - t0)(3x^2 - 2x^3)`, `x` in `[0, 1]`.
///
/// The substitution has zero slope at both ends, which turns the `(t - t0)^(3/2)` kinks of
/// `W` at the breakpoints into smooth behaviour, so Gauss-Kronrod converges fast.
fn smoothed(f: &dyn Fn(f64) -> f64, t0: f64, t1: f64, x: f64) -> f64 {
    let h = t1 - t0;
    let t = t0 + h * x * x * (3.0 - 2.0 * x);
    let dt = h * 6.0 * x * (1.0 - x);
    if dt == 0.0 { 0.0 } else { f(t) * dt }
}

/// Kronrod 21-point abscissae on `[0, 1]` (QUADPACK `qk21`); odd indices are the Gauss nodes.
const XGK: [f64; 11] = [
    0.995_657_163_025_808_1,
    0.973_906_528_517_171_7,
    0.930_157_491_355_708_2,
    0.865_063_366_688_984_5,
    0.780_817_726_586_416_9,
    0.679_409_568_299_024_4,
    0.562_757_134_668_604_7,
    0.433_395_394_129_247_2,
    0.294_392_862_701_460_2,
    0.148_874_338_981_631_2,
    0.0,
];
/// Kronrod 21-point weights.
const WGK: [f64; 11] = [
    0.011_694_638_867_371_874,
    0.032_558_162_307_964_73,
    0.054_755_896_574_352,
    0.075_039_674_810_919_95,
    0.093_125_454_583_697_6,
    0.109_387_158_802_297_64,
    0.123_491_976_262_065_85,
    0.134_709_217_311_473_33,
    0.142_775_938_577_060_08,
    0.147_739_104_901_338_5,
    0.149_445_554_002_916_9,
];
/// Gauss 10-point weights for the nodes `XGK[1], XGK[3], ..., XGK[9]`.
const WG: [f64; 5] = [
    0.066_671_344_308_688_14,
    0.149_451_349_150_580_6,
    0.219_086_362_515_982_04,
    0.269_266_719_309_996_35,
    0.295_524_224_714_752_87,
];

/// The 21-point Kronrod estimate of `int_lo^hi f` and `|K21 - G10|` as its error estimate.
fn gauss_kronrod_21(f: &dyn Fn(f64) -> f64, lo: f64, hi: f64) -> (f64, f64) {
    let half = 0.5 * (hi - lo);
    let centre = 0.5 * (hi + lo);
    let fc = f(centre);
    let mut kronrod = WGK[10] * fc;
    let mut gauss = 0.0;
    for j in 0..10 {
        let dx = half * XGK[j];
        let pair = f(centre - dx) + f(centre + dx);
        kronrod += WGK[j] * pair;
        if j % 2 == 1 {
            gauss += WG[j / 2] * pair;
        }
    }
    (kronrod * half, ((kronrod - gauss) * half).abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_section_integral_matches_its_limits() {
        // s = 0: the whole quarter circle, a b pi / 2.
        assert!((cross_section_integral(2.0, 3.0, 0.0) - 3.0 * PI).abs() < 1e-12);
        // beyond the rectangle's diagonal nothing fits.
        assert_eq!(cross_section_integral(2.0, 3.0, 13f64.sqrt() + 1e-9), 0.0);
    }

    #[test]
    fn cross_section_integral_matches_midpoint_rule() {
        let (a, b, s) = (1.0, 2.5, 1.7);
        let n = 200_000;
        let h = FRAC_PI_2 / n as f64;
        let brute: f64 = (0..n)
            .map(|i| {
                let p = (i as f64 + 0.5) * h;
                (a - s * p.cos()).max(0.0) * (b - s * p.sin()).max(0.0) * h
            })
            .sum();
        assert!(
            (cross_section_integral(a, b, s) - brute).abs() < 1e-9,
            "{brute}"
        );
    }

    #[test]
    fn gauss_kronrod_integrates_polynomials_exactly() {
        let (v, e) = gauss_kronrod_21(&|x| x.powi(20), 0.0, 1.0);
        assert!((v - 1.0 / 21.0).abs() < 1e-15 && e < 1e-3);
    }
}
