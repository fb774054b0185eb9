//! Householder bidiagonalization `A = Q B Pᵀ` of a tall matrix, the first stage of the
//! Golub–Kahan SVD.
//!
//! Reflectors `H_i = I - τ_i h_i h_iᵀ` from the left zero column `i` below the diagonal;
//! reflectors `G_i` from the right zero row `i` past the superdiagonal. What is left is the
//! upper bidiagonal `B`, and `Q = H_0 ⋯ H_{k-1}`, `P = G_0 ⋯ G_{k-2}` are kept as their vectors:
//! a singular pair of `B` becomes one of `A` by applying them to it, without forming `Q` or `P`.

use nalgebra::DMatrix;

use crate::linalg::dot::dot;
use crate::linalg::reflector::reflect_columns;
use crate::linalg::wide::with_avx2;

/// `A = Q B Pᵀ` for `rows >= cols = k`.
pub(super) struct Bidiagonalization {
    /// Column `i` below the diagonal: `h_i` (its leading 1 implicit, at row `i`).
    left: DMatrix<f64>,
    left_tau: Vec<f64>,
    /// Column `i` below row `i + 1`: `g_i` (its leading 1 implicit, at row `i + 1`).
    right: DMatrix<f64>,
    right_tau: Vec<f64>,
    /// `B`'s diagonal (`k`) and superdiagonal (`k - 1`).
    pub diagonal: Vec<f64>,
    pub super_diagonal: Vec<f64>,
}

impl Bidiagonalization {
    /// Compiled for AVX2 where the CPU has it ([`with_avx2`]).
    pub fn new(a: DMatrix<f64>) -> Self {
        with_avx2(
            #[inline(always)]
            || Self::reduce(a),
        )
    }

    #[inline(always)]
    fn reduce(mut a: DMatrix<f64>) -> Self {
        let (rows, k) = a.shape();
        debug_assert!(rows >= k);
        let mut right = DMatrix::zeros(k, k);
        let (mut left_tau, mut right_tau) = (Vec::with_capacity(k), Vec::with_capacity(k));
        let mut diagonal = Vec::with_capacity(k);
        let mut super_diagonal = Vec::with_capacity(k.saturating_sub(1));
        let mut row = vec![0.0; k];
        let mut w = vec![0.0; rows];
        for i in 0..k {
            let data = a.as_mut_slice();
            let (head, tail) = data.split_at_mut((i + 1) * rows);
            let h = &mut head[i * rows + i..];
            let (tau, beta) = reflect(h);
            diagonal.push(beta);
            left_tau.push(tau);
            // Columns j > i, over rows i..
            if tau != 0.0 {
                let columns = tail.chunks_exact_mut(rows).map(|column| &mut column[i..]);
                reflect_columns(&h[1..], 1, columns, |head, s| {
                    let f = tau * (head[0] + s);
                    head[0] -= f;
                    f
                });
            }
            if i + 1 >= k {
                continue;
            }
            // Row i, columns i+1..: its reflector from the right.
            let g = &mut row[i + 1..];
            for (j, x) in g.iter_mut().enumerate() {
                *x = a[(i, i + 1 + j)];
            }
            let (tau, beta) = reflect(g);
            g[0] = 1.0;
            super_diagonal.push(beta);
            right_tau.push(tau);
            right
                .view_mut((i + 1, i), (k - i - 1, 1))
                .copy_from_slice(g);
            if tau != 0.0 {
                // Rows r > i: row ← row - τ (row·g) gᵀ, as w = A[i+1.., i+1..] g then a rank-1
                // update, column by column.
                let w = &mut w[..rows - i - 1];
                w.fill(0.0);
                for (j, &gj) in g.iter().enumerate() {
                    let column = &a.as_slice()[(i + 1 + j) * rows + i + 1..(i + 2 + j) * rows];
                    for (x, &y) in w.iter_mut().zip(column) {
                        *x += gj * y;
                    }
                }
                for (j, &gj) in g.iter().enumerate() {
                    let f = tau * gj;
                    let column =
                        &mut a.as_mut_slice()[(i + 1 + j) * rows + i + 1..(i + 2 + j) * rows];
                    for (x, &y) in column.iter_mut().zip(w.iter()) {
                        *x -= f * y;
                    }
                }
            }
        }
        Bidiagonalization {
            left: a,
            left_tau,
            right,
            right_tau,
            diagonal,
            super_diagonal,
        }
    }

    /// The rows of `A`.
    pub fn rows(&self) -> usize {
        self.left.nrows()
    }

    /// `x ← Q x` (`x` has `rows` entries).
    pub fn apply_q(&self, x: &mut [f64]) {
        let rows = self.left.nrows();
        for (i, &tau) in self.left_tau.iter().enumerate().rev() {
            apply(
                tau,
                &self.left.as_slice()[i * rows + i..(i + 1) * rows],
                &mut x[i..],
            );
        }
    }

    /// `x ← P x` (`x` has `k` entries).
    pub fn apply_p(&self, x: &mut [f64]) {
        let k = self.right.nrows();
        for (i, &tau) in self.right_tau.iter().enumerate().rev() {
            apply(
                tau,
                &self.right.as_slice()[i * k + i + 1..(i + 1) * k],
                &mut x[i + 1..],
            );
        }
    }
}

/// `x ← (I - τ h hᵀ) x`, `h[0]` taken as 1.
fn apply(tau: f64, h: &[f64], x: &mut [f64]) {
    if tau == 0.0 {
        return;
    }
    let f = tau * (x[0] + dot(&h[1..], &x[1..]));
    x[0] -= f;
    for (x, &y) in x[1..].iter_mut().zip(&h[1..]) {
        *x -= f * y;
    }
}

/// The reflector `I - τ h hᵀ` taking `x` to `β e₁`: returns `(τ, β)` and leaves `h[1..]` in
/// `x[1..]` (`h[0] = 1`). A vector already along `e₁` gets `τ = 0`.
fn reflect(x: &mut [f64]) -> (f64, f64) {
    let alpha = x[0];
    let tail = dot(&x[1..], &x[1..]);
    if tail == 0.0 {
        return (0.0, alpha);
    }
    let norm = (alpha * alpha + tail).sqrt();
    let beta = if alpha >= 0.0 { -norm } else { norm };
    let scale = 1.0 / (alpha - beta);
    for v in &mut x[1..] {
        *v *= scale;
    }
    ((beta - alpha) / beta, beta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::markov::pseudo_random;

    /// Forms `Q` and `P` column by column from the identity.
    fn factors(b: &Bidiagonalization, rows: usize, k: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut q = DMatrix::identity(rows, rows);
        for mut c in q.column_iter_mut() {
            b.apply_q(c.as_mut_slice());
        }
        let mut p = DMatrix::identity(k, k);
        for mut c in p.column_iter_mut() {
            b.apply_p(c.as_mut_slice());
        }
        (q, p)
    }

    #[test]
    fn reconstructs_the_matrix_with_orthogonal_factors() {
        for (rows, k) in [(1, 1), (4, 1), (5, 5), (9, 4), (42, 20), (22, 10)] {
            for seed in 0..5 {
                let a = pseudo_random(rows, k, seed);
                let b = Bidiagonalization::new(a.clone());
                let mut dense = DMatrix::zeros(rows, k);
                for i in 0..k {
                    dense[(i, i)] = b.diagonal[i];
                    if i + 1 < k {
                        dense[(i, i + 1)] = b.super_diagonal[i];
                    }
                }
                let (q, p) = factors(&b, rows, k);
                assert!((q.transpose() * &q - DMatrix::identity(rows, rows)).amax() < 1e-14);
                assert!((p.transpose() * &p - DMatrix::identity(k, k)).amax() < 1e-14);
                let rebuilt = q * dense * p.transpose();
                assert!((rebuilt - &a).amax() < 1e-14, "{rows}x{k} seed {seed}");
            }
        }
    }

    proptest::proptest! {
        /// The AVX2 build (where this CPU has AVX2) against the baseline build of the same
        /// code, bit for bit: the bidiagonal and both sets of reflectors.
        #[test]
        fn avx2_build_is_bitwise_the_baseline(
            k in 1usize..24,
            extra in 0usize..24,
            seed in 0u64..1000,
        ) {
            let a = pseudo_random(k + extra, k, seed);
            let bits = |b: Bidiagonalization| {
                let all = b.left.iter().chain(&b.left_tau).chain(b.right.iter()).chain(&b.right_tau);
                let all = all.chain(&b.diagonal).chain(&b.super_diagonal);
                all.map(|x| x.to_bits()).collect::<Vec<_>>()
            };
            let dispatched = bits(Bidiagonalization::new(a.clone()));
            proptest::prop_assert_eq!(dispatched, bits(Bidiagonalization::reduce(a)));
        }
    }
}
