//! Dense linear algebra for the design pipeline (not the real-time path).
//!
//! Everything works on [`nalgebra::DMatrix<f64>`] and allocates freely: it runs once, before
//! the control loop starts. Every fallible function validates shapes and finiteness first
//! and returns a [`LinalgError`] instead of panicking.
//!
//! | function | what |
//! | --- | --- |
//! | [`expm()`], [`zoh`] | matrix exponential, exact zero-order-hold discretization |
//! | [`logm()`], [`d2c_zoh`], [`resample_zoh`] | real matrix logarithm, its inverse discretization, rate change |
//! | [`eigenvalues`], [`spectral_radius`], [`min_symmetric_eigenvalue`] | spectra and definiteness |
//! | [`solve_stein`] | discrete Lyapunov (Stein) equation X = A'XA + Q |
//! | [`solve_dare`] | discrete algebraic Riccati equation, LQR / Kalman gains |
//! | [`balanced_truncation`] | Hankel singular values, a minimal (balanced) realization |
//!
//! Physical models here mix units (tool displacement in metres, velocity in m/s, force in
//! newtons), so matrices are routinely scaled over 10+ orders of magnitude. The algorithms
//! balance such data by exact power-of-two diagonal similarities before iterating (see
//! `balance`), and judge accuracy by scale-invariant (componentwise) measures.

mod balance;
mod balanced;
mod check;
pub mod dare;
pub mod eig;
pub mod error;
pub mod expm;
mod hqr;
pub mod logm;
mod pbh;
pub mod stein;

pub use balanced::{Truncation, balanced_truncation};
pub use dare::{DareSolution, solve_dare};
pub use eig::{
    eigenvalues, ensure_positive_semidefinite, equilibrated_min_eigenvalue,
    min_symmetric_eigenvalue, spectral_radius,
};
pub use error::{DareAssumptions, LinalgError};
pub use expm::{expm, zoh};
pub use logm::{d2c_zoh, logm, resample_zoh};
pub use nalgebra::Complex;
pub use stein::{
    solve_regulator_equations, solve_stein, solve_stein_sylvester, stationary_covariance,
};
