//! NumPy `.npz` archives for datasets and models.
//!
//! dataset: `x` float64 (L, N+1, p), `u` float64 (L, N, q), `dt` float64 scalar, optional `free`
//! (L,) uint8 (1 = free-response run) and optional `t0` float64 scalar (start time, written only
//! when it is not 0).
//! model: `a` float64 (N, p, p), `b` float64 (N, p, q), `dt` float64 scalar.
//!
//! Arrays are written uncompressed in C order (as `numpy.savez`), each payload 64-byte aligned in
//! the file so that [`MappedDataset`] can borrow it; reading also accepts compressed archives
//! (`numpy.savez_compressed`), Fortran order and big-endian data.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, Write};
use std::path::Path;

use nalgebra::DMatrix;
use npyz::npz::{NpzArchive, NpzWriter};
use npyz::zip::read::ZipFile;
use npyz::zip::result::ZipError;
use npyz::zip::write::FileOptions;
use npyz::zip::CompressionMethod;
use npyz::{
    DType, Deserialize, Endianness, NpyFile, NpyHeader, Order, TypeChar, TypeStr, WriterBuilder,
};

use ltvkit::{Dataset, LtvModel};

use crate::atomic::write_atomically;
use crate::error::{Error, Result};

mod mapped;
pub use mapped::MappedDataset;

/// Views a buffer of values as its bytes.
type BytesOf<T> = fn(&mut [T]) -> &mut [u8];

/// An n-d array in C (row-major) order: its values as one slab, or as one slab per index of
/// the first axis (a dataset's trajectories, read straight into their own buffers).
struct Array<T> {
    shape: Vec<usize>,
    slabs: Vec<Vec<T>>,
}

impl<T> Array<T> {
    /// All values in C order.
    fn into_values(self) -> Vec<T> {
        let mut slabs = self.slabs;
        if slabs.len() == 1 {
            return slabs.pop().unwrap_or_default();
        }
        slabs.into_iter().flatten().collect()
    }

    fn len(&self) -> usize {
        self.slabs.iter().map(Vec::len).sum()
    }
}

/// An open archive with the file name used in every message: read from the file, or from
/// its bytes mapped into memory.
struct Archive<R: Read + Seek = BufReader<File>> {
    file: String,
    npz: NpzArchive<R>,
    names: Vec<String>,
}

impl Archive {
    fn open(path: &Path) -> Result<Self> {
        let file = path.display().to_string();
        let handle = File::open(path).map_err(|e| Error::io(&file, "cannot open", e))?;
        Archive::new(file, BufReader::new(handle))
    }
}

impl<R: Read + Seek> Archive<R> {
    fn new(file: String, reader: R) -> Result<Self> {
        let npz = NpzArchive::new(reader).map_err(|e| {
            Error::format(
                &file,
                format!("not a valid .npz archive (truncated or not a zip file: {e})"),
            )
        })?;
        let mut names: Vec<String> = npz.array_names().map(str::to_string).collect();
        names.sort();
        Ok(Archive { file, npz, names })
    }

    fn found(&self) -> String {
        if self.names.is_empty() {
            "the archive holds no arrays".to_string()
        } else {
            format!("found: {}", self.names.join(", "))
        }
    }

    fn has(&self, name: &str) -> bool {
        self.names.iter().any(|n| n == name)
    }

    /// Reads array `name` if present, checking its dtype with `accept`, split into one slab per
    /// index of the first axis when `split`. `as_bytes` views a buffer of `T` as its bytes:
    /// given (float64 on a little-endian machine), a little-endian C-order payload is read
    /// straight into the slabs, without a decoding pass.
    fn read<T: Deserialize + Copy + Default>(
        &mut self,
        name: &str,
        expected: &str,
        accept: impl Fn(&TypeStr) -> bool,
        as_bytes: Option<BytesOf<T>>,
        split: bool,
    ) -> Result<Option<Array<T>>> {
        let file = &self.file;
        let corrupt = |e: std::io::Error| corrupt(file, name, &e);
        let Some((mut entry, header, payload)) = open_entry(&mut self.npz, file, name)? else {
            return Ok(None);
        };
        let dtype = header.dtype();
        match &dtype {
            DType::Plain(ts) if accept(ts) => {}
            other => {
                return Err(Error::format(
                    file,
                    format!(
                        "array `{name}` has dtype {}, expected {expected}",
                        dtype_name(other)
                    ),
                ))
            }
        }
        let shape: Vec<usize> = header.shape().iter().map(|&s| s as usize).collect();
        let order = header.order();
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &s| acc.checked_mul(s))
            .ok_or_else(|| {
                Error::format(
                    file,
                    format!(
                        "array `{name}` has an impossible shape {}",
                        shape_text(&shape)
                    ),
                )
            })?;
        let size = std::mem::size_of::<T>();
        let held = usize::try_from(payload / size as u64).unwrap_or(usize::MAX);
        if held < count {
            return Err(Error::format(
                file,
                format!(
                    "array `{name}` holds {held} values, its shape {} needs {count}",
                    shape_text(&shape)
                ),
            ));
        }
        let little = matches!(&dtype, DType::Plain(ts)
            if ts.endianness() == Endianness::Little && ts.size_field() as usize == size);
        let parts = match shape.first() {
            Some(&first) if split && first > 0 => first,
            _ => 1,
        };
        let slab = count / parts;
        let slabs: Vec<Vec<T>> = match as_bytes {
            Some(as_bytes) if little && order == Order::C => (0..parts)
                .map(|_| {
                    let mut values = vec![T::default(); slab];
                    entry.read_exact(as_bytes(&mut values)).map_err(corrupt)?;
                    Ok(values)
                })
                .collect::<Result<_>>()?,
            _ => {
                let mut bytes = Vec::new();
                entry.read_to_end(&mut bytes).map_err(corrupt)?;
                let npy = NpyFile::with_header(header, bytes.as_slice());
                let values = npy.into_vec().map_err(corrupt)?;
                let values = match order {
                    Order::C => values,
                    Order::Fortran => fortran_to_c(&shape, &values),
                };
                if parts == 1 {
                    vec![values]
                } else {
                    (0..parts)
                        .map(|i| values[i * slab..(i + 1) * slab].to_vec())
                        .collect()
                }
            }
        };
        // To the end of the entry, where the zip reader checks the CRC.
        std::io::copy(&mut entry, &mut std::io::sink()).map_err(corrupt)?;
        Ok(Some(Array { shape, slabs }))
    }

    fn f64_array(&mut self, name: &str, split: bool) -> Result<Option<Array<f64>>> {
        self.read(
            name,
            "float64",
            |ts| ts.type_char() == TypeChar::Float && ts.size_field() == 8,
            cfg!(target_endian = "little").then_some(bytemuck::cast_slice_mut::<f64, u8>),
            split,
        )
    }

    /// A float64 array that must be present (split along its first axis when `split`).
    fn require_f64(&mut self, name: &str, what: &str, split: bool) -> Result<Array<f64>> {
        match self.f64_array(name, split)? {
            Some(a) => Ok(a),
            None => Err(Error::format(
                &self.file,
                format!("missing array `{name}` ({}; expected {what})", self.found()),
            )),
        }
    }

    /// A float64 scalar (shape `()` or `(1,)`).
    fn scalar(&mut self, name: &str, what: &str, required: bool) -> Result<Option<f64>> {
        let array = if required {
            Some(self.require_f64(name, what, false)?)
        } else {
            self.f64_array(name, false)?
        };
        match array {
            None => Ok(None),
            Some(a) if a.len() == 1 && a.shape.len() <= 1 => Ok(a.into_values().pop()),
            Some(a) => Err(Error::format(
                &self.file,
                format!(
                    "array `{name}` has shape {}, expected a scalar",
                    shape_text(&a.shape)
                ),
            )),
        }
    }

    /// A 0/1 flag vector stored as bool or any integer dtype.
    fn flags(&mut self, name: &str) -> Result<Option<Array<bool>>> {
        const EXPECTED: &str = "uint8 (or bool / another integer type)";
        let (char, size) = {
            let Some((_, header, _)) = open_entry(&mut self.npz, &self.file, name)? else {
                return Ok(None);
            };
            match header.dtype() {
                DType::Plain(ts) => (ts.type_char(), ts.size_field()),
                other => {
                    return Err(Error::format(
                        &self.file,
                        format!(
                            "array `{name}` has dtype {}, expected {EXPECTED}",
                            dtype_name(&other)
                        ),
                    ))
                }
            }
        };
        let ints: Option<Array<i128>> = match (char, size) {
            (TypeChar::Bool, 1) => self
                .read::<bool>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, |v| v as i128)),
            (TypeChar::Uint, 1) => self
                .read::<u8>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, i128::from)),
            (TypeChar::Uint, 2) => self
                .read::<u16>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, i128::from)),
            (TypeChar::Uint, 4) => self
                .read::<u32>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, i128::from)),
            (TypeChar::Uint, 8) => self
                .read::<u64>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, i128::from)),
            (TypeChar::Int, 1) => self
                .read::<i8>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, i128::from)),
            (TypeChar::Int, 2) => self
                .read::<i16>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, i128::from)),
            (TypeChar::Int, 4) => self
                .read::<i32>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, i128::from)),
            (TypeChar::Int, 8) => self
                .read::<i64>(name, EXPECTED, |_| true, None, false)?
                .map(|a| widen(a, i128::from)),
            _ => {
                let found =
                    type_name(char, size).unwrap_or_else(|| format!("{}{size}", char.to_str()));
                return Err(Error::format(
                    &self.file,
                    format!("array `{name}` has dtype {found}, expected {EXPECTED}"),
                ));
            }
        };
        let Some(ints) = ints else { return Ok(None) };
        let shape = ints.shape.clone();
        let values = ints.into_values();
        let mut data = Vec::with_capacity(values.len());
        for (i, &v) in values.iter().enumerate() {
            match v {
                0 => data.push(false),
                1 => data.push(true),
                _ => {
                    return Err(Error::format(
                        &self.file,
                        format!(
                        "array `{name}`[{i}] = {v}, expected 0 (forced run) or 1 (free response)"
                    ),
                    ))
                }
            }
        }
        Ok(Some(Array {
            shape,
            slabs: vec![data],
        }))
    }
}

/// The entry of array `name`, read up to its `.npy` header, with the header and the number of
/// payload bytes after it; `None` when the archive has no such array.
fn open_entry<'a, R: Read + Seek>(
    npz: &'a mut NpzArchive<R>,
    file: &str,
    name: &str,
) -> Result<Option<(ZipFile<'a>, NpyHeader, u64)>> {
    let mut entry = match npz
        .zip_archive()
        .by_name(&npyz::npz::file_name_from_array_name(name))
    {
        Ok(entry) => entry,
        Err(ZipError::FileNotFound) => return Ok(None),
        Err(e) => return Err(corrupt(file, name, &e)),
    };
    // At most three copies: the raw bytes (off the fast path), the values, and what is built
    // from them.
    crate::limits::check(
        &format!(
            "{file}: reading array `{name}` ({} uncompressed)",
            crate::limits::bytes_text(entry.size())
        ),
        entry.size().saturating_mul(3),
    )?;
    let size = entry.size();
    let mut stream = (&mut entry).take(size);
    let header = NpyHeader::from_reader(&mut stream).map_err(|e| corrupt(file, name, &e))?;
    let payload = stream.limit();
    Ok(Some((entry, header, payload)))
}

/// The error of an array whose entry or `.npy` bytes cannot be read.
fn corrupt(file: &str, name: &str, e: &dyn std::fmt::Display) -> Error {
    Error::format(
        file,
        format!("array `{name}` cannot be read (truncated or corrupt: {e})"),
    )
}

fn widen<T: Copy>(a: Array<T>, f: impl Fn(T) -> i128) -> Array<i128> {
    let shape = a.shape.clone();
    Array {
        shape,
        slabs: vec![a.into_values().into_iter().map(f).collect()],
    }
}

fn type_name(char: TypeChar, size: u64) -> Option<String> {
    let bits = size * 8;
    Some(match char {
        TypeChar::Float => format!("float{bits}"),
        TypeChar::Int => format!("int{bits}"),
        TypeChar::Uint => format!("uint{bits}"),
        TypeChar::Complex => format!("complex{bits}"),
        TypeChar::Bool => "bool".to_string(),
        _ => return None,
    })
}

fn dtype_name(dtype: &DType) -> String {
    match dtype {
        DType::Plain(ts) => type_name(ts.type_char(), ts.size_field())
            .map(|n| format!("{n} ({ts})"))
            .unwrap_or_else(|| ts.to_string()),
        other => format!("{} (structured)", other.descr()),
    }
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Reorders Fortran-order (first index fastest) data into C order (last index fastest).
fn fortran_to_c<T: Copy>(shape: &[usize], data: &[T]) -> Vec<T> {
    let mut fortran_stride = vec![1usize; shape.len()];
    for j in 1..shape.len() {
        fortran_stride[j] = fortran_stride[j - 1] * shape[j - 1];
    }
    let mut index = vec![0usize; shape.len()];
    let mut out = Vec::with_capacity(data.len());
    for _ in 0..data.len() {
        let at: usize = index.iter().zip(&fortran_stride).map(|(i, s)| i * s).sum();
        out.push(data[at]);
        for j in (0..shape.len()).rev() {
            index[j] += 1;
            if index[j] < shape[j] {
                break;
            }
            index[j] = 0;
        }
    }
    out
}

const DATASET_ARRAYS: &str = "a dataset with x (L, N+1, p), u (L, N, q) and dt";
const MODEL_ARRAYS: &str = "a model with a (N, p, p), b (N, p, q) and dt";

/// Reads a dataset archive; every problem is reported with the file, array and index.
pub fn read_dataset(path: &Path) -> Result<Dataset> {
    read_samples(path, "x", DATASET_ARRAYS)
}

/// Reads a dataset of measured outputs: `y` (L, N+1, ny) in place of the states, `u`, `dt`
/// (as Output-COSMIC takes them; the dataset's "states" are the outputs).
pub fn read_outputs(path: &Path) -> Result<Dataset> {
    read_samples(path, "y", OUTPUT_ARRAYS)
}

const OUTPUT_ARRAYS: &str = "outputs y (L, N+1, ny), inputs u (L, N, q) and dt";

/// A dataset whose sampled array (`x` or `y`) is `key`; `expected` describes the file.
fn read_samples(path: &Path, key: &str, expected: &str) -> Result<Dataset> {
    let mut ar = Archive::open(path)?;
    if !ar.has(key) && ar.has("a") && ar.has("b") {
        return Err(Error::format(
            &ar.file,
            format!(
                "missing array `{key}` ({}): this looks like a model file, expected {expected}",
                ar.found()
            ),
        ));
    }
    let x = ar.require_f64(key, expected, true)?;
    let u = ar.require_f64("u", expected, true)?;
    let Layout {
        n,
        p,
        q,
        dt,
        t0,
        free,
        ..
    } = ar.layout(key, expected, &x.shape, &u.shape)?;
    // C-order (L, N+1, p) slabs are the column-major p x (N+1) matrices of the trajectories.
    let trajectories = x
        .slabs
        .into_iter()
        .zip(u.slabs)
        .zip(free)
        .map(|((x, u), free)| {
            (
                DMatrix::from_vec(p, n + 1, x),
                DMatrix::from_vec(q, n, u),
                free,
            )
        });
    Dataset::from_parts(trajectories, dt, t0).map_err(|e| Error::data(ar.file, e))
}

/// What a dataset archive holds beside its samples: their sizes (L runs of N steps, p states,
/// q inputs), the sample and start times and the free-response flags.
struct Layout {
    l: usize,
    n: usize,
    p: usize,
    q: usize,
    dt: f64,
    t0: f64,
    free: Vec<bool>,
}

impl<R: Read + Seek> Archive<R> {
    /// The layout of a dataset whose samples `key` and inputs `u` have the given shapes: reads
    /// `dt`, `t0` and `free` and checks them and the shapes against each other.
    fn layout(
        &mut self,
        key: &str,
        expected: &str,
        x_shape: &[usize],
        u_shape: &[usize],
    ) -> Result<Layout> {
        let dt = self.scalar("dt", expected, true)?.unwrap_or_default();
        let t0 = self.scalar("t0", expected, false)?.unwrap_or(0.0);
        let file = &self.file;
        let [l, n1, p] = x_shape[..] else {
            return Err(Error::format(
                file,
                format!(
                    "array `{key}` has shape {}, expected 3 dimensions (L, N+1, p)",
                    shape_text(x_shape)
                ),
            ));
        };
        if l == 0 || n1 < 2 || p == 0 {
            return Err(Error::format(
                file,
                format!(
                    "array `{key}` has shape {}, expected (L, N+1, p) with L >= 1, N >= 1, p >= 1",
                    shape_text(x_shape)
                ),
            ));
        }
        let n = n1 - 1;
        let [lu, nu, q] = u_shape[..] else {
            return Err(Error::format(
                file,
                format!(
                    "array `u` has shape {}, expected 3 dimensions (L, N, q) = ({l}, {n}, q)",
                    shape_text(u_shape)
                ),
            ));
        };
        if lu != l || nu != n {
            return Err(Error::format(
                file,
                format!(
                    "array `u` has shape {} but `{key}` has shape {}: expected ({l}, {n}, q)",
                    shape_text(u_shape),
                    shape_text(x_shape)
                ),
            ));
        }
        let free = match self.flags("free")? {
            None => vec![false; l],
            Some(f) if f.shape == [l] => f.into_values(),
            Some(f) => {
                return Err(Error::format(
                    &self.file,
                    format!(
                        "array `free` has shape {}, expected ({l},) (one flag per trajectory)",
                        shape_text(&f.shape)
                    ),
                ))
            }
        };
        Ok(Layout {
            l,
            n,
            p,
            q,
            dt,
            t0,
            free,
        })
    }
}

/// Reads a model archive.
pub fn read_model(path: &Path) -> Result<LtvModel> {
    let mut ar = Archive::open(path)?;
    if !ar.has("a") && ar.has("x") && ar.has("u") {
        return Err(Error::format(
            &ar.file,
            format!(
                "missing array `a` ({}): this looks like a dataset file, expected {MODEL_ARRAYS}",
                ar.found()
            ),
        ));
    }
    let a = ar.require_f64("a", MODEL_ARRAYS, false)?;
    let b = ar.require_f64("b", MODEL_ARRAYS, false)?;
    let dt = ar.scalar("dt", MODEL_ARRAYS, true)?.unwrap_or_default();
    let file = ar.file.clone();
    let (n, p) = match a.shape[..] {
        [n, p, p2] if p == p2 && n >= 1 && p >= 1 => (n, p),
        _ => {
            return Err(Error::format(
                &file,
                format!(
                    "array `a` has shape {}, expected (N, p, p) with N >= 1, p >= 1",
                    shape_text(&a.shape)
                ),
            ))
        }
    };
    let q = match b.shape[..] {
        [nb, pb, q] if nb == n && pb == p => q,
        _ => {
            return Err(Error::format(
                &file,
                format!(
                    "array `b` has shape {} but `a` has shape {}: expected ({n}, {p}, q)",
                    shape_text(&b.shape),
                    shape_text(&a.shape)
                ),
            ))
        }
    };
    LtvModel::from_row_major(&a.into_values(), &b.into_values(), p, q, dt)
        .map_err(|e| Error::data(file, e))
}

/// The `.npy` header of a float64 array in C order, as npyz writes it: version 1.0, padded
/// with spaces and a newline to a multiple of 64 bytes.
fn f64_header(shape: &[usize]) -> Vec<u8> {
    let mut dict = String::from("{'descr': '<f8', 'fortran_order': False, 'shape': (");
    for s in shape {
        dict.push_str(&format!("{s}, "));
    }
    dict.push_str("), }");
    const PREAMBLE: usize = 10;
    let padding = 63 - (dict.len() + PREAMBLE) % 64;
    let mut header = Vec::with_capacity(PREAMBLE + dict.len() + padding + 1);
    header.extend_from_slice(b"\x93NUMPY\x01\x00");
    let text_len = u16::try_from(dict.len() + padding + 1).expect("a short shape");
    header.extend_from_slice(&text_len.to_le_bytes());
    header.extend_from_slice(dict.as_bytes());
    header.resize(header.len() + padding, b' ');
    header.push(b'\n');
    header
}

/// Little-endian float64 values written through a small buffer: the archive sees large writes,
/// and no copy of a whole array is made.
struct Chunked<'w, W: Write> {
    out: &'w mut W,
    chunk: Vec<u8>,
    /// Bytes of `chunk` filled.
    filled: usize,
}

impl<'w, W: Write> Chunked<'w, W> {
    /// Bytes per write; a multiple of 8.
    const CHUNK: usize = 1 << 16;

    fn new(out: &'w mut W) -> Self {
        let chunk = vec![0; Self::CHUNK];
        Chunked {
            out,
            chunk,
            filled: 0,
        }
    }

    fn push(&mut self, values: &[f64]) -> std::io::Result<()> {
        let mut rest = values;
        while !rest.is_empty() {
            let room = (Self::CHUNK - self.filled) / 8;
            let (now, later) = rest.split_at(room.min(rest.len()));
            let free = self.chunk[self.filled..].chunks_exact_mut(8);
            for (bytes, v) in free.zip(now) {
                bytes.copy_from_slice(&v.to_le_bytes());
            }
            self.filled += 8 * now.len();
            if self.filled == Self::CHUNK {
                self.out.write_all(&self.chunk)?;
                self.filled = 0;
            }
            rest = later;
        }
        Ok(())
    }

    fn finish(self) -> std::io::Result<()> {
        self.out.write_all(&self.chunk[..self.filled])
    }
}

/// Writes the values little-endian.
fn write_f64_values(
    out: &mut impl Write,
    values: impl IntoIterator<Item = f64>,
) -> std::io::Result<()> {
    let mut chunked = Chunked::new(out);
    let mut batch = Vec::with_capacity(BATCH);
    for v in values {
        batch.push(v);
        if batch.len() == BATCH {
            chunked.push(&batch)?;
            batch.clear();
        }
    }
    chunked.push(&batch)?;
    chunked.finish()
}

/// Values gathered before they go to the write buffer.
const BATCH: usize = 4096;

/// Writes column-major `rows x cols` blocks, one after another, in C order (each block row by
/// row): the model's `A(k)` and `B(k)` as its arrays hold them, with no transposed copy of
/// the whole array.
fn write_row_major(
    out: &mut impl Write,
    blocks: &[f64],
    rows: usize,
    cols: usize,
) -> std::io::Result<()> {
    let size = rows * cols;
    if size == 0 {
        return Ok(());
    }
    let mut chunked = Chunked::new(out);
    let mut batch = vec![0.0; BATCH.max(size) / size * size];
    for group in blocks.chunks(batch.len()) {
        let batch = &mut batch[..group.len()];
        for (block, rows_first) in group.chunks_exact(size).zip(batch.chunks_exact_mut(size)) {
            for i in 0..rows {
                for j in 0..cols {
                    rows_first[i * cols + j] = block[j * rows + i];
                }
            }
        }
        chunked.push(batch)?;
    }
    chunked.finish()
}

/// Starts the entry of float64 array `name` (C order, `shape`), its `.npy` header written.
fn start_f64<'a, W: Write + Seek>(
    npz: &'a mut NpzWriter<W>,
    name: &str,
    shape: &[usize],
) -> std::io::Result<&'a mut npyz::zip::ZipWriter<W>> {
    let header = f64_header(shape);
    let count: usize = shape.iter().product();
    let zip = start_entry(npz, name, header.len() + 8 * count)?;
    zip.write_all(&header)?;
    Ok(zip)
}

/// Stores float64 array `name` (C order) in the archive.
fn put_f64<W: Write + Seek>(
    npz: &mut NpzWriter<W>,
    name: &str,
    shape: &[usize],
    values: impl IntoIterator<Item = f64>,
) -> std::io::Result<()> {
    write_f64_values(start_f64(npz, name, shape)?, values)
}

/// Stores uint8 array `name` in the archive (npyz's encoding).
fn put_u8<W: Write + Seek>(
    npz: &mut NpzWriter<W>,
    name: &str,
    shape: &[usize],
    values: impl IntoIterator<Item = u8>,
) -> std::io::Result<()> {
    let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    let mut bytes = Vec::new();
    let mut w = npyz::WriteOptions::<u8>::new()
        .default_dtype()
        .shape(&shape)
        .writer(&mut bytes)
        .begin_nd()?;
    w.extend(values)?;
    w.finish()?;
    start_entry(npz, name, bytes.len())?.write_all(&bytes)
}

/// Where every entry's `.npy` bytes start in the archives written here (padded by a zip extra
/// field): the `.npy` header is a multiple of 64 bytes too, so each payload is 64-byte aligned
/// in the file and a reader that maps the file can borrow the values in place.
pub const ENTRY_ALIGNMENT: u16 = 64;

/// Starts the uncompressed entry of array `name`, `size` bytes long, at [`ENTRY_ALIGNMENT`].
fn start_entry<'a, W: Write + Seek>(
    npz: &'a mut NpzWriter<W>,
    name: &str,
    size: usize,
) -> std::io::Result<&'a mut npyz::zip::ZipWriter<W>> {
    // A fixed timestamp (1980-01-01, the zip epoch) makes equal data give byte-identical files.
    let options = FileOptions::default()
        .compression_method(CompressionMethod::Stored)
        .last_modified_time(npyz::zip::DateTime::default())
        .large_file(size as u64 >= u64::from(u32::MAX) / 2);
    let zip = npz.zip_writer();
    let name = npyz::npz::file_name_from_array_name(name);
    zip.start_file_aligned(name, options, ENTRY_ALIGNMENT)
        .map_err(std::io::Error::other)?;
    Ok(zip)
}

fn write_archive<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut NpzWriter<&mut BufWriter<File>>) -> std::io::Result<()>,
{
    write_atomically(path, |out| {
        let mut npz = NpzWriter::new(out);
        let shown = path.display();
        fill(&mut npz).map_err(|e| Error::io(&shown, "write failed", e))?;
        npz.zip_writer()
            .finish()
            .map(|_| ())
            .map_err(|e| Error::io(&shown, "write failed", std::io::Error::other(e)))
    })
}

/// Writes a dataset archive. NPZ arrays are rectangular, so every trajectory must have the same
/// length (CSV holds ragged data).
pub fn write_dataset(path: &Path, data: &Dataset) -> Result<()> {
    write_dataset_with(path, data, &[])
}

/// An extra float64 array stored beside a dataset: name, shape (C order), values.
pub type ExtraArray<'a> = (&'a str, Vec<usize>, Vec<f64>);

/// As [`write_dataset`], plus extra float64 arrays (which dataset readers ignore).
pub fn write_dataset_with(path: &Path, data: &Dataset, extras: &[ExtraArray<'_>]) -> Result<()> {
    for (name, shape, values) in extras {
        if ["x", "u", "dt", "t0", "free"].contains(name)
            || shape.iter().product::<usize>() != values.len()
        {
            return Err(Error::path(
                path.display(),
                format!(
                    "extra array `{name}` clashes with a dataset array or does not match its shape"
                ),
            ));
        }
    }
    let shown = path.display();
    let n = data.horizon();
    if let Some((l, t)) = data
        .trajectories()
        .iter()
        .enumerate()
        .find(|(_, t)| t.len() != n)
    {
        return Err(Error::format(&shown, format!(
            ".npz needs equal-length trajectories, but trajectory {l} has {} steps and the longest {n}; write .csv for ragged data",
            t.len()
        )));
    }
    let (l, p, q) = (data.len(), data.n_states(), data.n_inputs());
    let any_free = data.trajectories().iter().any(|t| t.is_free());
    write_archive(path, |npz| {
        let trajectories = data.trajectories().iter();
        let x = trajectories.clone().flat_map(|t| t.x().iter().copied());
        put_f64(npz, "x", &[l, n + 1, p], x)?;
        let u = trajectories.clone().flat_map(|t| t.u().iter().copied());
        put_f64(npz, "u", &[l, n, q], u)?;
        put_f64(npz, "dt", &[], [data.dt()])?;
        if data.t0() != 0.0 {
            put_f64(npz, "t0", &[], [data.t0()])?;
        }
        if any_free {
            let free = trajectories.map(|t| u8::from(t.is_free()));
            put_u8(npz, "free", &[l], free)?;
        }
        for (name, shape, values) in extras {
            put_f64(npz, name, shape, values.iter().copied())?;
        }
        Ok(())
    })
}

/// Writes a model archive.
pub fn write_model(path: &Path, model: &LtvModel) -> Result<()> {
    write_model_with(path, model, &[])
}

/// As [`write_model`], plus extra float64 arrays (which model readers ignore), e.g. COSMIC's
/// `a_std` and `b_std`.
pub fn write_model_with(path: &Path, model: &LtvModel, extras: &[ExtraArray<'_>]) -> Result<()> {
    let (n, p, q) = (model.horizon(), model.n_states(), model.n_inputs());
    write_archive(path, |npz| {
        write_row_major(start_f64(npz, "a", &[n, p, p])?, model.a_flat(), p, p)?;
        write_row_major(start_f64(npz, "b", &[n, p, q])?, model.b_flat(), p, q)?;
        put_f64(npz, "dt", &[], [model.dt()])?;
        for (name, shape, values) in extras {
            put_f64(npz, name, shape, values.iter().copied())?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// npyz's own encoding of a float64 array, the reference for [`f64_header`] and
    /// [`write_f64_values`].
    fn npyz_f64(shape: &[usize], values: &[f64]) -> Vec<u8> {
        let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
        let mut bytes = Vec::new();
        let mut w = npyz::WriteOptions::<f64>::new()
            .default_dtype()
            .shape(&shape)
            .writer(&mut bytes)
            .begin_nd()
            .unwrap();
        w.extend(values.iter().copied()).unwrap();
        w.finish().unwrap();
        bytes
    }

    #[test]
    fn float64_arrays_are_encoded_as_npyz_encodes_them() {
        let special = [
            0.0,
            -0.0,
            1.5,
            -2.25e-300,
            f64::INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
        ];
        // 8192 values fill the write buffer exactly.
        let shapes: [&[usize]; 9] = [
            &[],
            &[0],
            &[1],
            &[7],
            &[8192],
            &[3, 5],
            &[2, 3, 4],
            &[100_000, 2, 2],
            &[12_345_678_901, 0, 3],
        ];
        for shape in shapes {
            let count: usize = shape.iter().product();
            let values: Vec<f64> = (0..count)
                .map(|i| special[i % special.len()] * (1.0 + i as f64))
                .collect();
            let mut ours = f64_header(shape);
            write_f64_values(&mut ours, values.iter().copied()).unwrap();
            assert_eq!(ours, npyz_f64(shape, &values), "shape {shape:?}");
            assert_eq!(
                (ours.len() - 8 * count) % 64,
                0,
                "header of shape {shape:?}"
            );
        }
    }

    #[test]
    fn model_blocks_are_written_in_the_order_of_the_row_major_copies() {
        // 5000 steps of A fill the write buffer more than twice.
        for (n, p, q) in [
            (1, 1, 1),
            (3, 2, 1),
            (4, 3, 2),
            (2, 2, 0),
            (5, 1, 4),
            (5000, 2, 1),
        ] {
            let a: Vec<f64> = (0..n * p * p).map(|v| v as f64 + 0.5).collect();
            let b: Vec<f64> = (0..n * p * q).map(|v| -(v as f64) - 0.25).collect();
            let model = LtvModel::from_flat(a, b, p, q, 0.1).unwrap();
            let (mut a_rows, mut b_rows) = (Vec::new(), Vec::new());
            write_row_major(&mut a_rows, model.a_flat(), p, p).unwrap();
            write_row_major(&mut b_rows, model.b_flat(), p, q).unwrap();
            let mut a_copy = Vec::new();
            write_f64_values(&mut a_copy, model.a_row_major()).unwrap();
            let mut b_copy = Vec::new();
            write_f64_values(&mut b_copy, model.b_row_major()).unwrap();
            assert_eq!(a_rows, a_copy, "A, shape {:?}", (n, p, q));
            assert_eq!(b_rows, b_copy, "B, shape {:?}", (n, p, q));
        }
    }

    #[test]
    fn every_payload_written_is_aligned_in_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.npz");
        let model = LtvModel::from_flat(vec![0.5; 3 * 4], vec![1.0; 3 * 2], 2, 1, 0.1).unwrap();
        let extras = [("cost", vec![3], vec![1.0, 2.0, 3.0])];
        write_model_with(&path, &model, &extras).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let mut zip = npyz::zip::ZipArchive::new(std::io::Cursor::new(&bytes)).unwrap();
        for i in 0..zip.len() {
            let entry = zip.by_index(i).unwrap();
            let start = entry.data_start() as usize;
            let header_len = u16::from_le_bytes([bytes[start + 8], bytes[start + 9]]) as usize;
            let payload = start + 10 + header_len;
            assert_eq!(
                payload % usize::from(ENTRY_ALIGNMENT),
                0,
                "{}",
                entry.name()
            );
        }
        assert_eq!(read_model(&path).unwrap(), model);
    }
}
