//! The residual ECDF of the paper's Figure 3: relative absolute position errors of a model's
//! open-loop rollouts (state 0 of the spring-mass-damper plants is the position).

use ltvkit::data::Dataset;
use ltvkit::error::Result;
use ltvkit::model::LtvModel;

/// Relative absolute position residuals `|x̂1(k) - x1(k)| / mean_k |x1(k)|`, k = 1..N, pooled over
/// the trajectories and sorted ascending: the sample of the residual ECDF. A trajectory whose
/// mean absolute position is zero contributes no samples (the ratio is undefined); a diverged
/// rollout contributes +inf samples.
pub fn position_residuals(model: &LtvModel, data: &Dataset) -> Result<Vec<f64>> {
    let mut samples = Vec::new();
    for t in data.trajectories() {
        let predicted = model.predict(t)?;
        let n = t.len();
        let scale = (1..=n).map(|k| t.x()[(0, k)].abs()).sum::<f64>() / n as f64;
        if scale <= 0.0 {
            continue;
        }
        samples.extend((1..=n).map(|k| {
            let r = (predicted[(0, k)] - t.x()[(0, k)]).abs() / scale;
            if r.is_finite() {
                r
            } else {
                f64::INFINITY
            }
        }));
    }
    samples.sort_by(f64::total_cmp);
    Ok(samples)
}
