//! Allocation-free kernels on small dense matrices stored as flat column-major slices
//! (`a[i + j * n]` is row `i`, column `j`). The per-step loops of the structured solvers call
//! these millions of times on 2x2 .. 10x10 blocks, where nalgebra's heap-allocated `DMatrix`
//! temporaries would dominate the cost.
//!
//! Sizes are passed as a [`Dim`]: a plain `usize`, or [`Const<D>`] which makes the size a
//! compile-time constant after inlining, so the loops unroll. `with_dim!` turns a runtime size into `Const<1>` .. `Const<12>` (dynamic beyond).

/// A matrix dimension, known at run time (`usize`) or at compile time ([`Const`]).
pub trait Dim: Copy + Send + Sync {
    /// Storage for one `n x n` block: a fixed-size array for compile-time sizes (which can
    /// live in registers when it is a local), a vector otherwise.
    type Block: AsRef<[f64]> + AsMut<[f64]> + Clone + Send;

    fn get(self) -> usize;

    /// A zeroed [`Dim::Block`].
    fn block(self) -> Self::Block;
}

impl Dim for usize {
    type Block = Vec<f64>;

    #[inline(always)]
    fn get(self) -> usize {
        self
    }

    fn block(self) -> Vec<f64> {
        vec![0.0; self * self]
    }
}

/// The largest compile-time dimension (`with_dim!`).
pub const MAX_CONST_DIM: usize = 12;

/// A compile-time dimension.
#[derive(Debug, Clone, Copy, Default)]
pub struct Const<const D: usize>;

impl<const D: usize> Dim for Const<D> {
    type Block = [f64; MAX_CONST_DIM * MAX_CONST_DIM];

    #[inline(always)]
    fn get(self) -> usize {
        D
    }

    #[inline(always)]
    fn block(self) -> Self::Block {
        const { assert!(D <= MAX_CONST_DIM) };
        [0.0; MAX_CONST_DIM * MAX_CONST_DIM]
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

/// Calls `$body` with `($pn, $qn)` bound to compile-time dimensions for p in 1..=6, q in 1..=3
/// and to the runtime `usize` values otherwise.
macro_rules! with_states_inputs {
    ($p:expr, $q:expr, |$pn:ident, $qn:ident| $body:expr) => {{
        use $crate::linalg::small::Const;
        match ($p, $q) {
            (1, 1) => {
                let ($pn, $qn) = (Const::<1>, Const::<1>);
                $body
            }
            (1, 2) => {
                let ($pn, $qn) = (Const::<1>, Const::<2>);
                $body
            }
            (1, 3) => {
                let ($pn, $qn) = (Const::<1>, Const::<3>);
                $body
            }
            (2, 1) => {
                let ($pn, $qn) = (Const::<2>, Const::<1>);
                $body
            }
            (2, 2) => {
                let ($pn, $qn) = (Const::<2>, Const::<2>);
                $body
            }
            (2, 3) => {
                let ($pn, $qn) = (Const::<2>, Const::<3>);
                $body
            }
            (3, 1) => {
                let ($pn, $qn) = (Const::<3>, Const::<1>);
                $body
            }
            (3, 2) => {
                let ($pn, $qn) = (Const::<3>, Const::<2>);
                $body
            }
            (3, 3) => {
                let ($pn, $qn) = (Const::<3>, Const::<3>);
                $body
            }
            (4, 1) => {
                let ($pn, $qn) = (Const::<4>, Const::<1>);
                $body
            }
            (4, 2) => {
                let ($pn, $qn) = (Const::<4>, Const::<2>);
                $body
            }
            (4, 3) => {
                let ($pn, $qn) = (Const::<4>, Const::<3>);
                $body
            }
            (5, 1) => {
                let ($pn, $qn) = (Const::<5>, Const::<1>);
                $body
            }
            (5, 2) => {
                let ($pn, $qn) = (Const::<5>, Const::<2>);
                $body
            }
            (5, 3) => {
                let ($pn, $qn) = (Const::<5>, Const::<3>);
                $body
            }
            (6, 1) => {
                let ($pn, $qn) = (Const::<6>, Const::<1>);
                $body
            }
            (6, 2) => {
                let ($pn, $qn) = (Const::<6>, Const::<2>);
                $body
            }
            (6, 3) => {
                let ($pn, $qn) = (Const::<6>, Const::<3>);
                $body
            }
            (p, q) => {
                let ($pn, $qn): (usize, usize) = (p, q);
                $body
            }
        }
    }};
}
pub(crate) use with_states_inputs;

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

/// In-place `A = L D Lᵀ` factorization of the symmetric `n x n` matrix `a` (only its lower
/// triangle is read), with `L` unit lower triangular: on success the strict lower triangle holds
/// `L`, the diagonal `D`, the strict upper triangle is zeroed, and `d_inv` holds `1 / D`. Returns
/// `Err(j)` when the leading minor of order `j + 1` is not positive definite (`D_j` is not
/// positive and finite). Unlike Cholesky it takes no square root, and each column's division
/// waits only on that column's pivot: a shorter dependency chain for the block recursions.
#[inline(always)]
pub fn ldl_in_place(a: &mut [f64], n: impl Dim, d_inv: &mut [f64]) -> Result<(), usize> {
    let n = n.get();
    debug_assert!(a.len() >= n * n && d_inv.len() >= n);
    for j in 0..n {
        // Column j of L D (`c_ij = L_ij D_j`), kept in the upper triangle (at `(j, i)`) while
        // later columns need it, so no term waits on a product with `D`.
        for i in j..n {
            let mut c = a[i + j * n];
            for k in 0..j {
                c -= a[i + k * n] * a[k + j * n];
            }
            a[i + j * n] = c;
            a[j + i * n] = c;
        }
        let pivot = a[j + j * n];
        if !(pivot > 0.0 && pivot.is_finite()) {
            return Err(j);
        }
        let inv = 1.0 / pivot;
        d_inv[j] = inv;
        for i in j + 1..n {
            a[i + j * n] *= inv;
        }
    }
    for j in 1..n {
        for i in 0..j {
            a[i + j * n] = 0.0;
        }
    }
    Ok(())
}

/// Inverse of the unit lower-triangular matrix in the strict lower triangle of `l` into `out`
/// (unit lower triangular, strict upper triangle zeroed): multiply-adds only.
#[inline(always)]
pub fn unit_lower_inverse(l: &[f64], n: impl Dim, out: &mut [f64]) {
    let n = n.get();
    out[..n * n].fill(0.0);
    for c in 0..n {
        out[c + c * n] = 1.0;
        for i in c + 1..n {
            let mut s = l[i + c * n];
            for k in c + 1..i {
                s += l[i + k * n] * out[k + c * n];
            }
            out[i + c * n] = -s;
        }
    }
}

/// `out = alpha L B` for the unit lower-triangular `L` (its strict lower triangle is read) and
/// `B` of shape `n x m`.
#[inline(always)]
pub fn unit_lower_mul(l: &[f64], b: &[f64], n: impl Dim, m: usize, alpha: f64, out: &mut [f64]) {
    let n = n.get();
    debug_assert!(l.len() >= n * n && b.len() >= n * m && out.len() >= n * m);
    for c in 0..m {
        let (bc, oc) = (&b[c * n..(c + 1) * n], &mut out[c * n..(c + 1) * n]);
        for i in 0..n {
            let mut s = bc[i];
            for k in 0..i {
                s += l[i + k * n] * bc[k];
            }
            oc[i] = alpha * s;
        }
    }
}

/// `out = Lᵀ diag(weights) L` for the unit lower-triangular `L` (its strict lower triangle is
/// read; `out` is `n x n`, exactly symmetric): with the factors of [`ldl_in_place`] and
/// `L = M⁻¹` from [`unit_lower_inverse`], `M⁻ᵀ D⁻¹ M⁻¹` is the inverse of the factored matrix.
#[inline(always)]
pub fn unit_lower_gram(l: &[f64], weights: &[f64], n: impl Dim, out: &mut [f64]) {
    let n = n.get();
    debug_assert!(l.len() >= n * n && weights.len() >= n && out.len() >= n * n);
    for j in 0..n {
        for i in j..n {
            let lij = if i == j { 1.0 } else { l[i + j * n] };
            let mut s = weights[i] * lij;
            for k in i + 1..n {
                s += l[k + i * n] * weights[k] * l[k + j * n];
            }
            out[i + j * n] = s;
            out[j + i * n] = s;
        }
    }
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
    fn gemm_acc_matches_dense() {
        let a = spd(4);
        let b = DMatrix::from_fn(4, 2, |i, j| i as f64 - 2.0 * j as f64);
        let mut out = DMatrix::from_element(4, 2, 1.0);
        gemm_acc(out.as_mut_slice(), a.as_slice(), b.as_slice(), 4, 2, -0.5);
        let expected = DMatrix::from_element(4, 2, 1.0) - &a * &b * 0.5;
        assert!((out - expected).norm() < 1e-12);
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
    fn ldl_inverse_and_weighted_gram_match_dense() {
        for n in 1..8 {
            let a = spd(n);
            let mut f = a.clone();
            let mut d_inv = vec![0.0; n];
            ldl_in_place(f.as_mut_slice(), n, &mut d_inv).unwrap();
            let l = DMatrix::from_fn(n, n, |i, j| match i.cmp(&j) {
                std::cmp::Ordering::Greater => f[(i, j)],
                std::cmp::Ordering::Equal => 1.0,
                std::cmp::Ordering::Less => 0.0,
            });
            let d = DMatrix::from_fn(n, n, |i, j| if i == j { f[(i, i)] } else { 0.0 });
            assert!((&l * &d * l.transpose() - &a).norm() <= 1e-12 * a.norm());
            assert!((0..n).all(|i| d_inv[i] == 1.0 / f[(i, i)]));
            assert!((0..n).all(|j| (0..j).all(|i| f[(i, j)] == 0.0)));
            let mut m = DMatrix::from_element(n, n, f64::NAN);
            unit_lower_inverse(f.as_slice(), n, m.as_mut_slice());
            assert!((&l * &m - DMatrix::identity(n, n)).norm() <= 1e-12);
            let mut inv = DMatrix::zeros(n, n);
            unit_lower_gram(m.as_slice(), &d_inv, n, inv.as_mut_slice());
            assert!((&a * &inv - DMatrix::identity(n, n)).norm() <= 1e-11);
            assert_eq!(inv, inv.transpose());
            let b = DMatrix::from_fn(n, 3, |i, j| (i as f64 + 1.0) * (j as f64 - 1.2));
            let mut product = DMatrix::from_element(n, 3, f64::NAN);
            unit_lower_mul(
                m.as_slice(),
                b.as_slice(),
                n,
                3,
                -0.5,
                product.as_mut_slice(),
            );
            let dense_m = DMatrix::from_fn(n, n, |i, j| {
                if i > j {
                    m[(i, j)]
                } else if i == j {
                    1.0
                } else {
                    0.0
                }
            });
            assert!((&product + &dense_m * &b * 0.5).norm() <= 1e-13 * b.norm().max(1.0) * 10.0);
        }
    }

    #[test]
    fn ldl_reports_the_failing_pivot() {
        let mut a = DMatrix::from_row_slice(3, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0]);
        assert_eq!(ldl_in_place(a.as_mut_slice(), 3, &mut [0.0; 3]), Err(2));
        let mut nan = DMatrix::from_element(1, 1, f64::NAN);
        assert_eq!(ldl_in_place(nan.as_mut_slice(), 1, &mut [0.0]), Err(0));
    }
}
