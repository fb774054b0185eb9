//! The forced runs regrouped entry by entry for the per-step regressions.
//!
//! A regressor column of a per-step regression holds one entry (an input or a state at some
//! step) of every forced run. Gathered straight from the runs, each value is a load from a
//! different allocation; regrouped once, so that entry `i` of all runs is contiguous, a column
//! is one copy.

use crate::data::TrajectoryView;

/// Entry `i` of every forced run's inputs (or states), side by side, for every `i`.
pub(crate) struct ForcedColumns {
    runs: usize,
    /// `inputs[i * runs + l]` is entry `i` of run `l`'s column-major input matrix.
    inputs: Vec<f64>,
    /// `states[i * runs + l]` is entry `i` of run `l`'s column-major state matrix.
    states: Vec<f64>,
}

impl ForcedColumns {
    /// Regroups `forced`, runs of one shape (as an ensemble's are).
    pub(crate) fn new(forced: &[TrajectoryView]) -> Self {
        let runs = forced.len();
        let regroup = |entries: &[&[f64]]| {
            let len = entries.first().map_or(0, |e| e.len());
            let mut out = vec![0.0; len * runs];
            for (l, run) in entries.iter().enumerate() {
                for (column, &value) in out.chunks_exact_mut(runs).zip(*run) {
                    column[l] = value;
                }
            }
            out
        };
        let inputs: Vec<&[f64]> = forced.iter().map(TrajectoryView::inputs).collect();
        let states: Vec<&[f64]> = forced.iter().map(TrajectoryView::states).collect();
        ForcedColumns {
            runs,
            inputs: regroup(&inputs),
            states: regroup(&states),
        }
    }

    /// Entry `i` of every run's inputs (`u(k)` entry `c` is `i = k·r + c`).
    pub(crate) fn input(&self, i: usize) -> &[f64] {
        &self.inputs[i * self.runs..(i + 1) * self.runs]
    }

    /// Entry `i` of every run's states (`x(k)` entry `s` is `i = k·m + s`).
    pub(crate) fn state(&self, i: usize) -> &[f64] {
        &self.states[i * self.runs..(i + 1) * self.runs]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Trajectory;
    use nalgebra::DMatrix;

    #[test]
    fn columns_are_the_runs_entries() {
        let run = |l: usize| {
            let x = DMatrix::from_fn(2, 5, |s, k| (100 * l + 10 * k + s) as f64);
            let u = DMatrix::from_fn(3, 4, |c, k| -((100 * l + 10 * k + c) as f64));
            Trajectory::new(x, u).unwrap()
        };
        let runs: Vec<Trajectory> = (0..4).map(run).collect();
        let refs: Vec<TrajectoryView> = runs.iter().map(Trajectory::view).collect();
        let columns = ForcedColumns::new(&refs);
        for k in 0..4 {
            for c in 0..3 {
                let expected: Vec<f64> = runs.iter().map(|t| t.u()[(c, k)]).collect();
                assert_eq!(columns.input(k * 3 + c), &expected[..]);
            }
        }
        for k in 0..5 {
            for s in 0..2 {
                let expected: Vec<f64> = runs.iter().map(|t| t.x()[(s, k)]).collect();
                assert_eq!(columns.state(k * 2 + s), &expected[..]);
            }
        }
    }
}
