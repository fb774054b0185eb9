//! Structured linear algebra for the identification methods: the block-tridiagonal solve of
//! COSMIC's normal equations, and the small dense kernels (on flat column-major slices,
//! allocation free) it is built from. Crate-private: the methods are the public face.

pub(crate) mod banded;
pub(crate) mod buffer;
pub(crate) mod dot;
pub(crate) mod reflector;
pub(crate) mod size;
pub(crate) mod small;
pub(crate) mod wide;
