//! The paper's bench on ltvkit: five perturbed and reconfiguring spring-mass-damper plants, the
//! chirp experiment and its splits, the plant-derived baselines, the closed loop on the true
//! plants, the whole study with its configuration, and its report (tables, figures, HTML).
//!
//! It is built on the public API of the `ltvkit` crate only, and `ltvkit` knows nothing of it:
//! a user with their own system never needs this crate.

pub mod baseline;
pub mod config;
pub mod config_file;
pub mod excite;
pub mod experiment;
pub mod explain;
pub mod plant;
pub mod preset;
pub mod published;
pub mod report;
pub mod study;
pub mod tracking;

pub use config::Config;
pub use plant::{Plant, Scenario};
pub use preset::Preset;
