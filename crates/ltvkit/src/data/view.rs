//! Trajectories borrowed from memory the caller owns (a numpy array, a decoded file buffer):
//! fitted where they lie, without the copy into a [`Dataset`](super::Dataset).

use rayon::prelude::*;

use super::{check_finite, check_shapes, Sizes};
use crate::error::{check_positive, Error, Result};

/// One run's samples in the layout of a [`Trajectory`](super::Trajectory): `x` holds the
/// N + 1 states and `u` the N inputs, each sample contiguous (column-major `p x (N+1)`, which
/// is also time-first row-major `(N+1, p)`, as a C-ordered numpy array stores it).
///
/// Invariants: those of a `Trajectory`, checked by [`DatasetView::new`]; a view from
/// [`DatasetView::shapes_only`] has its shapes checked and leaves its values to the fit.
#[derive(Debug, Clone, Copy)]
pub struct TrajectoryView<'a> {
    x: &'a [f64],
    u: &'a [f64],
    p: usize,
    steps: usize,
    free: bool,
}

impl<'a> TrajectoryView<'a> {
    /// A view of samples already known to be valid.
    pub(crate) fn unchecked(x: &'a [f64], u: &'a [f64], p: usize, steps: usize) -> Self {
        TrajectoryView {
            x,
            u,
            p,
            steps,
            free: false,
        }
    }

    /// Marks this run as a free response (or not), as [`Trajectory::with_free`](super::Trajectory::with_free).
    pub(crate) fn with_free(self, free: bool) -> Self {
        TrajectoryView { free, ..self }
    }

    /// True for a free-response run (u = 0 from a random initial state).
    pub fn is_free(&self) -> bool {
        self.free
    }

    /// State `x(k)`.
    pub fn state(&self, k: usize) -> &'a [f64] {
        &self.x[k * self.p..(k + 1) * self.p]
    }

    /// Input `u(k)`.
    pub fn input(&self, k: usize) -> &'a [f64] {
        let q = self.n_inputs();
        &self.u[k * q..(k + 1) * q]
    }

    /// The view of one run given as `(x, u)`, its shapes checked against `p` states and `q`
    /// inputs (the dimensions of run 0); `index` names the run in errors.
    fn checked(index: usize, x: Samples<'a>, u: Samples<'a>, p: usize, q: usize) -> Result<Self> {
        x.check(index, "states", p)?;
        u.check(index, "inputs", q)?;
        let sizes = Sizes {
            states: p,
            samples: x.samples,
            steps: u.samples,
        };
        check_shapes(index, &sizes)?;
        Ok(TrajectoryView::unchecked(x.values, u.values, p, u.samples))
    }

    /// The first non-finite value, named as [`Dataset`](super::Dataset) names it.
    pub(crate) fn check_values(&self, index: usize) -> Result<()> {
        check_finite(self.x, self.p, index, "x")?;
        check_finite(self.u, self.n_inputs(), index, "u")
    }

    /// Number of steps N (inputs); the states have N + 1 samples.
    pub fn len(&self) -> usize {
        self.steps
    }

    /// Always false (N >= 1 is an invariant); present because `len` is.
    pub fn is_empty(&self) -> bool {
        self.steps == 0
    }

    pub fn n_states(&self) -> usize {
        self.p
    }

    pub fn n_inputs(&self) -> usize {
        self.u.len() / self.steps
    }

    /// The states, sample after sample: `x(k)` is `states()[k p..(k + 1) p]`.
    pub fn states(&self) -> &'a [f64] {
        self.x
    }

    /// The inputs, sample after sample: `u(k)` is `inputs()[k q..(k + 1) q]`.
    pub fn inputs(&self) -> &'a [f64] {
        self.u
    }
}

/// One run's states or inputs as the caller holds them: `samples` samples of `width` values,
/// sample after sample.
#[derive(Debug, Clone, Copy)]
pub struct Samples<'a> {
    pub values: &'a [f64],
    pub samples: usize,
    pub width: usize,
}

impl Samples<'_> {
    /// `width` is the dimension of run 0 (`expected`), and the values fill the shape.
    fn check(&self, index: usize, name: &str, expected: usize) -> Result<()> {
        if self.width != expected {
            return Err(Error::shape(
                format!("trajectory {index} {name}"),
                format!("{expected} {name} (as trajectory 0)"),
                self.width,
            ));
        }
        if self.values.len() != self.samples * self.width {
            return Err(Error::shape(
                format!("trajectory {index} {name} values"),
                format!(
                    "{} ({} samples of {})",
                    self.samples * self.width,
                    self.samples,
                    self.width
                ),
                self.values.len(),
            ));
        }
        Ok(())
    }
}

/// Borrowed trajectories with a shared sample time: what COSMIC needs of a dataset.
///
/// Invariants: those of a [`Dataset`](super::Dataset) (at least one run, each valid, equal
/// dimensions, `dt` finite and `> 0`), except that a view built by
/// [`DatasetView::shapes_only`] has not yet had its values checked finite: the fit that reads
/// it checks them in its own pass ([`Cosmic::fit_view`](crate::identify::cosmic::Cosmic::fit_view)),
/// which saves a pass over memory.
#[derive(Debug, Clone)]
pub struct DatasetView<'a> {
    runs: Vec<TrajectoryView<'a>>,
    dt: f64,
    /// False when built by [`DatasetView::shapes_only`]: the values are not yet known finite.
    scanned: bool,
}

impl<'a> DatasetView<'a> {
    /// Checks and borrows the `(x, u)` samples of each run: the checks of
    /// [`Dataset::from_parts`](super::Dataset::from_parts), with errors naming the run's index
    /// (the first faulty one; the finiteness scan is parallel over runs).
    pub fn new(
        parts: impl IntoIterator<Item = (Samples<'a>, Samples<'a>)>,
        dt: f64,
    ) -> Result<Self> {
        let view = DatasetView::shapes_only(parts, dt)?;
        view.check_values()?;
        Ok(DatasetView {
            scanned: true,
            ..view
        })
    }

    /// [`DatasetView::new`] without the scan of the values for non-finite ones: for a fit that
    /// checks them as it reads them.
    pub fn shapes_only(
        parts: impl IntoIterator<Item = (Samples<'a>, Samples<'a>)>,
        dt: f64,
    ) -> Result<Self> {
        check_positive("dt", dt)?;
        let parts: Vec<_> = parts.into_iter().collect();
        let Some((x, u)) = parts.first() else {
            return Err(Error::insufficient("dataset has no trajectories", 1, 0));
        };
        let (p, q) = (x.width, u.width);
        let runs = parts
            .into_iter()
            .enumerate()
            .map(|(l, (x, u))| TrajectoryView::checked(l, x, u, p, q))
            .collect::<Result<Vec<_>>>()?;
        Ok(DatasetView {
            runs,
            dt,
            scanned: false,
        })
    }

    /// The first non-finite value, named by run, step and entry (parallel over runs); none in
    /// a view built by [`DatasetView::new`] or from a dataset.
    pub fn check_values(&self) -> Result<()> {
        if self.scanned {
            return Ok(());
        }
        let faults: Vec<Result<()>> = self
            .runs
            .par_iter()
            .enumerate()
            .map(|(l, run)| run.check_values(l))
            .collect();
        faults.into_iter().collect()
    }

    /// A view of runs already known to be valid.
    pub(crate) fn unchecked(runs: Vec<TrajectoryView<'a>>, dt: f64) -> Self {
        DatasetView {
            runs,
            dt,
            scanned: true,
        }
    }

    /// The runs, at least one.
    pub fn trajectories(&self) -> &[TrajectoryView<'a>] {
        &self.runs
    }

    /// Marks the runs whose flag is set as free responses (u = 0 from a random initial state),
    /// one flag per run.
    pub fn with_free(mut self, free: &[bool]) -> Result<Self> {
        if free.len() != self.runs.len() {
            return Err(Error::shape(
                "free",
                format!("{} flags (one per trajectory)", self.runs.len()),
                free.len(),
            ));
        }
        for (run, &f) in self.runs.iter_mut().zip(free) {
            *run = run.with_free(f);
        }
        Ok(self)
    }

    /// The forced runs, in order.
    pub fn forced(&self) -> impl Iterator<Item = &TrajectoryView<'a>> {
        self.runs.iter().filter(|t| !t.free)
    }

    /// The free-response runs, in order.
    pub fn free(&self) -> impl Iterator<Item = &TrajectoryView<'a>> {
        self.runs.iter().filter(|t| t.free)
    }

    /// The first `count` runs (at least one).
    pub fn take(&self, count: usize) -> Result<Self> {
        if count == 0 || count > self.runs.len() {
            return Err(Error::insufficient(
                format!("the first {count} of {} trajectories", self.runs.len()),
                count.max(1),
                self.runs.len(),
            ));
        }
        Ok(DatasetView {
            runs: self.runs[..count].to_vec(),
            ..self.clone()
        })
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    pub fn len(&self) -> usize {
        self.runs.len()
    }

    /// Always false (a view has at least one run); present because `len` is.
    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }

    pub fn n_states(&self) -> usize {
        self.runs[0].n_states()
    }

    pub fn n_inputs(&self) -> usize {
        self.runs[0].n_inputs()
    }

    /// The longest run's number of steps.
    pub fn horizon(&self) -> usize {
        self.runs.iter().map(TrajectoryView::len).max().unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::DMatrix;
    use proptest::prelude::*;

    use super::*;
    use crate::data::{Dataset, Trajectory};
    use crate::identify::Method;
    use crate::identify::{Cosmic, StepStatistics};

    /// A run as the views take it: its states and inputs, sample after sample.
    fn samples(m: &DMatrix<f64>) -> Samples<'_> {
        Samples {
            values: m.as_slice(),
            samples: m.ncols(),
            width: m.nrows(),
        }
    }

    fn message<T: std::fmt::Debug>(r: Result<T>) -> String {
        r.unwrap_err().to_string()
    }

    type Parts = Vec<(DMatrix<f64>, DMatrix<f64>)>;

    /// Each fault gets the error `Dataset::from_parts` gives for it, naming the same run.
    #[test]
    fn faults_get_the_datasets_errors() {
        let good = || {
            (
                DMatrix::from_element(2, 5, 0.5),
                DMatrix::from_element(1, 4, 0.25),
            )
        };
        let faults: Vec<(&str, Parts)> = vec![
            ("no runs", vec![]),
            (
                "no steps",
                vec![good(), (DMatrix::zeros(2, 1), DMatrix::zeros(1, 0))],
            ),
            (
                "samples",
                vec![good(), (DMatrix::zeros(2, 4), DMatrix::zeros(1, 4))],
            ),
            (
                "states",
                vec![good(), (DMatrix::zeros(3, 5), DMatrix::zeros(1, 4))],
            ),
            (
                "inputs",
                vec![good(), (DMatrix::zeros(2, 5), DMatrix::zeros(2, 4))],
            ),
            (
                "no states",
                vec![(DMatrix::zeros(0, 5), DMatrix::zeros(1, 4))],
            ),
            (
                "nan x",
                vec![good(), good(), {
                    let (mut x, u) = good();
                    x[(1, 3)] = f64::NAN;
                    (x, u)
                }],
            ),
            (
                "inf u",
                vec![good(), {
                    let (x, mut u) = good();
                    u[(0, 2)] = f64::INFINITY;
                    (x, u)
                }],
            ),
        ];
        for (what, parts) in faults {
            let view = DatasetView::new(parts.iter().map(|(x, u)| (samples(x), samples(u))), 1.0);
            let owned = Dataset::from_parts(
                parts.iter().map(|(x, u)| (x.clone(), u.clone(), false)),
                1.0,
                0.0,
            );
            assert_eq!(message(view), message(owned), "{what}");
        }
        let (x, u) = good();
        let bad_dt = DatasetView::new([(samples(&x), samples(&u))], 0.0);
        assert!(message(bad_dt).contains("dt"));
        let short = Samples {
            values: &x.as_slice()[..9],
            ..samples(&x)
        };
        let err = message(DatasetView::new([(short, samples(&u))], 1.0));
        assert!(
            err.contains("trajectory 0 states values") && err.contains("10"),
            "{err}"
        );
    }

    /// An unscanned view's non-finite value is found by the COSMIC fit that reads it, with the
    /// error a dataset gives, on the statistics path (short) and the streamed one (long); sums
    /// beyond the float range of finite values are named as such.
    #[test]
    fn cosmic_names_what_an_unscanned_view_holds() {
        for steps in [30, 5000] {
            for (run, entry, value) in [
                (0, (1, 0), f64::NAN),
                (2, (0, steps), f64::INFINITY),
                (1, (0, 7), f64::NEG_INFINITY),
            ] {
                let mut parts: Parts = (0..3)
                    .map(|l| {
                        let t = run_of(2, 1, steps, l);
                        let (x, u, _) = t.into_parts();
                        (x, u)
                    })
                    .collect();
                parts[run].0[entry] = value;
                let owned = Dataset::from_parts(
                    parts.iter().map(|(x, u)| (x.clone(), u.clone(), false)),
                    1.0,
                    0.0,
                );
                let view = DatasetView::shapes_only(
                    parts.iter().map(|(x, u)| (samples(x), samples(u))),
                    1.0,
                )
                .unwrap();
                let fit = Cosmic::new(0.1).unwrap().fit(&view);
                assert_eq!(message(fit), message(owned), "{steps} steps, run {run}");
                let stats = StepStatistics::from_view(&view);
                assert_eq!(message(stats), message(view.check_values()));
            }
            let huge: Vec<Trajectory> = (0..2)
                .map(|l| {
                    let (x, u, _) = run_of(2, 1, steps, l).into_parts();
                    Trajectory::new(x * 1e200, u).unwrap()
                })
                .collect();
            let data = Dataset::new(huge, 1.0, 0.0).unwrap();
            let err = message(Cosmic::new(0.1).unwrap().fit(&data.view()));
            assert!(err.contains("beyond the float range"), "{err}");
        }
    }

    /// A run without inputs (q = 0) keeps its number of steps.
    #[test]
    fn runs_without_inputs_keep_their_steps() {
        let (x, u) = (
            DMatrix::from_element(2, 7, 1.0),
            DMatrix::<f64>::zeros(0, 6),
        );
        let view = DatasetView::new([(samples(&x), samples(&u))], 0.5).unwrap();
        assert_eq!(
            (view.horizon(), view.n_states(), view.n_inputs(), view.dt()),
            (6, 2, 0, 0.5)
        );
    }

    fn run_of(p: usize, q: usize, n: usize, seed: u64) -> Trajectory {
        let value = |i: usize, j: usize, salt: u64| {
            let h = (i as u64 * 7919 + j as u64 * 104_729 + (seed + salt) * 1_000_003) % 2_000_003;
            h as f64 / 1_000_001.5 - 1.0
        };
        let x = DMatrix::from_fn(p, n + 1, |i, j| value(i, j, 0));
        let u = DMatrix::from_fn(q, n, |i, j| value(i, j, 7));
        Trajectory::new(x, u).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(12))]

        /// COSMIC on views of caller-held samples is bitwise COSMIC on the dataset, on the
        /// statistics path (short horizons) and the streamed one (long horizons).
        #[test]
        fn cosmic_on_views_is_cosmic_on_the_dataset(
            p in 1usize..4,
            q in 0usize..3,
            long in any::<bool>(),
            lengths in prop::collection::vec(1usize..40, 1..5),
            seed in 0u64..1000,
        ) {
            let extra = if long { 4200 } else { 0 };
            let runs: Vec<Trajectory> = lengths
                .iter()
                .enumerate()
                .map(|(l, &n)| run_of(p, q, n + extra, seed + l as u64))
                .collect();
            let data = Dataset::new(runs, 0.1, 0.0).unwrap();
            let view = DatasetView::new(
                data.trajectories().iter().map(|t| (samples(t.x()), samples(t.u()))),
                0.1,
            )
            .unwrap();
            let cosmic = Cosmic::new(0.3).unwrap();
            match (cosmic.fit(&data.view()), cosmic.fit(&view)) {
                (Ok(owned), Ok(borrowed)) => prop_assert_eq!(owned.model, borrowed.model),
                (owned, borrowed) => prop_assert_eq!(message(owned), message(borrowed)),
            }
            prop_assert_eq!(
                StepStatistics::from_view(&data.view()).unwrap(),
                StepStatistics::from_view(&view).unwrap()
            );
        }
    }
}
