//! Allocation-free kernels on small dense matrices stored as flat column-major slices
//! (`a[i + j * n]` is row `i`, column `j`). The per-step loops of the structured solvers call
//! these millions of times on 2x2 .. 10x10 blocks, where nalgebra's heap-allocated `DMatrix`
//! temporaries would dominate the cost.

/// In-place Cholesky factorization `A = L Lᵀ` of the symmetric `n x n` matrix `a` (only its lower
/// triangle is read). On success the lower triangle holds `L` and the strict upper triangle is
/// zeroed. Returns `Err(j)` when the leading minor of order `j + 1` is not positive definite
/// (pivot `j` is not positive and finite).
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> Result<(), usize> {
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
pub fn solve_lower_in_place(l: &[f64], n: usize, b: &mut [f64], m: usize) {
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
pub fn solve_lower_transpose_in_place(l: &[f64], n: usize, b: &mut [f64], m: usize) {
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
pub fn cholesky_solve_in_place(l: &[f64], n: usize, b: &mut [f64], m: usize) {
    solve_lower_in_place(l, n, b, m);
    solve_lower_transpose_in_place(l, n, b, m);
}

/// `out = Wᵀ W` for `W` of shape `n x m` (out is `m x m`, symmetric, fully written).
pub fn gram_transpose(w: &[f64], n: usize, m: usize, out: &mut [f64]) {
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
    fn gram_transpose_matches_dense() {
        let w = DMatrix::from_fn(4, 3, |i, j| (i as f64 - j as f64) * 0.5 + 1.0);
        let mut out = DMatrix::zeros(3, 3);
        gram_transpose(w.as_slice(), 4, 3, out.as_mut_slice());
        assert!((out - w.transpose() * &w).norm() < 1e-13);
    }
}
