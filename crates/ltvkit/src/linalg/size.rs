//! Matrix sizes known at run time (`usize`) or at compile time ([`Fixed`]): the one way the
//! kernels specialize for small sizes. Size-generic code is written once over [`Size`];
//! [`with_size!`] and [`with_sizes!`] call it with `Fixed<d>` for the small sizes, so that its
//! loops have constant bounds and unroll, and with the `usize` otherwise.

/// A matrix dimension, known at run time (`usize`) or at compile time ([`Fixed`]).
pub trait Size: Copy + Send + Sync {
    /// Storage for one `n x n` block: a fixed-size array for compile-time sizes (which can
    /// live in registers when it is a local), a vector otherwise.
    type Block: AsRef<[f64]> + AsMut<[f64]> + Clone + Send;

    fn get(self) -> usize;

    /// A zeroed [`Size::Block`].
    fn block(self) -> Self::Block;
}

impl Size for usize {
    type Block = Vec<f64>;

    #[inline(always)]
    fn get(self) -> usize {
        self
    }

    fn block(self) -> Vec<f64> {
        vec![0.0; self * self]
    }
}

/// The largest compile-time dimension (`with_size!`).
pub const MAX_FIXED: usize = 12;

/// A compile-time dimension.
#[derive(Debug, Clone, Copy, Default)]
pub struct Fixed<const D: usize>;

impl<const D: usize> Size for Fixed<D> {
    type Block = [f64; MAX_FIXED * MAX_FIXED];

    #[inline(always)]
    fn get(self) -> usize {
        D
    }

    #[inline(always)]
    fn block(self) -> Self::Block {
        const { assert!(D <= MAX_FIXED) };
        [0.0; MAX_FIXED * MAX_FIXED]
    }
}

/// Calls `$body` with `$n` bound to `Fixed<d>` for `d` in 1..=12 and to `d` (a `usize`)
/// otherwise, so that size-generic code is monomorphized for the small sizes that matter.
macro_rules! with_size {
    ($d:expr, |$n:ident| $body:expr) => {{
        use $crate::linalg::size::Fixed;
        match $d {
            1 => {
                let $n = Fixed::<1>;
                $body
            }
            2 => {
                let $n = Fixed::<2>;
                $body
            }
            3 => {
                let $n = Fixed::<3>;
                $body
            }
            4 => {
                let $n = Fixed::<4>;
                $body
            }
            5 => {
                let $n = Fixed::<5>;
                $body
            }
            6 => {
                let $n = Fixed::<6>;
                $body
            }
            7 => {
                let $n = Fixed::<7>;
                $body
            }
            8 => {
                let $n = Fixed::<8>;
                $body
            }
            9 => {
                let $n = Fixed::<9>;
                $body
            }
            10 => {
                let $n = Fixed::<10>;
                $body
            }
            11 => {
                let $n = Fixed::<11>;
                $body
            }
            12 => {
                let $n = Fixed::<12>;
                $body
            }
            other => {
                let $n: usize = other;
                $body
            }
        }
    }};
}
pub(crate) use with_size;

/// Calls `$body` with `($pn, $qn)` bound to compile-time dimensions for p in 1..=6, q in 1..=3
/// and to the runtime `usize` values otherwise.
macro_rules! with_sizes {
    ($p:expr, $q:expr, |$pn:ident, $qn:ident| $body:expr) => {{
        use $crate::linalg::size::Fixed;
        match ($p, $q) {
            (1, 1) => {
                let ($pn, $qn) = (Fixed::<1>, Fixed::<1>);
                $body
            }
            (1, 2) => {
                let ($pn, $qn) = (Fixed::<1>, Fixed::<2>);
                $body
            }
            (1, 3) => {
                let ($pn, $qn) = (Fixed::<1>, Fixed::<3>);
                $body
            }
            (2, 1) => {
                let ($pn, $qn) = (Fixed::<2>, Fixed::<1>);
                $body
            }
            (2, 2) => {
                let ($pn, $qn) = (Fixed::<2>, Fixed::<2>);
                $body
            }
            (2, 3) => {
                let ($pn, $qn) = (Fixed::<2>, Fixed::<3>);
                $body
            }
            (3, 1) => {
                let ($pn, $qn) = (Fixed::<3>, Fixed::<1>);
                $body
            }
            (3, 2) => {
                let ($pn, $qn) = (Fixed::<3>, Fixed::<2>);
                $body
            }
            (3, 3) => {
                let ($pn, $qn) = (Fixed::<3>, Fixed::<3>);
                $body
            }
            (4, 1) => {
                let ($pn, $qn) = (Fixed::<4>, Fixed::<1>);
                $body
            }
            (4, 2) => {
                let ($pn, $qn) = (Fixed::<4>, Fixed::<2>);
                $body
            }
            (4, 3) => {
                let ($pn, $qn) = (Fixed::<4>, Fixed::<3>);
                $body
            }
            (5, 1) => {
                let ($pn, $qn) = (Fixed::<5>, Fixed::<1>);
                $body
            }
            (5, 2) => {
                let ($pn, $qn) = (Fixed::<5>, Fixed::<2>);
                $body
            }
            (5, 3) => {
                let ($pn, $qn) = (Fixed::<5>, Fixed::<3>);
                $body
            }
            (6, 1) => {
                let ($pn, $qn) = (Fixed::<6>, Fixed::<1>);
                $body
            }
            (6, 2) => {
                let ($pn, $qn) = (Fixed::<6>, Fixed::<2>);
                $body
            }
            (6, 3) => {
                let ($pn, $qn) = (Fixed::<6>, Fixed::<3>);
                $body
            }
            (p, q) => {
                let ($pn, $qn): (usize, usize) = (p, q);
                $body
            }
        }
    }};
}
pub(crate) use with_sizes;
