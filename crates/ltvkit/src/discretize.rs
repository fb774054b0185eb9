//! Zero-order-hold discretization of a continuous linear system.

use nalgebra::DMatrix;

use crate::error::{check_positive, Error, Result};

/// `(A, B)` of `x(k+1) = A x(k) + B u(k)` for `ẋ = A_c x + B_c u` with `u` held over `dt`.
///
/// Both blocks come from ONE exponential of the augmented matrix `[[A_c, B_c], [0, 0]] dt`:
/// its top-left block is `e^{A_c dt}` and its top-right block is `∫_0^dt e^{A_c s} ds B_c`.
/// Unlike the textbook `A_c^{-1} (e^{A_c dt} - I) B_c`, this never inverts `A_c`, which is
/// singular for any system with an integrator or a zero stiffness.
///
/// Errors: `Shape` unless `A_c` is square and `B_c` has its rows, `NonFinite` for a NaN or
/// infinite entry, `InvalidParameter` unless `dt` is finite and > 0.
pub fn zoh(
    a_c: &DMatrix<f64>,
    b_c: &DMatrix<f64>,
    dt: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let n = a_c.nrows();
    if a_c.ncols() != n {
        return Err(Error::shape(
            "zoh A_c",
            "a square matrix",
            format!("{n} x {}", a_c.ncols()),
        ));
    }
    if b_c.nrows() != n {
        return Err(Error::shape("zoh B_c rows", n, b_c.nrows()));
    }
    check_positive("dt", dt)?;
    if a_c.iter().chain(b_c.iter()).any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: "zoh A_c or B_c".into(),
        });
    }
    let m = b_c.ncols();
    let mut augmented = DMatrix::zeros(n + m, n + m);
    augmented.view_mut((0, 0), (n, n)).copy_from(&(a_c * dt));
    augmented.view_mut((0, n), (n, m)).copy_from(&(b_c * dt));
    let e = augmented.exp();
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_decay_matches_closed_form() {
        let a = DMatrix::from_element(1, 1, -2.0);
        let b = DMatrix::from_element(1, 1, 3.0);
        let (ad, bd) = zoh(&a, &b, 0.1).unwrap();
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
        )
        .unwrap();
        assert_eq!(ad, DMatrix::identity(2, 2));
        assert!((bd[(0, 0)] - 0.5).abs() < 1e-15 && (bd[(1, 0)] - 0.5).abs() < 1e-15);
    }

    #[test]
    fn bad_shapes_and_values_are_named_errors() {
        let square = DMatrix::zeros(2, 2);
        let err = zoh(&DMatrix::zeros(2, 3), &DMatrix::zeros(2, 1), 0.1).unwrap_err();
        assert!(err.to_string().contains("zoh A_c"), "{err}");
        let err = zoh(&square, &DMatrix::zeros(3, 1), 0.1).unwrap_err();
        assert!(err.to_string().contains("zoh B_c rows"), "{err}");
        let err = zoh(&square, &DMatrix::zeros(2, 1), 0.0).unwrap_err();
        assert!(err.to_string().contains("`dt`"), "{err}");
        let err = zoh(&square, &DMatrix::from_element(2, 1, f64::NAN), 0.1).unwrap_err();
        assert!(err.to_string().contains("non-finite"), "{err}");
    }
}
