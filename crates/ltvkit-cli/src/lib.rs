//! The `ltvkit` command line's building blocks: file formats (NPZ, CSV), configuration files, the
//! study's report directory and the one-line error type; the Python package reuses the formats
//! and the report. The binary (`src/main.rs`) wires them to the library's commands;
//! everything numerical lives in the `ltvkit` library.

pub mod config_file;
pub mod error;
pub mod fuzzing;
pub mod io;
pub mod limits;
pub mod report;
