//! Inner products and distances of vectors: the factorizations' (Householder QR, Jacobi
//! rotations), the solvers' (ADMM's residuals, Anderson's Gram matrix) and the smoother's.
//!
//! Partial sums in lanes instead of one running sum: a single sum is one chain of dependent
//! additions the compiler may not reorder, so it cannot use vector lanes. The result differs
//! from the left-to-right sum by rounding only (the same error bound, `len·ε·Σ|xᵢyᵢ|`), and
//! every function sums in one fixed order, so results are deterministic. Short vectors (the
//! columns of a factorization, tens of entries) take four lanes, which the fused update below
//! shares; long ones (a solver's iterates, `N d p` entries) take eight, two chains per register
//! pair, in [`long`].

/// `Σ f(xᵢ, yᵢ)` over the common length in `L` lanes, then the tail.
#[inline(always)]
fn lane_sums<const L: usize>(x: &[f64], y: &[f64], f: impl Fn(f64, f64) -> f64) -> ([f64; L], f64) {
    let len = x.len().min(y.len());
    let (x, y) = (&x[..len], &y[..len]);
    let mut lanes = [0.0f64; L];
    let (xs, ys) = (x.chunks_exact(L), y.chunks_exact(L));
    let (x_tail, y_tail) = (xs.remainder(), ys.remainder());
    for (a, b) in xs.zip(ys) {
        for l in 0..L {
            lanes[l] += f(a[l], b[l]);
        }
    }
    let mut tail = 0.0;
    for (&a, &b) in x_tail.iter().zip(y_tail) {
        tail += f(a, b);
    }
    (lanes, tail)
}

/// Four lanes combined pairwise, then the tail.
#[inline(always)]
fn combine4(lanes: &[f64; 4], tail: f64) -> f64 {
    (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]) + tail
}

/// `Σ xᵢ yᵢ` over the common length (four lanes).
#[inline]
pub(crate) fn dot(x: &[f64], y: &[f64]) -> f64 {
    let (lanes, tail) = lane_sums::<4>(x, y, |a, b| a * b);
    combine4(&lanes, tail)
}

/// The reductions of long vectors, in eight lanes summed in turn, then the tail.
pub(crate) mod long {
    use super::lane_sums;

    fn combine(lanes: &[f64; 8], tail: f64) -> f64 {
        lanes.iter().sum::<f64>() + tail
    }

    /// `(Σ aᵢ bᵢ, Σ aᵢ cᵢ)` in one pass over `a`.
    #[inline]
    pub(crate) fn dot2(a: &[f64], b: &[f64], c: &[f64]) -> (f64, f64) {
        let len = a.len().min(b.len()).min(c.len());
        let (a, b, c) = (&a[..len], &b[..len], &c[..len]);
        let (mut ab, mut ac) = ([0.0f64; 8], [0.0f64; 8]);
        let split = len - len % 8;
        for start in (0..split).step_by(8) {
            for l in 0..8 {
                let x = a[start + l];
                ab[l] += x * b[start + l];
                ac[l] += x * c[start + l];
            }
        }
        let tail = |y: &[f64]| {
            let mut t = 0.0;
            for (x, y) in a[split..].iter().zip(&y[split..]) {
                t += x * y;
            }
            t
        };
        (combine(&ab, tail(b)), combine(&ac, tail(c)))
    }

    /// `Σ (aᵢ - bᵢ)²` over the common length.
    #[inline]
    pub(crate) fn dist_sq(a: &[f64], b: &[f64]) -> f64 {
        let (lanes, tail) = lane_sums::<8>(a, b, |x, y| (x - y) * (x - y));
        combine(&lanes, tail)
    }

    /// `‖a‖`.
    #[inline]
    pub(crate) fn norm(a: &[f64]) -> f64 {
        let (lanes, tail) = lane_sums::<8>(a, a, |x, y| x * y);
        combine(&lanes, tail).sqrt()
    }
}

/// `yᵤ ← yᵤ - fᵤ v` for each of the `U` targets, and `dot(nextₔ, v)` (bitwise) for each of the
/// `D` others, in one pass over `v`: a reflector applied column after column needs the next
/// columns' products as soon as it is done with these, and independent sums overlap. Every
/// slice is at least as long as `v`.
#[inline(always)]
pub(crate) fn update_and_dot<const U: usize, const D: usize>(
    ys: [&mut [f64]; U],
    fs: [f64; U],
    v: &[f64],
    nexts: [&[f64]; D],
) -> [f64; D] {
    let len = v.len();
    let ys = ys.map(|y| &mut y[..len]);
    let nexts = nexts.map(|n| &n[..len]);
    let split = len - len % 4;
    let mut lanes = [[0.0f64; 4]; D];
    let mut ys = ys;
    for start in (0..split).step_by(4) {
        let vc = &v[start..start + 4];
        for (y, &f) in ys.iter_mut().zip(&fs) {
            let y = &mut y[start..start + 4];
            for l in 0..4 {
                y[l] -= f * vc[l];
            }
        }
        for (lanes, n) in lanes.iter_mut().zip(&nexts) {
            let n = &n[start..start + 4];
            for l in 0..4 {
                lanes[l] += n[l] * vc[l];
            }
        }
    }
    let v_tail = &v[split..];
    for (y, &f) in ys.iter_mut().zip(&fs) {
        for (y, &v) in y[split..].iter_mut().zip(v_tail) {
            *y -= f * v;
        }
    }
    let mut out = [0.0; D];
    for ((out, lanes), n) in out.iter_mut().zip(&lanes).zip(&nexts) {
        let tail: f64 = n[split..].iter().zip(v_tail).map(|(a, b)| a * b).sum();
        *out = (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]) + tail;
    }
    out
}

/// A xorshift stream of values uniform in [-0.5, 0.5) for the kernels' tests.
#[cfg(test)]
pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equals_the_exact_sum_of_small_integers() {
        // Products and partial sums of small integers are exact in f64, so every summation
        // order gives the same value: the kernel must equal the plain sum bitwise.
        for len in 0..40 {
            let x: Vec<f64> = (0..len).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
            let y: Vec<f64> = (0..len).map(|i| ((i * 3) % 13) as f64 - 6.0).collect();
            let plain: f64 = x.iter().zip(&y).map(|(a, b)| a * b).sum();
            assert_eq!(dot(&x, &y), plain, "length {len}");
        }
    }

    #[test]
    fn long_reductions_match_plain_sums() {
        let mut next = uniform(0x51_7c_c1_b7);
        for len in [0, 1, 7, 8, 9, 31, 100] {
            let a: Vec<f64> = (0..len).map(|_| next()).collect();
            let b: Vec<f64> = (0..len).map(|_| next()).collect();
            let d: f64 = a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum();
            assert!(
                (long::dist_sq(&a, &b) - d).abs() <= 1e-14 * d.max(1.0),
                "{len}"
            );
            let n = a.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!((long::norm(&a) - n).abs() <= 1e-14 * n.max(1.0), "{len}");
            let (ab, aa) = long::dot2(&a, &b, &a);
            assert_eq!(aa.sqrt().to_bits(), long::norm(&a).to_bits(), "{len}");
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((ab - plain).abs() <= 1e-14 * plain.abs().max(1.0), "{len}");
        }
    }

    #[test]
    fn fused_update_is_the_update_and_the_product_apart() {
        let mut next = uniform(0x9e37_79b9_7f4a_7c15);
        for len in 0..23 {
            let v: Vec<f64> = (0..len).map(|_| next()).collect();
            let y: Vec<f64> = (0..len).map(|_| next() * 7.0).collect();
            let n: Vec<f64> = (0..len).map(|_| next() * 1e-3).collect();
            let f = next();
            let m: Vec<f64> = (0..len).map(|_| next() * 1e5).collect();
            let g = next();
            let (mut y1, mut y2) = (y.clone(), n.clone());
            let [p1, p2] = update_and_dot([&mut y1, &mut y2], [f, g], &v, [&m, &y]);
            let apart = |y: &[f64], f: f64| -> Vec<f64> {
                y.iter().zip(&v).map(|(y, v)| y - f * v).collect()
            };
            assert_eq!((y1, y2), (apart(&y, f), apart(&n, g)), "length {len}");
            assert_eq!(p1.to_bits(), dot(&m, &v).to_bits(), "length {len}");
            assert_eq!(p2.to_bits(), dot(&y, &v).to_bits(), "length {len}");
        }
    }

    #[test]
    fn stays_within_the_rounding_bound_on_random_data() {
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        for len in [1, 3, 4, 5, 17, 64, 1001] {
            let x: Vec<f64> = (0..len).map(|_| next()).collect();
            let y: Vec<f64> = (0..len).map(|_| next() * 1e3).collect();
            // Reference in compensated (Kahan–Babuška) summation.
            let (mut sum, mut carry) = (0.0f64, 0.0f64);
            for (a, b) in x.iter().zip(&y) {
                let p = a * b;
                let t = sum + p;
                carry += if sum.abs() >= p.abs() {
                    (sum - t) + p
                } else {
                    (p - t) + sum
                };
                sum = t;
            }
            let exact = sum + carry;
            let magnitude: f64 = x.iter().zip(&y).map(|(a, b)| (a * b).abs()).sum();
            let bound = len as f64 * f64::EPSILON * magnitude;
            assert!((dot(&x, &y) - exact).abs() <= bound, "length {len}");
        }
    }
}
