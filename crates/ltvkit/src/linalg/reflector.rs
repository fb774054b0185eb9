//! A Householder reflector applied to the columns of a factorization, two columns at a time.

use super::dot::update_and_dot;

/// For each target column in turn, split as `[head; tail]` at `skip`: `f = factor(head, vᵀ tail)`
/// (which may update `head`), then `tail ← tail - f v`. Every operation is the one-column-at-a-time
/// loop's, in its order; the pair being updated and the next pair's products share one pass over
/// `v`, so their sums overlap.
#[inline(always)]
pub(crate) fn reflect_columns<'a>(
    v: &[f64],
    skip: usize,
    targets: impl Iterator<Item = &'a mut [f64]>,
    mut factor: impl FnMut(&mut [f64], f64) -> f64,
) {
    let mut targets = targets.map(|t| t.split_at_mut(skip));
    let Some((mut head_a, mut a)) = targets.next() else {
        return;
    };
    let Some((mut head_b, mut b)) = targets.next() else {
        let [s] = update_and_dot([], [], v, [&*a]);
        update_and_dot([a], [factor(head_a, s)], v, []);
        return;
    };
    let mut s = update_and_dot([], [], v, [&*a, &*b]);
    loop {
        let f = [factor(head_a, s[0]), factor(head_b, s[1])];
        match (targets.next(), targets.next()) {
            (Some((head_c, c)), Some((head_d, d))) => {
                s = update_and_dot([a, b], f, v, [&*c, &*d]);
                (head_a, a, head_b, b) = (head_c, c, head_d, d);
            }
            (Some((head_c, c)), None) => {
                let [s] = update_and_dot([a, b], f, v, [&*c]);
                update_and_dot([c], [factor(head_c, s)], v, []);
                return;
            }
            _ => {
                update_and_dot([a, b], f, v, []);
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::dot::{dot, uniform};

    /// Against the loop it replaces, one column at a time, bit for bit: every column count
    /// (pairs, an odd one out, none), lengths around the 4-wide chunks, with and without a head.
    #[test]
    fn is_bitwise_the_column_by_column_loop() {
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        for skip in [0, 1] {
            for len in [1, 3, 4, 5, 8, 13] {
                for columns in 0..7 {
                    let v: Vec<f64> = (0..len).map(|_| next()).collect();
                    let ld = skip + len;
                    let data: Vec<f64> = (0..ld * columns).map(|_| next() * 3.0).collect();
                    let factor = |head: &mut [f64], s: f64| {
                        let f = 0.7 * (head.first().copied().unwrap_or(0.0) + s);
                        if let Some(h) = head.first_mut() {
                            *h -= f;
                        }
                        f
                    };
                    let mut fused = data.clone();
                    reflect_columns(&v, skip, fused.chunks_exact_mut(ld), factor);
                    let mut apart = data.clone();
                    for column in apart.chunks_exact_mut(ld) {
                        let (head, tail) = column.split_at_mut(skip);
                        let f = factor(head, dot(tail, &v));
                        for (t, &w) in tail.iter_mut().zip(&v) {
                            *t -= f * w;
                        }
                    }
                    let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert_eq!(
                        bits(&fused),
                        bits(&apart),
                        "skip {skip} len {len} x {columns}"
                    );
                }
            }
        }
    }
}
