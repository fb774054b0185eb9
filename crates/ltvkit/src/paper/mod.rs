//! The paper's bench, built on the core's public API: five perturbed and reconfiguring
//! spring-mass-damper plants, the chirp experiment and its splits, the plant-derived baselines,
//! the closed loop on the true plants, and the whole study with its configuration.
//!
//! Nothing in the core (data, model, identify, linalg, metrics, tune, control) imports this
//! module; a user with their own system never needs it.

pub mod baseline;
pub mod config;
pub mod excite;
pub mod experiment;
pub mod plant;
pub mod study;
pub mod tracking;

pub use config::Config;
pub use plant::{Plant, Scenario};
