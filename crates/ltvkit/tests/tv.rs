//! LTVModels (total-variation ADMM) against independent computations: clarabel on the same
//! SOCP, the subgradient optimality conditions, exact recovery of a single jump, and the
//! time-invariant least-squares limit.

mod tv_common;

use ltvkit::identify::tv::{self, DifferenceOrder, RefitParams, Tv, TvParams};
use ltvkit::{Dataset, Error, Identifier};
use nalgebra::DMatrix;
use tv_common::*;

fn tight(lambda: f64, order: DifferenceOrder) -> TvParams {
    TvParams {
        lambda,
        order,
        eps_abs: 1e-9,
        eps_rel: 1e-9,
        max_iter: 200_000,
        ..TvParams::default()
    }
}

fn compare_with_clarabel(data: &Dataset, lambda: f64, order: DifferenceOrder) -> (f64, f64) {
    let fit = Tv::new(tight(lambda, order)).unwrap().solve(data).unwrap();
    let (c_ref, f_ref) = clarabel_tv(data, lambda, order, 1e-10);
    let c = stacked(&fit.penalized);
    // The reference objective recomputed from the data at clarabel's point.
    let f_ref_data = tv::objective(data, &c_ref, lambda, order).unwrap();
    assert!((f_ref - f_ref_data).abs() <= 1e-8 * f_ref.abs(), "{f_ref} vs {f_ref_data}");
    let rel = (fit.objective - f_ref_data).abs() / f_ref_data.abs();
    (rel, max_block_diff(&c, &c_ref))
}

#[test]
fn matches_clarabel_single_trajectory() {
    for (seed, lambda) in [(1, 1e-2), (2, 3e-2), (3, 1e-1), (4, 3e-3)] {
        let data = jump_dataset(seed, 2, 1, &[40], 0.05);
        let (rel, diff) = compare_with_clarabel(&data, lambda, DifferenceOrder::First);
        assert!(rel <= 1e-6, "seed {seed}: objective rel diff {rel:e}");
        assert!(diff <= 1e-4, "seed {seed}: solution diff {diff:e}");
    }
}

#[test]
fn matches_clarabel_many_trajectories_of_different_lengths() {
    for (seed, lambda) in [(11, 1e-2), (12, 1e-1), (13, 1e-3)] {
        let data = jump_dataset(seed, 2, 1, &[30, 30, 22], 0.05);
        let (rel, diff) = compare_with_clarabel(&data, lambda, DifferenceOrder::First);
        assert!(rel <= 1e-6, "seed {seed}: objective rel diff {rel:e}");
        assert!(diff <= 1e-4, "seed {seed}: solution diff {diff:e}");
    }
}

#[test]
fn matches_clarabel_second_differences() {
    for (seed, lambda) in [(21, 1e-2), (22, 1e-1)] {
        let data = jump_dataset(seed, 2, 1, &[30, 30], 0.05);
        let (rel, diff) = compare_with_clarabel(&data, lambda, DifferenceOrder::Second);
        assert!(rel <= 1e-6, "seed {seed}: objective rel diff {rel:e}");
        assert!(diff <= 1e-4, "seed {seed}: solution diff {diff:e}");
    }
}
