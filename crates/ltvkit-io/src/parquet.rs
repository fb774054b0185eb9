//! Long-format Parquet datasets: the CSV's columns (`trajectory`, `k`, `t`, `x1..xp`,
//! `u1..uq`, optional `free`) as typed columns: integers for `trajectory` and `k`, float64 for
//! the rest (u null, or NaN, on each trajectory's last row), `free` boolean or 0/1. Read a row
//! group at a time; written in row groups of [`ROW_GROUP`] rows, Snappy-compressed, as pandas
//! and pyarrow write them. Values are float64 throughout, so a round trip is bit-exact.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int32Type, Int64Type};
use arrow_array::{Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use ltvkit::Dataset;

use crate::atomic::write_atomically;
use crate::error::{Error, Result};
use crate::long_format::{Row, Rows, EXPECTED_COLUMNS};

/// Rows per row group written (and per batch read).
pub const ROW_GROUP: usize = 65_536;

/// Column positions in the file's schema.
struct Columns {
    trajectory: usize,
    k: usize,
    t: usize,
    x: Vec<usize>,
    u: Vec<usize>,
    free: Option<usize>,
}

fn columns(file: &str, schema: &Schema) -> Result<Columns> {
    let find = |name: &str| schema.index_of(name).ok();
    let need = |name: &str| {
        find(name).ok_or_else(|| {
            Error::format(
                file,
                format!("missing column `{name}` (expected {EXPECTED_COLUMNS})"),
            )
        })
    };
    let numbered = |prefix: char, at_least: usize| -> Result<Vec<usize>> {
        let count = schema
            .fields()
            .iter()
            .filter_map(|f| f.name().strip_prefix(prefix)?.parse::<usize>().ok())
            .max()
            .unwrap_or(0)
            .max(at_least);
        (1..=count).map(|n| need(&format!("{prefix}{n}"))).collect()
    };
    Ok(Columns {
        trajectory: need("trajectory")?,
        k: need("k")?,
        t: need("t")?,
        x: numbered('x', 1)?,
        u: numbered('u', 0)?,
        free: find("free"),
    })
}

/// An integer column's values as i64 (int64 or int32 in the file).
fn integers(file: &str, batch: &RecordBatch, i: usize, name: &str) -> Result<Vec<Option<i64>>> {
    let column = batch.column(i);
    let values = match column.data_type() {
        DataType::Int64 => column.as_primitive::<Int64Type>().iter().collect(),
        DataType::Int32 => column
            .as_primitive::<Int32Type>()
            .iter()
            .map(|v| v.map(i64::from))
            .collect(),
        other => bail!(
            &file,
            "column `{name}` has type {other}, expected an integer (int64)"
        ),
    };
    Ok(values)
}

fn floats<'a>(
    file: &str,
    batch: &'a RecordBatch,
    i: usize,
    name: &str,
) -> Result<&'a Float64Array> {
    batch
        .column(i)
        .as_primitive_opt::<Float64Type>()
        .ok_or_else(|| {
            Error::format(
                file,
                format!(
                    "column `{name}` has type {}, expected float64 (double)",
                    batch.column(i).data_type()
                ),
            )
        })
}

/// `free` as booleans (a boolean column, or integers 0 / 1).
fn flags(file: &str, batch: &RecordBatch, i: usize, first_row: u64) -> Result<Vec<Option<bool>>> {
    let column = batch.column(i);
    if let Some(b) = column.as_boolean_opt() {
        return Ok(b.iter().collect());
    }
    integers(file, batch, i, "free")?
        .into_iter()
        .enumerate()
        .map(|(r, v)| match v {
            None | Some(0) | Some(1) => Ok(v.map(|v| v == 1)),
            Some(other) => bail!(
                format!("{file} row {}", first_row + r as u64),
                "column `free` = {other}, expected 0 or 1"
            ),
        })
        .collect()
}

/// Reads a Parquet dataset a row group at a time, naming the column and row of every problem
/// (rows counted from 0, as pandas numbers them).
pub fn read_dataset(path: &Path) -> Result<Dataset> {
    let file = path.display().to_string();
    let handle = File::open(path).map_err(|e| Error::io(&file, "cannot open", e))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(handle)
        .map_err(|e| Error::format(&file, format!("not a readable Parquet file ({e})")))?;
    let cols = columns(&file, builder.schema())?;
    let reader = builder
        .with_batch_size(ROW_GROUP)
        .build()
        .map_err(|e| Error::format(&file, format!("{e}")))?;
    let (p, q) = (cols.x.len(), cols.u.len());
    let mut rows = Rows::new(&file, "row", q);
    let (mut x, mut u) = (vec![0.0; p], vec![0.0; q]);
    let mut first_row = 0u64;
    for batch in reader {
        let batch = batch
            .map_err(|e| Error::format(&file, format!("unreadable after row {first_row} ({e})")))?;
        let ids = integers(&file, &batch, cols.trajectory, "trajectory")?;
        let ks = integers(&file, &batch, cols.k, "k")?;
        let ts = floats(&file, &batch, cols.t, "t")?;
        let xs: Vec<&Float64Array> = (0..p)
            .map(|j| floats(&file, &batch, cols.x[j], &format!("x{}", j + 1)))
            .collect::<Result<_>>()?;
        let us: Vec<&Float64Array> = (0..q)
            .map(|j| floats(&file, &batch, cols.u[j], &format!("u{}", j + 1)))
            .collect::<Result<_>>()?;
        let free = cols
            .free
            .map(|i| flags(&file, &batch, i, first_row))
            .transpose()?;
        for r in 0..batch.num_rows() {
            let row = first_row + r as u64;
            let at = || rows.at(row);
            let required = |value: Option<f64>, name: &str| {
                value.ok_or_else(|| Error::format(at(), format!("column `{name}` is null")))
            };
            let Some(id) = ids[r] else {
                bail!(at(), "column `trajectory` is null");
            };
            let k = match ks[r] {
                Some(k) if k >= 0 => k as u64,
                Some(k) => bail!(at(), "column `k` = {k} is negative"),
                None => bail!(at(), "column `k` is null"),
            };
            let t = required(ts.is_valid(r).then(|| ts.value(r)), "t")?;
            for (j, column) in xs.iter().enumerate() {
                x[j] = required(
                    column.is_valid(r).then(|| column.value(r)),
                    &format!("x{}", j + 1),
                )?;
            }
            let nulls = us
                .iter()
                .filter(|c| c.is_null(r) || c.value(r).is_nan())
                .count();
            let missing = q > 0 && nulls == q;
            if !missing {
                for (j, column) in us.iter().enumerate() {
                    if column.is_null(r) {
                        bail!(
                            format!("{} (trajectory {id}, k = {k})", at()),
                            "column `u{}` is null while other u values are not",
                            j + 1
                        );
                    }
                    u[j] = column.value(r);
                }
            }
            let flag = free.as_ref().and_then(|f| f[r]);
            let u = (!missing).then_some(u.as_slice());
            rows.push(
                row,
                Row {
                    trajectory: id,
                    k,
                    t,
                    x: &x,
                    u,
                    free: flag,
                },
            )?;
        }
        first_row += batch.num_rows() as u64;
    }
    rows.finish()
}

/// Writes a dataset as long-format Parquet (a `free` column only when some run is free).
pub fn write_dataset(path: &Path, data: &Dataset) -> Result<()> {
    let shown = path.display().to_string();
    let (p, q) = (data.n_states(), data.n_inputs());
    let any_free = data.trajectories().iter().any(|t| t.is_free());
    let mut fields = vec![
        Field::new("trajectory", DataType::Int64, false),
        Field::new("k", DataType::Int64, false),
        Field::new("t", DataType::Float64, false),
    ];
    fields.extend((1..=p).map(|i| Field::new(format!("x{i}"), DataType::Float64, false)));
    fields.extend((1..=q).map(|i| Field::new(format!("u{i}"), DataType::Float64, true)));
    if any_free {
        fields.push(Field::new("free", DataType::Boolean, false));
    }
    let schema = Arc::new(Schema::new(fields));
    let fail = |e: parquet::errors::ParquetError| {
        Error::io(&shown, "write failed", std::io::Error::other(e))
    };
    // Every sample as (trajectory, k), in order; written a row group at a time.
    let samples: Vec<(usize, usize)> = data
        .trajectories()
        .iter()
        .enumerate()
        .flat_map(|(l, t)| (0..=t.len()).map(move |k| (l, k)))
        .collect();
    write_atomically(path, |out| {
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_max_row_group_row_count(Some(ROW_GROUP))
            .build();
        let mut writer = ArrowWriter::try_new(out, schema.clone(), Some(props)).map_err(fail)?;
        for group in samples.chunks(ROW_GROUP) {
            let runs = data.trajectories();
            let mut columns: Vec<ArrayRef> = vec![
                Arc::new(Int64Array::from_iter_values(
                    group.iter().map(|&(l, _)| l as i64),
                )),
                Arc::new(Int64Array::from_iter_values(
                    group.iter().map(|&(_, k)| k as i64),
                )),
                Arc::new(Float64Array::from_iter_values(
                    group.iter().map(|&(_, k)| data.t0() + k as f64 * data.dt()),
                )),
            ];
            for i in 0..p {
                columns.push(Arc::new(Float64Array::from_iter_values(
                    group.iter().map(|&(l, k)| runs[l].x()[(i, k)]),
                )));
            }
            for j in 0..q {
                columns.push(Arc::new(Float64Array::from_iter(
                    group
                        .iter()
                        .map(|&(l, k)| (k < runs[l].len()).then(|| runs[l].u()[(j, k)])),
                )));
            }
            if any_free {
                columns.push(Arc::new(BooleanArray::from_iter(
                    group.iter().map(|&(l, _)| Some(runs[l].is_free())),
                )));
            }
            let batch = RecordBatch::try_new(schema.clone(), columns)
                .map_err(|e| Error::io(&shown, "write failed", std::io::Error::other(e)))?;
            writer.write(&batch).map_err(fail)?;
        }
        writer.close().map_err(fail)?;
        Ok(())
    })
}
