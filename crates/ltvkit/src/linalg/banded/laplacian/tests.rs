//! The Laplacian solves against a dense solve of the assembled matrix, the three entry points
//! against each other (bitwise), and the energy against `Xᵀ (sB)` from the solution.

use nalgebra::DMatrix;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn random_matrix(rng: &mut ChaCha8Rng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

/// Random PSD Gram blocks (rank `rank` each) and weights in [0.01, 10].
fn random_problem(seed: u64, d: usize, n: usize, rank: usize) -> (Vec<DMatrix<f64>>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gram = (0..n)
        .map(|_| {
            let v = random_matrix(&mut rng, d, rank);
            &v * v.transpose()
        })
        .collect();
    let weights = (1..n)
        .map(|_| 10f64.powf(rng.random_range(-2.0..1.0)))
        .collect();
    (gram, weights)
}

fn flat(blocks: &[DMatrix<f64>]) -> Vec<f64> {
    blocks.iter().flat_map(|b| b.iter().copied()).collect()
}

/// The dense matrix `blockdiag(s G_k) + (path Laplacian with weights w) ⊗ I`.
fn assemble(gram: &[DMatrix<f64>], w: &[f64], s: f64) -> DMatrix<f64> {
    let d = gram[0].nrows();
    let n = gram.len();
    let mut m = DMatrix::zeros(n * d, n * d);
    for k in 0..n {
        let left = if k > 0 { w[k - 1] } else { 0.0 };
        let right = if k + 1 < n { w[k] } else { 0.0 };
        let block = &gram[k] * s + DMatrix::identity(d, d) * (left + right);
        m.view_mut((k * d, k * d), (d, d)).copy_from(&block);
        if k > 0 {
            for i in 0..d {
                m[(k * d + i, (k - 1) * d + i)] = -w[k - 1];
                m[((k - 1) * d + i, k * d + i)] = -w[k - 1];
            }
        }
    }
    m
}

/// [`solve_laplacian`] of the flat blocks; checks the energy it returns against `Xᵀ (s B)`.
fn solve(
    (d, n, m): (usize, usize, usize),
    gram: &[f64],
    rhs: &[f64],
    scale: f64,
    w: &[f64],
    ws: &mut LaplacianWorkspace,
) -> Result<Vec<f64>> {
    let system = LaplacianSystem {
        d,
        n,
        m,
        gram: |k| &gram[k * d * d..(k + 1) * d * d],
        rhs: |k| &rhs[k * d * m..(k + 1) * d * m],
        scale,
        weights: w,
    };
    let mut solution = vec![f64::NAN; n * d * m];
    let energy = solve_laplacian(&system, &mut solution, ws)?;
    let direct: f64 = solution.iter().zip(rhs).map(|(x, b)| x * scale * b).sum();
    assert!(
        (energy - direct).abs() <= 1e-10 * direct.abs().max(1e-300),
        "energy {energy} vs Xᵀ(sB) {direct}"
    );
    Ok(solution)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn solve_equals_dense_lu(seed in any::<u64>(), d in 1usize..7, n in 2usize..30, m in 1usize..4) {
        // Rank-one Gram blocks: the matrix is PD only through the coupling (as in COSMIC with
        // one trajectory), as long as the blocks together span R^d.
        let (gram, w) = random_problem(seed, d, n.max(d), 1);
        let n = gram.len();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xbeef);
        let blocks: Vec<_> = (0..n).map(|_| random_matrix(&mut rng, d, m)).collect();
        let rhs = flat(&blocks);
        let mut stacked_rhs = DMatrix::zeros(n * d, m);
        for (k, b) in blocks.iter().enumerate() {
            stacked_rhs.view_mut((k * d, 0), (d, m)).copy_from(&(b * 0.5));
        }
        let matrix = assemble(&gram, &w, 0.5);
        let dense = matrix.clone().lu().solve(&stacked_rhs).unwrap();
        // Both solvers are backward stable, so they agree to about cond(M) ε: rank-one blocks
        // with weak couplings can make M ill-conditioned enough to exceed a flat 1e-9.
        let sv = matrix.singular_values();
        let cond = sv.max() / sv.min();
        let tol = 1e-9_f64.max(1e2 * f64::EPSILON * cond);
        // The solution is `d x m` blocks; the dense one is `(n d) x m`.
        let x = solve((d, n, m), &flat(&gram), &rhs, 0.5, &w, &mut Default::default()).unwrap();
        let mut stacked = DMatrix::zeros(n * d, m);
        for k in 0..n {
            stacked
                .view_mut((k * d, 0), (d, m))
                .copy_from_slice(&x[k * d * m..(k + 1) * d * m]);
        }
        let err = (stacked - &dense).norm() / dense.norm();
        prop_assert!(err < tol, "relative error {err}, cond {cond:e}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The diagonal blocks of the inverse against the dense inverse of the assembled matrix.
    #[test]
    fn inverse_diagonal_equals_the_dense_inverse(seed in any::<u64>(), d in 1usize..6, n in 1usize..25) {
        let (gram, w) = random_problem(seed, d, n, if n > d { 1 } else { d });
        let rhs = vec![1.0; n * d];
        let mut ws = LaplacianWorkspace::default();
        solve((d, n, 1), &flat(&gram), &rhs, 0.3, &w, &mut ws).unwrap();
        let mut diagonal = vec![f64::NAN; n * d * d];
        let laplacian = inverse_diagonal(d, n, &ws.into_pivots(), &w, &mut diagonal);
        let matrix = assemble(&gram, &w, 0.3);
        let sv = matrix.singular_values();
        let tol = 1e-10_f64.max(1e2 * f64::EPSILON * sv.max() / sv.min());
        let inverse = matrix.try_inverse().unwrap();
        // tr((L ⊗ I) M⁻¹), with L ⊗ I the matrix of zero blocks and the same weights.
        let zero_blocks = vec![DMatrix::zeros(d, d); n];
        let dense_laplacian = (assemble(&zero_blocks, &w, 0.3) * &inverse).trace();
        let err = (laplacian - dense_laplacian).abs() / dense_laplacian.abs().max(1e-300);
        prop_assert!(err < tol, "tr((L ⊗ I) M⁻¹) {laplacian} vs {dense_laplacian}");
        for k in 0..n {
            let dense = inverse.view((k * d, k * d), (d, d)).clone_owned();
            let block = DMatrix::from_column_slice(d, d, &diagonal[k * d * d..(k + 1) * d * d]);
            let err = (&block - &dense).norm() / dense.norm();
            prop_assert!(err < tol, "block {k} of {n}: relative error {err}");
            prop_assert_eq!(&block, &block.transpose());
        }
    }
}

/// With weights 1e12 the solution is constant across blocks and equals the pooled solve
/// `(Σ G_k)⁻¹ Σ B_k` up to O(1/w): the recursion keeps that to 1e-8.
#[test]
fn huge_weights_tend_to_the_pooled_solution() {
    let (d, n) = (3, 40);
    let (gram, _) = random_problem(7, d, n, 2);
    let weights = vec![1e12; n - 1];
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let rhs: Vec<_> = (0..n).map(|_| random_matrix(&mut rng, d, 2)).collect();
    let pooled_g = gram.iter().fold(DMatrix::zeros(d, d), |a, g| a + g);
    let pooled_b = rhs.iter().fold(DMatrix::zeros(d, 2), |a, b| a + b);
    let pooled = pooled_g.cholesky().unwrap().solve(&pooled_b);
    let x = solve(
        (d, n, 2),
        &flat(&gram),
        &flat(&rhs),
        1.0,
        &weights,
        &mut Default::default(),
    )
    .unwrap();
    for (k, xk) in x.chunks_exact(2 * d).enumerate() {
        let err = (DMatrix::from_column_slice(d, 2, xk) - &pooled).norm() / pooled.norm();
        assert!(err < 1e-8, "block {k}: {err}");
    }
}

#[test]
fn single_block_is_a_plain_cholesky_solve() {
    let g = [4.0, 1.0, 1.0, 3.0];
    let b = [1.0, 2.0];
    let x = solve((2, 1, 1), &g, &b, 1.0, &[], &mut Default::default()).unwrap();
    let residual = DMatrix::from_column_slice(2, 2, &g) * DMatrix::from_column_slice(2, 1, &x)
        - DMatrix::from_column_slice(2, 1, &b);
    assert!(residual.norm() < 1e-14);
}

#[test]
fn not_positive_definite_names_the_block() {
    // Zero Gram blocks: the Laplacian alone is singular (constant vectors); the middle block,
    // where the downward and upward eliminations meet, is the one that fails.
    let d = 2;
    let (mut gram, mut rhs) = (vec![0.0; 3 * d * d], vec![1.0; 3 * d]);
    let err = solve(
        (d, 3, 1),
        &gram,
        &rhs,
        1.0,
        &[1.0, 1.0],
        &mut Default::default(),
    );
    match err.unwrap_err() {
        Error::NotPositiveDefinite { what, block } => {
            assert_eq!(block, 1);
            assert!(what.contains("pivot block 1"), "{what}");
        }
        other => panic!("unexpected {other:?}"),
    }
    // The same through the in-place solve, and the shape and value checks.
    let mut ws = Default::default();
    let mut in_place = |gram: &mut [f64], rhs: &mut [f64], w: &[f64]| {
        solve_laplacian_in_place(d, 3, 1, gram, rhs, 1.0, w, &mut ws)
    };
    let err = in_place(&mut gram, &mut rhs, &[1.0, 1.0]).unwrap_err();
    assert!(err.to_string().contains("pivot block 1"), "{err}");
    let err = in_place(&mut gram, &mut rhs, &[1.0]).unwrap_err();
    assert!(matches!(err, Error::Shape { .. }), "{err}");
    let err = in_place(&mut gram, &mut rhs, &[1.0, f64::NAN]).unwrap_err();
    assert!(matches!(err, Error::NonFinite { .. }), "{err}");
    let err = solve(
        (0, 3, 1),
        &[],
        &[],
        1.0,
        &[1.0, 1.0],
        &mut Default::default(),
    );
    assert!(matches!(err.unwrap_err(), Error::Shape { .. }));
}

/// Solved in place (pivots over the Gram blocks, solution over the right-hand side) gives
/// bitwise the workspace solve, for every N from 1 (the middle block alone) up, odd and even;
/// a workspace reused across sizes and after a failed solve gives the bits of a fresh one.
#[test]
fn in_place_and_reused_workspace_equal_a_fresh_solve() {
    let mut reused = LaplacianWorkspace::default();
    for (seed, d, n, m) in [
        (4, 3, 1, 2),
        (5, 2, 2, 1),
        (6, 3, 3, 2),
        (7, 4, 10, 3),
        (8, 9, 11, 6),
        (9, 2, 40, 1),
    ] {
        let (gram, w) = random_problem(seed, d, n, if n > d { 1 } else { d });
        let gram = flat(&gram);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rhs = flat(
            &(0..n)
                .map(|_| random_matrix(&mut rng, d, m))
                .collect::<Vec<_>>(),
        );
        let fresh = solve((d, n, m), &gram, &rhs, 0.5, &w, &mut Default::default()).unwrap();
        let zero = vec![0.0; gram.len()];
        assert!(solve((d, n, m), &zero, &rhs, 0.5, &w, &mut reused).is_err());
        assert_eq!(
            solve((d, n, m), &gram, &rhs, 0.5, &w, &mut reused).unwrap(),
            fresh
        );
        let (mut gram_in_place, mut in_place) = (gram.clone(), rhs.clone());
        let energy = solve_laplacian_in_place(
            d,
            n,
            m,
            &mut gram_in_place,
            &mut in_place,
            0.5,
            &w,
            &mut Default::default(),
        )
        .unwrap();
        assert_eq!(in_place, fresh, "in place, d={d} n={n}");
        let direct: f64 = in_place.iter().zip(&rhs).map(|(x, b)| x * 0.5 * b).sum();
        assert!(
            (energy - direct).abs() <= 1e-10 * direct.abs(),
            "d={d} n={n}"
        );
    }
}

/// Blocks handed out a tile at a time from flat arrays; the sum records which blocks were
/// filled.
struct FlatTiles<'a> {
    d: usize,
    m: usize,
    gram: &'a [f64],
    rhs: &'a [f64],
}

impl LaplacianTiles for FlatTiles<'_> {
    type Sum = Vec<usize>;

    fn fill(&self, first: usize, gram: &mut [f64], rhs: &mut [f64], filled: &mut Vec<usize>) {
        let (dd, len) = (self.d * self.d, self.d * self.m);
        let count = gram.len() / dd;
        gram.copy_from_slice(&self.gram[first * dd..(first + count) * dd]);
        rhs.copy_from_slice(&self.rhs[first * len..(first + count) * len]);
        filled.extend(first..first + count);
    }
}

/// Blocks produced tile by tile give bitwise the solve of the stored blocks, with every block
/// filled exactly once: one block, odd and even N, N across several tiles, and N from 4096 on
/// (two threads).
#[test]
fn tiled_solve_equals_the_stored_solve() {
    for (seed, d, n, m) in [
        (11, 3, 1, 2),
        (12, 2, 2, 1),
        (13, 3, 11, 2),
        (14, 9, 601, 6),
        (15, 3, 5001, 2),
    ] {
        let (gram, w) = random_problem(seed, d, n, if n > d { 1 } else { d });
        let gram = flat(&gram);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rhs: Vec<f64> = (0..n * d * m)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let stored = solve((d, n, m), &gram, &rhs, 0.25, &w, &mut Default::default()).unwrap();
        let tiles = FlatTiles {
            d,
            m,
            gram: &gram,
            rhs: &rhs,
        };
        let (mut inverses, mut tiled) = (vec![0.0; n * d * d], vec![f64::NAN; n * d * m]);
        let (filled, energy) = solve_laplacian_tiles(
            d,
            n,
            m,
            &tiles,
            0.25,
            &w,
            &mut inverses,
            &mut tiled,
            &mut Default::default(),
        )
        .unwrap();
        assert_eq!(tiled, stored, "d={d} n={n}");
        let direct: f64 = tiled.iter().zip(&rhs).map(|(x, b)| x * 0.25 * b).sum();
        assert!(
            (energy - direct).abs() <= 1e-10 * direct.abs(),
            "d={d} n={n}"
        );
        let mut all: Vec<usize> = filled.concat();
        all.sort_unstable();
        assert_eq!(all, (0..n).collect::<Vec<_>>(), "d={d} n={n}");
    }
    // A singular system is reported, not solved.
    let zero = vec![0.0; 3 * 4];
    let tiles = FlatTiles {
        d: 2,
        m: 1,
        gram: &zero,
        rhs: &zero,
    };
    let (mut inverses, mut out) = (vec![0.0; 12], vec![0.0; 6]);
    let err = solve_laplacian_tiles(
        2,
        3,
        1,
        &tiles,
        1.0,
        &[1.0, 1.0],
        &mut inverses,
        &mut out,
        &mut Default::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("pivot block 1"), "{err}");
}
