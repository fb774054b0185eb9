//! How good a model is: trajectory prediction loss, residual ECDF, tracking error statistics.

use serde::Serialize;

use crate::data::{DatasetView, TrajectoryView};
use crate::error::Result;
use crate::linalg::size::{with_sizes, Size};
use crate::model::{propagate, LtvModel};

/// A rollout or closed loop has diverged once a state is this many times the scale of what it
/// is compared with (the largest magnitude of the recorded states, or of the reference; at
/// least 1): its error is then +inf, reported as diverged, never as a huge finite number.
pub const DIVERGENCE_FACTOR: f64 = 1e6;

/// The magnitude beyond which values compared with `reference` count as diverged.
pub fn divergence_bound(reference: &[f64]) -> f64 {
    DIVERGENCE_FACTOR * reference.iter().fold(1.0_f64, |m, v| m.max(v.abs()))
}

/// Trajectory prediction loss over a set (paper eq. trajectory-loss).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictionLoss {
    /// Mean of the per-trajectory RMSE; +inf when any trajectory diverged.
    pub mean: f64,
    /// Population standard deviation of the per-trajectory RMSE; +inf when any diverged.
    pub std: f64,
    /// `RMSE_l = sqrt(1/N Σ_{k=1..N} ‖x̂(k) - x(k)‖²)`; +inf for a diverged rollout (a
    /// non-finite state, or one beyond [`DIVERGENCE_FACTOR`] times the recorded states' scale).
    pub per_trajectory: Vec<f64>,
    /// How many trajectories diverged.
    pub diverged: usize,
}

/// Rolls the model out open loop from each trajectory's true `x(0)` with its recorded inputs.
pub fn prediction_loss(model: &LtvModel, data: &DatasetView) -> Result<PredictionLoss> {
    let mut per_trajectory = Vec::with_capacity(data.len());
    let (p, q) = (model.n_states(), model.n_inputs());
    for group in data.trajectories().chunks(LANES) {
        let rmse = with_sizes!(p, q, |pn, qn| rmse_side_by_side((pn, qn), model, group));
        per_trajectory.extend(rmse?);
    }
    let diverged = per_trajectory.iter().filter(|v| v.is_infinite()).count();
    let (mean, std) = mean_std(&per_trajectory);
    Ok(PredictionLoss {
        mean,
        std,
        per_trajectory,
        diverged,
    })
}

/// Trajectories whose rollouts [`prediction_loss`] runs in lockstep: one rollout is a chain of
/// dependent steps, and independent chains side by side overlap.
const LANES: usize = 4;

/// `RMSE_l` of each trajectory of `group` (at most [`LANES`]), the rollouts in lockstep. Each
/// rollout and its sum of squares (over steps, then states) is the one of the trajectory alone.
fn rmse_side_by_side<P: Size, Q: Size>(
    dims: (P, Q),
    model: &LtvModel,
    group: &[TrajectoryView],
) -> Result<Vec<f64>> {
    for t in group {
        model.check_predictable(t)?;
    }
    let (p, q) = (dims.0.get(), dims.1.get());
    let mut lanes: Vec<Lane> = group.iter().map(|t| Lane::new(t, p)).collect();
    let longest = group.iter().map(TrajectoryView::len).max().unwrap_or(0);
    let mut next = vec![0.0; p];
    for k in 0..longest {
        let (a, b) = (model.a_slice(k), model.b_slice(k));
        for lane in lanes
            .iter_mut()
            .filter(|lane| k < lane.steps && !lane.diverged)
        {
            let u = &lane.inputs[k * q..(k + 1) * q];
            propagate(dims, a, &lane.state, b, u, &mut next);
            // Column 0 is the true x(0); the prediction starts at column 1.
            let truth = &lane.states[(k + 1) * p..(k + 2) * p];
            for (&x_hat, &x) in next.iter().zip(truth) {
                if x_hat.is_nan() || x_hat.abs() > lane.bound {
                    lane.diverged = true;
                    break;
                }
                lane.sum += (x_hat - x) * (x_hat - x);
            }
            lane.state.copy_from_slice(&next);
        }
    }
    // Within the bound, the sum of squares is finite.
    Ok(lanes
        .iter()
        .map(|lane| {
            if lane.diverged {
                f64::INFINITY
            } else {
                (lane.sum / lane.steps as f64).sqrt()
            }
        })
        .collect())
}

/// One rollout of [`rmse_side_by_side`]: the recorded run, the predicted state, and the sum of
/// squared errors so far.
struct Lane<'a> {
    states: &'a [f64],
    inputs: &'a [f64],
    steps: usize,
    bound: f64,
    state: Vec<f64>,
    sum: f64,
    diverged: bool,
}

impl<'a> Lane<'a> {
    fn new(t: &TrajectoryView<'a>, p: usize) -> Self {
        let states = t.states();
        Lane {
            states,
            inputs: t.inputs(),
            steps: t.len(),
            bound: divergence_bound(states),
            state: states[..p].to_vec(),
            sum: 0.0,
            diverged: false,
        }
    }
}

/// Two-sided 97.5 % quantiles of Student's t with 1..=30 degrees of freedom (to 3 decimals).
const T_975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

/// The mean of `values` and the half-width of its 95 % confidence interval (Student's t with
/// n - 1 degrees of freedom on the sample standard deviation; the normal 1.96 beyond 31
/// values). The half-width is +inf for fewer than two values; `None` for no values.
pub fn mean_ci95(values: &[f64]) -> Option<(f64, f64)> {
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    match n {
        0 => None,
        1 => Some((mean, f64::INFINITY)),
        _ => {
            let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            let t = T_975.get(n - 2).copied().unwrap_or(1.96);
            Some((mean, t * (var / n as f64).sqrt()))
        }
    }
}

/// Mean and population standard deviation; both +inf if any value is infinite, 0 for no values.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (0.0, 0.0);
    }
    if values.iter().any(|v| !v.is_finite()) {
        return (f64::INFINITY, f64::INFINITY);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Empirical CDF points `(value, fraction <= value)` of a sorted sample.
pub fn ecdf(sorted: &[f64]) -> Vec<(f64, f64)> {
    let n = sorted.len() as f64;
    sorted
        .iter()
        .enumerate()
        .map(|(i, &v)| (v, (i + 1) as f64 / n))
        .collect()
}

/// Tracking statistics of absolute errors `e = |x1 - r1|`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackingStats {
    pub mean: f64,
    pub std: f64,
    pub rmse: f64,
}

impl TrackingStats {
    /// From absolute errors; non-finite errors make every statistic +inf.
    pub fn from_errors(errors: &[f64]) -> Self {
        let (mean, std) = mean_std(errors);
        let rmse = if errors.is_empty() {
            0.0
        } else {
            (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
        };
        let rmse = if rmse.is_finite() {
            rmse
        } else {
            f64::INFINITY
        };
        TrackingStats { mean, std, rmse }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Dataset;

    /// `P(0 < T < t)` for Student's t with `nu` degrees of freedom, by Simpson's rule on the
    /// density (the constant `Γ((ν+1)/2) / (√(νπ) Γ(ν/2))` by its recurrence in ν).
    fn t_mass(nu: usize, t: f64) -> f64 {
        let mut c = [1.0 / std::f64::consts::PI, 0.5 / std::f64::consts::SQRT_2];
        for k in 3..=nu {
            // c(k) = c(k-2) sqrt((k-2)/k) (k-1)/(k-2)
            let slot = (k - 1) % 2;
            c[slot] *= ((k - 2) as f64 / k as f64).sqrt() * (k - 1) as f64 / (k - 2) as f64;
        }
        let constant = c[(nu - 1) % 2];
        let density = |x: f64| constant * (1.0 + x * x / nu as f64).powf(-(nu as f64 + 1.0) / 2.0);
        let steps = 20_000;
        let h = t / steps as f64;
        let inner: f64 = (1..steps)
            .map(|i| if i % 2 == 1 { 4.0 } else { 2.0 } * density(i as f64 * h))
            .sum();
        h / 3.0 * (density(0.0) + inner + density(t))
    }

    #[test]
    fn the_t_quantiles_hold_97_5_percent() {
        for (i, &t) in T_975.iter().enumerate() {
            let mass = t_mass(i + 1, t);
            assert!(
                (mass - 0.475).abs() < 2e-4,
                "nu = {}: P(0 < T < {t}) = {mass}",
                i + 1
            );
        }
    }

    #[test]
    fn intervals_of_known_samples() {
        assert_eq!(mean_ci95(&[]), None);
        assert_eq!(mean_ci95(&[2.0]), Some((2.0, f64::INFINITY)));
        // Mean 2, sample std 1, n = 3: half-width 4.303 / sqrt(3).
        let (mean, half) = mean_ci95(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(mean, 2.0);
        assert!((half - 4.303 / 3f64.sqrt()).abs() < 1e-12);
    }
    use crate::data::Trajectory;
    use nalgebra::DMatrix;

    #[test]
    fn loss_of_exact_model_is_zero_and_of_offset_is_known() {
        let a = DMatrix::from_element(1, 1, 0.9);
        let b = DMatrix::from_element(1, 1, 1.0);
        let model = LtvModel::time_invariant(a, b, 3, 0.1).unwrap();
        let u = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, -1.0]);
        let x = model
            .rollout(DMatrix::from_element(1, 1, 1.0).column(0), &u)
            .unwrap();
        let mut shifted = x.clone();
        for k in 1..4 {
            shifted[(0, k)] += 2.0;
        }
        let data = Dataset::new(
            vec![
                Trajectory::new(x, u.clone()).unwrap(),
                Trajectory::new(shifted, u).unwrap(),
            ],
            0.1,
            0.0,
        )
        .unwrap();
        let loss = prediction_loss(&model, &data.view()).unwrap();
        assert!(loss.per_trajectory[0].abs() < 1e-15);
        assert!((loss.per_trajectory[1] - 2.0).abs() < 1e-12);
        assert!((loss.mean - 1.0).abs() < 1e-12 && (loss.std - 1.0).abs() < 1e-12);
    }

    #[test]
    fn diverged_rollout_gives_inf_not_nan() {
        let model = scalar_model(1e200, 0.0, 4);
        let x = DMatrix::from_row_slice(1, 5, &[1.0, 1.0, 1.0, 1.0, 1.0]);
        let data = Dataset::new(
            vec![Trajectory::new(x, DMatrix::zeros(1, 4)).unwrap()],
            0.1,
            0.0,
        )
        .unwrap();
        let loss = prediction_loss(&model, &data.view()).unwrap();
        assert_eq!(loss.diverged, 1);
        assert!(loss.mean.is_infinite() && loss.std.is_infinite());
    }

    /// `x(k+1) = a x(k) + b u(k)` over `horizon` steps.
    fn scalar_model(a: f64, b: f64, horizon: usize) -> LtvModel {
        let [a, b] = [a, b].map(|v| DMatrix::from_element(1, 1, v));
        LtvModel::time_invariant(a, b, horizon, 0.1).unwrap()
    }

    /// The RMSE of one trajectory from [`LtvModel::predict`], summed over steps, then states.
    fn rmse_alone(model: &LtvModel, t: &Trajectory) -> f64 {
        let predicted = model.predict(t).unwrap();
        let bound = divergence_bound(t.x().as_slice());
        let p = t.n_states();
        let mut sum = 0.0;
        for (x_hat, x) in predicted.as_slice()[p..].iter().zip(&t.x().as_slice()[p..]) {
            if x_hat.is_nan() || x_hat.abs() > bound {
                return f64::INFINITY;
            }
            sum += (x_hat - x) * (x_hat - x);
        }
        (sum / t.len() as f64).sqrt()
    }

    proptest::proptest! {
        /// Side by side, each trajectory's loss is bitwise its rollout's alone: any count (full
        /// and partial groups), shapes, mixed lengths, and unstable models that diverge in some
        /// runs and not in others.
        #[test]
        fn lockstep_losses_are_each_trajectory_alone(
            p in 1usize..5,
            q in 0usize..3,
            count in 1usize..10,
            growth in proptest::prop_oneof![0.5f64..1.0, 1.2f64..1.6],
            seed in 0u64..1000,
        ) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let horizon = 60;
            let a = (0..horizon)
                .map(|_| DMatrix::from_fn(p, p, |i, j| {
                    growth * f64::from(u8::from(i == j)) + rng.random_range(-0.2..0.2)
                }))
                .collect();
            let b = (0..horizon)
                .map(|_| DMatrix::from_fn(p, q, |_, _| rng.random_range(-1.0..1.0)))
                .collect();
            let model = LtvModel::new(a, b, 0.1).unwrap();
            let trajectories: Vec<Trajectory> = (0..count)
                .map(|_| {
                    let n = rng.random_range(1..=horizon);
                    let scale = if rng.random_bool(0.3) { 1e-9 } else { 1.0 };
                    let x = DMatrix::from_fn(p, n + 1, |_, _| scale * rng.random_range(-1.0..1.0));
                    let u = DMatrix::from_fn(q, n, |_, _| rng.random_range(-1.0..1.0));
                    Trajectory::new(x, u).unwrap()
                })
                .collect();
            let data = Dataset::new(trajectories, 0.1, 0.0).unwrap();
            let loss = prediction_loss(&model, &data.view()).unwrap();
            let alone: Vec<f64> = data.trajectories().iter().map(|t| rmse_alone(&model, t)).collect();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            proptest::prop_assert_eq!(bits(&loss.per_trajectory), bits(&alone));
            proptest::prop_assert_eq!(loss.diverged, alone.iter().filter(|v| v.is_infinite()).count());
        }
    }

    #[test]
    fn a_trajectory_the_model_cannot_predict_is_an_error() {
        let model = scalar_model(0.5, 1.0, 3);
        let run = |n: usize| Trajectory::new(DMatrix::zeros(1, n + 1), DMatrix::zeros(1, n));
        let data = Dataset::new(vec![run(3).unwrap(), run(4).unwrap()], 0.1, 0.0).unwrap();
        let err = prediction_loss(&model, &data.view())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("at most 3 steps") && err.contains("4 steps"),
            "{err}"
        );
        let wide = Trajectory::new(DMatrix::zeros(2, 3), DMatrix::zeros(1, 2)).unwrap();
        let data = Dataset::new(vec![wide], 0.1, 0.0).unwrap();
        let err = prediction_loss(&model, &data.view())
            .unwrap_err()
            .to_string();
        assert!(err.contains("trajectory dimensions"), "{err}");
    }

    #[test]
    fn tracking_stats_match_hand_computation() {
        let s = TrackingStats::from_errors(&[1.0, 3.0]);
        assert_eq!((s.mean, s.std), (2.0, 1.0));
        assert!((s.rmse - 5f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn ecdf_reaches_one() {
        let e = ecdf(&[0.1, 0.2, 0.4, 0.8]);
        assert_eq!(e[0], (0.1, 0.25));
        assert_eq!(e[3], (0.8, 1.0));
    }
}
