//! Absurd sizes from user input are errors naming the setting, never an allocation abort,
//! a capacity-overflow panic or an integer overflow.

use ltvkit::identify::tv::{self, TvParams, MAX_ANDERSON_MEMORY};
use ltvkit::identify::tvera::TveraParams;
use ltvkit::identify::tvokid::TvokidParams;
use ltvkit::prelude::*;
use nalgebra::DMatrix;

fn message<T: std::fmt::Debug>(r: ltvkit::Result<T>) -> String {
    r.unwrap_err().to_string()
}

/// Two forced runs of 5 steps (p = 2, q = 1) and two free ones.
fn small_ensemble() -> Dataset {
    let run = |l: usize, free: bool| {
        let x = DMatrix::from_fn(2, 6, |i, k| ((l * 7 + k * 3 + i) % 5) as f64 - 2.0);
        let u = if free {
            DMatrix::zeros(1, 5)
        } else {
            DMatrix::from_fn(1, 5, |_, k| ((l + k) % 3) as f64 - 1.0)
        };
        Trajectory::new(x, u).unwrap().with_free(free)
    };
    Dataset::new(
        vec![run(0, false), run(1, false), run(2, true), run(3, true)],
        0.1,
        0.0,
    )
    .unwrap()
}

#[test]
fn anderson_memory_is_bounded_before_anything_is_allocated() {
    let huge = TvParams {
        anderson: 1 << 40,
        ..TvParams::default()
    };
    let err = message(huge.check());
    assert!(err.contains("`anderson`"), "{err}");
    // The sweep checks the settings before it builds the solver's workspace.
    let data = small_ensemble();
    let fits = tv::sweep(&data.view(), &[0.1, 1.0], &huge);
    assert_eq!(fits.len(), 2);
    for fit in fits {
        assert!(message(fit).contains("`anderson`"));
    }
    let at_limit = TvParams {
        anderson: MAX_ANDERSON_MEMORY,
        ..TvParams::default()
    };
    assert!(at_limit.check().is_ok());
}

#[test]
fn huge_hankel_sizes_fail_the_data_checks_without_overflow() {
    let data = small_ensemble();
    let tvera = TveraParams {
        future_steps: usize::MAX,
        past_steps: usize::MAX,
        ..TveraParams::default()
    };
    let err = message(tvera.check().and_then(|t| t.fit(&data.view())));
    assert!(
        err.contains("has 5 steps") && err.contains("future_steps + past_steps + 1"),
        "{err}"
    );
    let tvokid = TvokidParams {
        future_steps: usize::MAX,
        past_steps: 2,
        ..TvokidParams::default()
    };
    let err = message(tvokid.check().and_then(|t| t.fit(&data.view())));
    assert!(err.contains("future_steps + past_steps + 1"), "{err}");
}

#[test]
fn a_huge_refit_window_is_clamped_to_the_neighbouring_change_points() {
    use ltvkit::identify::tv::RefitParams;
    // Two regimes, so that the refit has a change point to move.
    let runs: Vec<Trajectory> = (0..3)
        .map(|l| {
            let u = DMatrix::from_fn(1, 20, |_, k| (((l + 1) * (k + 3)) % 7) as f64 - 3.0);
            let mut x = DMatrix::zeros(2, 21);
            x[(0, 0)] = l as f64 - 1.0;
            x[(1, 0)] = 0.5;
            for k in 0..20 {
                let a = if k < 10 { 0.9 } else { 0.5 };
                x[(0, k + 1)] = a * x[(0, k)] + 0.1 * x[(1, k)] + u[(0, k)];
                x[(1, k + 1)] = 0.8 * x[(1, k)] - 0.2 * u[(0, k)];
            }
            Trajectory::new(x, u).unwrap()
        })
        .collect();
    let data = Dataset::new(runs, 0.1, 0.0).unwrap();
    let fit = |window: usize| {
        TvParams {
            lambda: 1e-2,
            refit: Some(RefitParams {
                threshold: 1e-3,
                window,
            }),
            ..TvParams::default()
        }
        .check()
        .unwrap()
        .fit(&data.view())
        .unwrap()
    };
    // A window wider than the data searches the same splits as one exactly as wide.
    assert_eq!(fit(usize::MAX), fit(20));
}
