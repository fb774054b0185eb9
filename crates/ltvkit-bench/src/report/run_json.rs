//! `run.json`: the machine-readable record of a run: full configuration, seed, quick flag,
//! version, per-stage timings and the per-model summary numbers. Non-finite numbers are written
//! as `null`, with a `status` field saying why.

use std::path::PathBuf;

use crate::study::StudyResults;
use serde_json::{json, Value};

use super::tables::{Prediction, Tracking};

pub fn run_json(results: &StudyResults, files: &[PathBuf]) -> Value {
    let scenarios: Vec<Value> = results
        .scenarios
        .iter()
        .map(|s| {
            let models: Vec<Value> = s
                .models
                .iter()
                .map(|m| {
                    let prediction_status = match Prediction::of(m) {
                        Prediction::Ok { .. } => "ok",
                        Prediction::Diverged { .. } => "diverged",
                        Prediction::Failed(_) => "failed",
                    };
                    let tracking_status = match Tracking::of(m) {
                        Tracking::Ok { .. } => "ok",
                        Tracking::Diverged => "diverged",
                        Tracking::Missing(_) => "missing",
                    };
                    json!({
                        "name": m.model.name(),
                        "key": m.model.key(),
                        "kind": m.model.kind(),
                        "hyperparameters": m.hyperparameters,
                        "grid_edge": m.grid_edge,
                        "prediction_status": prediction_status,
                        "test_loss": m.test_loss.as_ref().map(|l| json!({
                            "mean": l.mean,
                            "std": l.std,
                            "diverged": l.diverged,
                            "per_trajectory": l.per_trajectory,
                        })),
                        "failure": m.failure,
                        "tracking_status": tracking_status,
                        "tracking": m.tracking,
                        "fit_seconds": m.fit_seconds,
                        "tuning": m.tuning,
                        "residual_samples": m.residuals.len(),
                    })
                })
                .collect();
            json!({
                "scenario": s.scenario,
                "label": s.scenario.label(),
                "reconfiguration_times": s.reconfiguration_times,
                "models": models,
                "cosmic_sweep": s.cosmic_sweep,
            })
        })
        .collect();
    let total: f64 = results.timings.iter().map(|t| t.seconds).sum();
    json!({
        "tool": "ltvkit paper",
        "version": env!("CARGO_PKG_VERSION"),
        "seed": results.config.seed,
        "quick": results.quick,
        "config": results.config,
        "timings": results.timings,
        "total_seconds": total,
        "scenarios": scenarios,
        "files": files
            .iter()
            .map(|p| p.to_string_lossy().replace('\\', "/"))
            .collect::<Vec<_>>(),
    })
}
