//! Solves of COSMIC's normal equations: symmetric positive-definite block-tridiagonal systems
//! "data plus path Laplacian",
//!
//! ```text
//! (blockdiag(s G_k) + (path Laplacian with weights w) ⊗ I) X = s B,
//! ```
//!
//! i.e. diagonal blocks `D_k = s G_k + (w_k + w_{k+1}) I` (`w_0 = w_N = 0`) and couplings
//! `-w_k I` between blocks `k-1` and `k`, with `G_k = S_k`, `B_k = Θ_k`, `s = 1/N`, `w = λ`.
//!
//! The factorization is a *twisted* block LDLᵀ: blocks above the middle block `m = (N-1)/2` are
//! eliminated downward, blocks below it upward, and the two eliminations meet at `m`. Each chain
//! computes its pivots as `T_k = R_k + w I` (w the weight toward the next block of the chain)
//! with `R = s G` at an end block and `R_next = s G_next + (R_k - R_k T_k⁻¹ R_k)`; the middle
//! pivot is `s G_m` plus what both chains pass on. What a block passes on is computed as the
//! product `w R_k T_k⁻¹` (equal, since `T_k = R_k + w I`), never as a difference: no
//! cancellation when the weights are small against the data, and no `2w - w²/w` when they dwarf
//! it (COSMIC with λ → ∞, where the middle pivot tends to `Σ_k G_k`, the time-invariant normal
//! matrix).
//!
//! The two chains are independent (on two threads for long horizons, with the same arithmetic
//! either way), and the core overlaps their latencies on one thread: the recursion is a chain of
//! small dependent factorizations. Each pivot is checked positive definite by a square-root-free
//! `L D Lᵀ` factorization and stored as its explicit inverse `L⁻ᵀ D⁻¹ L⁻¹`, so that the
//! elimination is a chain of small matrix products. The forward elimination (`z_k = T_k⁻¹ (s b_k + w z_neighbour)`) runs
//! inside the factorization; the back substitution (`x_k = z_k + w T_k⁻¹ x_neighbour`) follows.
//!
//! Three entry points share this elimination: [`solve_laplacian`] (pivots in a reusable
//! workspace: λ sweeps), [`solve_laplacian_in_place`] (pivots over the Gram blocks, solution over
//! the right-hand side: one-shot fits) and [`solve_laplacian_tiles`] (blocks produced a tile at a
//! time, never stored: the streamed COSMIC fit). All three also return the energy
//! `Xᵀ (sB) = (sB)ᵀ M⁻¹ (sB)` of the solution, as `Σ_k tr(y_kᵀ T_k⁻¹ y_k)` over the forward
//! elimination `y` (an LDLᵀ identity that holds in any elimination order): COSMIC's cost terms
//! follow from it without the statistics.

use std::ops::Range;

use crate::error::{Error, Result};
use crate::linalg::buffer::zeroed;
use crate::linalg::size::{with_size, Size};
use crate::linalg::small::{
    block_dot, gemm, ldl_in_place, unit_lower_gram, unit_lower_inverse, unit_lower_mul,
};

/// Storage of the solves, reused across calls (λ sweeps, refits): the pivot inverses of
/// [`solve_laplacian`] (`N d²` values) and two `d x m` scratch blocks (one per half).
#[derive(Debug, Clone, Default)]
pub(crate) struct LaplacianWorkspace {
    inverses: Vec<f64>,
    blocks: Vec<f64>,
}

impl LaplacianWorkspace {
    /// Ensures room for two `d x m` blocks of `len` values (allocates only when it grows).
    fn blocks(&mut self, len: usize) -> &mut [f64] {
        if self.blocks.len() < 2 * len {
            self.blocks.resize(2 * len, 0.0);
        }
        &mut self.blocks[..2 * len]
    }
}

/// Blocks of a Laplacian system produced on the fly, a tile of consecutive blocks at a time
/// ([`solve_laplacian_tiles`]): COSMIC computes the statistics of a tile of
/// steps from the trajectories just before the elimination reaches them, so they are never
/// stored.
pub(crate) trait LaplacianTiles: Sync {
    /// What the producer sums alongside, per half (COSMIC: the pooled Gram matrix).
    type Sum: Default + Send;

    /// Writes blocks `first ..` of `G` (`d x d` each) into `gram` and of `B` (`d x m` each)
    /// into `rhs`, as many as `gram` holds, overwriting what is there, and adds to `sum`.
    fn fill(&self, first: usize, gram: &mut [f64], rhs: &mut [f64], sum: &mut Self::Sum);
}

/// Values per tile of blocks produced and consumed while cache-resident (256 kB: a tile stays
/// in L2): the tiles of [`LaplacianTiles`], and COSMIC's statistics tiles.
pub(crate) const TILE_VALUES: usize = 32768;

/// The system `(blockdiag(s G_k) + (path Laplacian with weights w) ⊗ I) X = s B` of COSMIC
/// (`s = 1/N`, `G_k = S_k`, `B_k = Θ_k`, `w = λ`), given by flat column-major blocks where they
/// lie, so that nothing is copied or scaled beforehand.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LaplacianSystem<'w, G, B> {
    /// Block size d.
    pub d: usize,
    /// Number of blocks N.
    pub n: usize,
    /// Right-hand-side columns m (0: factor only).
    pub m: usize,
    /// `G_k` (`d * d` values, symmetric, positive semidefinite).
    pub gram: G,
    /// `B_k` (`d * m` values).
    pub rhs: B,
    /// The scale `s` of both the Gram blocks and the right-hand side.
    pub scale: f64,
    /// The `N - 1` weights (finite, > 0).
    pub weights: &'w [f64],
}

/// Solves `system` into `out` (`N` blocks of `d x m`): the twisted factorization, with the
/// forward elimination fused into it (reading the right-hand side where it lies, so nothing is
/// copied), then the back substitution. The pivot inverses go to `ws`. Returns the energy
/// `Xᵀ (sB)` of the solution (see the module docs). On error `out` is unspecified.
///
/// # Panics
/// When `out.len()` is not `n * d * m`.
pub(crate) fn solve_laplacian<'a, 'b, G, B>(
    system: &LaplacianSystem<'_, G, B>,
    out: &mut [f64],
    ws: &mut LaplacianWorkspace,
) -> Result<f64>
where
    G: Fn(usize) -> &'a [f64] + Sync,
    B: Fn(usize) -> &'b [f64] + Sync,
{
    let LaplacianSystem {
        d, n, m, weights, ..
    } = *system;
    check_laplacian(d, n, weights)?;
    assert_eq!(
        out.len(),
        n * d * m,
        "block-tridiagonal flat solution length"
    );
    if ws.inverses.len() < n * d * d {
        // The old pivots need no copy.
        ws.inverses = zeroed(n * d * d);
    }
    let LaplacianWorkspace { inverses, blocks } = ws;
    if blocks.len() < 2 * d * m {
        blocks.resize(2 * d * m, 0.0);
    }
    let tmp = &mut blocks[..2 * d * m];
    let inverses = &mut inverses[..n * d * d];
    let input = Input {
        gram: Given(&system.gram),
        rhs: Given(&system.rhs),
        scale: system.scale,
        m,
    };
    let energy = with_size!(d, |dim| factor_laplacian(
        dim, n, weights, &input, inverses, out, tmp
    ))?;
    back_substitute(d, n, inverses, weights, out, m);
    Ok(energy)
}

/// Solves `(blockdiag(s G_k) + (path Laplacian with weights w) ⊗ I) X = s B` in place, for
/// a one-shot solve that needs no factorization afterwards: `gram` holds the `N` blocks `G_k`
/// (`d x d`) and is overwritten by the pivot inverses, `rhs` holds the `N` blocks `B_k`
/// (`d x m`) and is overwritten by the solution `X`. The arithmetic is that of
/// [`solve_laplacian`], so the solution is bitwise the same; what it
/// saves is the `N d (d + m)` values of fresh memory for pivots and solution. Returns the
/// energy `Xᵀ (sB)` as [`solve_laplacian`] does. On error both
/// buffers are unspecified.
///
/// # Panics
/// When `gram.len()` is not `n * d * d` or `rhs.len()` is not `n * d * m`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve_laplacian_in_place(
    d: usize,
    n: usize,
    m: usize,
    gram: &mut [f64],
    rhs: &mut [f64],
    scale: f64,
    weights: &[f64],
    ws: &mut LaplacianWorkspace,
) -> Result<f64> {
    check_laplacian(d, n, weights)?;
    assert_eq!(gram.len(), n * d * d, "block-tridiagonal flat Gram length");
    assert_eq!(
        rhs.len(),
        n * d * m,
        "block-tridiagonal flat solution length"
    );
    let tmp = ws.blocks(d * m);
    let input = Input::<InPlaceFn, InPlaceFn> {
        gram: InPlace,
        rhs: InPlace,
        scale,
        m,
    };
    let energy = with_size!(d, |dim| factor_laplacian(
        dim, n, weights, &input, gram, rhs, tmp
    ))?;
    back_substitute(d, n, gram, weights, rhs, m);
    Ok(energy)
}

/// Solves the system of [`solve_laplacian_in_place`] with blocks that are
/// never stored: `tiles` fills each tile of consecutive blocks just before the elimination
/// reaches it (each half on its own thread for long horizons), so `G_k` and `B_k` stay in
/// cache. The pivot inverses go to `inverses` (`n * d * d`), the solution to `out`
/// (`n * d * m`). The arithmetic is that of [`solve_laplacian`] on
/// the same blocks, so the solution is bitwise the same. Returns what `tiles` summed over
/// the blocks above the middle block, the middle block, and below it, and the energy
/// `Xᵀ (sB)`.
///
/// # Panics
/// When `inverses` or `out` have the wrong length.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve_laplacian_tiles<T: LaplacianTiles>(
    d: usize,
    n: usize,
    m: usize,
    tiles: &T,
    scale: f64,
    weights: &[f64],
    inverses: &mut [f64],
    out: &mut [f64],
    ws: &mut LaplacianWorkspace,
) -> Result<([T::Sum; 3], f64)> {
    check_laplacian(d, n, weights)?;
    assert_eq!(
        inverses.len(),
        n * d * d,
        "block-tridiagonal flat pivot length"
    );
    assert_eq!(
        out.len(),
        n * d * m,
        "block-tridiagonal flat solution length"
    );
    let (dd, len) = (d * d, d * m);
    let tile = (TILE_VALUES / (dd + len)).max(16);
    let mut mid_sum = T::Sum::default();
    let (mut mid_gram, mut mid_rhs) = (vec![0.0; dd], vec![0.0; len]);
    tiles.fill(middle(n), &mut mid_gram, &mut mid_rhs, &mut mid_sum);
    let tmp = ws.blocks(len);
    let shape = (n, m, scale);
    let mid_blocks = (Some(&mid_gram[..]), Some(&mid_rhs[..]));
    let ((above, below), energy) = with_size!(d, |dim| {
        let run_half = |half: Half,
                        inv: &mut [f64],
                        out: &mut [f64],
                        tmp: &mut [f64],
                        chain: &mut Chain<_>| {
            tiled_half(dim, half, tiles, (tile, m, scale), inv, out, tmp, chain)
        };
        twisted(
            dim, shape, weights, mid_blocks, run_half, inverses, out, tmp,
        )
    })?;
    back_substitute(d, n, inverses, weights, out, m);
    Ok(([above, mid_sum, below], energy))
}

/// From this many blocks on, the two halves are factored and solved on two threads
/// (`rayon::join`). The arithmetic is the same either way, so results do not depend on it.
pub(crate) const PARALLEL_MIN_BLOCKS: usize = 4096;

/// The block where the downward and the upward elimination meet.
fn middle(n: usize) -> usize {
    n.saturating_sub(1) / 2
}

/// Runs `a` and `b`, on two threads when `parallel`.
fn both<RA: Send, RB: Send>(
    parallel: bool,
    a: impl FnOnce() -> RA + Send,
    b: impl FnOnce() -> RB + Send,
) -> (RA, RB) {
    if parallel {
        rayon::join(a, b)
    } else {
        (a(), b())
    }
}

/// One half (the blocks on one side of the middle block), walked from its end block toward the
/// middle. Blocks are numbered locally; step `i` of the walk is local block `i` above the middle,
/// `len - 1 - i` below it. The half's couplings are indexed by local block: `coupling[k]` joins
/// block `k` to its neighbour toward the middle.
#[derive(Debug, Clone, Copy)]
struct Half<'a> {
    len: usize,
    below: bool,
    /// Global index of local block 0 (for error messages and Gram lookups).
    offset: usize,
    coupling: &'a [f64],
}

impl<'a> Half<'a> {
    /// The two halves of an `n`-block matrix with couplings `coupling` (`c_1 .. c_{n-1}`).
    fn split(n: usize, coupling: &'a [f64]) -> (Half<'a>, Half<'a>) {
        let mid = middle(n);
        let (above, below) = coupling.split_at(mid);
        (
            Half {
                len: mid,
                below: false,
                offset: 0,
                coupling: above,
            },
            Half {
                len: n - 1 - mid,
                below: true,
                offset: mid + 1,
                coupling: below,
            },
        )
    }

    /// Local block at step `i` of the walk.
    #[inline(always)]
    fn block(self, i: usize) -> usize {
        if self.below {
            self.len - 1 - i
        } else {
            i
        }
    }

    /// The half's block next to the middle, with its coupling to it.
    fn last(self) -> Option<(usize, f64)> {
        (self.len > 0).then(|| {
            let k = self.block(self.len - 1);
            (k, self.coupling[k])
        })
    }
}

/// Splits `n` blocks of `len` values into (above the middle, the middle block, below it).
fn split_blocks(data: &mut [f64], n: usize, len: usize) -> (&mut [f64], &mut [f64], &mut [f64]) {
    let (above, rest) = data.split_at_mut(middle(n) * len);
    let (mid, below) = rest.split_at_mut(len);
    (above, mid, below)
}

/// One elimination chain of the Laplacian recursion, walking toward the middle block. `r` is the
/// current block's `R` (its Gram block plus what the eliminated blocks pass on), `passed` what
/// the last eliminated block passes to the next one, `R - R T⁻¹ R`; the blocks are fixed-size
/// arrays for compile-time sizes ([`Size::Block`]).
#[derive(Clone)]
struct Chain<B> {
    r: B,
    t: B,
    l_inv: B,
    /// `1 / D` of the pivot's `L D Lᵀ`.
    d_inv: B,
    w_block: B,
    passed: B,
    /// `Σ_k y_k ⊙ T_k⁻¹ y_k` over the blocks eliminated so far, entry by entry (`d x m`): the
    /// energy of [`twisted`] is the sum of its entries. Kept per entry so that the sums are
    /// independent of each other and of the elimination chain.
    energy: Vec<f64>,
}

impl<B: AsRef<[f64]> + AsMut<[f64]>> Chain<B> {
    fn new<N: Size<Block = B>>(dim: N, len: usize) -> Self {
        Chain {
            r: dim.block(),
            t: dim.block(),
            l_inv: dim.block(),
            d_inv: dim.block(),
            w_block: dim.block(),
            passed: dim.block(),
            energy: vec![0.0; len],
        }
    }

    /// Enters a block: `R = scale G + passed`, or `R = scale G` at an end block.
    #[inline(always)]
    fn enter(&mut self, gram: &[f64], scale: f64, first: bool) {
        let r = &mut self.r.as_mut()[..gram.len()];
        if first {
            for (r, g) in r.iter_mut().zip(gram) {
                *r = scale * g;
            }
        } else {
            for ((r, g), p) in r.iter_mut().zip(gram).zip(self.passed.as_ref()) {
                *r = scale * g + p;
            }
        }
    }

    /// Eliminates the current block, whose weight toward the next block is `w`: writes the
    /// pivot inverse `T⁻¹ = (R + w I)⁻¹` to `inverse` and `R - R T⁻¹ R = w R T⁻¹` to `passed`.
    #[inline(always)]
    fn eliminate<N: Size>(
        &mut self,
        dim: N,
        w: f64,
        inverse: &mut [f64],
    ) -> std::result::Result<(), usize> {
        let d = dim.get();
        let dd = d * d;
        // Local slices of the block length: no aliasing between them, constant lengths.
        let r = &self.r.as_ref()[..dd];
        let t = &mut self.t.as_mut()[..dd];
        let l_inv = &mut self.l_inv.as_mut()[..dd];
        let w_block = &mut self.w_block.as_mut()[..dd];
        let passed = &mut self.passed.as_mut()[..dd];
        t.copy_from_slice(r);
        for i in 0..d {
            t[i + i * d] += w;
        }
        let d_inv = &mut self.d_inv.as_mut()[..d];
        ldl_in_place(t, dim, d_inv)?;
        unit_lower_inverse(t, dim, l_inv);
        unit_lower_gram(l_inv, d_inv, dim, &mut inverse[..dd]);
        // R - R T⁻¹ R = w R T⁻¹ = (w L⁻¹ R)ᵀ D⁻¹ L⁻¹: a product, with no cancellation when w
        // is small, and in which only the last row's D⁻¹ waits for the last pivot.
        unit_lower_mul(l_inv, r, dim, d, w, w_block);
        for j in 0..d {
            for i in j..d {
                let mut s = 0.0;
                for k in j..d {
                    s += d_inv[k] * (w_block[k + i * d] * l_inv[k + j * d]);
                }
                passed[i + j * d] = s;
                passed[j + i * d] = s;
            }
        }
        Ok(())
    }
}

/// Where the fused factorization reads a block of the Gram matrices or of the right-hand side.
enum Source<'s, F> {
    /// From the caller's function of the block index.
    Given(&'s F),
    /// From the output slot of the same block (pivot inverse or solution), before it is
    /// overwritten.
    InPlace,
}

use Source::{Given, InPlace};

/// The function type of an [`InPlace`] source (never called).
type InPlaceFn = fn(usize) -> &'static [f64];

impl<'s, 'a, F: Fn(usize) -> &'a [f64]> Source<'s, F> {
    /// Block `k`, or `None` when it is in its output slot.
    #[inline(always)]
    fn get(&self, k: usize) -> Option<&'a [f64]> {
        match self {
            Given(f) => Some(f(k)),
            InPlace => None,
        }
    }
}

/// The inputs of the fused factorization: Gram blocks, right-hand side (`m` columns) and
/// their common scale.
struct Input<'s, G, B> {
    gram: Source<'s, G>,
    rhs: Source<'s, B>,
    scale: f64,
    m: usize,
}

/// The Laplacian pivots of one half, fused with its forward elimination into `out` (the
/// half's blocks). Leaves in `chain.passed` what the half passes on to the middle block.
fn factor_half_laplacian<'a, 'b, N: Size>(
    dim: N,
    half: Half,
    input: &Input<'_, impl Fn(usize) -> &'a [f64], impl Fn(usize) -> &'b [f64]>,
    inverses: &mut [f64],
    out: &mut [f64],
    tmp: &mut [f64],
    chain: &mut Chain<N::Block>,
) -> Result<()> {
    let walk = 0..half.len;
    eliminate_walk(dim, half, input, walk, inverses, out, tmp, chain)
}

/// Steps `walk` of one half's elimination (see [`factor_half_laplacian`]), reading the blocks
/// they visit from `input`.
#[allow(clippy::too_many_arguments)]
fn eliminate_walk<'a, 'b, N: Size>(
    dim: N,
    half: Half,
    input: &Input<'_, impl Fn(usize) -> &'a [f64], impl Fn(usize) -> &'b [f64]>,
    walk: Range<usize>,
    inverses: &mut [f64],
    out: &mut [f64],
    tmp: &mut [f64],
    chain: &mut Chain<N::Block>,
) -> Result<()> {
    // A local copy: fixed-size blocks that nothing else can alias stay in registers.
    let mut local = chain.clone();
    let dd = dim.get() * dim.get();
    let (m, scale) = (input.m, input.scale);
    let len = dim.get() * m;
    for i in walk {
        let k = half.block(i);
        let global = half.offset + k;
        let inverse = &mut inverses[k * dd..(k + 1) * dd];
        match input.gram.get(global) {
            Some(gram) => local.enter(&gram[..dd], scale, i == 0),
            None => local.enter(inverse, scale, i == 0),
        }
        local
            .eliminate(dim, half.coupling[k], inverse)
            .map_err(|p| not_pd(global, p))?;
        let source = input.rhs.get(global);
        let prev = (i > 0).then(|| half.block(i - 1));
        let prev = prev.map(|j| (j, half.coupling[j]));
        forward_step(dim, inverse, out, len, k, source, scale, prev, m, tmp);
        let z = &out[k * len..(k + 1) * len];
        for ((e, &y), &z) in local.energy.iter_mut().zip(&tmp[..len]).zip(z) {
            *e += y * z;
        }
    }
    *chain = local;
    Ok(())
}

/// The twisted Laplacian factorization (`n` blocks, `weights` between them) of `input` into
/// `inverses`, fused with the forward elimination of its right-hand side into `out`; returns the
/// energy of [`twisted`].
fn factor_laplacian<'a, 'b, N: Size>(
    dim: N,
    n: usize,
    weights: &[f64],
    input: &Input<'_, impl Fn(usize) -> &'a [f64] + Sync, impl Fn(usize) -> &'b [f64] + Sync>,
    inverses: &mut [f64],
    out: &mut [f64],
    tmp: &mut [f64],
) -> Result<f64> {
    let mid = middle(n);
    let mid_blocks = (input.gram.get(mid), input.rhs.get(mid));
    let run_half = |half: Half,
                    inverses: &mut [f64],
                    out: &mut [f64],
                    tmp: &mut [f64],
                    chain: &mut Chain<_>| {
        factor_half_laplacian(dim, half, input, inverses, out, tmp, chain)
    };
    let shape = (n, input.m, input.scale);
    twisted(
        dim, shape, weights, mid_blocks, run_half, inverses, out, tmp,
    )
    .map(|(_, energy)| energy)
}

/// The twisted elimination of `shape = (n blocks, m right-hand-side columns, scale)`: both
/// halves by `run_half` (on two threads for long horizons), then the middle block, whose
/// Gram and right-hand-side blocks are `mid_blocks` (`None`: in their output slots). Returns
/// what the two halves returned, and the energy `Σ_k tr(y_kᵀ T_k⁻¹ y_k)` of the forward
/// elimination `y` (the right-hand side eliminated down to block k), which equals
/// `(sB)ᵀ M⁻¹ (sB) = Xᵀ (sB)` for the solution X: an LDLᵀ identity in any elimination order.
#[allow(clippy::too_many_arguments)]
fn twisted<N: Size, S: Send>(
    dim: N,
    (n, m, scale): (usize, usize, f64),
    weights: &[f64],
    mid_blocks: (Option<&[f64]>, Option<&[f64]>),
    run_half: impl Fn(Half, &mut [f64], &mut [f64], &mut [f64], &mut Chain<N::Block>) -> Result<S>
        + Sync,
    inverses: &mut [f64],
    out: &mut [f64],
    tmp: &mut [f64],
) -> Result<((S, S), f64)> {
    let dd = dim.get() * dim.get();
    let len = dim.get() * m;
    let mid = middle(n);
    let (above, below) = Half::split(n, weights);
    let (inv_above, inv_mid, inv_below) = split_blocks(inverses, n, dd);
    let (out_above, out_mid, out_below) = split_blocks(out, n, len);
    let (tmp_above, tmp_below) = tmp.split_at_mut(len);
    let (mut chain_above, mut chain_below) = (Chain::new(dim, len), Chain::new(dim, len));
    let (a, b) = both(
        n >= PARALLEL_MIN_BLOCKS,
        || run_half(above, inv_above, out_above, tmp_above, &mut chain_above),
        || run_half(below, inv_below, out_below, tmp_below, &mut chain_below),
    );
    let sums = (a?, b?);
    // The middle pivot: its Gram block plus what both halves pass on.
    let gram_mid = mid_blocks.0.unwrap_or(inv_mid);
    let mut z: Vec<f64> = gram_mid[..dd].iter().map(|g| scale * g).collect();
    for (half, chain) in [(above, &chain_above), (below, &chain_below)] {
        if half.len > 0 {
            for (zi, p) in z.iter_mut().zip(chain.passed.as_ref()) {
                *zi += p;
            }
        }
    }
    let (d_inv, l_inv) = (chain_above.d_inv.as_mut(), chain_above.l_inv.as_mut());
    ldl_in_place(&mut z, dim, d_inv).map_err(|p| not_pd(mid, p))?;
    unit_lower_inverse(&z, dim, l_inv);
    unit_lower_gram(l_inv, d_inv, dim, inv_mid);
    let rhs_mid = mid_blocks.1.unwrap_or(out_mid);
    for (t, &b) in tmp_above.iter_mut().zip(&rhs_mid[..len]) {
        *t = scale * b;
    }
    let halves = [(above, &*out_above), (below, &*out_below)];
    middle_step(dim, inv_mid, out_mid, halves, m, tmp_above);
    let energy = chain_above.energy.iter().sum::<f64>()
        + chain_below.energy.iter().sum::<f64>()
        + block_dot(tmp_above, out_mid, dim, m);
    Ok((sums, energy))
}

/// One half of [`solve_laplacian_tiles`]: the elimination walk in tiles of
/// `tile` blocks, each filled by `tiles` just before the walk reaches it.
#[allow(clippy::too_many_arguments)]
fn tiled_half<N: Size, T: LaplacianTiles>(
    dim: N,
    half: Half,
    tiles: &T,
    (tile, m, scale): (usize, usize, f64),
    inverses: &mut [f64],
    out: &mut [f64],
    tmp: &mut [f64],
    chain: &mut Chain<N::Block>,
) -> Result<T::Sum> {
    let (dd, len) = (dim.get() * dim.get(), dim.get() * m);
    let mut sum = T::Sum::default();
    let (mut gram, mut rhs) = (vec![0.0; tile * dd], vec![0.0; tile * len]);
    for start in (0..half.len).step_by(tile) {
        let end = (start + tile).min(half.len);
        // The blocks visited by walk steps start..end, a contiguous range from `first`.
        let first = half.offset + if half.below { half.len - end } else { start };
        let count = end - start;
        tiles.fill(
            first,
            &mut gram[..count * dd],
            &mut rhs[..count * len],
            &mut sum,
        );
        let (g, b) = (&gram[..], &rhs[..]);
        let gram_of = |k: usize| &g[(k - first) * dd..(k - first + 1) * dd];
        let rhs_of = |k: usize| &b[(k - first) * len..(k - first + 1) * len];
        let input = Input {
            gram: Given(&gram_of),
            rhs: Given(&rhs_of),
            scale,
            m,
        };
        eliminate_walk(dim, half, &input, start..end, inverses, out, tmp, chain)?;
    }
    Ok(sum)
}

/// Forward elimination of block `k` (blocks of `len` values in `rhs`):
/// `z_k = T_k⁻¹ (s b_k + c_j z_j)` into block `k`, with `c_j z_j` from the previous block `j` of
/// the walk and `b_k` from `source` (`None`: `b_k` is block `k` itself). `tmp` holds `y_k`; it
/// is built by arithmetic loops, not copies, so that no per-step `memcpy` call or
/// store-forwarding stall is left in the chain.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn forward_step<N: Size>(
    dim: N,
    inverse: &[f64],
    rhs: &mut [f64],
    len: usize,
    k: usize,
    source: Option<&[f64]>,
    s: f64,
    prev: Option<(usize, f64)>,
    m: usize,
    tmp: &mut [f64],
) {
    match (source, prev) {
        (Some(b), Some((j, c))) => {
            let z = &rhs[j * len..(j + 1) * len];
            for ((t, &bi), &zi) in tmp.iter_mut().zip(&b[..len]).zip(z) {
                *t = s * bi + c * zi;
            }
        }
        (Some(b), None) => {
            for (t, &bi) in tmp.iter_mut().zip(&b[..len]) {
                *t = s * bi;
            }
        }
        (None, Some((j, c))) => {
            let (b, z) = two_blocks(rhs, len, k, j);
            for ((t, &bi), &zi) in tmp.iter_mut().zip(&*b).zip(z) {
                *t = s * bi + c * zi;
            }
        }
        (None, None) => {
            for (t, &bi) in tmp.iter_mut().zip(&rhs[k * len..(k + 1) * len]) {
                *t = s * bi;
            }
        }
    }
    gemm(
        &mut rhs[k * len..(k + 1) * len],
        1.0,
        inverse,
        tmp,
        (dim, dim, m),
        0.0,
    );
}

/// Blocks `k` (mutable) and `j != k` of `len` values.
#[inline(always)]
fn two_blocks(rhs: &mut [f64], len: usize, k: usize, j: usize) -> (&mut [f64], &[f64]) {
    if k < j {
        let (lo, hi) = rhs.split_at_mut(j * len);
        (&mut lo[k * len..(k + 1) * len], &hi[..len])
    } else {
        let (lo, hi) = rhs.split_at_mut(k * len);
        (&mut hi[..len], &lo[j * len..(j + 1) * len])
    }
}

/// Forward elimination of the middle block, whose right-hand side is in `tmp`, from the last
/// blocks of both halves.
fn middle_step<N: Size>(
    dim: N,
    inverse: &[f64],
    block: &mut [f64],
    halves: [(Half, &[f64]); 2],
    m: usize,
    tmp: &mut [f64],
) {
    let len = block.len();
    for (half, rhs) in halves {
        if let Some((j, c)) = half.last() {
            for (t, &z) in tmp.iter_mut().zip(&rhs[j * len..(j + 1) * len]) {
                *t += c * z;
            }
        }
    }
    gemm(block, 1.0, inverse, tmp, (dim, dim, m), 0.0);
}

impl LaplacianWorkspace {
    /// The pivot inverses of the last [`solve_laplacian`] (for [`inverse_diagonal`]).
    pub(crate) fn into_pivots(self) -> Vec<f64> {
        self.inverses
    }
}

/// The diagonal blocks of `M⁻¹` of a system factored by one of the solves, from its twisted
/// pivot inverses `pivots` (`n` blocks of size `d`) and its `weights`, into `out` (`n` blocks
/// of `d x d`). The middle pivot is the Schur complement of all other blocks, so its inverse is
/// the middle diagonal block of `M⁻¹`; outward from it, `Σ_kk = T_k⁻¹ + w² T_k⁻¹ Σ_jj T_k⁻¹`
/// with `j` the neighbour toward the middle and `w` their weight: the covariance recursion of a
/// Rauch–Tung–Striebel smoother, O(n d³), each half on its own thread for long horizons. Each
/// block is exactly symmetric.
///
/// Returns `tr((L ⊗ I) M⁻¹)` for the weights' path Laplacian `L`, `Σ_edges w (tr Σ_kk + tr Σ_jj
/// - 2 tr Σ_kj)` with the off-diagonal blocks `Σ_kj = w T_k⁻¹ Σ_jj` the recursion passes
/// through: so `tr(blockdiag(D_k) M⁻¹) = n d - ` this, with no other pass over the blocks.
///
/// # Panics
/// When `pivots` holds fewer than `n` blocks or `out.len()` is not `n * d * d`.
pub(crate) fn inverse_diagonal(
    d: usize,
    n: usize,
    pivots: &[f64],
    weights: &[f64],
    out: &mut [f64],
) -> f64 {
    let dd = d * d;
    assert!(pivots.len() >= n * dd, "pivots of the factorization");
    assert_eq!(out.len(), n * dd, "inverse diagonal length");
    let pivots = &pivots[..n * dd];
    let (above, below) = Half::split(n, weights);
    let (inv_above, rest) = pivots.split_at(middle(n) * dd);
    let (inv_mid, inv_below) = rest.split_at(dd);
    let (out_above, out_mid, out_below) = split_blocks(out, n, dd);
    out_mid.copy_from_slice(inv_mid);
    let sigma_mid = &*out_mid;
    let (from_above, from_below) = with_size!(d, |dim| {
        both(
            n >= PARALLEL_MIN_BLOCKS,
            || covariance_half(dim, above, inv_above, out_above, sigma_mid),
            || covariance_half(dim, below, inv_below, out_below, sigma_mid),
        )
    });
    from_above + from_below
}

/// Walks one half outward from the middle block: `step(k, block, next)` gets local block `k`
/// of `blocks` (blocks of `len` values) and its neighbour toward the middle, already visited
/// (`mid` for the block next to the middle).
fn outward(
    half: Half,
    blocks: &mut [f64],
    len: usize,
    mid: &[f64],
    mut step: impl FnMut(usize, &mut [f64], &[f64]),
) {
    for i in (0..half.len).rev() {
        let k = half.block(i);
        if i + 1 < half.len {
            let (block, next) = two_blocks(blocks, len, k, half.block(i + 1));
            step(k, block, next);
        } else {
            step(k, &mut blocks[k * len..(k + 1) * len], mid);
        }
    }
}

/// [`inverse_diagonal`] of one half, outward from the middle block's `sigma_mid`:
/// `Σ_kk = T⁻¹ + c² T⁻¹ (Σ_jj T⁻¹)`; returns the half's edges' part of `tr((L ⊗ I) M⁻¹)`.
fn covariance_half<N: Size>(
    dim: N,
    half: Half,
    inverses: &[f64],
    out: &mut [f64],
    sigma_mid: &[f64],
) -> f64 {
    let (d, dd) = (dim.get(), dim.get() * dim.get());
    let mut block = dim.block();
    let scratch = &mut block.as_mut()[..dd];
    let trace = |m: &[f64]| (0..d).map(|i| m[i + i * d]).sum::<f64>();
    let mut laplacian = 0.0;
    outward(half, out, dd, sigma_mid, |k, sigma, next| {
        let t_inv = &inverses[k * dd..(k + 1) * dd];
        let c = half.coupling[k];
        gemm(scratch, 1.0, next, t_inv, (dim, dim, d), 0.0);
        sigma.copy_from_slice(t_inv);
        gemm(sigma, c * c, t_inv, scratch, (dim, dim, d), 1.0);
        for col in 0..d {
            for row in col + 1..d {
                let mean = 0.5 * (sigma[row + col * d] + sigma[col + row * d]);
                sigma[row + col * d] = mean;
                sigma[col + row * d] = mean;
            }
        }
        // tr Σ_kj = c tr(T⁻¹ Σ_jj) = c tr(scratch).
        laplacian += c * (trace(sigma) + trace(next) - 2.0 * c * trace(scratch));
    });
    laplacian
}

/// Back substitution of one half, outward from the solved middle block `x_mid`:
/// `x_k = z_k + c_k T_k⁻¹ x_next`.
fn backward_half<N: Size>(
    dim: N,
    half: Half,
    inverses: &[f64],
    rhs: &mut [f64],
    x_mid: &[f64],
    m: usize,
) {
    let dd = dim.get() * dim.get();
    outward(half, rhs, x_mid.len(), x_mid, |k, x, next| {
        gemm(
            x,
            half.coupling[k],
            &inverses[k * dd..(k + 1) * dd],
            next,
            (dim, dim, m),
            1.0,
        );
    });
}

/// The pivot inverses and the forward-eliminated right-hand side, split at the middle block,
/// for the back substitution.
struct Split<'a> {
    n: usize,
    above: Half<'a>,
    below: Half<'a>,
    inv_above: &'a [f64],
    inv_below: &'a [f64],
    rhs_above: &'a mut [f64],
    rhs_mid: &'a mut [f64],
    rhs_below: &'a mut [f64],
}

impl<'a> Split<'a> {
    fn new(
        d: usize,
        n: usize,
        inverses: &'a [f64],
        coupling: &'a [f64],
        rhs: &'a mut [f64],
        m: usize,
    ) -> Self {
        let dd = d * d;
        let (above, below) = Half::split(n, coupling);
        let (inv_above, rest) = inverses.split_at(middle(n) * dd);
        let inv_below = &rest[dd..];
        let (rhs_above, rhs_mid, rhs_below) = split_blocks(rhs, n, d * m);
        Split {
            n,
            above,
            below,
            inv_above,
            inv_below,
            rhs_above,
            rhs_mid,
            rhs_below,
        }
    }

    /// Back substitution of both halves, once the middle block is solved.
    fn backward<N: Size>(&mut self, dim: N, m: usize) {
        let x_mid = &*self.rhs_mid;
        both(
            self.n >= PARALLEL_MIN_BLOCKS,
            || backward_half(dim, self.above, self.inv_above, self.rhs_above, x_mid, m),
            || backward_half(dim, self.below, self.inv_below, self.rhs_below, x_mid, m),
        );
    }
}

/// The sizes and weights of a Laplacian system: at least one block of size >= 1, `n - 1`
/// finite weights.
fn check_laplacian(d: usize, n: usize, weights: &[f64]) -> Result<()> {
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
    Ok(())
}

/// The back substitution of a fused factor-and-solve: `out` holds the forward elimination
/// (`n` blocks of `d x m`) and receives the solution.
fn back_substitute(
    d: usize,
    n: usize,
    inverses: &[f64],
    weights: &[f64],
    out: &mut [f64],
    m: usize,
) {
    if m > 0 {
        let mut split = Split::new(d, n, inverses, weights, out, m);
        with_size!(d, |dim| split.backward(dim, m));
    }
}

fn not_pd(block: usize, pivot: usize) -> Error {
    Error::NotPositiveDefinite {
        what: format!(
            "block-tridiagonal matrix: pivot block {block} fails at its leading minor of order {}",
            pivot + 1
        ),
        block,
    }
}

#[cfg(test)]
mod tests;
