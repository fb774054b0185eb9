//! Symmetric positive-definite block-banded systems, the normal equations of every method that
//! couples neighbouring time steps: [`laplacian`] for COSMIC's "data plus path Laplacian"
//! (tridiagonal, couplings a multiple of the identity: a twisted elimination that never forms
//! the factor) and [`cholesky`] for any band of full blocks (TV's C-step and its polish).

pub(crate) mod cholesky;
pub(crate) mod laplacian;

pub(crate) use cholesky::BlockBanded;
