//! The discrete linear time-varying model `x(k+1) = A(k) x(k) + B(k) u(k)` that every method
//! produces and every controller is designed on.

use nalgebra::{DMatrix, DMatrixView, DVectorView};

use crate::data::{Trajectory, TrajectoryView};
use crate::error::{check_positive, first_non_finite, Error, Result};
use crate::linalg::size::{with_sizes, Size};

/// One `(A(k), B(k))` per step `k = 0..N-1`, and the sample time they were built for.
///
/// The blocks live in two flat column-major buffers (`A(k)` at `a[k p² .. (k+1) p²]`, `B(k)` at
/// `b[k p q .. (k+1) p q]`) so that long horizons cost two allocations, not one per block.
#[derive(Debug, Clone, PartialEq)]
pub struct LtvModel {
    a: Vec<f64>,
    b: Vec<f64>,
    p: usize,
    q: usize,
    dt: f64,
}

impl LtvModel {
    /// Validates: at least one step, `A(k)` p x p, `B(k)` p x q for every k, finite, `dt > 0`.
    pub fn new(a: Vec<DMatrix<f64>>, b: Vec<DMatrix<f64>>, dt: f64) -> Result<Self> {
        check_positive("dt", dt)?;
        if a.is_empty() {
            return Err(Error::insufficient("model has no steps", 1, 0));
        }
        if a.len() != b.len() {
            return Err(Error::shape("model B steps", a.len(), b.len()));
        }
        let p = a[0].nrows();
        let q = b[0].ncols();
        if p == 0 {
            return Err(Error::shape("model A(0)", "at least 1 x 1", "0 x 0"));
        }
        for (k, (ak, bk)) in a.iter().zip(&b).enumerate() {
            if ak.shape() != (p, p) {
                return Err(Error::shape(
                    format!("model A({k})"),
                    format!("{p} x {p}"),
                    format!("{} x {}", ak.nrows(), ak.ncols()),
                ));
            }
            if bk.shape() != (p, q) {
                return Err(Error::shape(
                    format!("model B({k})"),
                    format!("{p} x {q}"),
                    format!("{} x {}", bk.nrows(), bk.ncols()),
                ));
            }
            if ak.iter().any(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: format!("model A({k})"),
                });
            }
            if bk.iter().any(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: format!("model B({k})"),
                });
            }
        }
        let flat_a = a.iter().flat_map(|m| m.iter().copied()).collect();
        let flat_b = b.iter().flat_map(|m| m.iter().copied()).collect();
        Ok(LtvModel {
            a: flat_a,
            b: flat_b,
            p,
            q,
            dt,
        })
    }

    /// From the flat column-major buffers (see [`LtvModel`]): `a` holds N blocks of p x p,
    /// `b` N blocks of p x q. Validates lengths, finiteness and `dt > 0` like [`LtvModel::new`].
    pub fn from_flat(a: Vec<f64>, b: Vec<f64>, p: usize, q: usize, dt: f64) -> Result<Self> {
        check_positive("dt", dt)?;
        if p == 0 {
            return Err(Error::shape("model A(0)", "at least 1 x 1", "0 x 0"));
        }
        let (pp, pq) = (p * p, p * q);
        if a.is_empty() {
            return Err(Error::insufficient("model has no steps", 1, 0));
        }
        if !a.len().is_multiple_of(pp) {
            return Err(Error::shape(
                "model flat A length",
                format!("a multiple of {p} x {p} = {pp}"),
                a.len(),
            ));
        }
        let n = a.len() / pp;
        if b.len() != n * pq {
            return Err(Error::shape(
                "model flat B length",
                format!("{n} steps x {p} x {q} = {}", n * pq),
                b.len(),
            ));
        }
        if let Some(i) = first_non_finite(&a) {
            return Err(Error::NonFinite {
                what: format!("model A({})", i / pp),
            });
        }
        if let Some(i) = first_non_finite(&b) {
            return Err(Error::NonFinite {
                what: format!("model B({})", i / pq.max(1)),
            });
        }
        Ok(LtvModel { a, b, p, q, dt })
    }

    /// From `(N, p, p)` and `(N, p, q)` arrays in C order (each block row-major, as numpy and
    /// `.npz` files hold them); validated like [`LtvModel::from_flat`].
    pub fn from_row_major(a: &[f64], b: &[f64], p: usize, q: usize, dt: f64) -> Result<Self> {
        LtvModel::from_flat(
            transpose_blocks(a, p, p),
            transpose_blocks(b, p, q),
            p,
            q,
            dt,
        )
    }

    /// `A` as an `(N, p, p)` array in C order.
    pub fn a_row_major(&self) -> Vec<f64> {
        transpose_blocks(&self.a, self.p, self.p)
    }

    /// `B` as an `(N, p, q)` array in C order.
    pub fn b_row_major(&self) -> Vec<f64> {
        transpose_blocks(&self.b, self.q, self.p)
    }

    /// The same `(A, B)` at each of `horizon` steps.
    pub fn time_invariant(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        horizon: usize,
        dt: f64,
    ) -> Result<Self> {
        LtvModel::new(vec![a; horizon], vec![b; horizon], dt)
    }

    pub fn a(&self, k: usize) -> DMatrixView<'_, f64> {
        DMatrixView::from_slice(self.a_slice(k), self.p, self.p)
    }

    pub fn b(&self, k: usize) -> DMatrixView<'_, f64> {
        DMatrixView::from_slice(self.b_slice(k), self.p, self.q)
    }

    /// `A(k)` as its column-major entries.
    pub fn a_slice(&self, k: usize) -> &[f64] {
        let pp = self.p * self.p;
        &self.a[k * pp..(k + 1) * pp]
    }

    /// `B(k)` as its column-major entries.
    pub fn b_slice(&self, k: usize) -> &[f64] {
        let pq = self.p * self.q;
        &self.b[k * pq..(k + 1) * pq]
    }

    /// All `A(k)` blocks, flat and column-major, step after step.
    pub fn a_flat(&self) -> &[f64] {
        &self.a
    }

    /// All `B(k)` blocks, flat and column-major, step after step.
    pub fn b_flat(&self) -> &[f64] {
        &self.b
    }

    /// The steps `range` of this model as a model of their own.
    pub fn steps(&self, range: std::ops::Range<usize>) -> Result<Self> {
        if range.start >= range.end || range.end > self.horizon() {
            return Err(Error::shape(
                "model step range",
                format!("a non-empty range within 0..{}", self.horizon()),
                format!("{}..{}", range.start, range.end),
            ));
        }
        let (pp, pq) = (self.p * self.p, self.p * self.q);
        Ok(LtvModel {
            a: self.a[range.start * pp..range.end * pp].to_vec(),
            b: self.b[range.start * pq..range.end * pq].to_vec(),
            p: self.p,
            q: self.q,
            dt: self.dt,
        })
    }

    /// The same blocks with another sample time.
    pub fn with_dt(&self, dt: f64) -> Result<Self> {
        check_positive("dt", dt)?;
        Ok(LtvModel { dt, ..self.clone() })
    }

    /// Number of steps N.
    pub fn horizon(&self) -> usize {
        self.a.len() / (self.p * self.p)
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    pub fn n_states(&self) -> usize {
        self.p
    }

    pub fn n_inputs(&self) -> usize {
        self.q
    }

    /// `C(k) = [A(k)ᵀ; B(k)ᵀ]`, the d x p unknown of the least-squares methods.
    pub fn stacked(&self, k: usize) -> DMatrix<f64> {
        let (p, q) = (self.n_states(), self.n_inputs());
        let mut c = DMatrix::zeros(p + q, p);
        c.rows_mut(0, p).copy_from(&self.a(k).transpose());
        c.rows_mut(p, q).copy_from(&self.b(k).transpose());
        c
    }

    /// Builds a model from the stacked `C(k)` blocks (inverse of [`LtvModel::stacked`]).
    pub fn from_stacked(c: &[DMatrix<f64>], n_states: usize, dt: f64) -> Result<Self> {
        let p = n_states;
        let mut a = Vec::with_capacity(c.len());
        let mut b = Vec::with_capacity(c.len());
        for (k, ck) in c.iter().enumerate() {
            if ck.ncols() != p || ck.nrows() < p {
                return Err(Error::shape(
                    format!("stacked C({k})"),
                    format!("(p + q) x {p}"),
                    format!("{} x {}", ck.nrows(), ck.ncols()),
                ));
            }
            a.push(ck.rows(0, p).transpose());
            b.push(ck.rows(p, ck.nrows() - p).transpose());
        }
        LtvModel::new(a, b, dt)
    }

    /// `‖C(k) - C(k-1)‖_F` for k = 1..N-1: how fast the model varies.
    pub fn variation(&self) -> Vec<f64> {
        (1..self.horizon())
            .map(|k| {
                ((self.a(k) - self.a(k - 1)).norm_squared()
                    + (self.b(k) - self.b(k - 1)).norm_squared())
                .sqrt()
            })
            .collect()
    }

    /// Open-loop rollout from `x0` under the inputs `u` (q x n, n <= horizon): returns the
    /// `p x (n+1)` predicted states. A diverging rollout yields non-finite values, never a panic.
    pub fn rollout(&self, x0: DVectorView<'_, f64>, u: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let (p, q) = (self.n_states(), self.n_inputs());
        if x0.len() != p {
            return Err(Error::shape("rollout initial state", p, x0.len()));
        }
        if u.nrows() != q {
            return Err(Error::shape(
                "rollout inputs",
                format!("{q} rows"),
                u.nrows(),
            ));
        }
        let n = u.ncols();
        self.check_horizon(n)?;
        let mut x = DMatrix::zeros(p, n + 1);
        x.column_mut(0).copy_from(&x0);
        let states = x.as_mut_slice();
        with_sizes!(p, q, |pn, qn| {
            for k in 0..n {
                let (done, rest) = states.split_at_mut((k + 1) * p);
                let (a, b) = (self.a_slice(k), self.b_slice(k));
                let u = &u.as_slice()[k * q..(k + 1) * q];
                propagate((pn, qn), a, &done[k * p..], b, u, &mut rest[..p]);
            }
        });
        Ok(x)
    }

    /// Rollout of a recorded trajectory from its true initial state with its recorded inputs.
    pub fn predict(&self, trajectory: &Trajectory) -> Result<DMatrix<f64>> {
        self.check_dimensions(trajectory.n_states(), trajectory.n_inputs())?;
        self.rollout(trajectory.state(0), trajectory.u())
    }

    /// The errors [`LtvModel::predict`] gives for `trajectory`, without the rollout.
    pub(crate) fn check_predictable(&self, trajectory: &TrajectoryView) -> Result<()> {
        self.check_dimensions(trajectory.n_states(), trajectory.n_inputs())?;
        self.check_horizon(trajectory.len())
    }

    fn check_dimensions(&self, n_states: usize, n_inputs: usize) -> Result<()> {
        if n_states != self.n_states() || n_inputs != self.n_inputs() {
            return Err(Error::shape(
                "trajectory dimensions (states, inputs)",
                format!("({}, {}) as the model", self.n_states(), self.n_inputs()),
                format!("({n_states}, {n_inputs})"),
            ));
        }
        Ok(())
    }

    fn check_horizon(&self, steps: usize) -> Result<()> {
        if steps > self.horizon() {
            return Err(Error::shape(
                "rollout inputs",
                format!("at most {} steps (model horizon)", self.horizon()),
                format!("{steps} steps"),
            ));
        }
        Ok(())
    }
}

/// `next = A x + B u` for column-major `A` (p x p) and `B` (p x q), summed term by term over
/// A's columns, then B's: the order of nalgebra's `gemv`, which the rollouts used before.
/// Compile-time sizes unroll the loops.
#[inline(always)]
pub(crate) fn propagate<P: Size, Q: Size>(
    (p, q): (P, Q),
    a: &[f64],
    x: &[f64],
    b: &[f64],
    u: &[f64],
    next: &mut [f64],
) {
    let (p, q) = (p.get(), q.get());
    let (a, x, b, u, next) = (&a[..p * p], &x[..p], &b[..p * q], &u[..q], &mut next[..p]);
    for i in 0..p {
        next[i] = a[i] * x[0];
    }
    for j in 1..p {
        for i in 0..p {
            next[i] += a[j * p + i] * x[j];
        }
    }
    for j in 0..q {
        for i in 0..p {
            next[i] += b[j * p + i] * u[j];
        }
    }
}

/// Each block of `rows x cols` values transposed: row-major blocks to column-major ones, or
/// (called with the dimensions swapped) back. A trailing partial block is left as zeros, for
/// the length checks of the constructors to report.
pub(crate) fn transpose_blocks(values: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let size = rows * cols;
    let mut out = vec![0.0; values.len()];
    if size == 0 {
        return out;
    }
    for (from, to) in values.chunks_exact(size).zip(out.chunks_exact_mut(size)) {
        for i in 0..rows {
            for j in 0..cols {
                to[j * rows + i] = from[i * cols + j];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    #[test]
    fn row_major_arrays_round_trip_and_match_the_blocks() {
        let (n, p, q) = (3, 2, 3);
        let a: Vec<f64> = (0..n * p * p).map(|v| v as f64 + 0.5).collect();
        let b: Vec<f64> = (0..n * p * q).map(|v| -(v as f64)).collect();
        let m = LtvModel::from_row_major(&a, &b, p, q, 0.1).unwrap();
        // a[k, i, j] is A(k)[(i, j)].
        assert_eq!(m.a(1)[(0, 1)], a[p * p + 1]);
        assert_eq!(m.b(2)[(1, 2)], b[2 * p * q + q + 2]);
        assert_eq!((m.a_row_major(), m.b_row_major()), (a.clone(), b.clone()));
        assert!(LtvModel::from_row_major(&a[1..], &b, p, q, 0.1).is_err());
        let no_inputs = LtvModel::from_row_major(&a, &[], p, 0, 0.1).unwrap();
        assert!(no_inputs.b_row_major().is_empty());
    }

    /// The rollout against a step-by-step one from nalgebra: the same bits as its `gemv` (the
    /// summation order the rollout keeps), and each step within 1e-12 of `A x + B u` formed as
    /// two products from the rollout's own previous state, on random shapes (one without
    /// inputs).
    #[test]
    fn rollout_matches_nalgebra_products_on_random_shapes() {
        use crate::identify::markov::pseudo_random;
        for (case, (p, q)) in [(1, 1), (2, 1), (3, 2), (6, 3), (4, 0), (7, 7)]
            .into_iter()
            .enumerate()
        {
            let n = 25;
            let seed = case as u64;
            let a: Vec<DMatrix<f64>> = (0..n)
                .map(|k| pseudo_random(p, p, seed * 100 + k as u64) * 1.5)
                .collect();
            let b: Vec<DMatrix<f64>> = (0..n)
                .map(|k| pseudo_random(p, q, seed * 100 + 50 + k as u64))
                .collect();
            let model = LtvModel::new(a.clone(), b.clone(), 0.1).unwrap();
            let u = pseudo_random(q, n, seed + 7);
            let x0 = pseudo_random(p, 1, seed + 9);
            let x = model.rollout(x0.column(0), &u).unwrap();
            let mut state = x0.column(0).into_owned();
            for k in 0..n {
                let mut next = DVector::zeros(p);
                next.gemv(1.0, &a[k], &state, 0.0);
                next.gemv(1.0, &b[k], &u.column(k), 1.0);
                let products = &a[k] * x.column(k) + &b[k] * u.column(k);
                let scale = products.amax().max(1.0);
                assert!(
                    (x.column(k + 1) - &products).amax() <= 1e-12 * scale,
                    "p = {p}, q = {q}, k = {k}"
                );
                let bits = |v: &[f64]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(x.column(k + 1).as_slice()),
                    bits(next.as_slice()),
                    "p = {p}, q = {q}, k = {k}"
                );
                state = next;
            }
        }
    }

    #[test]
    fn rollout_of_scalar_system_is_geometric() {
        let m = LtvModel::time_invariant(
            DMatrix::from_element(1, 1, 0.5),
            DMatrix::from_element(1, 1, 1.0),
            4,
            0.1,
        )
        .unwrap();
        let x = m
            .rollout(
                DVector::from_element(1, 8.0).as_view(),
                &DMatrix::zeros(1, 4),
            )
            .unwrap();
        assert_eq!(x.as_slice(), &[8.0, 4.0, 2.0, 1.0, 0.5]);
    }

    #[test]
    fn stacked_round_trip_and_shape_errors() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 4.0]);
        let b = DMatrix::from_row_slice(2, 1, &[5.0, 6.0]);
        let m = LtvModel::time_invariant(a, b, 3, 0.1).unwrap();
        let c: Vec<_> = (0..3).map(|k| m.stacked(k)).collect();
        assert_eq!(LtvModel::from_stacked(&c, 2, 0.1).unwrap(), m);
        let err = LtvModel::new(vec![DMatrix::zeros(2, 2)], vec![DMatrix::zeros(3, 1)], 0.1);
        assert!(err.unwrap_err().to_string().contains("model B(0)"));
    }

    #[test]
    fn flat_storage_matches_the_blocks_and_is_validated() {
        let a: Vec<_> = (0..3)
            .map(|k| DMatrix::from_fn(2, 2, |r, c| (k * 10 + r * 2 + c) as f64))
            .collect();
        let b: Vec<_> = (0..3)
            .map(|k| DMatrix::from_fn(2, 1, |r, _| -((k * 10 + r) as f64)))
            .collect();
        let m = LtvModel::new(a.clone(), b.clone(), 0.1).unwrap();
        let flat = LtvModel::from_flat(m.a_flat().to_vec(), m.b_flat().to_vec(), 2, 1, 0.1);
        assert_eq!(flat.unwrap(), m);
        for k in 0..3 {
            assert_eq!(m.a(k), a[k]);
            assert_eq!(m.b(k), b[k]);
        }
        let tail = m.steps(1..3).unwrap();
        assert_eq!((tail.horizon(), tail.a(0), tail.b(1)), (2, m.a(1), m.b(2)));
        assert!(m.steps(2..4).is_err());
        let short = LtvModel::from_flat(vec![0.0; 8], vec![0.0; 3], 2, 1, 0.1);
        assert!(short.unwrap_err().to_string().contains("flat B length"));
        let ragged = LtvModel::from_flat(vec![0.0; 7], vec![0.0; 2], 2, 1, 0.1);
        assert!(ragged.unwrap_err().to_string().contains("flat A length"));
        let mut bad = vec![0.0; 8];
        bad[5] = f64::NAN;
        let nan = LtvModel::from_flat(bad, vec![0.0; 4], 2, 1, 0.1);
        assert!(nan.unwrap_err().to_string().contains("model A(1)"));
        assert!(LtvModel::from_flat(vec![0.0; 4], vec![0.0; 2], 2, 1, 0.0).is_err());
    }

    #[test]
    fn diverging_rollout_is_not_a_panic() {
        let m = LtvModel::time_invariant(
            DMatrix::from_element(1, 1, 1e300),
            DMatrix::from_element(1, 1, 0.0),
            5,
            0.1,
        )
        .unwrap();
        let x = m
            .rollout(
                DVector::from_element(1, 1e300).as_view(),
                &DMatrix::zeros(1, 5),
            )
            .unwrap();
        assert!(x[(0, 5)].is_infinite());
    }
}
