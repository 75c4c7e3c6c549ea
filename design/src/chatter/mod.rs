//! Regenerative chatter: the chip thickness h0 + x(t) - mu x(t - T) closes a loop through the
//! cut around the tool, and the tool chatters when that loop is unstable. This module gives
//! the limiting depth of cut b_lim over spindle speed (the stability lobes) for the passive tool
//! and for the tool with the P-LQG loop closed, from the tool holder's structure, the controller
//! and the force model.
//!
//! - [`compliance`]: the edge's compliance, passive or with the sampled-data loop closed;
//! - [`lobes()`]: the lobes by the parametric sweep of the characteristic equation over the
//!   chatter frequency;
//! - [`lifted`]: an independent check, the spectral radius of the truth's exact linear map over
//!   one tick (the sampled-data loop and the delay line, all harmonics included).

pub mod compliance;
pub mod lifted;
pub mod lobes;

pub use compliance::{
    CompliancePoint, ControlledLoop, EdgeCompliance, LawResponse, MeasuredCompliance,
    PulseTransfer, held_command,
};
pub use lifted::{LiftedCheck, LiftedLoop};
pub use lobes::{CutDynamics, DepthLimit, LobeCurve, Lobes, depth_limit_at, lobes};
