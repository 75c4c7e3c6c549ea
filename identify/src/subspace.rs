//! State-space identification by PO-MOESP (past-output MOESP, Verhaegen 1994).
//!
//! Block Hankel matrices of past inputs/outputs `W_p = [U_p; Y_p]` and future
//! inputs/outputs `U_f, Y_f` (`s` block rows each) are compressed by one LQ factorization
//! of `[U_f; W_p; Y_f]` (computed as the QR of its transpose). The SVD of the block
//! `L32` (future outputs explained by the past, with the future inputs projected out)
//! gives the extended observability matrix `Gamma_s = U1 S1^(1/2)`; `C` is its first
//! row and `A` follows from its shift invariance. `B`, `D` and the initial state come
//! from a linear least-squares fit of the simulated output. Past outputs as instruments
//! make the estimate consistent under (coloured) output noise.

use nalgebra::{Complex, DMatrix, DVector};
use serde_json::json;

use super::error::IdentifyError;
use super::hw::{HwModel, HwOptions};
use super::linear::LinearModel;
use super::model::{ForceModel, LinearArx, ModelKind};
use super::regress::{Orders, Scaling, lstsq};

/// How to identify a state-space model.
#[derive(Debug, Clone)]
pub struct SsOptions {
    /// Model order (number of states).
    pub states: usize,
    /// Block rows of the Hankel matrices (0: `max(2 n, 10)`).
    pub horizon: usize,
}

impl Default for SsOptions {
    fn default() -> Self {
        Self {
            states: 4,
            horizon: 0,
        }
    }
}

/// A discrete state-space model `x+ = A x + B u`, `y = C x + D u` on normalized signals.
#[derive(Debug, Clone, PartialEq)]
pub struct SsModel {
    /// Normalization (operating point).
    pub scaling: Scaling,
    /// `A` (n x n).
    pub a: DMatrix<f64>,
    /// `B` (n).
    pub b: DVector<f64>,
    /// `C` (n).
    pub c: DVector<f64>,
    /// `D`.
    pub d: f64,
    /// Singular values of `L32`, for choosing the order.
    pub singular_values: Vec<f64>,
}

impl SsModel {
    /// Identifies an `opts.states`-state model from displacement `x_m` and force `f_n`.
    pub fn fit(opts: &SsOptions, x_m: &[f64], f_n: &[f64]) -> Result<Self, IdentifyError> {
        let n = opts.states;
        let s = if opts.horizon == 0 {
            (2 * n).max(10)
        } else {
            opts.horizon
        };
        if n == 0 || s <= n {
            return Err(IdentifyError::InvalidOption(format!(
                "ss needs 1 <= states < horizon, got states {n}, horizon {s}"
            )));
        }
        let scaling = Scaling::from_signals(x_m, f_n);
        let u = scaling.norm_x(x_m);
        let y = scaling.norm_f(f_n);
        let cols = u.len().saturating_sub(2 * s) + 1;
        if u.len() < 2 * s || cols < 4 * s {
            return Err(fit_error(format!(
                "{} samples are too few for horizon {s}",
                u.len()
            )));
        }
        let (gamma, singular_values) = observability(&u, &y, s, n, cols)?;
        let c = gamma.row(0).transpose();
        let up = gamma.rows(0, s - 1).into_owned();
        let down = gamma.rows(1, s - 1).into_owned();
        let mut a = up
            .svd(true, true)
            .solve(&down, 1e-12)
            .map_err(|e| fit_error(format!("shift invariance: {e}")))?;
        if spectral_radius(&a) >= 1.0 {
            a = stabilized_shift(&gamma, &down)?;
        }
        let (b, d) = input_matrices(&a, &c, &u, &y)?;
        Ok(Self {
            scaling,
            a,
            b,
            c,
            d,
            singular_values,
        })
    }

    /// Output-error PEM refinement: the model's transfer function (denominator
    /// `det(zI - A)`, numerator from the Markov parameters) is refined by
    /// Levenberg-Marquardt on the simulation error and realized again (companion form).
    pub fn refine_pem(
        &self,
        max_iterations: usize,
        progress: bool,
        x_m: &[f64],
        f_n: &[f64],
    ) -> Result<Self, IdentifyError> {
        let (den, num) = self.transfer_function_normalized();
        let n = den.len();
        let opts = HwOptions {
            orders: Orders {
                na: n,
                nb: num.len(),
                nk: 0,
                extra_input_lags: Vec::new(),
            },
            degree: 1,
            max_iterations,
            progress,
        };
        let oe = HwModel::fit_from_linear(&opts, self.scaling, (&den, &num, 0.0), x_m, f_n)?;
        let lin = LinearModel::companion(&LinearArx {
            a: oe.f.clone(),
            b: oe.b.iter().copied().enumerate().collect(),
        });
        Ok(Self {
            scaling: self.scaling,
            a: lin.a,
            b: lin.b,
            c: lin.c,
            d: lin.d,
            singular_values: self.singular_values.clone(),
        })
    }

    /// `([a1..an], [n0..nn])` of `D + C (zI - A)^-1 B` in normalized units.
    fn transfer_function_normalized(&self) -> (Vec<f64>, Vec<f64>) {
        let den = characteristic_polynomial(&self.a);
        let n = self.a.nrows();
        let mut h = vec![self.d];
        let mut ab = self.b.clone();
        for _ in 0..n {
            h.push(self.c.dot(&ab));
            ab = &self.a * ab;
        }
        let num = (0..=n)
            .map(|k| h[k] + (1..=k).map(|i| den[i] * h[k - i]).sum::<f64>())
            .collect();
        (den[1..].to_vec(), num)
    }

    /// Eigenvalues of `A` (discrete poles).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        self.a.complex_eigenvalues().iter().copied().collect()
    }

    /// Normalized output of the model from initial state `x0`.
    fn simulate_normalized(&self, u: &[f64], x0: &DVector<f64>) -> Vec<f64> {
        let mut x = x0.clone();
        let mut y = Vec::with_capacity(u.len());
        for &ut in u {
            y.push(self.c.dot(&x) + self.d * ut);
            x = &self.a * &x + &self.b * ut;
        }
        y
    }

    /// Initial state that best explains the first samples of `y` (MATLAB `compare`
    /// estimates initial conditions too).
    fn initial_state(&self, u: &[f64], y: &[f64]) -> DVector<f64> {
        let n = self.a.nrows();
        let w = (10 * n).max(50).min(u.len());
        let zero = self.simulate_normalized(&u[..w], &DVector::zeros(n));
        let mut obs = DMatrix::zeros(w, n);
        let mut row = self.c.transpose();
        for t in 0..w {
            obs.set_row(t, &row);
            row = &row * &self.a;
        }
        let resid = DVector::from_iterator(w, (0..w).map(|t| y[t] - zero[t]));
        lstsq(&obs, &resid, "ss").unwrap_or_else(|_| DVector::zeros(n))
    }
}

/// Largest eigenvalue modulus.
fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|p| p.norm())
        .fold(0.0, f64::max)
}

/// The shift-invariance estimate with a zero block appended, `A = Gamma^+ [Gamma_down; 0]`
/// (Maciejowski, "Guaranteed stability with subspace methods", Systems & Control Letters
/// 26, 1995): always stable, at the price of a bias. Used only when the least-squares
/// estimate is unstable, which happens when more states are asked for than the data
/// support (a static or low-order force law fitted with 4 states: the extra states
/// fit noise and can land outside the unit circle, and the simulated output diverges).
fn stabilized_shift(
    gamma: &DMatrix<f64>,
    down: &DMatrix<f64>,
) -> Result<DMatrix<f64>, IdentifyError> {
    let n = gamma.ncols();
    let mut target = DMatrix::zeros(gamma.nrows(), n);
    target.rows_mut(0, down.nrows()).copy_from(down);
    gamma
        .clone()
        .svd(true, true)
        .solve(&target, 1e-12)
        .map_err(|e| fit_error(format!("stabilized shift invariance: {e}")))
}

fn fit_error(message: String) -> IdentifyError {
    IdentifyError::Fit {
        model: "ss",
        message,
    }
}

/// Block Hankel matrix: `rows` block rows starting at sample `first`, `cols` columns.
fn hankel(v: &[f64], first: usize, rows: usize, cols: usize) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |i, j| v[first + i + j])
}

/// `Gamma_s` (s x n) and the singular values of `L32`.
fn observability(
    u: &[f64],
    y: &[f64],
    s: usize,
    n: usize,
    cols: usize,
) -> Result<(DMatrix<f64>, Vec<f64>), IdentifyError> {
    let mut h = DMatrix::zeros(4 * s, cols);
    h.rows_mut(0, s).copy_from(&hankel(u, s, s, cols));
    h.rows_mut(s, s).copy_from(&hankel(u, 0, s, cols));
    h.rows_mut(2 * s, s).copy_from(&hankel(y, 0, s, cols));
    h.rows_mut(3 * s, s).copy_from(&hankel(y, s, s, cols));
    let l = h.transpose().qr().r().transpose();
    let l32 = l.view((3 * s, s), (s, 2 * s)).into_owned();
    let svd = l32.svd(true, false);
    let u1 = svd.u.ok_or_else(|| fit_error("SVD failed".into()))?;
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let sv: Vec<f64> = order.iter().map(|&i| svd.singular_values[i]).collect();
    if sv.len() < n || sv[n - 1] <= 0.0 {
        return Err(fit_error(format!("order {n} exceeds the data's rank")));
    }
    let mut gamma = DMatrix::zeros(s, n);
    for (k, &i) in order.iter().take(n).enumerate() {
        gamma.set_column(k, &(u1.column(i) * svd.singular_values[i].sqrt()));
    }
    Ok((gamma, sv))
}

/// `B`, `D` (and a discarded initial state) by least squares on the simulated output.
fn input_matrices(
    a: &DMatrix<f64>,
    c: &DVector<f64>,
    u: &[f64],
    y: &[f64],
) -> Result<(DVector<f64>, f64), IdentifyError> {
    let n = a.nrows();
    let len = u.len();
    let mut phi = DMatrix::zeros(len, 2 * n + 1);
    for i in 0..n {
        let mut x = DVector::zeros(n);
        let mut x0 = DVector::zeros(n);
        x0[i] = 1.0;
        for t in 0..len {
            phi[(t, i)] = c.dot(&x);
            phi[(t, n + i)] = c.dot(&x0);
            x = a * &x;
            x[i] += u[t];
            x0 = a * &x0;
        }
    }
    for t in 0..len {
        phi[(t, 2 * n)] = u[t];
    }
    let theta = lstsq(&phi, &DVector::from_column_slice(y), "ss")?;
    Ok((theta.rows(0, n).into_owned(), theta[2 * n]))
}

impl ForceModel for SsModel {
    fn kind(&self) -> ModelKind {
        ModelKind::Ss
    }

    fn warmup(&self) -> usize {
        0
    }

    fn simulate(&self, x_m: &[f64], f_measured_n: &[f64]) -> Vec<f64> {
        let s = &self.scaling;
        let u = s.norm_x(x_m);
        let x0 = self.initial_state(&u, &s.norm_f(f_measured_n));
        self.simulate_normalized(&u, &x0)
            .into_iter()
            .map(|v| s.denorm_f(v))
            .collect()
    }

    fn simulate_at_rest(&self, x_m: &[f64]) -> Vec<f64> {
        let s = &self.scaling;
        let x0 = DVector::zeros(self.a.nrows());
        self.simulate_normalized(&s.norm_x(x_m), &x0)
            .into_iter()
            .map(|v| s.denorm_f(v))
            .collect()
    }

    /// The model is linear: its transfer function `D + C (zI - A)^-1 B` as a difference
    /// equation (characteristic polynomial of `A` and Markov parameters).
    fn linearize(&self) -> LinearArx {
        let (a, num) = self.transfer_function_normalized();
        let gain = self.scaling.gain_n_per_m();
        LinearArx {
            a,
            b: num.into_iter().map(|v| v * gain).enumerate().collect(),
        }
    }

    fn scaling(&self) -> Scaling {
        self.scaling
    }

    fn to_json(&self) -> serde_json::Value {
        let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
            m.row_iter().map(|r| r.iter().copied().collect()).collect()
        };
        json!({
            "states": self.a.nrows(),
            "A": rows(&self.a),
            "B_normalized": self.b.as_slice(),
            "C_normalized": self.c.as_slice(),
            "D_normalized": self.d,
            "singular_values": self.singular_values,
            "poles": self.poles().iter().map(|p| [p.re, p.im]).collect::<Vec<_>>(),
        })
    }

    fn describe(&self) -> String {
        format!("state space (PO-MOESP subspace), {} states", self.a.nrows())
    }
}

/// Coefficients `[1, a1, .., an]` of `det(zI - A) = z^n + a1 z^(n-1) + .. + an`,
/// expanded from the eigenvalues.
pub fn characteristic_polynomial(a: &DMatrix<f64>) -> Vec<f64> {
    let mut coef = vec![Complex::new(1.0, 0.0)];
    for lambda in a.complex_eigenvalues().iter() {
        let mut next = coef.clone();
        next.push(Complex::new(0.0, 0.0));
        for i in 1..next.len() {
            next[i] -= lambda * coef[i - 1];
        }
        coef = next;
    }
    coef.iter().map(|c| c.re).collect()
}
