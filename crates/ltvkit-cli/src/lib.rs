//! The `ltvkit` command line's building blocks: file formats (NPZ, CSV), configuration files and
//! the one-line error type. The binary (`src/main.rs`) wires them to the library's commands;
//! everything numerical lives in the `ltvkit` library.

pub mod config_file;
pub mod error;
pub mod io;
