//! Allocation-free kernels on small dense matrices stored as flat column-major slices
//! (`a[i + j * n]` is row `i`, column `j`): the factorizations, solves and products of the
//! per-step loops (COSMIC's and TV's block solves, the LQR recursion, the smoother), which run
//! them millions of times on 2x2 .. 10x10 blocks, where nalgebra's heap-allocated temporaries
//! would dominate the cost. Sizes are a [`Size`]: compile-time for the small ones.

use super::size::Size;

/// The pivot of a factorization that is not positive: the matrix is not (numerically)
/// positive definite at its leading minor of order `column + 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NotPositive {
    pub column: usize,
    pub pivot: f64,
}

/// In-place Cholesky factorization `A = L Lᵀ` of the symmetric `n x n` matrix `a` (only its lower
/// triangle is read). On success the lower triangle holds `L` and the strict upper triangle is
/// zeroed; every pivot must pass [`is_positive_pivot`].
#[inline(always)]
pub fn cholesky_in_place(a: &mut [f64], n: impl Size) -> Result<(), NotPositive> {
    let n = n.get();
    debug_assert!(a.len() >= n * n);
    for j in 0..n {
        let diagonal = a[j + j * n];
        let mut pivot = diagonal;
        for k in 0..j {
            pivot -= a[j + k * n] * a[j + k * n];
        }
        if !is_positive_pivot(pivot, diagonal) {
            return Err(NotPositive { column: j, pivot });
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

/// A Cholesky pivot must be finite and above `ε` times its diagonal entry of `A`: below that
/// it is what cancellation left, not curvature.
#[inline(always)]
pub fn is_positive_pivot(pivot: f64, diagonal: f64) -> bool {
    pivot > f64::EPSILON * diagonal.abs() && pivot.is_finite()
}

/// In-place `A = L D Lᵀ` factorization of the symmetric `n x n` matrix `a` (only its lower
/// triangle is read), with `L` unit lower triangular: on success the strict lower triangle holds
/// `L`, the diagonal `D`, the strict upper triangle is zeroed, and `d_inv` holds `1 / D`. Returns
/// `Err(j)` when the leading minor of order `j + 1` is not positive definite (`D_j` is not
/// positive and finite). Unlike Cholesky it takes no square root, and each column's division
/// waits only on that column's pivot: a shorter dependency chain for the block recursions.
#[inline(always)]
pub fn ldl_in_place(a: &mut [f64], n: impl Size, d_inv: &mut [f64]) -> Result<(), usize> {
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
pub fn unit_lower_inverse(l: &[f64], n: impl Size, out: &mut [f64]) {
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
pub fn unit_lower_mul(l: &[f64], b: &[f64], n: impl Size, m: usize, alpha: f64, out: &mut [f64]) {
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
pub fn unit_lower_gram(l: &[f64], weights: &[f64], n: impl Size, out: &mut [f64]) {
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
pub fn solve_lower_in_place(l: &[f64], n: impl Size, b: &mut [f64], m: usize) {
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
pub fn solve_lower_transpose_in_place(l: &[f64], n: impl Size, b: &mut [f64], m: usize) {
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
pub fn cholesky_solve_in_place(l: &[f64], n: impl Size, b: &mut [f64], m: usize) {
    solve_lower_in_place(l, n, b, m);
    solve_lower_transpose_in_place(l, n, b, m);
}

/// `C = α A B + β C` for `A` of `m x l` and `B` of `l x n`, by column axpys (which vectorize and
/// carry no dependency chain, unlike a triangular solve). With `β = 0`, `C` is written, not read.
#[inline(always)]
pub fn gemm<M: Size, L: Size, N: Size>(
    c: &mut [f64],
    alpha: f64,
    a: &[f64],
    b: &[f64],
    (m, l, n): (M, L, N),
    beta: f64,
) {
    let (m, l, n) = (m.get(), l.get(), n.get());
    debug_assert!(a.len() >= m * l && b.len() >= l * n && c.len() >= m * n);
    for (cj, bj) in c.chunks_exact_mut(m).zip(b.chunks_exact(l)).take(n) {
        let mut terms = a.chunks_exact(m).zip(bj);
        if beta == 0.0 {
            match terms.next() {
                Some((a0, &b0)) => {
                    let s = alpha * b0;
                    for (o, &x) in cj.iter_mut().zip(a0) {
                        *o = x * s;
                    }
                }
                None => cj.fill(0.0),
            }
        } else if beta != 1.0 {
            cj.iter_mut().for_each(|v| *v *= beta);
        }
        for (at, &bt) in terms {
            let s = alpha * bt;
            for (o, &x) in cj.iter_mut().zip(at) {
                *o += x * s;
            }
        }
    }
}

/// `C = α Aᵀ B + β C` for `A` of `l x m` and `B` of `l x n`, each entry one inner product.
#[inline(always)]
pub fn gemm_tn<M: Size, L: Size, N: Size>(
    c: &mut [f64],
    alpha: f64,
    a: &[f64],
    b: &[f64],
    (m, l, n): (M, L, N),
    beta: f64,
) {
    let (m, l, n) = (m.get(), l.get(), n.get());
    debug_assert!(a.len() >= m * l && b.len() >= l * n && c.len() >= m * n);
    for j in 0..n {
        let b_j = &b[j * l..(j + 1) * l];
        for i in 0..m {
            let dot: f64 = a[i * l..(i + 1) * l]
                .iter()
                .zip(b_j)
                .map(|(x, y)| x * y)
                .sum();
            let c_ij = &mut c[i + j * m];
            *c_ij = if beta == 0.0 {
                alpha * dot
            } else {
                alpha * dot + beta * *c_ij
            };
        }
    }
}

/// Makes the square `n x n` block exactly symmetric: each off-diagonal pair becomes its mean.
#[inline(always)]
pub fn symmetrize(m: &mut [f64], n: impl Size) {
    let n = n.get();
    for j in 0..n {
        for i in j + 1..n {
            let v = 0.5 * (m[i + j * n] + m[j + i * n]);
            m[i + j * n] = v;
            m[j + i * n] = v;
        }
    }
}

/// `Σ_ij a_ij b_ij` of two `n x m` column-major blocks.
#[inline(always)]
pub fn block_dot(a: &[f64], b: &[f64], n: impl Size, m: usize) -> f64 {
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
        let err = cholesky_in_place(a.as_mut_slice(), 3).unwrap_err();
        assert_eq!((err.column, err.pivot), (2, 0.0));
        let mut nan = DMatrix::from_element(1, 1, f64::NAN);
        assert_eq!(
            cholesky_in_place(nan.as_mut_slice(), 1).unwrap_err().column,
            0
        );
        // A pivot at rounding level of its diagonal entry is not curvature.
        let e = f64::EPSILON;
        let mut flat = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0 + e]);
        assert_eq!(
            cholesky_in_place(flat.as_mut_slice(), 2)
                .unwrap_err()
                .column,
            1
        );
    }

    #[test]
    fn products_match_nalgebra_for_every_beta() {
        let a = DMatrix::from_fn(3, 4, |i, j| (i as f64 + 1.0) * 0.7 - j as f64 * 0.3);
        let b = DMatrix::from_fn(4, 2, |i, j| (i * j) as f64 * 0.5 - 1.0);
        let c0 = DMatrix::from_fn(3, 2, |i, j| i as f64 - j as f64);
        for (alpha, beta) in [(2.0, 0.5), (-1.0, 1.0), (1.0, 0.0), (0.3, 0.0)] {
            let expected = &a * &b * alpha + &c0 * beta;
            let mut c = c0.clone();
            gemm(
                c.as_mut_slice(),
                alpha,
                a.as_slice(),
                b.as_slice(),
                (3, 4, 2),
                beta,
            );
            assert!((&c - &expected).amax() < 1e-14, "{alpha} {beta}");
            let at = a.transpose();
            let mut c = c0.clone();
            gemm_tn(
                c.as_mut_slice(),
                alpha,
                at.as_slice(),
                b.as_slice(),
                (3, 4, 2),
                beta,
            );
            assert!((&c - &expected).amax() < 1e-14, "{alpha} {beta}");
        }
        // β = 0 writes C without reading it.
        let mut c = DMatrix::from_element(3, 2, f64::NAN);
        gemm(
            c.as_mut_slice(),
            1.0,
            a.as_slice(),
            b.as_slice(),
            (3, 4, 2),
            0.0,
        );
        assert!((c - &a * &b).amax() < 1e-14);
    }

    #[test]
    fn compile_time_sizes_give_the_runtime_bits() {
        use crate::linalg::size::Fixed;
        let a = spd(4);
        let b = DMatrix::from_fn(4, 3, |i, j| (i as f64 + 1.0) * (j as f64 - 1.2));
        let mut runtime = DMatrix::from_element(4, 3, 0.25);
        let mut fixed = runtime.clone();
        gemm(
            runtime.as_mut_slice(),
            -0.5,
            a.as_slice(),
            b.as_slice(),
            (4, 4, 3),
            1.0,
        );
        let dims = (Fixed::<4>, Fixed::<4>, 3);
        gemm(
            fixed.as_mut_slice(),
            -0.5,
            a.as_slice(),
            b.as_slice(),
            dims,
            1.0,
        );
        assert_eq!(runtime, fixed);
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
