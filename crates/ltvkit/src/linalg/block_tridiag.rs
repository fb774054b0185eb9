//! Factor / solve for symmetric positive-definite block-tridiagonal matrices whose off-diagonal
//! blocks are multiples of the identity:
//!
//! ```text
//!     [ D_0      -c_1 I                         ]
//!     [ -c_1 I   D_1      -c_2 I                ]
//! M = [          -c_2 I   D_2     ...           ]
//!     [                   ...     ...  -c_{N-1}I]
//!     [                        -c_{N-1}I D_{N-1}]
//! ```
//!
//! This is the normal-equation matrix of COSMIC (`D_k = S_k/N + (λ_k + λ_{k+1}) I`, `c_k = λ_k`)
//! and of the LTVModels ADMM C-step (ρ in place of λ). The factorization is a block LDLᵀ:
//! `M = L T Lᵀ` with `L` unit block lower bidiagonal, `L_{k,k-1} = -c_k T_{k-1}⁻¹`, and the pivot
//! blocks (Schur complements) `T_0 = D_0`, `T_k = D_k - c_k² T_{k-1}⁻¹`. Each pivot is checked
//! positive definite by a Cholesky factorization and stored as its explicit inverse `L⁻ᵀ L⁻¹`,
//! so that a solve is a chain of small matrix products (no divisions, no triangular dependency
//! chains: for the d = 3 .. 9 blocks of COSMIC that is several times faster, with the same
//! forward accuracy for these well-scaled pivots). Factoring costs O(N d³) once; every solve
//! then costs O(N d² m) and allocates nothing given a [`BlockTridiagWorkspace`].
//!
//! For the "data plus path Laplacian" structure `D_k = G_k + (w_k + w_{k+1}) I`, `c_k = w_k`,
//! [`BlockTridiag::laplacian`] computes the pivots as `T_k = R_k + w_{k+1} I` with the recursion
//! `R_0 = G_0`, `R_{k+1} = G_{k+1} + R_k - R_k T_k⁻¹ R_k`. It never forms `2w - w²/w`, so it
//! keeps full precision when the weights dwarf the data (COSMIC with λ → ∞, where the last pivot
//! tends to `Σ_k G_k`, the time-invariant normal matrix); the generic recursion of
//! [`BlockTridiag::new`] would lose `log10(w / ‖G‖)` digits there.

use nalgebra::DMatrix;

use crate::error::{Error, Result};
use crate::linalg::small::{
    cholesky_in_place, gemm_acc, gram_transpose, spd_inverse_from_cholesky, Dim,
};
use crate::with_dim;

/// Reusable factorization of an SPD block-tridiagonal matrix with `N` diagonal blocks `D_k`
/// (`d x d`) and couplings `-c_k I` between blocks `k-1` and `k`.
#[derive(Debug, Clone)]
pub struct BlockTridiag {
    d: usize,
    n: usize,
    /// Inverses of the pivot blocks `T_k`, `n` blocks of `d * d`, column-major.
    inverses: Vec<f64>,
    /// `c_1 .. c_{N-1}`.
    coupling: Vec<f64>,
}

/// Scratch space for [`BlockTridiag::solve_in_place`]: one `d x m` block.
#[derive(Debug, Clone, Default)]
pub struct BlockTridiagWorkspace {
    block: Vec<f64>,
}

impl BlockTridiagWorkspace {
    /// Ensures room for a `d x m` block (allocates only when it grows).
    fn ensure(&mut self, len: usize) -> &mut [f64] {
        if self.block.len() < len {
            self.block.resize(len, 0.0);
        }
        &mut self.block[..len]
    }
}

impl BlockTridiag {
    /// Factors the matrix with diagonal blocks `diag` (`N` blocks, all `d x d`, symmetric: only
    /// the lower triangles are read) and couplings `coupling` (`N - 1` finite values; block
    /// `(k, k-1)` is `-coupling[k-1] I`).
    ///
    /// Errors: `Shape` for inconsistent sizes, `NonFinite` for NaN/inf entries, `Numerical`
    /// naming the pivot block when the matrix is not positive definite.
    pub fn new(diag: &[DMatrix<f64>], coupling: &[f64]) -> Result<Self> {
        let (d, n) = check_blocks("block-tridiagonal diagonal", diag, coupling)?;
        let inverses = with_dim!(d, |dim| factor_generic(dim, n, diag, coupling))?;
        Ok(BlockTridiag {
            d,
            n,
            inverses,
            coupling: coupling.to_vec(),
        })
    }

    /// Factors `blockdiag(G_k) + (path Laplacian with weights w) ⊗ I`, i.e. diagonal blocks
    /// `G_k + (w_k + w_{k+1}) I` (with `w_0 = w_N = 0`) and couplings `w_k`, by the
    /// cancellation-free recursion described in the module docs. `gram` holds the `N` symmetric
    /// blocks `G_k` (positive semidefinite for the matrix to be positive definite), `weights` the
    /// `N - 1` weights (finite, > 0 for the recursion's guarantees).
    pub fn laplacian(gram: &[DMatrix<f64>], weights: &[f64]) -> Result<Self> {
        let (d, _) = check_blocks("block-tridiagonal Gram", gram, weights)?;
        Self::laplacian_flat(d, gram.len(), |k| gram[k].as_slice(), 1.0, weights)
    }

    /// [`BlockTridiag::laplacian`] on blocks given as flat column-major `d * d` slices, scaled
    /// by `scale` (`G_k = scale * gram(k)`), so that callers holding statistics in flat storage
    /// (COSMIC) factor without copying them into matrices. Entries are assumed finite.
    pub fn laplacian_flat<'a>(
        d: usize,
        n: usize,
        gram: impl Fn(usize) -> &'a [f64],
        scale: f64,
        weights: &[f64],
    ) -> Result<Self> {
        let mut factor = BlockTridiag::empty();
        factor.refactor_laplacian_flat(d, n, gram, scale, weights)?;
        Ok(factor)
    }

    /// An empty factorization (no blocks), to be filled by
    /// [`BlockTridiag::refactor_laplacian_flat`].
    pub fn empty() -> Self {
        BlockTridiag {
            d: 0,
            n: 0,
            inverses: Vec::new(),
            coupling: Vec::new(),
        }
    }

    /// [`BlockTridiag::laplacian_flat`] into this factorization, reusing its storage (no
    /// allocation when the size does not grow): for solvers that refactor often (λ sweeps,
    /// ADMM with a changing ρ). On error the factorization is left empty.
    pub fn refactor_laplacian_flat<'a>(
        &mut self,
        d: usize,
        n: usize,
        gram: impl Fn(usize) -> &'a [f64],
        scale: f64,
        weights: &[f64],
    ) -> Result<()> {
        self.d = 0;
        self.n = 0;
        if d == 0 || n == 0 {
            return Err(Error::shape(
                "block-tridiagonal blocks",
                "at least one block of size >= 1",
                format!("{n} blocks of size {d}"),
            ));
        }
        if weights.len() + 1 != n {
            return Err(Error::shape(
                "block-tridiagonal weights",
                n - 1,
                weights.len(),
            ));
        }
        if let Some(k) = weights.iter().position(|w| !w.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("block-tridiagonal weight {}", k + 1),
            });
        }
        self.inverses.resize(n * d * d, 0.0);
        with_dim!(d, |dim| factor_laplacian(
            dim,
            n,
            &gram,
            scale,
            weights,
            &mut self.inverses
        ))?;
        self.coupling.clear();
        self.coupling.extend_from_slice(weights);
        self.d = d;
        self.n = n;
        Ok(())
    }

    /// Number of diagonal blocks N.
    pub fn blocks(&self) -> usize {
        self.n
    }

    /// Size d of each block.
    pub fn block_size(&self) -> usize {
        self.d
    }

    /// A workspace for solves with `m` right-hand-side columns.
    pub fn workspace(&self, m: usize) -> BlockTridiagWorkspace {
        BlockTridiagWorkspace {
            block: vec![0.0; self.d * m],
        }
    }

    /// Solves `M X = B` in place: `rhs[k]` is the `d x m` block `k` of `B` and is overwritten by
    /// block `k` of `X`. Allocates nothing when `ws` came from [`BlockTridiag::workspace`] with
    /// at least `m` columns.
    ///
    /// # Panics
    /// When `rhs` does not have `N` blocks of `d` rows and equal column counts (a programming
    /// error, like a dimension mismatch in nalgebra's `solve`).
    pub fn solve_in_place(&self, rhs: &mut [DMatrix<f64>], ws: &mut BlockTridiagWorkspace) {
        assert_eq!(rhs.len(), self.n, "block-tridiagonal rhs: block count");
        let m = rhs.first().map_or(0, |b| b.ncols());
        for (k, b) in rhs.iter().enumerate() {
            assert_eq!(
                b.shape(),
                (self.d, m),
                "block-tridiagonal rhs: shape of block {k}"
            );
        }
        self.sweep(&mut MatrixBlocks(rhs), m, ws);
    }

    /// [`BlockTridiag::solve_in_place`] on a flat right-hand side: `N` consecutive column-major
    /// `d x m` blocks (`rhs.len() == N * d * m`).
    ///
    /// # Panics
    /// When `rhs.len()` is not `N * d * m`.
    pub fn solve_flat_in_place(&self, rhs: &mut [f64], m: usize, ws: &mut BlockTridiagWorkspace) {
        assert_eq!(
            rhs.len(),
            self.n * self.d * m,
            "block-tridiagonal flat rhs length"
        );
        self.sweep(
            &mut FlatBlocks {
                data: rhs,
                len: self.d * m,
            },
            m,
            ws,
        );
    }

    /// Allocating convenience: returns the solution of `M X = B`.
    ///
    /// # Panics
    /// As [`BlockTridiag::solve_in_place`].
    pub fn solve(&self, rhs: &[DMatrix<f64>]) -> Vec<DMatrix<f64>> {
        let mut x = rhs.to_vec();
        let m = rhs.first().map_or(0, |b| b.ncols());
        let mut ws = self.workspace(m);
        self.solve_in_place(&mut x, &mut ws);
        x
    }

    fn sweep(&self, rhs: &mut impl Blocks, m: usize, ws: &mut BlockTridiagWorkspace) {
        let tmp = ws.ensure(self.d * m);
        with_dim!(self.d, |dim| sweep_generic(
            dim,
            &self.inverses,
            &self.coupling,
            rhs,
            m,
            tmp
        ))
    }
}

/// `T_0 = D_0`, `T_k = D_k - c_k² T_{k-1}⁻¹`; returns the pivot inverses.
fn factor_generic<N: Dim>(
    dim: N,
    n: usize,
    diag: &[DMatrix<f64>],
    coupling: &[f64],
) -> Result<Vec<f64>> {
    let d = dim.get();
    let dd = d * d;
    let mut inverses = vec![0.0; n * dd];
    let mut t = vec![0.0; dd];
    let mut scratch = vec![0.0; dd];
    for k in 0..n {
        t.copy_from_slice(diag[k].as_slice());
        if k > 0 {
            let c2 = coupling[k - 1] * coupling[k - 1];
            for (ti, pi) in t.iter_mut().zip(&inverses[(k - 1) * dd..k * dd]) {
                *ti -= c2 * pi;
            }
        }
        cholesky_in_place(&mut t, dim).map_err(|j| not_pd(k, j))?;
        spd_inverse_from_cholesky(&t, dim, &mut scratch, &mut inverses[k * dd..(k + 1) * dd]);
    }
    Ok(inverses)
}

/// `T_k = R_k + w_{k+1} I`, `R_0 = G_0`, `R_{k+1} = G_{k+1} + R_k - R_k T_k⁻¹ R_k`; returns the
/// pivot inverses.
fn factor_laplacian<'a, N: Dim>(
    dim: N,
    n: usize,
    gram: &impl Fn(usize) -> &'a [f64],
    scale: f64,
    weights: &[f64],
    inverses: &mut [f64],
) -> Result<()> {
    let d = dim.get();
    let dd = d * d;
    let mut r: Vec<f64> = gram(0)[..dd].iter().map(|g| scale * g).collect();
    let mut t = vec![0.0; dd];
    let mut l_inv = vec![0.0; dd];
    let mut w_block = vec![0.0; dd];
    let mut correction = vec![0.0; dd];
    for k in 0..n {
        t.copy_from_slice(&r);
        if k + 1 < n {
            for i in 0..d {
                t[i + i * d] += weights[k];
            }
        }
        cholesky_in_place(&mut t, dim).map_err(|j| not_pd(k, j))?;
        let inverse = &mut inverses[k * dd..(k + 1) * dd];
        spd_inverse_from_cholesky(&t, dim, &mut l_inv, inverse);
        if k + 1 < n {
            // W = L_k⁻¹ R_k, so Wᵀ W = R_k T_k⁻¹ R_k.
            w_block.fill(0.0);
            gemm_acc(&mut w_block, &l_inv, &r, dim, d, 1.0);
            gram_transpose(&w_block, dim, dim, &mut correction);
            let next = &gram(k + 1)[..dd];
            for ((ri, &gi), &ci) in r.iter_mut().zip(next).zip(&correction) {
                *ri = scale * gi + (*ri - ci);
            }
        }
    }
    Ok(())
}

/// Forward elimination `y_k = b_k + c_k T_{k-1}⁻¹ y_{k-1}` (storing `z_k = T_k⁻¹ y_k`), then
/// back substitution `x_k = z_k + c_{k+1} T_k⁻¹ x_{k+1}`.
fn sweep_generic<N: Dim>(
    dim: N,
    inverses: &[f64],
    coupling: &[f64],
    rhs: &mut impl Blocks,
    m: usize,
    tmp: &mut [f64],
) {
    let d = dim.get();
    let dd = d * d;
    let n = inverses.len() / dd;
    for k in 0..n {
        let block = if k > 0 {
            let c = coupling[k - 1];
            let (prev, cur) = rhs.pair(k - 1);
            for ((t, ci), pi) in tmp.iter_mut().zip(cur.iter()).zip(prev.iter()) {
                *t = ci + c * pi;
            }
            cur
        } else {
            let cur = rhs.block(0);
            tmp.copy_from_slice(cur);
            cur
        };
        block.fill(0.0);
        gemm_acc(block, &inverses[k * dd..(k + 1) * dd], tmp, dim, m, 1.0);
    }
    for k in (0..n.saturating_sub(1)).rev() {
        let (cur, next) = rhs.pair(k);
        gemm_acc(
            cur,
            &inverses[k * dd..(k + 1) * dd],
            next,
            dim,
            m,
            coupling[k],
        );
    }
}

/// Access to consecutive right-hand-side blocks, two at a time, without allocating.
trait Blocks {
    fn block(&mut self, k: usize) -> &mut [f64];
    /// Blocks `k` and `k + 1`.
    fn pair(&mut self, k: usize) -> (&mut [f64], &mut [f64]);
}

struct MatrixBlocks<'a>(&'a mut [DMatrix<f64>]);

impl Blocks for MatrixBlocks<'_> {
    fn block(&mut self, k: usize) -> &mut [f64] {
        self.0[k].as_mut_slice()
    }
    fn pair(&mut self, k: usize) -> (&mut [f64], &mut [f64]) {
        let (a, b) = self.0.split_at_mut(k + 1);
        (a[k].as_mut_slice(), b[0].as_mut_slice())
    }
}

struct FlatBlocks<'a> {
    data: &'a mut [f64],
    len: usize,
}

impl Blocks for FlatBlocks<'_> {
    fn block(&mut self, k: usize) -> &mut [f64] {
        &mut self.data[k * self.len..(k + 1) * self.len]
    }
    fn pair(&mut self, k: usize) -> (&mut [f64], &mut [f64]) {
        let (a, b) = self.data[k * self.len..(k + 2) * self.len].split_at_mut(self.len);
        (a, b)
    }
}

fn not_pd(block: usize, pivot: usize) -> Error {
    Error::Numerical(format!(
        "block-tridiagonal matrix is not positive definite: pivot block {block} fails at its \
         leading minor of order {}",
        pivot + 1
    ))
}

/// Validates block shapes and finiteness; returns `(d, N)`.
fn check_blocks(what: &str, blocks: &[DMatrix<f64>], coupling: &[f64]) -> Result<(usize, usize)> {
    let first = blocks
        .first()
        .ok_or_else(|| Error::shape(format!("{what} blocks"), "at least one block", "none"))?;
    let d = first.nrows();
    if d == 0 {
        return Err(Error::shape(
            format!("{what} block 0"),
            "size >= 1",
            "0 x 0",
        ));
    }
    for (k, b) in blocks.iter().enumerate() {
        if b.shape() != (d, d) {
            return Err(Error::shape(
                format!("{what} block {k}"),
                format!("{d} x {d}"),
                format!("{} x {}", b.nrows(), b.ncols()),
            ));
        }
        if b.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("{what} block {k}"),
            });
        }
    }
    if coupling.len() + 1 != blocks.len() {
        return Err(Error::shape(
            "block-tridiagonal couplings",
            blocks.len() - 1,
            coupling.len(),
        ));
    }
    if let Some(k) = coupling.iter().position(|c| !c.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("block-tridiagonal coupling {}", k + 1),
        });
    }
    Ok((d, blocks.len()))
}
