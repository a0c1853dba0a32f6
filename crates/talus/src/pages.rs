//! Transparent huge pages for large arrays: a global allocator for programs that step large
//! systems.
//!
//! A step of 10⁶ spheres walks a dozen arrays of 8–24 MB each (positions, velocities, spins,
//! radii, masses, the neighbour list, the contact springs), row by row and at the partners'
//! front a slab of cells ahead. In pages of 4 KiB those arrays span some 10⁵ pages, far more
//! than the processor's translation caches hold (a few thousand entries), so many loads first
//! walk the page tables. Backed by pages of 2 MiB they span a few hundred. Linux backs memory
//! with such pages when a program asks for it (`madvise(MADV_HUGEPAGE)`, the setting
//! `madvise` of `/sys/kernel/mm/transparent_hugepage/enabled`, the default of many
//! distributions) or always (`always`); see the kernel's admin guide, "Transparent Hugepage
//! Support" (Documentation/admin-guide/mm/transhuge.rst).
//!
//! [`HugePages`] is the system allocator, which asks for huge pages for every allocation of
//! [`HugePages::MIN_BYTES`] or more. The `talus` command and the benchmarks use it; a program
//! embedding the engine opts in with
//!
//! ```
//! #[global_allocator]
//! static ALLOC: talus::pages::HugePages = talus::pages::HugePages;
//! ```
//!
//! It changes no result, only where memory comes from: elsewhere than Linux, or where huge
//! pages are off (`never`), it is the system allocator.

use std::alloc::{GlobalAlloc, Layout, System};

/// The system allocator, asking the kernel to back allocations of at least
/// [`HugePages::MIN_BYTES`] with transparent huge pages (see the [module](self)).
#[derive(Debug, Clone, Copy, Default)]
pub struct HugePages;

impl HugePages {
    /// Allocations from this size on are advised: below it the arrays are small enough for
    /// the translation caches, and a huge page would mostly hold other allocations.
    pub const MIN_BYTES: usize = 4 << 20;
    /// The size of a huge page on x86-64 and most aarch64 kernels.
    const PAGE: usize = 2 << 20;
}

/// Advises the whole huge pages within `len` bytes from `p` (the kernel backs only aligned
/// 2 MiB ranges with huge pages; a partial page at either end stays in small pages).
#[inline]
fn advise(p: *mut u8, len: usize) {
    #[cfg(target_os = "linux")]
    if !p.is_null() && len >= HugePages::MIN_BYTES {
        let start = (p as usize).next_multiple_of(HugePages::PAGE);
        let end = (p as usize + len) & !(HugePages::PAGE - 1);
        if end > start {
            // SAFETY: the range lies within an allocation just made for the caller; the advice
            // changes how its pages are backed, never their contents. A kernel without
            // transparent huge pages answers EINVAL, which changes nothing: ignored.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (p, len);
}

// SAFETY: every call is the system allocator's, with the same layouts; `advise` touches no
// memory and returns nothing to the caller.
unsafe impl GlobalAlloc for HugePages {
    #[inline]
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract for `GlobalAlloc::alloc`, passed on.
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    #[inline]
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as for `alloc`.
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    #[inline]
    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        // SAFETY: `p` came from `System` with this layout (every allocation here does).
        unsafe { System.dealloc(p, layout) }
    }

    #[inline]
    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as for `dealloc`, and the caller's contract for `GlobalAlloc::realloc`.
        let q = unsafe { System.realloc(p, layout, new_size) };
        advise(q, new_size);
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocations_of_every_size_work_and_keep_their_contents() {
        let a = HugePages;
        for size in [8, 4096, HugePages::MIN_BYTES - 8, HugePages::MIN_BYTES, 3 * HugePages::MIN_BYTES + 24] {
            let layout = Layout::from_size_align(size, 8).unwrap();
            // SAFETY: a non-zero size; the pointers are used within their layouts.
            unsafe {
                let p = a.alloc(layout);
                assert!(!p.is_null());
                p.write_bytes(0xab, size);
                let q = a.realloc(p, layout, 2 * size);
                assert!(!q.is_null());
                assert!((0..size).step_by(997).all(|k| *q.add(k) == 0xab), "{size}");
                a.dealloc(q, Layout::from_size_align(2 * size, 8).unwrap());
                let z = a.alloc_zeroed(layout);
                assert!((0..size).step_by(997).all(|k| *z.add(k) == 0), "{size}");
                a.dealloc(z, layout);
            }
        }
    }
}
