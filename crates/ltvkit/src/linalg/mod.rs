pub mod block_tridiag;
