//! Every method's memory estimate against what its fit really allocates: a counting allocator
//! records the peak above the data while one fit runs on one thread, on random shapes. The
//! estimate must bound the peak and stay within 8x of it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use ltvkit::data::Dataset;
use ltvkit::identify::{CosmicIo, DataShape, Method, Registry, Training, Tvera, Tvokid};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Counting;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let now = NOW.fetch_add(layout.size(), Ordering::SeqCst) + layout.size();
        PEAK.fetch_max(now, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        NOW.fetch_sub(layout.size(), Ordering::SeqCst);
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// `forced` runs from rest with distinct inputs and `free` responses with u = 0.
fn ensemble(
    rng: &mut ChaCha8Rng,
    n: usize,
    forced: usize,
    free: usize,
    p: usize,
    q: usize,
) -> Dataset {
    let runs = (0..forced + free).map(|l| {
        let is_free = l >= forced;
        let phase: f64 = rng.random_range(0.0..6.0);
        let x = DMatrix::from_fn(p, n + 1, |i, k| {
            if k == 0 && !is_free {
                0.0
            } else {
                ((i + 1) as f64 * 0.05 * k as f64 + phase).sin()
            }
        });
        let u = DMatrix::from_fn(q, n, |j, k| {
            if is_free {
                0.0
            } else {
                ((j + 2) as f64 * 0.07 * k as f64 + 3.0 * phase).cos()
            }
        });
        (x, u, is_free)
    });
    Dataset::from_parts(runs, 0.01, 0.0).unwrap()
}

#[test]
fn every_estimate_bounds_the_peak_allocation_of_its_fit() {
    let registry = Registry::builtin();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let drawn: Vec<(usize, usize, usize)> = (0..5)
        .map(|_| {
            (
                rng.random_range(100..400),
                rng.random_range(1..6),
                rng.random_range(1..3),
            )
        })
        .collect();
    // The paper's shape among them.
    for (n, p, q) in drawn.into_iter().chain([(1000, 2, 1)]) {
        let data = ensemble(&mut rng, n, 14 * q + 8, 8, p, q);
        let data = data.view();
        let shape = DataShape::of(&data);
        for name in registry.names() {
            let method = registry.get(name).unwrap();
            let mut params = method.default_params();
            if [Tvera::NAME, Tvokid::NAME].contains(&name) {
                // The smallest Hankel matrix that can have rank p, so that the runs suffice.
                let size = p.div_ceil(q).max(4);
                params["future_steps"] = size.into();
                params["past_steps"] = size.into();
            }
            if name == CosmicIo::NAME {
                // Every state measured: the states are the outputs' least squares.
                let h: Vec<Vec<f64>> = (0..p)
                    .map(|i| (0..p).map(|j| f64::from(u8::from(i == j))).collect())
                    .collect();
                params["h"] = h.into();
            }
            let estimate = method.working_bytes(&params, None, shape).unwrap();
            let base = NOW.load(Ordering::SeqCst);
            PEAK.store(base, Ordering::SeqCst);
            let fit = pool.install(|| method.fit(&params, Training::Data(&data)));
            let peak = (PEAK.load(Ordering::SeqCst) - base) as u64;
            assert!(fit.is_ok(), "{name} on {shape:?}: {:?}", fit.err());
            drop(fit);
            assert!(
                peak <= estimate && estimate <= 8 * peak,
                "{name} on {shape:?}: peak {peak} bytes, estimate {estimate}"
            );
        }
    }
}
