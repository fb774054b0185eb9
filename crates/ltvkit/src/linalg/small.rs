//! Allocation-free kernels on small dense matrices stored as flat column-major slices
//! (`a[i + j * n]` is row `i`, column `j`). The per-step loops of the structured solvers call
//! these millions of times on 2x2 .. 10x10 blocks, where nalgebra's heap-allocated `DMatrix`
//! temporaries would dominate the cost.
//!
//! Sizes are passed as a [`Dim`]: a plain `usize`, or [`Const<D>`] which makes the size a
//! compile-time constant after inlining, so the loops unroll. `with_dim!` turns a runtime size into `Const<1>` .. `Const<12>` (dynamic beyond).

/// A matrix dimension, known at run time (`usize`) or at compile time ([`Const`]).
pub trait Dim: Copy + Send + Sync {
    fn get(self) -> usize;
}

impl Dim for usize {
    #[inline(always)]
    fn get(self) -> usize {
        self
    }
}

/// A compile-time dimension.
#[derive(Debug, Clone, Copy, Default)]
pub struct Const<const D: usize>;

impl<const D: usize> Dim for Const<D> {
    #[inline(always)]
    fn get(self) -> usize {
        D
    }
}

/// Calls `$body` with `$n` bound to `Const<d>` for `d` in 1..=12 and to `d` (a `usize`)
/// otherwise, so that size-generic code is monomorphized for the small sizes that matter.
macro_rules! with_dim {
    ($d:expr, |$n:ident| $body:expr) => {{
        use $crate::linalg::small::Const;
        match $d {
            1 => {
                let $n = Const::<1>;
                $body
            }
            2 => {
                let $n = Const::<2>;
                $body
            }
            3 => {
                let $n = Const::<3>;
                $body
            }
            4 => {
                let $n = Const::<4>;
                $body
            }
            5 => {
                let $n = Const::<5>;
                $body
            }
            6 => {
                let $n = Const::<6>;
                $body
            }
            7 => {
                let $n = Const::<7>;
                $body
            }
            8 => {
                let $n = Const::<8>;
                $body
            }
            9 => {
                let $n = Const::<9>;
                $body
            }
            10 => {
                let $n = Const::<10>;
                $body
            }
            11 => {
                let $n = Const::<11>;
                $body
            }
            12 => {
                let $n = Const::<12>;
                $body
            }
            other => {
                let $n: usize = other;
                $body
            }
        }
    }};
}
pub(crate) use with_dim;

/// In-place Cholesky factorization `A = L Lᵀ` of the symmetric `n x n` matrix `a` (only its lower
/// triangle is read). On success the lower triangle holds `L` and the strict upper triangle is
/// zeroed. Returns `Err(j)` when the leading minor of order `j + 1` is not positive definite
/// (pivot `j` is not positive and finite).
#[inline(always)]
pub fn cholesky_in_place(a: &mut [f64], n: impl Dim) -> Result<(), usize> {
    let n = n.get();
    debug_assert!(a.len() >= n * n);
    for j in 0..n {
        let mut pivot = a[j + j * n];
        for k in 0..j {
            let l = a[j + k * n];
            pivot -= l * l;
        }
        if !(pivot > 0.0 && pivot.is_finite()) {
            return Err(j);
        }
        let ljj = pivot.sqrt();
        a[j + j * n] = ljj;
        let inv = 1.0 / ljj;
        for i in j + 1..n {
            let mut s = a[i + j * n];
            for k in 0..j {
                s -= a[i + k * n] * a[j + k * n];
            }
            a[i + j * n] = s * inv;
        }
        for i in 0..j {
            a[i + j * n] = 0.0;
        }
    }
    Ok(())
}

/// Solves `L Y = B` in place (`B` is `n x m`, overwritten by `Y`) for the lower-triangular `L`.
#[inline(always)]
pub fn solve_lower_in_place(l: &[f64], n: impl Dim, b: &mut [f64], m: usize) {
    let n = n.get();
    debug_assert!(l.len() >= n * n && b.len() >= n * m);
    for c in 0..m {
        let col = &mut b[c * n..(c + 1) * n];
        for i in 0..n {
            let mut s = col[i];
            for k in 0..i {
                s -= l[i + k * n] * col[k];
            }
            col[i] = s / l[i + i * n];
        }
    }
}

/// Solves `Lᵀ X = B` in place (`B` is `n x m`) for the lower-triangular `L`.
#[inline(always)]
pub fn solve_lower_transpose_in_place(l: &[f64], n: impl Dim, b: &mut [f64], m: usize) {
    let n = n.get();
    debug_assert!(l.len() >= n * n && b.len() >= n * m);
    for c in 0..m {
        let col = &mut b[c * n..(c + 1) * n];
        for i in (0..n).rev() {
            let mut s = col[i];
            for k in i + 1..n {
                s -= l[k + i * n] * col[k];
            }
            col[i] = s / l[i + i * n];
        }
    }
}

/// Solves `L Lᵀ X = B` in place given the Cholesky factor `L`.
#[inline(always)]
pub fn cholesky_solve_in_place(l: &[f64], n: impl Dim, b: &mut [f64], m: usize) {
    solve_lower_in_place(l, n, b, m);
    solve_lower_transpose_in_place(l, n, b, m);
}

/// `out += alpha * A B` for `A` of shape `n x n` and `B` of shape `n x m` (column axpys, which
/// vectorize and carry no dependency chain, unlike a triangular solve).
#[inline(always)]
pub fn gemm_acc(out: &mut [f64], a: &[f64], b: &[f64], n: impl Dim, m: usize, alpha: f64) {
    let n = n.get();
    debug_assert!(a.len() >= n * n && b.len() >= n * m && out.len() >= n * m);
    for (oc, bc) in out.chunks_exact_mut(n).zip(b.chunks_exact(n)).take(m) {
        for (aj, &bj) in a.chunks_exact(n).zip(bc) {
            let s = alpha * bj;
            for (o, &x) in oc.iter_mut().zip(aj) {
                *o += x * s;
            }
        }
    }
}

/// `out = A B` for `A` of shape `n x n` and `B` of shape `n x m`: [`gemm_acc`] onto zero
/// (bitwise the same), without a separate zeroing pass.
#[inline(always)]
pub fn gemm_into(out: &mut [f64], a: &[f64], b: &[f64], n: impl Dim, m: usize) {
    let n = n.get();
    debug_assert!(a.len() >= n * n && b.len() >= n * m && out.len() >= n * m);
    for (oc, bc) in out.chunks_exact_mut(n).zip(b.chunks_exact(n)).take(m) {
        let mut columns = a.chunks_exact(n).zip(bc);
        if let Some((a0, &b0)) = columns.next() {
            for (o, &x) in oc.iter_mut().zip(a0) {
                *o = x * b0;
            }
        }
        for (aj, &bj) in columns {
            for (o, &x) in oc.iter_mut().zip(aj) {
                *o += x * bj;
            }
        }
    }
}

/// `Σ_ij a_ij b_ij` of two `n x m` column-major blocks.
#[inline(always)]
pub fn block_dot(a: &[f64], b: &[f64], n: impl Dim, m: usize) -> f64 {
    let n = n.get();
    let mut sum = 0.0;
    for (ac, bc) in a.chunks_exact(n).zip(b.chunks_exact(n)).take(m) {
        for (x, y) in ac.iter().zip(bc) {
            sum += x * y;
        }
    }
    sum
}

/// Inverse of a lower-triangular `n x n` matrix into `out` (lower triangular; the strict upper
/// triangle is zeroed). The diagonal of `L⁻¹` is `1 / l_ii`, so each of the `n` divisions is done
/// once and the rest is multiply-adds.
#[inline(always)]
pub fn lower_inverse(l: &[f64], n: impl Dim, out: &mut [f64]) {
    let n = n.get();
    out[..n * n].fill(0.0);
    for i in 0..n {
        out[i + i * n] = 1.0 / l[i + i * n];
    }
    for c in 0..n {
        for i in c + 1..n {
            let mut s = 0.0;
            for k in c..i {
                s += l[i + k * n] * out[k + c * n];
            }
            out[i + c * n] = -s * out[i + i * n];
        }
    }
}

/// Inverse of a symmetric positive-definite matrix from its Cholesky factor: `out = L⁻ᵀ L⁻¹`
/// (exactly symmetric). `scratch` receives `L⁻¹` (both `n x n`).
#[inline(always)]
pub fn spd_inverse_from_cholesky(l: &[f64], n: impl Dim, scratch: &mut [f64], out: &mut [f64]) {
    lower_inverse(l, n, scratch);
    gram_transpose(scratch, n, n, out);
}

/// `out = Wᵀ W` for `W` of shape `n x m` (out is `m x m`, symmetric, fully written).
#[inline(always)]
pub fn gram_transpose(w: &[f64], n: impl Dim, m: impl Dim, out: &mut [f64]) {
    let (n, m) = (n.get(), m.get());
    debug_assert!(w.len() >= n * m && out.len() >= m * m);
    for j in 0..m {
        let wj = &w[j * n..(j + 1) * n];
        for i in j..m {
            let wi = &w[i * n..(i + 1) * n];
            let s: f64 = wi.iter().zip(wj).map(|(a, b)| a * b).sum();
            out[i + j * m] = s;
            out[j + i * m] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn spd(n: usize) -> DMatrix<f64> {
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 - 1.5);
        &a * a.transpose() + DMatrix::identity(n, n)
    }

    #[test]
    fn cholesky_matches_nalgebra_and_solves() {
        for n in 1..7 {
            let a = spd(n);
            let mut l = a.clone();
            cholesky_in_place(l.as_mut_slice(), n).unwrap();
            let reference = a.clone().cholesky().unwrap().l();
            assert!((&l - &reference).norm() <= 1e-12 * reference.norm());
            let b = DMatrix::from_fn(n, 3, |i, j| (i + 2 * j) as f64 - 1.0);
            let mut x = b.clone();
            cholesky_solve_in_place(l.as_slice(), n, x.as_mut_slice(), 3);
            assert!((&a * &x - &b).norm() <= 1e-10 * b.norm());
        }
    }

    #[test]
    fn cholesky_reports_the_failing_pivot() {
        let mut a = DMatrix::from_row_slice(3, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0]);
        assert_eq!(cholesky_in_place(a.as_mut_slice(), 3), Err(2));
        let mut nan = DMatrix::from_element(1, 1, f64::NAN);
        assert_eq!(cholesky_in_place(nan.as_mut_slice(), 1), Err(0));
    }

    #[test]
    fn gemm_and_inverse_match_dense() {
        let a = spd(4);
        let b = DMatrix::from_fn(4, 2, |i, j| i as f64 - 2.0 * j as f64);
        let mut out = DMatrix::from_element(4, 2, 1.0);
        gemm_acc(out.as_mut_slice(), a.as_slice(), b.as_slice(), 4, 2, -0.5);
        let expected = DMatrix::from_element(4, 2, 1.0) - &a * &b * 0.5;
        assert!((out - expected).norm() < 1e-12);
        let mut l = a.clone();
        cholesky_in_place(l.as_mut_slice(), 4).unwrap();
        let (mut scratch, mut inv) = (DMatrix::zeros(4, 4), DMatrix::zeros(4, 4));
        spd_inverse_from_cholesky(l.as_slice(), 4, scratch.as_mut_slice(), inv.as_mut_slice());
        assert!((&a * &inv - DMatrix::identity(4, 4)).norm() < 1e-12);
        assert_eq!(inv, inv.transpose());
        let l_inv = DMatrix::from_column_slice(4, 4, scratch.as_slice());
        assert!((&l * &l_inv - DMatrix::identity(4, 4)).norm() < 1e-12);
    }

    #[test]
    fn gemm_into_matches_dense() {
        for n in 1..8 {
            let a = spd(n);
            let b = DMatrix::from_fn(n, 3, |i, j| (i as f64 + 1.0) * (j as f64 - 1.2));
            let mut product = DMatrix::from_element(n, 3, f64::NAN);
            gemm_into(product.as_mut_slice(), a.as_slice(), b.as_slice(), n, 3);
            assert!((&product - &a * &b).norm() <= 1e-13 * product.norm());
        }
    }

    #[test]
    fn gram_transpose_matches_dense() {
        let w = DMatrix::from_fn(4, 3, |i, j| (i as f64 - j as f64) * 0.5 + 1.0);
        let mut out = DMatrix::zeros(3, 3);
        gram_transpose(w.as_slice(), 4, 3, out.as_mut_slice());
        assert!((out - w.transpose() * &w).norm() < 1e-13);
    }
}
