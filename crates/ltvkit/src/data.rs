//! Trajectory data: the input of every identification method.
//!
//! States are stored column-wise (`p x (N+1)`, column `k` is `x(k)`) and inputs likewise
//! (`q x N`), so that a time step is one contiguous column.
//!
//! The fields are private and every constructor validates, so a [`Trajectory`] or [`Dataset`]
//! that exists is well formed and the code reading it (identifiers' hot loops) may rely on it.

use nalgebra::{DMatrix, DVectorView};

use crate::error::{check_positive, first_non_finite, Error, Result};

mod view;
pub use view::{DatasetView, Samples, TrajectoryView};

/// One recorded run: `N + 1` state samples and the `N` inputs held between them.
///
/// Invariants (checked by every constructor): `x` is `p x (N+1)` and `u` is `q x N` with
/// `N >= 1`, `p >= 1` (`q` may be 0); every entry is finite. There is no in-place access to
/// `x` or `u`: take them out with [`Trajectory::into_parts`] and build a new trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// States, `p x (N+1)`.
    x: DMatrix<f64>,
    /// Inputs, `q x N`.
    u: DMatrix<f64>,
    /// A free-response run (u = 0 from a random initial state), as used by TVERA ensembles.
    free: bool,
}

impl Trajectory {
    /// A forced run; checks the shapes and finiteness (errors name it trajectory 0; build a
    /// dataset with [`Dataset::from_parts`] to have errors name each run's index).
    pub fn new(x: DMatrix<f64>, u: DMatrix<f64>) -> Result<Self> {
        let t = Trajectory { x, u, free: false };
        t.validate(0)?;
        Ok(t)
    }

    /// Marks this run as a free response (or not). The flag is not an invariant of the data:
    /// methods that need `u = 0` for free runs check it themselves.
    pub fn with_free(mut self, free: bool) -> Self {
        self.free = free;
        self
    }

    /// States, `p x (N+1)`; column `k` is `x(k)`.
    pub fn x(&self) -> &DMatrix<f64> {
        &self.x
    }

    /// Inputs, `q x N`; column `k` is `u(k)`.
    pub fn u(&self) -> &DMatrix<f64> {
        &self.u
    }

    /// True for a free-response run (see [`Trajectory::with_free`]).
    pub fn is_free(&self) -> bool {
        self.free
    }

    /// The states, inputs and free flag, moved out (e.g. to edit them and build a new run).
    pub fn into_parts(self) -> (DMatrix<f64>, DMatrix<f64>, bool) {
        (self.x, self.u, self.free)
    }

    /// Number of steps N (inputs); the states have N + 1 samples.
    pub fn len(&self) -> usize {
        self.u.ncols()
    }

    /// Always false (N >= 1 is an invariant); present because `len` is.
    pub fn is_empty(&self) -> bool {
        self.u.ncols() == 0
    }

    pub fn n_states(&self) -> usize {
        self.x.nrows()
    }

    pub fn n_inputs(&self) -> usize {
        self.u.nrows()
    }

    /// State `x(k)`.
    pub fn state(&self, k: usize) -> DVectorView<'_, f64> {
        self.x.column(k)
    }

    /// Input `u(k)`.
    pub fn input(&self, k: usize) -> DVectorView<'_, f64> {
        self.u.column(k)
    }

    /// Checks shapes and finiteness; `index` names the trajectory in messages.
    fn validate(&self, index: usize) -> Result<()> {
        check_run(
            index,
            Sizes {
                states: self.x.nrows(),
                samples: self.x.ncols(),
                steps: self.u.ncols(),
            },
            self.x.as_slice(),
            self.u.as_slice(),
        )
    }

    /// The run as a [`TrajectoryView`] (no copy).
    pub fn view(&self) -> TrajectoryView<'_> {
        TrajectoryView::unchecked(
            self.x.as_slice(),
            self.u.as_slice(),
            self.n_states(),
            self.len(),
        )
        .with_free(self.free)
    }
}

/// The sizes of a run's samples as stored: `states` x `samples` state values and `steps`
/// inputs.
pub(crate) struct Sizes {
    pub states: usize,
    pub samples: usize,
    pub steps: usize,
}

/// The checks of a run (its shapes shared with the views): at least one step,
/// one more state sample than inputs, at least one state, every value finite. `x` and `u`
/// hold the samples column by column.
pub(crate) fn check_run(index: usize, sizes: Sizes, x: &[f64], u: &[f64]) -> Result<()> {
    check_shapes(index, &sizes)?;
    check_finite(x, sizes.states, index, "x")?;
    check_finite(u, u.len() / sizes.steps, index, "u")
}

/// The shape checks of [`check_run`].
pub(crate) fn check_shapes(index: usize, sizes: &Sizes) -> Result<()> {
    let &Sizes {
        states,
        samples,
        steps,
    } = sizes;
    if steps == 0 {
        return Err(Error::insufficient(
            format!("trajectory {index} has no steps (at least one input and two states needed)"),
            1,
            0,
        ));
    }
    if samples != steps + 1 {
        return Err(Error::shape(
            format!("trajectory {index} states"),
            format!("{} samples (inputs + 1)", steps + 1),
            format!("{samples} samples"),
        ));
    }
    if states == 0 {
        return Err(Error::shape(
            format!("trajectory {index} states"),
            "at least one state",
            "0",
        ));
    }
    Ok(())
}

/// `values` hold `rows` per sample; the first non-finite one is named by trajectory, step and
/// entry.
pub(crate) fn check_finite(values: &[f64], rows: usize, index: usize, name: &str) -> Result<()> {
    match first_non_finite(values) {
        Some(at) => Err(Error::NonFinite {
            what: format!(
                "trajectory {index}, step {}, {name}{}",
                at / rows,
                at % rows + 1
            ),
        }),
        None => Ok(()),
    }
}

/// L trajectories with a shared sample time and start time. Lengths may differ; all start at
/// `t0`, so step `k` means time `t0 + k dt` in every trajectory.
///
/// Invariants (checked by every constructor): at least one trajectory, each valid (see
/// [`Trajectory`]), all with the same state dimension p and input dimension q; `dt` finite and
/// `> 0`; `t0` finite.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    trajectories: Vec<Trajectory>,
    dt: f64,
    t0: f64,
}

impl Dataset {
    /// Checks: at least one trajectory, `dt > 0`, finite `t0`, equal state and input
    /// dimensions (each trajectory is already valid).
    pub fn new(trajectories: Vec<Trajectory>, dt: f64, t0: f64) -> Result<Self> {
        Dataset::assemble(trajectories, dt, t0, |_, _| Ok(()))
    }

    /// Builds the trajectories from `(x, u, free)` parts (as [`Trajectory::into_parts`] gives
    /// them) and checks everything [`Dataset::new`] and [`Trajectory::new`] check, with errors
    /// naming the index of the faulty trajectory: the constructor for data read from a file.
    pub fn from_parts(
        parts: impl IntoIterator<Item = (DMatrix<f64>, DMatrix<f64>, bool)>,
        dt: f64,
        t0: f64,
    ) -> Result<Self> {
        // Unchecked until `assemble` validates them; none escapes on error.
        let trajectories = parts
            .into_iter()
            .map(|(x, u, free)| Trajectory { x, u, free })
            .collect();
        Dataset::assemble(trajectories, dt, t0, |l, t| t.validate(l))
    }

    /// The shared checks of the constructors; `check` is applied to every trajectory after its
    /// dimensions, so the first fault found is reported in the same order by both.
    fn assemble(
        trajectories: Vec<Trajectory>,
        dt: f64,
        t0: f64,
        check: impl Fn(usize, &Trajectory) -> Result<()>,
    ) -> Result<Self> {
        check_positive("dt", dt)?;
        check_t0(t0)?;
        let first = trajectories
            .first()
            .ok_or_else(|| Error::insufficient("dataset has no trajectories", 1, 0))?;
        let (p, q) = (first.n_states(), first.n_inputs());
        for (l, t) in trajectories.iter().enumerate() {
            if t.n_states() != p {
                return Err(Error::shape(
                    format!("trajectory {l} states"),
                    format!("{p} states (as trajectory 0)"),
                    t.n_states(),
                ));
            }
            if t.n_inputs() != q {
                return Err(Error::shape(
                    format!("trajectory {l} inputs"),
                    format!("{q} inputs (as trajectory 0)"),
                    t.n_inputs(),
                ));
            }
            check(l, t)?;
        }
        Ok(Dataset {
            trajectories,
            dt,
            t0,
        })
    }

    /// The same trajectories with another sample time (checked like in [`Dataset::new`]).
    pub fn with_dt(mut self, dt: f64) -> Result<Self> {
        check_positive("dt", dt)?;
        self.dt = dt;
        Ok(self)
    }

    /// The same trajectories with another start time (checked like in [`Dataset::new`]).
    pub fn with_t0(mut self, t0: f64) -> Result<Self> {
        check_t0(t0)?;
        self.t0 = t0;
        Ok(self)
    }

    /// The trajectories, at least one.
    pub fn trajectories(&self) -> &[Trajectory] {
        &self.trajectories
    }

    /// The runs and sample time as a [`DatasetView`] (no copy).
    pub fn view(&self) -> DatasetView<'_> {
        DatasetView::unchecked(
            self.trajectories.iter().map(Trajectory::view).collect(),
            self.dt,
        )
    }

    /// The trajectories, moved out (e.g. to rebuild the dataset with some of them changed).
    pub fn into_trajectories(self) -> Vec<Trajectory> {
        self.trajectories
    }

    /// Sample time, finite and > 0.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Start time of every trajectory, finite.
    pub fn t0(&self) -> f64 {
        self.t0
    }

    pub fn len(&self) -> usize {
        self.trajectories.len()
    }

    /// Always false (a dataset has at least one trajectory); present because `len` is.
    pub fn is_empty(&self) -> bool {
        self.trajectories.is_empty()
    }

    /// State dimension p, shared by all trajectories.
    pub fn n_states(&self) -> usize {
        self.trajectories[0].n_states()
    }

    /// Input dimension q, shared by all trajectories.
    pub fn n_inputs(&self) -> usize {
        self.trajectories[0].n_inputs()
    }

    /// The longest trajectory's number of steps: the horizon a model fitted on this data covers.
    pub fn horizon(&self) -> usize {
        self.trajectories
            .iter()
            .map(Trajectory::len)
            .max()
            .unwrap_or(0)
    }

    /// True when every trajectory has the same number of steps.
    pub fn is_uniform(&self) -> bool {
        self.trajectories.iter().all(|t| t.len() == self.horizon())
    }

    /// The forced runs only (free responses removed), keeping dt and t0.
    pub fn forced(&self) -> Vec<&Trajectory> {
        self.trajectories.iter().filter(|t| !t.free).collect()
    }

    /// The free-response runs only.
    pub fn free(&self) -> Vec<&Trajectory> {
        self.trajectories.iter().filter(|t| t.free).collect()
    }

    /// A dataset of the first `count` trajectories (e.g. the single-trajectory methods).
    pub fn take(&self, count: usize) -> Result<Dataset> {
        Dataset::new(
            self.trajectories.iter().take(count).cloned().collect(),
            self.dt,
            self.t0,
        )
    }
}

fn check_t0(t0: f64) -> Result<()> {
    if t0.is_finite() {
        Ok(())
    } else {
        Err(Error::param("t0", format!("must be finite, got {t0}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj(p: usize, q: usize, n: usize) -> Trajectory {
        Trajectory::new(DMatrix::zeros(p, n + 1), DMatrix::zeros(q, n)).unwrap()
    }

    /// `(x, u, free)` parts of a valid run, p = 2, q = 1, N = 4.
    fn parts() -> (DMatrix<f64>, DMatrix<f64>, bool) {
        traj(2, 1, 4).into_parts()
    }

    fn message<T: std::fmt::Debug>(r: Result<T>) -> String {
        r.unwrap_err().to_string()
    }

    #[test]
    fn rejects_wrong_state_count() {
        let err = Trajectory::new(DMatrix::zeros(2, 5), DMatrix::zeros(1, 5)).unwrap_err();
        assert!(err.to_string().contains("trajectory 0 states"), "{err}");
    }

    #[test]
    fn trajectory_new_refuses_each_invariant_violation() {
        let err = message(Trajectory::new(DMatrix::zeros(2, 1), DMatrix::zeros(1, 0)));
        assert!(err.contains("trajectory 0 has no steps"), "{err}");
        let err = message(Trajectory::new(DMatrix::zeros(2, 4), DMatrix::zeros(1, 4)));
        assert_eq!(
            err,
            "shape mismatch in trajectory 0 states: expected 5 samples (inputs + 1), got 4 samples"
        );
        let err = message(Trajectory::new(DMatrix::zeros(0, 5), DMatrix::zeros(1, 4)));
        assert!(
            err.contains("trajectory 0 states") && err.contains("at least one state"),
            "{err}"
        );
        let mut x = DMatrix::zeros(2, 5);
        x[(1, 2)] = f64::NAN;
        let err = message(Trajectory::new(x, DMatrix::zeros(1, 4)));
        assert_eq!(err, "non-finite value in trajectory 0, step 2, x2");
        let mut u = DMatrix::zeros(1, 4);
        u[(0, 3)] = f64::NEG_INFINITY;
        let err = message(Trajectory::new(DMatrix::zeros(2, 5), u));
        assert_eq!(err, "non-finite value in trajectory 0, step 3, u1");
    }

    #[test]
    fn trajectories_without_inputs_are_valid() {
        let t = traj(2, 0, 3);
        assert_eq!((t.n_states(), t.n_inputs(), t.len()), (2, 0, 3));
    }

    #[test]
    fn names_trajectory_step_and_field_of_a_nan() {
        let (mut x, u, free) = parts();
        x[(1, 3)] = f64::NAN;
        let err = message(Dataset::from_parts([parts(), (x, u, free)], 0.1, 0.0));
        assert_eq!(err, "non-finite value in trajectory 1, step 3, x2");
    }

    #[test]
    fn from_parts_names_the_faulty_trajectory() {
        let (x, _, _) = parts();
        let err = message(Dataset::from_parts(
            [parts(), parts(), (x, DMatrix::zeros(1, 5), false)],
            0.1,
            0.0,
        ));
        assert!(err.contains("trajectory 2 states"), "{err}");
        let err = message(Dataset::from_parts(
            [parts(), (DMatrix::zeros(2, 1), DMatrix::zeros(1, 0), true)],
            0.1,
            0.0,
        ));
        assert!(err.contains("trajectory 1 has no steps"), "{err}");
        let (_, mut u, _) = parts();
        u[(0, 0)] = f64::INFINITY;
        let err = message(Dataset::from_parts(
            [parts(), parts(), parts(), (DMatrix::zeros(2, 5), u, false)],
            0.1,
            0.0,
        ));
        assert_eq!(err, "non-finite value in trajectory 3, step 0, u1");
        let err = message(Dataset::from_parts(
            [parts(), (DMatrix::zeros(3, 5), DMatrix::zeros(1, 4), false)],
            0.1,
            0.0,
        ));
        assert!(
            err.contains("trajectory 1 states") && err.contains("2 states (as trajectory 0)"),
            "{err}"
        );
    }

    #[test]
    fn rejects_mismatched_inputs_and_bad_dt() {
        let err = Dataset::new(vec![traj(2, 1, 4), traj(2, 2, 4)], 0.1, 0.0).unwrap_err();
        assert!(err.to_string().contains("trajectory 1 inputs"), "{err}");
        let err = message(Dataset::new(vec![traj(2, 1, 4), traj(3, 1, 4)], 0.1, 0.0));
        assert!(err.contains("trajectory 1 states"), "{err}");
        for dt in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            let err = message(Dataset::new(vec![traj(2, 1, 4)], dt, 0.0));
            assert!(err.contains("`dt`"), "{err}");
            let err = message(Dataset::from_parts([parts()], dt, 0.0));
            assert!(err.contains("`dt`"), "{err}");
            let data = Dataset::new(vec![traj(2, 1, 4)], 0.1, 0.0).unwrap();
            assert!(message(data.with_dt(dt)).contains("`dt`"));
        }
        for t0 in [f64::NAN, f64::NEG_INFINITY] {
            let err = message(Dataset::new(vec![traj(2, 1, 4)], 0.1, t0));
            assert!(err.contains("`t0`"), "{err}");
            let data = Dataset::new(vec![traj(2, 1, 4)], 0.1, 0.0).unwrap();
            assert!(message(data.with_t0(t0)).contains("`t0`"));
        }
        let err = message(Dataset::new(vec![], 0.1, 0.0));
        assert!(err.contains("dataset has no trajectories"), "{err}");
        let none: [(DMatrix<f64>, DMatrix<f64>, bool); 0] = [];
        let err = message(Dataset::from_parts(none, 0.1, 0.0));
        assert!(err.contains("dataset has no trajectories"), "{err}");
        let err = message(Dataset::new(vec![traj(2, 1, 4)], 0.1, 0.0).unwrap().take(0));
        assert!(err.contains("dataset has no trajectories"), "{err}");
    }

    #[test]
    fn accessors_round_trip() {
        let x = DMatrix::from_fn(2, 4, |i, k| (i + 10 * k) as f64);
        let u = DMatrix::from_fn(1, 3, |_, k| -(k as f64));
        let t = Trajectory::new(x.clone(), u.clone()).unwrap();
        assert_eq!((t.x(), t.u(), t.is_free()), (&x, &u, false));
        assert_eq!(t.clone().into_parts(), (x.clone(), u.clone(), false));
        let free = t.clone().with_free(true);
        assert!(free.is_free());
        assert_eq!(free.clone().with_free(false), t);

        let data = Dataset::from_parts(
            [(x.clone(), u.clone(), false), (x.clone(), u.clone(), true)],
            0.25,
            -1.5,
        )
        .unwrap();
        assert_eq!((data.dt(), data.t0(), data.len()), (0.25, -1.5, 2));
        assert_eq!(data.trajectories(), [t.clone(), free.clone()]);
        assert_eq!(
            data,
            Dataset::new(vec![t.clone(), free], 0.25, -1.5).unwrap()
        );
        let moved = data.clone().with_dt(0.5).unwrap().with_t0(2.0).unwrap();
        assert_eq!((moved.dt(), moved.t0()), (0.5, 2.0));
        assert_eq!(moved.trajectories(), data.trajectories());
        let runs: Vec<_> = data
            .into_trajectories()
            .into_iter()
            .map(Trajectory::into_parts)
            .collect();
        assert_eq!(runs, [(x.clone(), u.clone(), false), (x, u, true)]);
    }

    #[test]
    fn ragged_lengths_are_allowed() {
        let d = Dataset::new(vec![traj(2, 1, 4), traj(2, 1, 7)], 0.1, 0.0).unwrap();
        assert_eq!(d.horizon(), 7);
        assert!(!d.is_uniform());
    }
}
