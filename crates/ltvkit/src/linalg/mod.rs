//! Structured linear algebra for the identification methods: the symmetric positive-definite
//! block-tridiagonal solver shared by COSMIC and the LTVModels ADMM C-step, and the small dense
//! kernels (on flat column-major slices, allocation free) it is built from.

pub mod block_tridiag;
pub(crate) mod buffer;
pub mod small;

pub use block_tridiag::{BlockTridiag, BlockTridiagWorkspace, LaplacianSystem, LaplacianTiles};
