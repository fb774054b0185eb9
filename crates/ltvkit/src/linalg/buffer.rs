//! Large zeroed buffers that ask the OS for transparent huge pages.
//!
//! A fresh buffer is faulted in page by page on first touch, one fault (on a virtual machine often
//! a hypervisor exit) every 4 KiB, which for COSMIC's long horizons can cost more than the
//! arithmetic (`benches/cosmic.rs` has the figures). Linux backs memory advised `MADV_HUGEPAGE` with
//! 2 MiB pages where it can (the default `transparent_hugepage=madvise` setting honours the
//! hint), 512 times fewer faults. The hint never changes the contents; where it is unsupported
//! or refused, the buffer is simply backed by ordinary pages.

/// Size of a transparent huge page on x86-64 and (with 4 KiB base pages) aarch64.
const HUGE_PAGE: usize = 2 << 20;

/// `vec![T::default(); len]` (a zeroed allocation for numbers: the allocator hands out fresh
/// zero pages without a pass over them), with the huge-page hint on every 2 MiB-aligned part
/// of it before anything touches it.
pub(crate) fn zeroed<T: Clone + Default>(len: usize) -> Vec<T> {
    let buffer = vec![T::default(); len];
    advise_huge_pages(&buffer);
    buffer
}

#[cfg(target_os = "linux")]
fn advise_huge_pages<T>(buffer: &[T]) {
    let start = buffer.as_ptr() as usize;
    let end = start + std::mem::size_of_val(buffer);
    let (first, last) = (
        start.next_multiple_of(HUGE_PAGE),
        end / HUGE_PAGE * HUGE_PAGE,
    );
    if last > first {
        // SAFETY: `[first, last)` lies inside `buffer`'s allocation, which the caller owns.
        // MADV_HUGEPAGE only changes how the kernel backs those pages, never what they hold,
        // and on failure (older kernels, THP disabled) nothing changes: the result is ignored.
        unsafe {
            libc::madvise(
                first as *mut libc::c_void,
                last - first,
                libc::MADV_HUGEPAGE,
            );
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages<T>(_buffer: &[T]) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_buffers_are_zero_and_writable_at_every_size() {
        for len in [
            0,
            1,
            7,
            HUGE_PAGE / 8 - 1,
            HUGE_PAGE / 8,
            3 * HUGE_PAGE / 8 + 5,
        ] {
            let mut buffer: Vec<f64> = zeroed(len);
            assert_eq!(buffer.len(), len);
            assert!(buffer.iter().all(|&v| v == 0.0));
            for (i, v) in buffer.iter_mut().enumerate() {
                *v = i as f64;
            }
            assert!(buffer.iter().enumerate().all(|(i, &v)| v == i as f64));
        }
        let counts: Vec<usize> = zeroed(HUGE_PAGE);
        assert!(counts.iter().all(|&c| c == 0));
    }
}
