//! Finite-horizon LQR and closed-loop simulation on the true plants.

pub mod closed_loop;
pub mod lqr;

pub use closed_loop::{reference, run, track, ClosedLoopRun, Tracking};
pub use lqr::{design, design_with, Lqr, LqrWeights, LqrWorkspace};
