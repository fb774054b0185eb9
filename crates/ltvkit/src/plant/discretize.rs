//! Zero-order-hold discretization of a continuous linear system.

use nalgebra::DMatrix;

/// `(A, B)` of `x(k+1) = A x(k) + B u(k)` for `ẋ = A_c x + B_c u` with `u` held over `dt`.
///
/// Both blocks come from ONE exponential of the augmented matrix `[[A_c, B_c], [0, 0]] dt`:
/// its top-left block is `e^{A_c dt}` and its top-right block is `∫_0^dt e^{A_c s} ds B_c`.
/// Unlike the textbook `A_c^{-1} (e^{A_c dt} - I) B_c`, this never inverts `A_c`, which is
/// singular whenever the spring constant `C_s(t)` passes through zero.
///
/// # Panics
/// If `a_c` is not square or `b_c` does not have as many rows as `a_c` (a programming error:
/// the plant builds these matrices itself).
pub fn zoh(a_c: &DMatrix<f64>, b_c: &DMatrix<f64>, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a_c.nrows();
    assert_eq!(a_c.ncols(), n, "zoh: A_c must be square");
    assert_eq!(b_c.nrows(), n, "zoh: B_c must have as many rows as A_c");
    let m = b_c.ncols();
    let mut augmented = DMatrix::zeros(n + m, n + m);
    augmented.view_mut((0, 0), (n, n)).copy_from(&(a_c * dt));
    augmented.view_mut((0, n), (n, m)).copy_from(&(b_c * dt));
    let e = augmented.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_decay_matches_closed_form() {
        let a = DMatrix::from_element(1, 1, -2.0);
        let b = DMatrix::from_element(1, 1, 3.0);
        let (ad, bd) = zoh(&a, &b, 0.1);
        let e = (-0.2f64).exp();
        assert!((ad[(0, 0)] - e).abs() < 1e-15);
        assert!((bd[(0, 0)] - 3.0 * (1.0 - e) / 2.0).abs() < 1e-15);
    }

    #[test]
    fn zero_system_integrates_the_input() {
        let (ad, bd) = zoh(
            &DMatrix::zeros(2, 2),
            &DMatrix::from_element(2, 1, 1.0),
            0.5,
        );
        assert_eq!(ad, DMatrix::identity(2, 2));
        assert!((bd[(0, 0)] - 0.5).abs() < 1e-15 && (bd[(1, 0)] - 0.5).abs() < 1e-15);
    }
}
