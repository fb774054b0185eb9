//! A dataset archive fitted where it lies: the file is mapped into memory and its float64
//! samples are borrowed in place, with no copy and no freshly allocated memory for them. That
//! needs `x` and `u` stored uncompressed, little-endian, in C order and 8-byte aligned in the
//! file, as every archive ltvkit writes them ([`ENTRY_ALIGNMENT`](super::ENTRY_ALIGNMENT)).
//! Any other archive is read by [`read_dataset`](super::read_dataset), which also names any
//! problem.

use std::fs::File;
use std::io::{Cursor, Read, Seek};
use std::ops::Range;
use std::path::Path;

#[cfg(target_os = "linux")]
use memmap2::Advice;
use memmap2::Mmap;
use npyz::zip::CompressionMethod;
use npyz::{DType, Endianness, NpyHeader, Order, TypeChar};
use rayon::prelude::*;

use ltvkit::data::{DatasetView, Samples};

use super::{Archive, Layout, DATASET_ARRAYS};

/// A mapped dataset archive whose samples a [`DatasetView`] borrows.
pub struct MappedDataset {
    map: Mmap,
    /// Byte ranges of the `x` and `u` payloads in the file.
    x: Range<usize>,
    u: Range<usize>,
    layout: Layout,
}

/// Where an array's values lie in the file, its shape, and its whole entry with the CRC the
/// archive records for it.
struct InPlace {
    shape: Vec<usize>,
    bytes: Range<usize>,
    entry: Range<usize>,
    crc: u32,
}

impl InPlace {
    /// The entry's bytes in `archive` match their CRC.
    fn intact(&self, archive: &[u8]) -> bool {
        crc32(&archive[self.entry.clone()]) == self.crc
    }
}

impl MappedDataset {
    /// The dataset archive at `path`, mapped; `None` when its samples cannot be borrowed in
    /// place or when anything in it is wrong (the reader then reports it).
    pub fn open(path: &Path) -> Option<Self> {
        let file = File::open(path).ok()?;
        // SAFETY: the map is only read. Another process changing the file while it is mapped
        // would change the samples under the fit, as it would change what a reader reads.
        let map = unsafe { Mmap::map(&file) }.ok()?;
        let (x, u, layout) = {
            let mut ar = Archive::new(path.display().to_string(), Cursor::new(&map[..])).ok()?;
            let x = ar.in_place("x", &map)?;
            let u = ar.in_place("u", &map)?;
            let layout = ar.layout("x", DATASET_ARRAYS, &x.shape, &u.shape).ok()?;
            (x, u, layout)
        };
        if !layout.t0.is_finite() {
            return None;
        }
        // Every page is about to be read (the CRCs, then the fit): mapped in one call rather
        // than fault by fault, where the kernel can (Linux 5.14 on).
        #[cfg(target_os = "linux")]
        let _ = map.advise(Advice::PopulateRead);
        (x.intact(&map) && u.intact(&map)).then_some(MappedDataset {
            map,
            x: x.bytes,
            u: u.bytes,
            layout,
        })
    }

    /// The runs, their shapes checked; the fit checks their values as it reads them.
    pub fn view<'a>(&'a self) -> ltvkit::Result<DatasetView<'a>> {
        let Layout { l, n, p, q, dt, .. } = self.layout;
        // Checked aligned when the file was opened; an empty slice would fail the shapes.
        let values = |bytes: &Range<usize>| -> &'a [f64] {
            bytemuck::try_cast_slice(&self.map[bytes.clone()]).unwrap_or_default()
        };
        let (x, u) = (values(&self.x), values(&self.u));
        // Run i's samples: its slab of the (L, samples, width) array.
        let run = |values: &'a [f64], i: usize, samples: usize, width: usize| {
            let len = samples * width;
            Samples {
                values: values.get(i * len..(i + 1) * len).unwrap_or_default(),
                samples,
                width,
            }
        };
        let runs = (0..l).map(|i| (run(x, i, n + 1, p), run(u, i, n, q)));
        DatasetView::shapes_only(runs, dt)?.with_free(&self.layout.free)
    }

    /// How many runs are free responses.
    pub fn free_runs(&self) -> usize {
        self.layout.free.iter().filter(|&&free| free).count()
    }
}

impl<R: Read + Seek> Archive<R> {
    /// Where the values of float64 array `name` lie in `bytes` (the whole archive), if they can
    /// be borrowed in place: stored uncompressed, little-endian on a little-endian machine, in
    /// C order, 8-byte aligned and as long as the shape says (the CRC is left to the caller).
    fn in_place(&mut self, name: &str, bytes: &[u8]) -> Option<InPlace> {
        let entry = self
            .npz
            .zip_archive()
            .by_name(&npyz::npz::file_name_from_array_name(name))
            .ok()?;
        if entry.compression() != CompressionMethod::Stored {
            return None;
        }
        let start = usize::try_from(entry.data_start()).ok()?;
        let size = usize::try_from(entry.size()).ok()?;
        let crc = entry.crc32();
        let stored = bytes.get(start..start.checked_add(size)?)?;
        let mut rest = stored;
        let header = NpyHeader::from_reader(&mut rest).ok()?;
        let DType::Plain(ts) = header.dtype() else {
            return None;
        };
        let little_float64 = ts.type_char() == TypeChar::Float
            && ts.size_field() == 8
            && ts.endianness() == Endianness::Little
            && cfg!(target_endian = "little");
        if !little_float64 || header.order() != Order::C {
            return None;
        }
        let shape: Vec<usize> = header
            .shape()
            .iter()
            .map(|&s| usize::try_from(s).ok())
            .collect::<Option<_>>()?;
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &s| acc.checked_mul(s))?;
        let payload = start + (stored.len() - rest.len());
        let end = payload.checked_add(count.checked_mul(8)?)?;
        if end > start + size {
            return None;
        }
        bytemuck::try_cast_slice::<u8, f64>(&bytes[payload..end]).ok()?;
        Some(InPlace {
            shape,
            bytes: payload..end,
            entry: start..start + size,
            crc,
        })
    }
}

/// The CRC-32 of `bytes`, chunks hashed in parallel and combined in order.
fn crc32(bytes: &[u8]) -> u32 {
    const CHUNK: usize = 1 << 22;
    bytes
        .par_chunks(CHUNK)
        .map(|chunk| {
            let mut hasher = crc32fast::Hasher::new();
            hasher.update(chunk);
            hasher
        })
        .reduce_with(|mut first, next| {
            first.combine(&next);
            first
        })
        .unwrap_or_default()
        .finalize()
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use nalgebra::DMatrix;
    use npyz::npz::NpzWriter;
    use npyz::zip::write::FileOptions;
    use npyz::WriterBuilder;

    use ltvkit::Dataset;

    use super::*;
    use crate::npz::{f64_header, put_f64, read_dataset, write_archive, write_dataset};

    /// L runs of N steps, p states, q inputs, every third run from the second a free response
    /// when `free`; distinct values, every one exactly representable.
    fn dataset(l: usize, n: usize, p: usize, q: usize, free: bool) -> Dataset {
        let parts = (0..l).map(|r| {
            let x = DMatrix::from_fn(p, n + 1, |i, k| (r * 1000 + k * 10 + i) as f64 * 0.25);
            let u = DMatrix::from_fn(q, n, |j, k| -((r * 1000 + k * 10 + j) as f64) * 0.5);
            (x, u, free && r % 3 == 1)
        });
        Dataset::from_parts(parts, 0.05, 0.0).unwrap()
    }

    /// The same arrays as `data`, written by npyz with `options` (as numpy writes them: the
    /// payloads where the zip headers leave them, unaligned).
    fn write_with_npyz(path: &Path, data: &Dataset, options: FileOptions) {
        let (l, n, p, q) = (data.len(), data.horizon(), data.n_states(), data.n_inputs());
        let runs = data.trajectories();
        let x: Vec<f64> = runs.iter().flat_map(|t| t.x().iter().copied()).collect();
        let u: Vec<f64> = runs.iter().flat_map(|t| t.u().iter().copied()).collect();
        let mut npz = NpzWriter::create(path).unwrap();
        for (name, shape, values) in [
            ("x", vec![l, n + 1, p], x),
            ("u", vec![l, n, q], u),
            ("dt", vec![], vec![data.dt()]),
        ] {
            let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
            let mut w = npz
                .array::<f64>(name, options)
                .unwrap()
                .default_dtype()
                .shape(&shape)
                .begin_nd()
                .unwrap();
            w.extend(values).unwrap();
            w.finish().unwrap();
        }
        npz.zip_writer().finish().unwrap().flush().unwrap();
    }

    #[test]
    fn written_archives_are_borrowed_in_place_bitwise() {
        let dir = tempfile::tempdir().unwrap();
        for (l, n, p, q) in [(1, 1, 1, 1), (3, 7, 2, 1), (4, 50, 3, 2), (2, 5, 2, 0)] {
            let data = dataset(l, n, p, q, true);
            let path = dir.path().join(format!("d{l}{n}{p}{q}.npz"));
            write_dataset(&path, &data).unwrap();
            let mapped = MappedDataset::open(&path).expect("an archive written here maps");
            let view = mapped.view().unwrap();
            assert_eq!((view.len(), view.dt()), (l, data.dt()));
            for (run, t) in view.trajectories().iter().zip(data.trajectories()) {
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(run.states()), bits(t.x().as_slice()));
                assert_eq!(bits(run.inputs()), bits(t.u().as_slice()));
                assert_eq!((run.len(), run.n_states()), (n, p));
            }
            let free = data.trajectories().iter().filter(|t| t.is_free()).count();
            assert_eq!(mapped.free_runs(), free);
        }
    }

    #[test]
    fn archives_that_cannot_be_borrowed_are_left_to_the_reader() {
        let dir = tempfile::tempdir().unwrap();
        let data = dataset(3, 20, 2, 1, false);
        let stored = dir.path().join("numpy_like.npz");
        write_with_npyz(&stored, &data, FileOptions::default());
        assert!(MappedDataset::open(&stored).is_none(), "unaligned payloads");
        assert_eq!(read_dataset(&stored).unwrap(), data);
        let deflated = dir.path().join("compressed.npz");
        let options =
            FileOptions::default().compression_method(npyz::zip::CompressionMethod::Deflated);
        write_with_npyz(&deflated, &data, options);
        assert!(MappedDataset::open(&deflated).is_none(), "compressed");
        assert_eq!(read_dataset(&deflated).unwrap(), data);

        // A changed payload byte fails the CRC: not mapped, and the reader names the array.
        let good = dir.path().join("good.npz");
        write_dataset(&good, &data).unwrap();
        let mut bytes = std::fs::read(&good).unwrap();
        let x_entry = npyz::zip::ZipArchive::new(Cursor::new(&bytes))
            .unwrap()
            .by_name("x.npy")
            .unwrap()
            .data_start() as usize;
        let x_payload = x_entry + f64_header(&[3, 21, 2]).len();
        bytes[x_payload + 8] ^= 1; // the second value of `x`
        let damaged = dir.path().join("damaged.npz");
        std::fs::write(&damaged, &bytes).unwrap();
        assert!(MappedDataset::open(&damaged).is_none(), "CRC mismatch");
        let e = read_dataset(&damaged).unwrap_err().to_string();
        assert!(e.contains("array `x`"), "{e}");

        for missing in ["nothing.npz", "not_an_archive.npz"] {
            let path = dir.path().join(missing);
            if missing == "not_an_archive.npz" {
                std::fs::write(&path, "x,u\n1,2\n").unwrap();
            }
            assert!(MappedDataset::open(&path).is_none(), "{missing}");
        }
    }

    #[test]
    fn crc_of_chunks_combined_is_the_crc_of_the_whole() {
        let bytes: Vec<u8> = (0..(9u64 << 20) + 13)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for len in [0, 1, 1 << 22, (1 << 22) + 1, bytes.len()] {
            assert_eq!(
                crc32(&bytes[..len]),
                crc32fast::hash(&bytes[..len]),
                "{len} bytes"
            );
        }
    }

    #[test]
    fn a_mapped_non_finite_sample_is_named_by_the_fit_as_the_reader_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nan.npz");
        let (l, n, p, q) = (2, 40, 2, 1);
        let mut x: Vec<f64> = (0..l * (n + 1) * p)
            .map(|v| (v as f64 * 0.37).sin())
            .collect();
        let u: Vec<f64> = (0..l * n * q).map(|v| (v as f64 * 0.91).cos()).collect();
        x[(n + 1) * p + 3 * p + 1] = f64::NAN; // run 1, step 3, second state
        write_archive(&path, |npz| {
            put_f64(npz, "x", &[l, n + 1, p], x)?;
            put_f64(npz, "u", &[l, n, q], u)?;
            put_f64(npz, "dt", &[], [0.1])
        })
        .unwrap();
        let mapped = MappedDataset::open(&path).expect("aligned, so mapped");
        use ltvkit::identify::Method;
        let fitted = ltvkit::identify::Cosmic::new(1e-3)
            .unwrap()
            .fit(&mapped.view().unwrap())
            .unwrap_err()
            .to_string();
        let read = read_dataset(&path).unwrap_err().to_string();
        assert!(fitted.contains("trajectory 1, step 3, x2"), "{fitted}");
        assert!(read.ends_with(&fitted), "{read} / {fitted}");
    }

    proptest::proptest! {
        /// Damaged archives (flipped bytes, cut short) never panic the mapped reader, and where
        /// both it and the reader take one, they see the same samples.
        #[test]
        fn damaged_archives_are_refused_or_read_as_the_reader_reads_them(
            flips in proptest::collection::vec((0usize..4096, 1u8..=255), 0..4),
            cut in proptest::option::of(0usize..4096),
        ) {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("damaged.npz");
            write_dataset(&path, &dataset(3, 12, 2, 1, true)).unwrap();
            let mut bytes = std::fs::read(&path).unwrap();
            for &(at, bits) in &flips {
                let at = at % bytes.len();
                bytes[at] ^= bits;
            }
            if let Some(cut) = cut {
                bytes.truncate(cut % (bytes.len() + 1));
            }
            std::fs::write(&path, &bytes).unwrap();
            let read = read_dataset(&path);
            if let Some(mapped) = MappedDataset::open(&path) {
                if let (Ok(view), Ok(read)) = (mapped.view(), read) {
                    proptest::prop_assert_eq!(view.len(), read.len());
                    for (run, t) in view.trajectories().iter().zip(read.trajectories()) {
                        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        proptest::prop_assert_eq!(bits(run.states()), bits(t.x().as_slice()));
                        proptest::prop_assert_eq!(bits(run.inputs()), bits(t.u().as_slice()));
                    }
                }
            }
        }
    }
}
