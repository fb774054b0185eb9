//! Findings generated from the numbers: which method predicts best per scenario and by how much,
//! and how COSMIC's controller tracks compared with the paper's two baselines. No claim here is
//! written by hand; every sentence is computed from `StudyResults`.

use crate::study::{ModelId, ModelKind, ModelResults, ScenarioResults, StudyResults};

use super::format::{ratio, value};
use super::tables::{Prediction, Tracking};

/// The generated text: a summary and one sentence per scenario for each table.
#[derive(Debug, Clone, PartialEq)]
pub struct Findings {
    pub summary: String,
    pub prediction: Vec<String>,
    pub tracking: Vec<String>,
}

/// The best identified model of a scenario by mean test loss, with its loss.
pub fn best_identified(s: &ScenarioResults) -> Option<(&ModelResults, f64)> {
    ranked_identified(s).into_iter().next()
}

/// Identified models with a finite test loss, best first (ties keep table order).
fn ranked_identified(s: &ScenarioResults) -> Vec<(&ModelResults, f64)> {
    let mut ranked: Vec<(&ModelResults, f64)> = s
        .models
        .iter()
        .filter(|m| m.model.kind() == ModelKind::Identified)
        .filter_map(|m| Prediction::of(m).mean().map(|v| (m, v)))
        .collect();
    ranked.sort_by(|a, b| a.1.total_cmp(&b.1));
    ranked
}

/// "3.20× lower than X (0.0400)" or "1.50× higher than X (...)" or "equal to X (...)".
fn compare(best: f64, name: &str, other: f64) -> String {
    if value(best) == value(other) {
        return format!("equal to {name} ({})", value(other));
    }
    if best == 0.0 {
        return format!("against {} for {name}", value(other));
    }
    let (factor, direction) = if best < other {
        (other / best, "lower")
    } else {
        (best / other, "higher")
    };
    // Near-equal values read better as a percentage than as "1.00×".
    if factor < 1.05 {
        format!(
            "{:.1} % {direction} than {name} ({})",
            (factor - 1.0) * 100.0,
            value(other)
        )
    } else {
        format!(
            "{}× {direction} than {name} ({})",
            ratio(factor),
            value(other)
        )
    }
}

fn prediction_sentence(s: &ScenarioResults) -> String {
    let ranked = ranked_identified(s);
    let mut sentence = match ranked.as_slice() {
        [] => format!(
            "{}: no identified model produced a finite test loss.",
            s.scenario.label()
        ),
        [(best, v), rest @ ..] => {
            let mut text = format!(
                "{}: {} has the lowest mean test loss among the identified models ({})",
                s.scenario.label(),
                best.model.name(),
                value(*v)
            );
            match rest.first() {
                Some((second, v2)) => {
                    let runner_up = format!("the runner-up {}", second.model.name());
                    text.push_str(&format!(", {}", compare(*v, &runner_up, *v2)));
                }
                None => text.push_str(", the only identified model with a finite loss"),
            }
            if let Some(lin) = s.models.iter().find(|m| m.model == ModelId::Linearization) {
                match Prediction::of(lin) {
                    Prediction::Ok { mean, .. } => {
                        text.push_str(&format!(", and {}", compare(*v, lin.model.name(), mean)))
                    }
                    Prediction::Diverged { .. } => {
                        text.push_str(&format!(", while {} diverged", lin.model.name()))
                    }
                    Prediction::Failed(_) => {
                        text.push_str(&format!(", while {} has no result", lin.model.name()))
                    }
                }
            }
            text.push('.');
            text
        }
    };
    let diverged: Vec<&str> = s
        .models
        .iter()
        .filter(|m| matches!(Prediction::of(m), Prediction::Diverged { .. }))
        .map(|m| m.model.name())
        .collect();
    let failed: Vec<&str> = s
        .models
        .iter()
        .filter(|m| matches!(Prediction::of(m), Prediction::Failed(_)))
        .map(|m| m.model.name())
        .collect();
    if !diverged.is_empty() {
        sentence.push_str(&format!(" Diverged: {}.", diverged.join(", ")));
    }
    if !failed.is_empty() {
        sentence.push_str(&format!(" Failed: {}.", failed.join(", ")));
    }
    sentence
}

fn tracking_rmse(s: &ScenarioResults, id: ModelId) -> Option<(&ModelResults, Tracking)> {
    s.models
        .iter()
        .find(|m| m.model == id)
        .map(|m| (m, Tracking::of(m)))
}

fn tracking_sentence(s: &ScenarioResults) -> String {
    let Some((cosmic, t)) = tracking_rmse(s, ModelId::Cosmic) else {
        return format!("{}: there is no COSMIC controller.", s.scenario.label());
    };
    let Some([_, _, rmse]) = t.values() else {
        return match t {
            Tracking::Diverged => {
                format!("{}: the COSMIC closed loop diverged.", s.scenario.label())
            }
            _ => format!(
                "{}: the COSMIC controller has no tracking result.",
                s.scenario.label()
            ),
        };
    };
    let mut parts = Vec::new();
    for id in [ModelId::Linearization, ModelId::NominalLti] {
        if let Some((m, other)) = tracking_rmse(s, id) {
            parts.push(match other.values() {
                Some([_, _, r]) => compare(rmse, m.model.name(), r),
                None => format!("while {} has no finite result", m.model.name()),
            });
        }
    }
    let mut text = format!(
        "{}: the tracking RMSE of the {} controller is {}",
        s.scenario.label(),
        cosmic.model.name(),
        value(rmse)
    );
    if !parts.is_empty() {
        text.push_str(", ");
        text.push_str(&parts.join(" and "));
    }
    let best = s
        .models
        .iter()
        .filter_map(|m| Tracking::of(m).values().map(|v| (m, v[2])))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((m, r)) = best {
        if value(r) != value(rmse) {
            text.push_str(&format!(
                "; the lowest RMSE is that of {} ({})",
                m.model.name(),
                value(r)
            ));
        } else {
            text.push_str("; no controller tracks better");
        }
    }
    text.push('.');
    text
}

/// How often each model is the best identified one, as a sentence.
fn summary(results: &StudyResults) -> String {
    let mut wins: Vec<(&str, Vec<&str>)> = Vec::new();
    for s in &results.scenarios {
        if let Some((m, _)) = best_identified(s) {
            match wins.iter_mut().find(|(name, _)| *name == m.model.name()) {
                Some((_, labels)) => labels.push(s.scenario.label()),
                None => wins.push((m.model.name(), vec![s.scenario.label()])),
            }
        }
    }
    if wins.is_empty() {
        return "No identified model produced a finite test loss in any scenario.".to_string();
    }
    wins.sort_by_key(|w| std::cmp::Reverse(w.1.len()));
    let n = results.scenarios.len();
    let parts: Vec<String> = wins
        .iter()
        .map(|(name, labels)| format!("{name} in {} of {n} ({})", labels.len(), labels.join(", ")))
        .collect();
    format!(
        "Lowest mean test prediction loss among the identified models: {}.",
        parts.join("; ")
    )
}

/// All findings of a study.
pub fn findings(results: &StudyResults) -> Findings {
    Findings {
        summary: summary(results),
        prediction: results.scenarios.iter().map(prediction_sentence).collect(),
        tracking: results.scenarios.iter().map(tracking_sentence).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comparisons_read_correctly() {
        assert_eq!(compare(0.01, "B", 0.05), "5.00× lower than B (0.0500)");
        assert_eq!(compare(0.3, "B", 0.1), "3.00× higher than B (0.1000)");
        assert_eq!(compare(0.1810, "B", 0.1807), "0.2 % higher than B (0.1807)");
        assert_eq!(compare(0.10001, "B", 0.1), "equal to B (0.1000)");
        assert_eq!(compare(0.0, "B", 0.1), "against 0.1000 for B");
    }

    #[test]
    fn ties_and_lone_models_are_worded_from_the_numbers() {
        let mut results = crate::report::testdata::results(10);
        let s = &mut results.scenarios[0];
        // Only COSMIC and the baselines keep a loss: COSMIC is the only finite identified model.
        for m in s.models.iter_mut() {
            if m.model.kind() == ModelKind::Identified && m.model != ModelId::Cosmic {
                m.test_loss = None;
                m.failure = Some("rank deficient".into());
            }
        }
        let text = prediction_sentence(s);
        assert!(
            text.contains("COSMIC has the lowest mean test loss among the identified models (0.0145), the only identified model with a finite loss"),
            "{text}"
        );
        assert!(text.ends_with(
            "Failed: TVERA, TVERA/TVOKID, LTVModels, COSMIC single trajectory, LTI least squares."
        ));
        // No identified model at all.
        s.models.retain(|m| m.model.kind() == ModelKind::Baseline);
        assert_eq!(
            prediction_sentence(s),
            "LTV: no identified model produced a finite test loss."
        );
        assert_eq!(tracking_sentence(s), "LTV: there is no COSMIC controller.");
    }
}
