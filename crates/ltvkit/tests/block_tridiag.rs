//! The block-tridiagonal factor/solve against a dense Cholesky solve of the assembled matrix.

use ltvkit::linalg::{BlockTridiag, LaplacianSystem, LaplacianTiles};
use ltvkit::Error;
use nalgebra::DMatrix;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_matrix(rng: &mut ChaCha8Rng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

/// Random PSD Gram blocks (rank `rank` each) and couplings in [0.01, 10].
fn random_problem(seed: u64, d: usize, n: usize, rank: usize) -> (Vec<DMatrix<f64>>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gram = (0..n)
        .map(|_| {
            let v = random_matrix(&mut rng, d, rank);
            &v * v.transpose()
        })
        .collect();
    let coupling = (1..n)
        .map(|_| 10f64.powf(rng.random_range(-2.0..1.0)))
        .collect();
    (gram, coupling)
}

fn laplacian_diag(gram: &[DMatrix<f64>], w: &[f64]) -> Vec<DMatrix<f64>> {
    let d = gram[0].nrows();
    let n = gram.len();
    (0..n)
        .map(|k| {
            let left = if k > 0 { w[k - 1] } else { 0.0 };
            let right = if k + 1 < n { w[k] } else { 0.0 };
            &gram[k] + DMatrix::identity(d, d) * (left + right)
        })
        .collect()
}

fn assemble(diag: &[DMatrix<f64>], coupling: &[f64]) -> DMatrix<f64> {
    let d = diag[0].nrows();
    let n = diag.len();
    let mut m = DMatrix::zeros(n * d, n * d);
    for k in 0..n {
        m.view_mut((k * d, k * d), (d, d)).copy_from(&diag[k]);
        if k > 0 {
            for i in 0..d {
                m[(k * d + i, (k - 1) * d + i)] = -coupling[k - 1];
                m[((k - 1) * d + i, k * d + i)] = -coupling[k - 1];
            }
        }
    }
    m
}

fn stack(blocks: &[DMatrix<f64>]) -> DMatrix<f64> {
    let d = blocks[0].nrows();
    let m = blocks[0].ncols();
    let mut out = DMatrix::zeros(blocks.len() * d, m);
    for (k, b) in blocks.iter().enumerate() {
        out.view_mut((k * d, 0), (d, m)).copy_from(b);
    }
    out
}

fn relative_error(x: &[DMatrix<f64>], reference: &DMatrix<f64>) -> f64 {
    (stack(x) - reference).norm() / reference.norm().max(f64::MIN_POSITIVE)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn solve_equals_dense_cholesky(seed in any::<u64>(), d in 1usize..7, n in 1usize..30, m in 1usize..4) {
        let (gram, coupling) = random_problem(seed, d, n, 1);
        // Diagonally dominant blocks: PD for any couplings.
        let diag: Vec<_> = laplacian_diag(&gram, &coupling)
            .into_iter()
            .map(|b| b + DMatrix::identity(d, d) * 0.1)
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        let rhs: Vec<_> = (0..n).map(|_| random_matrix(&mut rng, d, m)).collect();
        let dense = assemble(&diag, &coupling).cholesky().unwrap().solve(&stack(&rhs));
        let factor = BlockTridiag::new(&diag, &coupling).unwrap();
        prop_assert_eq!(factor.blocks(), n);
        prop_assert_eq!(factor.block_size(), d);
        let x = factor.solve(&rhs);
        prop_assert!(relative_error(&x, &dense) < 1e-10, "{}", relative_error(&x, &dense));

        // In place with a reused workspace, twice: same answer.
        let mut ws = factor.workspace(m);
        for _ in 0..2 {
            let mut y = rhs.clone();
            factor.solve_in_place(&mut y, &mut ws);
            prop_assert_eq!(&y, &x);
        }
        // Flat storage gives the same bits.
        let mut flat: Vec<f64> = rhs.iter().flat_map(|b| b.iter().copied()).collect();
        factor.solve_flat_in_place(&mut flat, m, &mut ws);
        let from_blocks: Vec<f64> = x.iter().flat_map(|b| b.iter().copied()).collect();
        prop_assert_eq!(flat, from_blocks);
    }

    #[test]
    fn laplacian_form_equals_dense_cholesky(seed in any::<u64>(), d in 1usize..7, n in 2usize..30, m in 1usize..4) {
        // Rank-one Gram blocks: the matrix is PD only through the coupling (as in COSMIC with
        // one trajectory), as long as the blocks together span R^d.
        let (gram, coupling) = random_problem(seed, d, n.max(d), 1);
        let n = gram.len();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xbeef);
        let rhs: Vec<_> = (0..n).map(|_| random_matrix(&mut rng, d, m)).collect();
        let diag = laplacian_diag(&gram, &coupling);
        let matrix = assemble(&diag, &coupling);
        let dense = matrix.clone().lu().solve(&stack(&rhs)).unwrap();
        // Both solvers are backward stable, so they agree to about cond(M) * eps: rank-one
        // blocks with weak couplings can make M ill-conditioned enough to exceed a flat 1e-9.
        let sv = matrix.singular_values();
        let cond = sv.max() / sv.min();
        let tol = 1e-9_f64.max(1e2 * f64::EPSILON * cond);
        let x = BlockTridiag::laplacian(&gram, &coupling).unwrap().solve(&rhs);
        let generic = BlockTridiag::new(&diag, &coupling).unwrap().solve(&rhs);
        let scale = dense.norm();
        let err = relative_error(&x, &dense);
        let generic_err = (stack(&generic) - &dense).norm() / scale;
        prop_assert!(err < tol, "laplacian {err}, cond {cond:e}");
        prop_assert!(generic_err < tol, "generic {generic_err}, cond {cond:e}");
    }
}

/// With weights 1e12 the solution is constant across blocks and equals the pooled solve
/// `(Σ G_k)⁻¹ Σ B_k` up to O(1/w); the Laplacian recursion keeps that to 1e-8 where the generic
/// one loses about 12 digits.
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
    let x = BlockTridiag::laplacian(&gram, &weights)
        .unwrap()
        .solve(&rhs);
    for (k, xk) in x.iter().enumerate() {
        let err = (xk - &pooled).norm() / pooled.norm();
        assert!(err < 1e-8, "block {k}: {err}");
    }
}

#[test]
fn single_block_is_a_plain_cholesky_solve() {
    let g = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 3.0]);
    let b = DMatrix::from_row_slice(2, 1, &[1.0, 2.0]);
    let x = BlockTridiag::new(std::slice::from_ref(&g), &[])
        .unwrap()
        .solve(std::slice::from_ref(&b));
    assert!((&g * &x[0] - &b).norm() < 1e-14);
}

#[test]
fn not_positive_definite_names_the_block() {
    let d = 2;
    let diag = vec![
        DMatrix::identity(d, d),
        DMatrix::identity(d, d),
        DMatrix::identity(d, d),
    ];
    // Coupling 1 between identity blocks: the second pivot is I - I = 0.
    let err = BlockTridiag::new(&diag, &[1.0, 0.1]).unwrap_err();
    match &err {
        Error::NotPositiveDefinite { what, block } => {
            assert_eq!(*block, 1);
            assert!(what.contains("pivot block 1"), "{what}");
        }
        other => panic!("unexpected {other:?}"),
    }
    // Zero Gram blocks: the Laplacian alone is singular (constant vectors); the middle block,
    // where the downward and upward eliminations meet, is the one that fails.
    let zero = vec![DMatrix::zeros(d, d); 3];
    let err = BlockTridiag::laplacian(&zero, &[1.0, 1.0]).unwrap_err();
    assert!(err.to_string().contains("pivot block 1"), "{err}");
    // The same through the in-place solve, and its shape checks.
    let (mut gram, mut rhs) = (vec![0.0; 3 * d * d], vec![1.0; 3 * d]);
    let mut ws = Default::default();
    let solve = |gram: &mut [f64], rhs: &mut [f64], n, w: &[f64], ws: &mut _| {
        BlockTridiag::solve_laplacian_in_place(d, n, 1, gram, rhs, 1.0, w, ws)
    };
    let err = solve(&mut gram, &mut rhs, 3, &[1.0, 1.0], &mut ws).unwrap_err();
    assert!(err.to_string().contains("pivot block 1"), "{err}");
    let err = solve(&mut gram, &mut rhs, 3, &[1.0], &mut ws).unwrap_err();
    assert!(matches!(err, Error::Shape { .. }), "{err}");
    let err = solve(&mut gram, &mut rhs, 3, &[1.0, f64::NAN], &mut ws).unwrap_err();
    assert!(matches!(err, Error::NonFinite { .. }), "{err}");
}

#[test]
fn bad_shapes_and_values_are_errors() {
    let i2 = DMatrix::<f64>::identity(2, 2);
    assert!(matches!(
        BlockTridiag::new(&[], &[]),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        BlockTridiag::new(&[i2.clone(), i2.clone()], &[]),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        BlockTridiag::new(&[i2.clone(), DMatrix::identity(3, 3)], &[0.1]),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        BlockTridiag::new(&[i2.clone(), i2.clone()], &[f64::NAN]),
        Err(Error::NonFinite { .. })
    ));
    let mut bad = i2.clone();
    bad[(1, 0)] = f64::INFINITY;
    let err = BlockTridiag::laplacian(&[i2, bad], &[0.1]).unwrap_err();
    assert!(err.to_string().contains("block 1"), "{err}");
}

/// The fused factor-and-solve of the system with flat Gram blocks `gram`, right-hand side
/// `rhs` (`n` blocks of `d x m`), scale `scale` and weights `w`: the factorization kept and the
/// solution. Checks the energy it returns against `Xᵀ (s B)` from the solution.
fn fused_solve(
    (d, n, m): (usize, usize, usize),
    gram: &[f64],
    rhs: &[f64],
    scale: f64,
    w: &[f64],
) -> (BlockTridiag, Vec<f64>) {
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
    let mut factor = BlockTridiag::empty();
    let energy = factor
        .refactor_solve_laplacian(&system, &mut solution, &mut Default::default())
        .unwrap();
    let direct: f64 = solution.iter().zip(rhs).map(|(x, b)| x * scale * b).sum();
    assert!(
        (energy - direct).abs() <= 1e-10 * direct.abs().max(1e-300),
        "energy {energy} vs Xᵀ(sB) {direct}"
    );
    (factor, solution)
}

/// The fused factor-and-solve (right-hand side read in place and scaled) gives bitwise the
/// result of factoring, then solving the scaled right-hand side, for every
/// N from 1 (the middle block alone) up, odd and even.
#[test]
fn fused_factor_solve_equals_factor_then_solve() {
    for (seed, d, n, m) in [
        (4, 3, 1, 2),
        (5, 2, 2, 1),
        (6, 3, 3, 2),
        (7, 4, 10, 3),
        (8, 9, 11, 6),
    ] {
        let (gram, w) = random_problem(seed, d, n, d);
        let flat: Vec<f64> = gram.iter().flat_map(|g| g.iter().copied()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rhs: Vec<_> = (0..n).map(|_| random_matrix(&mut rng, d, m)).collect();
        let rhs_flat: Vec<f64> = rhs.iter().flat_map(|b| b.iter().copied()).collect();
        let (factor, fused) = fused_solve((d, n, m), &flat, &rhs_flat, 0.5, &w);
        let half: Vec<_> = gram.iter().map(|g| g * 0.5).collect();
        let half_rhs: Vec<_> = rhs.iter().map(|b| b * 0.5).collect();
        let separate = BlockTridiag::laplacian(&half, &w).unwrap().solve(&half_rhs);
        let separate: Vec<f64> = separate.iter().flat_map(|b| b.iter().copied()).collect();
        assert_eq!(fused, separate, "d={d} n={n}");
        // Solved in place: pivots over the Gram blocks, solution over the right-hand side.
        let (mut gram_in_place, mut in_place) = (flat.clone(), rhs_flat.clone());
        let energy = BlockTridiag::solve_laplacian_in_place(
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
        assert_eq!(in_place, separate, "in place, d={d} n={n}");
        let direct: f64 = in_place
            .iter()
            .zip(&rhs_flat)
            .map(|(x, b)| x * 0.5 * b)
            .sum();
        assert!(
            (energy - direct).abs() <= 1e-10 * direct.abs(),
            "d={d} n={n}"
        );
        // The kept factorization solves further right-hand sides.
        let mut again: Vec<f64> = half_rhs.iter().flat_map(|b| b.iter().copied()).collect();
        factor.solve_flat_in_place(&mut again, m, &mut factor.workspace(m));
        assert_eq!(again, separate);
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

/// Blocks produced tile by tile give bitwise the fused solve of the stored blocks, with every
/// block filled exactly once: one block, odd and even N, N across several tiles, and N from
/// 4096 on (two threads).
#[test]
fn tiled_solve_equals_fused_solve() {
    for (seed, d, n, m) in [
        (11, 3, 1, 2),
        (12, 2, 2, 1),
        (13, 3, 11, 2),
        (14, 9, 601, 6),
        (15, 3, 5001, 2),
    ] {
        let (gram, w) = random_problem(seed, d, n, d);
        let flat: Vec<f64> = gram.iter().flat_map(|g| g.iter().copied()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rhs: Vec<f64> = (0..n * d * m)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let (_, fused) = fused_solve((d, n, m), &flat, &rhs, 0.25, &w);
        let tiles = FlatTiles {
            d,
            m,
            gram: &flat,
            rhs: &rhs,
        };
        let (mut inverses, mut tiled) = (vec![0.0; n * d * d], vec![f64::NAN; n * d * m]);
        let (filled, energy) = BlockTridiag::solve_laplacian_tiles(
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
        assert_eq!(tiled, fused, "d={d} n={n}");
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
    let err = BlockTridiag::solve_laplacian_tiles(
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

/// Refactoring in place (as the ADMM does when ρ changes) equals a fresh factorization, also
/// after a failed factorization and across sizes.
#[test]
fn refactor_reuses_storage_and_equals_fresh() {
    let mut factor = BlockTridiag::empty();
    for (seed, d, n) in [(1, 3, 20), (2, 5, 7), (3, 2, 40)] {
        let (gram, w) = random_problem(seed, d, n, 1);
        let flat: Vec<f64> = gram.iter().flat_map(|g| g.iter().copied()).collect();
        let zero = vec![0.0; flat.len()];
        assert!(factor
            .refactor_laplacian_flat(d, n, |k| &zero[k * d * d..], 1.0, &w)
            .is_err());
        factor
            .refactor_laplacian_flat(d, n, |k| &flat[k * d * d..(k + 1) * d * d], 1.0, &w)
            .unwrap();
        let fresh = BlockTridiag::laplacian(&gram, &w).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rhs: Vec<_> = (0..n).map(|_| random_matrix(&mut rng, d, 2)).collect();
        assert_eq!(factor.solve(&rhs), fresh.solve(&rhs));
        assert_eq!((factor.blocks(), factor.block_size()), (n, d));
    }
}
