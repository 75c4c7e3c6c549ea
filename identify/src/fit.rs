//! Goodness of fit as MATLAB's `compare` reports it.

/// `100 (1 - ||y - y_sim|| / ||y - mean(y)||)` in percent over `y[skip..]`.
///
/// 100 is a perfect simulation, 0 is as good as the mean, negative is worse. A
/// simulation that diverged (non-finite values) gets `f64::NEG_INFINITY`.
pub fn fit_percent(y: &[f64], y_sim: &[f64], skip: usize) -> f64 {
    let n = y.len().min(y_sim.len());
    if skip >= n {
        return f64::NAN;
    }
    let y = &y[skip..n];
    let y_sim = &y_sim[skip..n];
    if y_sim.iter().any(|v| !v.is_finite()) {
        return f64::NEG_INFINITY;
    }
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let err: f64 = y.iter().zip(y_sim).map(|(a, b)| (a - b).powi(2)).sum();
    let dev: f64 = y.iter().map(|a| (a - mean).powi(2)).sum();
    if dev == 0.0 {
        return if err == 0.0 { 100.0 } else { f64::NEG_INFINITY };
    }
    100.0 * (1.0 - (err / dev).sqrt())
}
