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
    fn stays_within_the_rounding_bound_on_random_data() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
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
