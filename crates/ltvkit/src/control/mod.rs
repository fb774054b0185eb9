//! Finite-horizon LQR on any LTV model, and closed-loop simulation on any true system.

pub mod closed_loop;
pub mod lqr;

pub use closed_loop::{simulate, ClosedLoopRun, StepFn, System};
pub use lqr::{design, design_with, Lqr, LqrWeights, LqrWorkspace, TrackingLaw};
