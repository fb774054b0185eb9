//! The leading singular pairs and all singular values of a matrix, by Golub–Kahan:
//! Householder bidiagonalization `A = Q B Pᵀ`, then implicit-shift QR sweeps that drive `B`'s
//! superdiagonal to zero (Golub, Van Loan, *Matrix Computations*, §8.6).
//!
//! A realization keeps a few pairs of each Hankel block but wants every singular value (their
//! decay shows the order). So the sweeps record their Givens rotations instead of accumulating
//! them: `B = L Σ Rᵀ` with `L`, `R` the products of the recorded rotations, and the kept pair
//! `j` is `(Q L e_j, P R e_j)`, one pass over the rotations and reflectors per vector.
//!
//! The values are accurate to `ε·‖A‖` (the bidiagonalization's backward error), the vectors of
//! `σ_j` to `ε·‖A‖ / gap_j`.

use nalgebra::DMatrix;

use super::bidiagonal::Bidiagonalization;
use crate::error::{Error, Result};

/// Sweeps per singular value after which the iteration is declared stuck (it needs about two).
const MAX_SWEEPS_PER_VALUE: usize = 30;

/// Matrices whose largest entry lies within this factor of 1 are decomposed unscaled.
const SAFE_RANGE: f64 = 1e100;

/// The leading `n` singular pairs of `M` and all its singular values (descending):
/// `U_n` is `rows x n`, `V_n` is `cols x n`. Pairs of zero singular values may be zero.
#[derive(Debug, Clone)]
pub struct TruncatedSvd {
    pub u: DMatrix<f64>,
    pub singular_values: Vec<f64>,
    pub v: DMatrix<f64>,
}

impl TruncatedSvd {
    /// Decomposes `m` keeping `n <= min(rows, cols)` pairs; `step` names the time step in an
    /// error (a non-finite entry, or sweeps that do not converge).
    pub fn new(m: &DMatrix<f64>, n: usize, step: usize) -> Result<Self> {
        Decomposition::start(m, n, step)?.complete(step)
    }

    /// [`TruncatedSvd::new`] of two matrices (of the steps `steps`), bitwise each one's alone:
    /// their QR sweeps run side by side, a step of each in turn, so that the two chains of
    /// dependent square roots and divisions overlap.
    pub fn pair(m: [&DMatrix<f64>; 2], n: usize, steps: [usize; 2]) -> [Result<Self>; 2] {
        let [a, b] = [0, 1].map(|i| Decomposition::start(m[i], n, steps[i]));
        match (a, b) {
            (Ok(Started::Sweeping(mut a)), Ok(Started::Sweeping(mut b))) => {
                let [done_a, done_b] =
                    Sweeps::diagonalize_pair([&mut a.sweeps, &mut b.sweeps], steps);
                [done_a.map(|()| a.finish()), done_b.map(|()| b.finish())]
            }
            (a, b) => [(a, steps[0]), (b, steps[1])]
                .map(|(started, step)| started.and_then(|s| s.complete(step))),
        }
    }

    /// `(U_n Σ_n^½, Σ_n^½ V_nᵀ)`: balanced rank-n factors.
    pub fn balanced_factors(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut left = self.u.clone();
        let mut right = self.v.transpose();
        for i in 0..left.ncols() {
            let s = self.singular_values[i].sqrt();
            left.column_mut(i).scale_mut(s);
            right.row_mut(i).scale_mut(s);
        }
        (left, right)
    }
}

/// A decomposition begun: done already (a zero matrix), or bidiagonalized with its sweeps due.
enum Started {
    Done(TruncatedSvd),
    Sweeping(Decomposition),
}

impl Started {
    /// The sweeps (if due) and the kept pairs.
    fn complete(self, step: usize) -> Result<TruncatedSvd> {
        match self {
            Started::Done(svd) => Ok(svd),
            Started::Sweeping(mut d) => {
                d.sweeps.diagonalize(step)?;
                Ok(d.finish())
            }
        }
    }
}

/// What [`TruncatedSvd::new`] holds between the bidiagonalization and the kept pairs.
struct Decomposition {
    bidiagonal: Bidiagonalization,
    sweeps: Sweeps,
    /// The input was wide (decomposed as its transpose).
    wide: bool,
    /// The power of two the matrix was scaled by.
    exponent: i32,
    n: usize,
}

/// `x · 2^e`, exact (in two factors, so that neither overflows).
fn scale_by(x: f64, e: i32) -> f64 {
    x * 2f64.powi(e / 2) * 2f64.powi(e - e / 2)
}

impl Decomposition {
    /// Checks, scales and bidiagonalizes `m` (see [`TruncatedSvd::new`]).
    fn start(m: &DMatrix<f64>, n: usize, step: usize) -> Result<Started> {
        let (rows, cols) = m.shape();
        debug_assert!(n <= rows.min(cols));
        // Tall from here on: a wide matrix's pairs are its transpose's, swapped.
        let wide = rows < cols;
        let mut a = if wide { m.transpose() } else { m.clone() };
        let k = a.ncols();
        // NaN-propagating, unlike `amax` (whose `max` skips NaN).
        let largest = a.iter().fold(0.0f64, |m, x| {
            if x.is_nan() || x.abs() > m {
                x.abs()
            } else {
                m
            }
        });
        if !largest.is_finite() {
            return Err(Error::Numerical(format!(
                "singular value decomposition at step {step}: the matrix has a non-finite entry"
            )));
        }
        if largest == 0.0 {
            return Ok(Started::Done(TruncatedSvd {
                u: DMatrix::zeros(rows, n),
                singular_values: vec![0.0; k],
                v: DMatrix::zeros(cols, n),
            }));
        }
        // Entries far from 1 are brought near it by a power of two (exact), so that the
        // sweeps' squares neither overflow nor underflow.
        let exponent = if (SAFE_RANGE.recip()..SAFE_RANGE).contains(&largest) {
            0
        } else {
            -(largest.log2().round() as i32)
        };
        if exponent != 0 {
            a.apply(|x| *x = scale_by(*x, exponent));
        }
        let mut bidiagonal = Bidiagonalization::new(a);
        let sweeps = Sweeps::new(
            std::mem::take(&mut bidiagonal.diagonal),
            std::mem::take(&mut bidiagonal.super_diagonal),
        );
        Ok(Started::Sweeping(Decomposition {
            bidiagonal,
            sweeps,
            wide,
            exponent,
            n,
        }))
    }

    /// The kept pairs and all values, from the diagonalized sweeps.
    fn finish(self) -> TruncatedSvd {
        let Decomposition {
            bidiagonal,
            sweeps,
            wide,
            exponent,
            n,
        } = self;
        let (tall_rows, k) = (bidiagonal.rows(), sweeps.d.len());
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&x, &y| sweeps.d[y].abs().total_cmp(&sweeps.d[x].abs()));
        let mut left = DMatrix::zeros(tall_rows, n);
        let mut right = DMatrix::zeros(k, n);
        for (t, &j) in order.iter().take(n).enumerate() {
            let mut u = left.column_mut(t);
            rotate_unit(&sweeps.left, j, sweeps.d[j].signum(), u.as_mut_slice());
            bidiagonal.apply_q(u.as_mut_slice());
            let mut v = right.column_mut(t);
            rotate_unit(&sweeps.right, j, 1.0, v.as_mut_slice());
            bidiagonal.apply_p(v.as_mut_slice());
        }
        let singular_values = order
            .iter()
            .map(|&j| scale_by(sweeps.d[j].abs(), -exponent))
            .collect();
        let (u, v) = if wide { (right, left) } else { (left, right) };
        TruncatedSvd {
            u,
            singular_values,
            v,
        }
    }
}

/// `x ← G_1 ⋯ G_m (value e_j)` for the recorded `rotations` `G_1, …, G_m` (`x` zero on entry).
fn rotate_unit(rotations: &[Rotation], j: usize, value: f64, x: &mut [f64]) {
    x[j] = value;
    for rotation in rotations.iter().rev() {
        rotation.apply(x);
    }
}

/// A plane rotation of coordinates `a`, `b`: `(x_a, x_b) ← (c x_a - s x_b, s x_a + c x_b)`.
#[derive(Debug, Clone, Copy)]
struct Rotation {
    a: usize,
    b: usize,
    c: f64,
    s: f64,
}

impl Rotation {
    /// The rotation whose transpose takes `(x, y)` to `(r, 0)`, and `r`. Below `1e-154`
    /// (squares underflow; far below the deflation threshold of a matrix whose largest entry
    /// is at least `1 / SAFE_RANGE`) it is the identity.
    fn zeroing(a: usize, b: usize, x: f64, y: f64) -> (Self, f64) {
        let r = (x * x + y * y).sqrt();
        let (c, s) = if r > 0.0 { (x / r, y / r) } else { (1.0, 0.0) };
        (Rotation { a, b, c, s }, if r > 0.0 { r } else { x })
    }

    fn apply(&self, x: &mut [f64]) {
        let (xa, xb) = (x[self.a], x[self.b]);
        x[self.a] = self.c * xa - self.s * xb;
        x[self.b] = self.s * xa + self.c * xb;
    }
}

/// The upper bidiagonal `B` (`d` on the diagonal, `e` above it), diagonalized in place as
/// `B = L diag(d) Rᵀ`, with `L` and `R` the products of the recorded rotations in order.
struct Sweeps {
    d: Vec<f64>,
    e: Vec<f64>,
    left: Vec<Rotation>,
    right: Vec<Rotation>,
    /// `ε·‖B‖` of the bidiagonal as given: entries below it are zero.
    negligible: f64,
    /// Sweeps left before the iteration is declared stuck.
    budget: usize,
}

/// A QR sweep under way over the block `p..=r`: `(y, z)` is what the next right rotation
/// zeroes.
struct Chase {
    p: usize,
    r: usize,
    y: f64,
    z: f64,
}

impl Sweeps {
    fn new(d: Vec<f64>, e: Vec<f64>) -> Self {
        let k = d.len();
        let norm = (0..k)
            .map(|i| d[i].abs() + e.get(i).map_or(0.0, |e| e.abs()))
            .fold(0.0, f64::max);
        // About two sweeps per value, each a rotation per remaining value on either side.
        let expected = k * k;
        Sweeps {
            d,
            e,
            left: Vec::with_capacity(expected),
            right: Vec::with_capacity(expected),
            negligible: f64::EPSILON * norm,
            budget: MAX_SWEEPS_PER_VALUE * k,
        }
    }

    /// Sweeps the lowest unreduced block until every superdiagonal entry is negligible.
    fn diagonalize(&mut self, step: usize) -> Result<()> {
        let next = self.next_sweep(step);
        self.diagonalize_from(next, step)
    }

    /// [`Sweeps::diagonalize`] from `next`, the sweep found due (or not) last.
    fn diagonalize_from(&mut self, mut next: Result<Option<Chase>>, step: usize) -> Result<()> {
        while let Some(mut chase) = next? {
            for i in chase.p..chase.r {
                self.sweep_step(&mut chase, i);
            }
            next = self.next_sweep(step);
        }
        Ok(())
    }

    /// [`Sweeps::diagonalize`] of two bidiagonals (of the steps `steps`): while both have a
    /// sweep due, the two sweeps advance a step each in turn. Each one's operations are those
    /// it does alone.
    fn diagonalize_pair(sweeps: [&mut Sweeps; 2], steps: [usize; 2]) -> [Result<()>; 2] {
        let [a, b] = sweeps;
        let (mut next_a, mut next_b) = (a.next_sweep(steps[0]), b.next_sweep(steps[1]));
        loop {
            match (next_a, next_b) {
                (Ok(Some(mut chase_a)), Ok(Some(mut chase_b))) => {
                    let (pa, pb) = (chase_a.p, chase_b.p);
                    let (len_a, len_b) = (chase_a.r - pa, chase_b.r - pb);
                    for t in 0..len_a.max(len_b) {
                        if t < len_a {
                            a.sweep_step(&mut chase_a, pa + t);
                        }
                        if t < len_b {
                            b.sweep_step(&mut chase_b, pb + t);
                        }
                    }
                    (next_a, next_b) = (a.next_sweep(steps[0]), b.next_sweep(steps[1]));
                }
                (next_a, next_b) => {
                    return [
                        a.diagonalize_from(next_a, steps[0]),
                        b.diagonalize_from(next_b, steps[1]),
                    ]
                }
            }
        }
    }

    /// Zeroes the negligible entries and chases out zeros on the diagonal until a QR sweep of
    /// the lowest unreduced block is due (counted against the budget), or none is left.
    fn next_sweep(&mut self, step: usize) -> Result<Option<Chase>> {
        let k = self.d.len();
        let negligible = self.negligible;
        loop {
            for i in 0..self.e.len() {
                let e = self.e[i].abs();
                if e <= negligible || e <= f64::EPSILON * (self.d[i].abs() + self.d[i + 1].abs()) {
                    self.e[i] = 0.0;
                }
            }
            // The unreduced block p..=r: e[r-1] ≠ 0 and e[p..r] all nonzero.
            let Some(r) = (1..k).rev().find(|&r| self.e[r - 1] != 0.0) else {
                return Ok(None);
            };
            let p = (1..r).rev().find(|&i| self.e[i - 1] == 0.0).unwrap_or(0);
            if let Some(i) = (p..r).find(|&i| self.d[i].abs() <= negligible) {
                self.d[i] = 0.0;
                self.chase_row(i, r);
            } else if self.d[r].abs() <= negligible {
                self.d[r] = 0.0;
                self.chase_column(p, r);
            } else {
                if self.budget == 0 {
                    return Err(Error::Numerical(format!(
                        "singular value decomposition did not converge at step {step}"
                    )));
                }
                self.budget -= 1;
                return Ok(Some(self.sweep_start(p, r)));
            }
        }
    }

    /// The start of one implicit-shift QR sweep over the unreduced block `p..=r`, the shift the
    /// eigenvalue of `BᵀB`'s trailing 2 x 2 closer to its last entry (Wilkinson's).
    fn sweep_start(&self, p: usize, r: usize) -> Chase {
        let (d, e) = (&self.d, &self.e);
        let above = if r >= p + 2 { e[r - 2] } else { 0.0 };
        let t11 = d[r - 1] * d[r - 1] + above * above;
        let t12 = d[r - 1] * e[r - 1];
        let t22 = d[r] * d[r] + e[r - 1] * e[r - 1];
        let half = 0.5 * (t11 - t22);
        let root = (half * half + t12 * t12).sqrt();
        let shift = if half == 0.0 && t12 == 0.0 {
            t22
        } else {
            t22 - t12 * t12 / (half + if half >= 0.0 { root } else { -root })
        };
        Chase {
            p,
            r,
            y: d[p] * d[p] - shift,
            z: d[p] * e[p],
        }
    }

    /// Step `i` (from `p` to `r - 1`) of the sweep `chase`: the rotations on columns, then
    /// rows, `i` and `i + 1`, which move the bulge down by one.
    #[inline(always)]
    fn sweep_step(&mut self, chase: &mut Chase, i: usize) {
        let (d, e) = (&mut self.d, &mut self.e);
        // From the right, on columns i, i+1: zeroes the bulge at (i-1, i+1) (or starts the
        // chase at i = p).
        let (rot, length) = Rotation::zeroing(i, i + 1, chase.y, chase.z);
        if i > chase.p {
            e[i - 1] = length;
        }
        let (c, s) = (rot.c, rot.s);
        let (di, ei) = (d[i], e[i]);
        d[i] = c * di + s * ei;
        e[i] = -s * di + c * ei;
        let bulge = s * d[i + 1];
        d[i + 1] *= c;
        self.right.push(rot);
        // From the left, on rows i, i+1: zeroes the bulge at (i+1, i).
        let (rot, length) = Rotation::zeroing(i, i + 1, d[i], bulge);
        d[i] = length;
        let (c, s) = (rot.c, rot.s);
        let (ei, di1) = (e[i], d[i + 1]);
        e[i] = c * ei + s * di1;
        d[i + 1] = -s * ei + c * di1;
        self.left.push(rot);
        if i + 1 < chase.r {
            chase.y = e[i];
            chase.z = s * e[i + 1];
            e[i + 1] *= c;
        }
    }

    /// With `d[i] = 0` (`i < r`): rotations from the left on rows `j`, `i` for `j = i+1..=r`
    /// zero row `i`, splitting the block there.
    fn chase_row(&mut self, i: usize, r: usize) {
        let mut f = self.e[i];
        self.e[i] = 0.0;
        for j in i + 1..=r {
            let (rot, length) = Rotation::zeroing(j, i, self.d[j], f);
            self.d[j] = length;
            if j < r {
                f = -rot.s * self.e[j];
                self.e[j] *= rot.c;
            }
            self.left.push(rot);
        }
    }

    /// With `d[r] = 0`: rotations from the right on columns `j`, `r` for `j = r-1..=p` zero
    /// column `r`, splitting the block there.
    fn chase_column(&mut self, p: usize, r: usize) {
        let mut f = self.e[r - 1];
        self.e[r - 1] = 0.0;
        for j in (p..r).rev() {
            let (rot, length) = Rotation::zeroing(j, r, self.d[j], f);
            self.d[j] = length;
            if j > p {
                f = -rot.s * self.e[j - 1];
                self.e[j - 1] *= rot.c;
            }
            self.right.push(rot);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::svd::Svd;
    use super::*;
    use crate::identify::markov::pseudo_random;
    use proptest::prelude::*;

    /// `U diag(s) Vᵀ` with random orthonormal `U`, `V` (QR of pseudo-random matrices).
    fn with_singular_values(rows: usize, cols: usize, s: &[f64], seed: u64) -> DMatrix<f64> {
        let u = pseudo_random(rows, s.len(), seed).qr().q();
        let v = pseudo_random(cols, s.len(), seed + 1).qr().q();
        let sigma = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(s));
        u * sigma * v.transpose()
    }

    /// Against the Jacobi SVD: every value to `tol·σ_max`, and each kept pair, up to sign, to
    /// `tol·σ_max / gap` (its distance to the other values). Pairs of a zero value are any
    /// pair of null vectors and are not compared.
    fn assert_matches_jacobi(m: &DMatrix<f64>, n: usize, tol: f64) {
        let full = Svd::new(m, 0).unwrap();
        let t = TruncatedSvd::new(m, n, 0).unwrap();
        let s = &full.singular_values;
        assert_eq!(t.singular_values.len(), s.len());
        assert_eq!((t.u.shape(), t.v.shape()), ((m.nrows(), n), (m.ncols(), n)));
        for (a, b) in t.singular_values.iter().zip(s) {
            assert!((a - b).abs() <= tol * full.max(), "{a} against {b}");
        }
        for i in (0..n).filter(|&i| s[i] > tol * full.max()) {
            let gap = (0..s.len())
                .filter(|&j| j != i)
                .map(|j| (s[i] - s[j]).abs())
                .fold(f64::INFINITY, f64::min);
            let bound = tol * full.max() / gap.min(full.max());
            let sign = t.u.column(i).dot(&full.u.column(i)).signum();
            let du = (t.u.column(i) * sign - full.u.column(i)).norm();
            let dv = (t.v.column(i) * sign - full.v.column(i)).norm();
            assert!(du.max(dv) <= bound, "pair {i}: {du} {dv} against {bound}");
        }
    }

    #[test]
    fn pairs_and_values_match_the_jacobi_decomposition() {
        // Tall, square and wide; a decay of 1e-6 with a gap after the third pair, as in a
        // Hankel block of a third-order system with noise.
        for (rows, cols) in [
            (42, 20),
            (22, 10),
            (12, 9),
            (9, 12),
            (20, 40),
            (6, 3),
            (5, 5),
        ] {
            let k = rows.min(cols);
            let s: Vec<f64> = (0..k)
                .map(|i| {
                    if i < 3 {
                        10f64.powi(-(i as i32))
                    } else {
                        1e-6 / (i as f64)
                    }
                })
                .collect();
            for seed in 0..20 {
                let m = with_singular_values(rows, cols, &s, 3 * seed);
                for n in [1, 3, k] {
                    assert_matches_jacobi(&m, n, 1e-14);
                }
                // The balanced factors multiply to the rank-3 truncation.
                let full = Svd::new(&m, 0).unwrap();
                let (left, right) = TruncatedSvd::new(&m, 3, 0).unwrap().balanced_factors();
                let u3 = full.u.columns(0, 3);
                let s3 = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&s[..3]));
                let best = u3 * s3 * full.v.columns(0, 3).transpose();
                assert!((left * right - best).norm() < 1e-13);
            }
        }
    }

    #[test]
    fn reconstructs_matrices_where_nalgebra_fails() {
        // The seeds 46 and 77 of this family break nalgebra 0.33's SVD (U Σ Vᵀ ≠ M).
        for seed in 0..300 {
            for (rows, cols) in [(8, 3), (3, 8), (5, 3)] {
                let m = pseudo_random(rows, cols, seed);
                let k = rows.min(cols);
                let t = TruncatedSvd::new(&m, k, 0).unwrap();
                let sigma =
                    DMatrix::from_diagonal(&nalgebra::DVector::from_vec(t.singular_values.clone()));
                assert!(
                    (&t.u * sigma * t.v.transpose() - &m).amax() < 1e-14,
                    "seed {seed}"
                );
                assert_matches_jacobi(&m, k, 1e-14);
            }
        }
    }

    #[test]
    fn rank_deficient_zero_and_scaled_matrices() {
        let low = pseudo_random(9, 2, 3) * pseudo_random(2, 5, 4);
        let t = TruncatedSvd::new(&low, 4, 0).unwrap();
        assert!(t.singular_values[2] < 1e-14 * t.singular_values[0]);
        let (left, right) = t.balanced_factors();
        assert!((left * right - &low).norm() < 1e-13 * low.norm());
        let zero = TruncatedSvd::new(&DMatrix::zeros(4, 3), 2, 0).unwrap();
        assert_eq!(zero.singular_values, vec![0.0; 3]);
        assert_eq!((zero.u.norm(), zero.v.norm()), (0.0, 0.0));
        // All ones: one value sqrt(rows·cols), the rest zero.
        let ones = TruncatedSvd::new(&DMatrix::from_element(6, 21, 1.0), 1, 0).unwrap();
        assert!((ones.singular_values[0] - 126f64.sqrt()).abs() < 1e-13);
        assert!(ones.singular_values[1] < 1e-13);
        // Far from unit scale, where unscaled squares would overflow or underflow.
        for scale in [1e-200, 1e200] {
            let m = pseudo_random(8, 5, 7) * scale;
            let t = TruncatedSvd::new(&m, 5, 0).unwrap();
            let unit = TruncatedSvd::new(&(pseudo_random(8, 5, 7)), 5, 0).unwrap();
            for (a, b) in t.singular_values.iter().zip(&unit.singular_values) {
                assert!((a / scale - b).abs() < 1e-14, "{scale}");
            }
        }
        let mut bad = pseudo_random(4, 3, 1);
        bad[(2, 1)] = f64::NAN;
        let error = TruncatedSvd::new(&bad, 1, 7).unwrap_err().to_string();
        assert!(
            error.contains("step 7") && error.contains("non-finite"),
            "{error}"
        );
        bad[(2, 1)] = f64::INFINITY;
        let error = TruncatedSvd::new(&bad, 1, 7).unwrap_err().to_string();
        assert!(error.contains("non-finite"), "{error}");
    }

    #[test]
    fn zeros_on_the_bidiagonal_are_chased_out() {
        // Already bidiagonal, so the reflectors leave it: a zero inside the diagonal, a zero
        // at its end, and a zero on both.
        for (d, e) in [
            (vec![1.0, 0.0, 2.0, 3.0], vec![1.0, 1.0, 1.0]),
            (vec![1.0, 2.0, 3.0, 0.0], vec![1.0, 1.0, 1.0]),
            (vec![0.0, 2.0, 0.0, 1.0, 0.0], vec![0.5, 1.0, 1.0, 2.0]),
        ] {
            let k = d.len();
            let mut m = DMatrix::zeros(k, k);
            for i in 0..k {
                m[(i, i)] = d[i];
                if i + 1 < k {
                    m[(i, i + 1)] = e[i];
                }
            }
            assert_matches_jacobi(&m, k, 1e-14);
        }
    }

    #[test]
    fn repeated_values_give_an_orthonormal_basis_of_their_space() {
        // Pairs of equal values (a lightly damped oscillator's Hankel block has nearly equal
        // pairs): the vectors are not unique, the truncation is.
        let m = with_singular_values(10, 6, &[2.0, 2.0, 1.0, 1.0, 1.0, 0.1], 5);
        let t = TruncatedSvd::new(&m, 5, 0).unwrap();
        for f in [&t.u, &t.v] {
            assert!((f.transpose() * f - DMatrix::identity(5, 5)).amax() < 1e-14);
        }
        let (left, right) = t.balanced_factors();
        let full = Svd::new(&m, 0).unwrap();
        let best = full.u.columns(0, 5)
            * DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[
                2.0, 2.0, 1.0, 1.0, 1.0,
            ]))
            * full.v.columns(0, 5).transpose();
        assert!((left * right - best).amax() < 1e-14);
    }

    /// Side by side, each decomposition is bitwise its own alone, whatever the other does: a
    /// different shape, a zero matrix, a non-finite entry, or sweeps that end earlier or later.
    #[test]
    fn pairs_are_bitwise_each_decomposition_alone() {
        let bits = |t: &TruncatedSvd| {
            let all = t.u.iter().chain(&t.singular_values).chain(t.v.iter());
            all.map(|x| x.to_bits()).collect::<Vec<_>>()
        };
        let same = |pair: &Result<TruncatedSvd>, alone: &Result<TruncatedSvd>| match (pair, alone) {
            (Ok(a), Ok(b)) => bits(a) == bits(b),
            (Err(a), Err(b)) => a.to_string() == b.to_string(),
            _ => false,
        };
        let mut bad = pseudo_random(6, 4, 9);
        bad[(1, 2)] = f64::NAN;
        let graded = with_singular_values(12, 7, &[1.0, 0.5, 1e-3, 1e-3, 1e-8, 1e-9, 0.0], 2);
        let matrices = [
            pseudo_random(42, 20, 1),
            pseudo_random(42, 20, 2),
            pseudo_random(22, 10, 3),
            pseudo_random(10, 22, 4),
            DMatrix::zeros(5, 4),
            bad,
            graded,
            pseudo_random(1, 1, 5),
        ];
        for (i, a) in matrices.iter().enumerate() {
            for (j, b) in matrices.iter().enumerate() {
                let n = 1.max(
                    a.nrows()
                        .min(a.ncols())
                        .min(b.nrows().min(b.ncols()))
                        .min(3),
                );
                let [pa, pb] = TruncatedSvd::pair([a, b], n, [i, j]);
                assert!(same(&pa, &TruncatedSvd::new(a, n, i)), "{i} beside {j}");
                assert!(same(&pb, &TruncatedSvd::new(b, n, j)), "{j} beside {i}");
            }
        }
    }

    proptest! {
        #[test]
        fn random_shapes_match_the_jacobi_decomposition(
            rows in 1usize..24,
            cols in 1usize..24,
            seed in 0u64..1000,
            graded in proptest::bool::ANY,
        ) {
            let mut m = pseudo_random(rows, cols, seed);
            if graded {
                // Columns decaying over ten orders of magnitude.
                for (j, mut c) in m.column_iter_mut().enumerate() {
                    c.scale_mut(10f64.powf(-10.0 * j as f64 / cols as f64));
                }
            }
            let k = rows.min(cols);
            assert_matches_jacobi(&m, k.min(3), 1e-13);
            let t = TruncatedSvd::new(&m, k, 0).unwrap();
            let sigma = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(t.singular_values.clone()));
            prop_assert!((&t.u * sigma * t.v.transpose() - &m).amax() < 1e-14);
        }
    }
}
