//! One step's statistics summed over a group of trajectories: `S_k += v vᵀ`, `Θ_k += v x'ᵀ`
//! with `v = [x(k); u(k)]`, `x' = x(k+1)`.
//!
//! Both forms add each trajectory's products to each entry in the trajectories' order, so they
//! give bitwise the same sums; the compile-time form keeps the block in registers (fixed-size
//! arrays, column by column) and loads and stores it once per group.

use crate::data::TrajectoryView;
use crate::linalg::size::Fixed;

/// The sizes `(p, q)` of a statistics block, known at run time or at compile time.
pub(crate) trait StepSums: Copy {
    fn states(self) -> usize;
    fn inputs(self) -> usize;

    /// Adds the transitions at step `k` of the trajectories of `group` that reach it to the
    /// step's `gram` (`d x d`, column-major, symmetric), `cross` (`d x p`), `target_sq`
    /// (`Σ ‖x'‖²`) and `count`.
    fn add_step(
        self,
        group: &[TrajectoryView],
        k: usize,
        gram: &mut [f64],
        cross: &mut [f64],
        target_sq: &mut f64,
        count: &mut usize,
    );
}

impl StepSums for (usize, usize) {
    fn states(self) -> usize {
        self.0
    }

    fn inputs(self) -> usize {
        self.1
    }

    fn add_step(
        self,
        group: &[TrajectoryView],
        k: usize,
        gram: &mut [f64],
        cross: &mut [f64],
        target_sq: &mut f64,
        count: &mut usize,
    ) {
        let (p, q) = self;
        let d = p + q;
        for t in group.iter().filter(|t| k < t.len()) {
            let (x, u) = (t.states(), t.inputs());
            let v = |i: usize| {
                if i < p {
                    x[k * p + i]
                } else {
                    u[k * q + i - p]
                }
            };
            let y = &x[(k + 1) * p..(k + 2) * p];
            for j in 0..d {
                let vj = v(j);
                for i in 0..d {
                    gram[i + j * d] += v(i) * vj;
                }
            }
            for (j, &yj) in y.iter().enumerate() {
                for i in 0..d {
                    cross[i + j * d] += v(i) * yj;
                }
            }
            *target_sq += y.iter().map(|v| v * v).sum::<f64>();
            *count += 1;
        }
    }
}

impl<const P: usize, const Q: usize> StepSums for (Fixed<P>, Fixed<Q>) {
    fn states(self) -> usize {
        P
    }

    fn inputs(self) -> usize {
        Q
    }

    #[inline(always)]
    fn add_step(
        self,
        group: &[TrajectoryView],
        k: usize,
        gram: &mut [f64],
        cross: &mut [f64],
        target_sq: &mut f64,
        count: &mut usize,
    ) {
        #[cfg(target_arch = "x86_64")]
        if (P, Q) == (2, 1) {
            return sse2::add_step_2_1(group, k, gram, cross, target_sq, count);
        }
        add_step_fixed::<P, Q>(group, k, gram, cross, target_sq, count);
    }
}

/// [`StepSums::add_step`] for compile-time sizes: the symmetric `S_k` by its lower triangle
/// (`s_xx[j][i]` is `S_k[i, j]` for i >= j, `s_ux[j][i]` is `S_k[P + i, j]`, `s_uu[j][i]` is
/// `S_k[P + i, P + j]` for i >= j) and `Θ_k` by its state and input rows (`c_x[j][i]` is
/// `Θ_k[i, j]`, `c_u[j][i]` is `Θ_k[P + i, j]`), stored back mirrored.
#[inline(always)]
fn add_step_fixed<const P: usize, const Q: usize>(
    group: &[TrajectoryView],
    k: usize,
    gram: &mut [f64],
    cross: &mut [f64],
    target_sq: &mut f64,
    count: &mut usize,
) {
    let d = P + Q;
    let mut s_xx = [[0.0; P]; P];
    let mut s_ux = [[0.0; Q]; P];
    let mut s_uu = [[0.0; Q]; Q];
    let mut c_x = [[0.0; P]; P];
    let mut c_u = [[0.0; Q]; P];
    for j in 0..P {
        for i in j..P {
            s_xx[j][i] = gram[i + j * d];
        }
        for i in 0..Q {
            s_ux[j][i] = gram[P + i + j * d];
        }
        for i in 0..P {
            c_x[j][i] = cross[i + j * d];
        }
        for i in 0..Q {
            c_u[j][i] = cross[P + i + j * d];
        }
    }
    for j in 0..Q {
        for i in j..Q {
            s_uu[j][i] = gram[P + i + (P + j) * d];
        }
    }
    let (mut sum_sq, mut n) = (*target_sq, *count);
    for t in group.iter().filter(|t| k < t.len()) {
        let (x, y, u) = sample::<P, Q>(t, k);
        for j in 0..P {
            for i in j..P {
                s_xx[j][i] += x[i] * x[j];
            }
            for i in 0..Q {
                s_ux[j][i] += u[i] * x[j];
            }
            for i in 0..P {
                c_x[j][i] += x[i] * y[j];
            }
            for i in 0..Q {
                c_u[j][i] += u[i] * y[j];
            }
        }
        for j in 0..Q {
            for i in j..Q {
                s_uu[j][i] += u[i] * u[j];
            }
        }
        sum_sq += y.iter().map(|v| v * v).sum::<f64>();
        n += 1;
    }
    for j in 0..P {
        for i in j..P {
            gram[i + j * d] = s_xx[j][i];
            gram[j + i * d] = s_xx[j][i];
        }
        for i in 0..Q {
            gram[P + i + j * d] = s_ux[j][i];
            gram[j + (P + i) * d] = s_ux[j][i];
        }
        for i in 0..P {
            cross[i + j * d] = c_x[j][i];
        }
        for i in 0..Q {
            cross[P + i + j * d] = c_u[j][i];
        }
    }
    for j in 0..Q {
        for i in j..Q {
            gram[P + i + (P + j) * d] = s_uu[j][i];
            gram[P + j + (P + i) * d] = s_uu[j][i];
        }
    }
    (*target_sq, *count) = (sum_sq, n);
}

/// `(x(k), x(k+1), u(k))` of a trajectory that reaches step `k`, with one bounds check per
/// slice.
#[inline(always)]
fn sample<const P: usize, const Q: usize>(
    t: &TrajectoryView,
    k: usize,
) -> ([f64; P], [f64; P], [f64; Q]) {
    let xs = &t.states()[k * P..(k + 2) * P];
    let us = &t.inputs()[k * Q..(k + 1) * Q];
    (
        std::array::from_fn(|i| xs[i]),
        std::array::from_fn(|i| xs[P + i]),
        std::array::from_fn(|i| us[i]),
    )
}

/// The paper's size, two states and one input, with SSE2 pairs (part of every x86-64 CPU):
/// each product and sum is the one of [`add_step_fixed`], so the sums are bitwise the same.
#[cfg(target_arch = "x86_64")]
mod sse2 {
    use std::arch::x86_64::{
        __m128d, _mm_add_pd, _mm_add_sd, _mm_cvtsd_f64, _mm_load_sd, _mm_loadu_pd, _mm_mul_pd,
        _mm_mul_sd, _mm_set_pd, _mm_storeu_pd, _mm_unpackhi_pd, _mm_unpacklo_pd,
    };

    use super::sample;
    use crate::data::TrajectoryView;

    /// Column-major `d = 3` blocks: `gram` rows (0, 1) of columns 0..3 and `S_22`, `cross`
    /// rows (0, 1) of both columns and row 2 (`u y0`, `u y1`).
    #[inline(always)]
    pub(super) fn add_step_2_1(
        group: &[TrajectoryView],
        k: usize,
        gram: &mut [f64],
        cross: &mut [f64],
        target_sq: &mut f64,
        count: &mut usize,
    ) {
        let (gram, cross) = (&mut gram[..9], &mut cross[..6]);
        // SAFETY: SSE2 is part of the x86-64 baseline; every load and store is within the
        // fixed-length slices above (unaligned forms).
        unsafe {
            let mut s0 = _mm_loadu_pd(gram.as_ptr());
            let mut s1 = _mm_loadu_pd(gram.as_ptr().add(3));
            let mut s2 = _mm_loadu_pd(gram.as_ptr().add(6));
            let mut s22 = _mm_load_sd(gram.as_ptr().add(8));
            let mut c0 = _mm_loadu_pd(cross.as_ptr());
            let mut c1 = _mm_loadu_pd(cross.as_ptr().add(3));
            let mut cu = _mm_set_pd(cross[5], cross[2]);
            let mut sum_sq = *target_sq;
            let mut n = *count;
            for t in group.iter().filter(|t| k < t.len()) {
                let (x, y, u) = sample::<2, 1>(t, k);
                let x: __m128d = _mm_loadu_pd(x.as_ptr());
                let y: __m128d = _mm_loadu_pd(y.as_ptr());
                let u1 = _mm_load_sd(u.as_ptr());
                let uu = _mm_unpacklo_pd(u1, u1);
                // S[m, j] += v_m v_j, Θ[m, j] += v_m y_j: the column times one number.
                s0 = _mm_add_pd(s0, _mm_mul_pd(x, _mm_unpacklo_pd(x, x)));
                s1 = _mm_add_pd(s1, _mm_mul_pd(x, _mm_unpackhi_pd(x, x)));
                s2 = _mm_add_pd(s2, _mm_mul_pd(x, uu));
                s22 = _mm_add_sd(s22, _mm_mul_sd(u1, u1));
                c0 = _mm_add_pd(c0, _mm_mul_pd(x, _mm_unpacklo_pd(y, y)));
                c1 = _mm_add_pd(c1, _mm_mul_pd(x, _mm_unpackhi_pd(y, y)));
                cu = _mm_add_pd(cu, _mm_mul_pd(uu, y));
                let yy = _mm_mul_pd(y, y);
                sum_sq += _mm_cvtsd_f64(yy) + _mm_cvtsd_f64(_mm_unpackhi_pd(yy, yy));
                n += 1;
            }
            let mut pair = [0.0; 2];
            _mm_storeu_pd(pair.as_mut_ptr(), s0);
            [gram[0], gram[1]] = pair;
            _mm_storeu_pd(pair.as_mut_ptr(), s1);
            [gram[3], gram[4]] = pair;
            _mm_storeu_pd(pair.as_mut_ptr(), s2);
            [gram[6], gram[7]] = pair;
            // S_k is symmetric: row 2 of columns 0, 1 mirrors column 2.
            [gram[2], gram[5]] = pair;
            gram[8] = _mm_cvtsd_f64(s22);
            _mm_storeu_pd(pair.as_mut_ptr(), c0);
            [cross[0], cross[1]] = pair;
            _mm_storeu_pd(pair.as_mut_ptr(), c1);
            [cross[3], cross[4]] = pair;
            _mm_storeu_pd(pair.as_mut_ptr(), cu);
            [cross[2], cross[5]] = pair;
            (*target_sq, *count) = (sum_sq, n);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Trajectory;
    use nalgebra::DMatrix;
    use proptest::prelude::*;

    /// Scrambled values of mixed sign and magnitude.
    fn value(i: usize, j: usize, seed: u64) -> f64 {
        let h = (i as u64 * 7919 + j as u64 * 104729 + seed * 1_000_003) % 2_000_003;
        (h as f64 / 1_000_001.5 - 1.0) * 10f64.powi((h % 7) as i32 - 3)
    }

    fn trajectory(p: usize, q: usize, n: usize, seed: u64) -> Trajectory {
        let x = DMatrix::from_fn(p, n + 1, |i, j| value(i, j, seed));
        let u = DMatrix::from_fn(q, n, |i, j| value(i + p, j, seed + 17));
        Trajectory::new(x, u).unwrap()
    }

    /// One way of adding a step: `(gram, cross, target_sq, count)`.
    type Form<'a> = dyn Fn(&mut [f64], &mut [f64], &mut f64, &mut usize) + 'a;

    /// Every step of every block form: runtime sizes, compile-time sizes and (on x86-64) the
    /// SSE2 kernel of the paper's size give bitwise the same sums, on top of existing sums.
    fn all_forms_agree<const P: usize, const Q: usize>(lengths: &[usize], seed: u64) {
        let runs: Vec<Trajectory> = lengths
            .iter()
            .enumerate()
            .map(|(l, &n)| trajectory(P, Q, n, seed + l as u64))
            .collect();
        let group: Vec<TrajectoryView> = runs.iter().map(Trajectory::view).collect();
        let d = P + Q;
        let longest = lengths.iter().copied().max().unwrap_or(0);
        for k in 0..longest {
            let gram0: Vec<f64> = (0..d * d)
                .map(|e| value((e % d).min(e / d), (e % d).max(e / d), seed + 99))
                .collect();
            let cross0: Vec<f64> = (0..d * P).map(|e| value(e, k, seed + 98)).collect();
            let run = |form: &Form<'_>| {
                let (mut g, mut c, mut t, mut n) = (gram0.clone(), cross0.clone(), 0.5, 3);
                form(&mut g, &mut c, &mut t, &mut n);
                (g, c, t.to_bits(), n)
            };
            let runtime = run(&|g, c, t, n| (P, Q).add_step(&group, k, g, c, t, n));
            let fixed = run(&|g, c, t, n| add_step_fixed::<P, Q>(&group, k, g, c, t, n));
            let dispatched =
                run(&|g, c, t, n| (Fixed::<P>, Fixed::<Q>).add_step(&group, k, g, c, t, n));
            assert_eq!(fixed, runtime, "step {k}");
            assert_eq!(dispatched, runtime, "step {k}");
        }
    }

    proptest! {
        #[test]
        fn block_forms_are_bitwise_equal(
            lengths in prop::collection::vec(1usize..12, 1..9),
            seed in 0u64..1000,
        ) {
            all_forms_agree::<2, 1>(&lengths, seed);
            all_forms_agree::<1, 1>(&lengths, seed);
            all_forms_agree::<3, 2>(&lengths, seed);
            all_forms_agree::<6, 3>(&lengths, seed);
        }
    }
}
