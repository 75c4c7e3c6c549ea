//! lathe-design: the numerics the controller is designed with, run before the control loop
//! starts (allocation is fine here). Configuration-free: the app turns its TOML tables into the
//! plain inputs these functions take.
//!
//! | module | what it is | paper |
//! | --- | --- | --- |
//! | [`linalg`] | matrix exponential/logarithm, ZOH, DARE, Stein, eigenvalues | design numerics |
//! | [`microhardness`] | the sample shape function, the sample mean variance, the hardness-driven force scatter | section 2, eqs. 1-18 |
//! | [`model`] | eq. 25 tool-actuator, eq. 23/28 force model, the delay, the disturbance model, eq. 26 augmentation | section 4 |
//! | [`chatter`] | the edge's compliance passive and controlled, the stability lobes, their independent check | chatter (beyond the paper) |
//! | [`plqg`] | the P-LQG design: LQR with output-regulation feedforward, Kalman gains, the law as matrices, margins, the mismatch screen, covariance predictions | section 4, eq. 27 |
#![warn(missing_docs)]

pub mod chatter;
pub mod linalg;
pub mod microhardness;
pub mod model;
pub mod plqg;
