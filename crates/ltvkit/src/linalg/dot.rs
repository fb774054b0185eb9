//! The inner product of the per-step factorizations (Householder QR, Jacobi rotations).
//!
//! Four partial sums instead of one running sum: a single sum is one chain of dependent
//! additions the compiler may not reorder, so it cannot use vector lanes. The result differs
//! from the left-to-right sum by rounding only (the same error bound, `len·ε·Σ|xᵢyᵢ|`).

/// `Σ xᵢ yᵢ` over the common length.
#[inline]
pub(crate) fn dot(x: &[f64], y: &[f64]) -> f64 {
    let len = x.len().min(y.len());
    let (x, y) = (&x[..len], &y[..len]);
    let mut lanes = [0.0f64; 4];
    let (xs, ys) = (x.chunks_exact(4), y.chunks_exact(4));
    let (x_tail, y_tail) = (xs.remainder(), ys.remainder());
    for (a, b) in xs.zip(ys) {
        for l in 0..4 {
            lanes[l] += a[l] * b[l];
        }
    }
    let tail: f64 = x_tail.iter().zip(y_tail).map(|(a, b)| a * b).sum();
    (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]) + tail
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
