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
//! [`HugePages`] maps every allocation of [`HugePages::MIN_BYTES`] or more straight from the
//! kernel (`mmap`, grown and shrunk by `mremap`, returned by `munmap`) with huge pages asked
//! for, and leaves smaller ones to the system allocator. Not advised inside the system
//! allocator's heap: advice there outlives the block (the heap's pages go on to hold small
//! allocations, and a page of 2 MiB faulted in for a few bytes costs as much as a whole
//! one). The `talus` command and the benchmarks use it; a program embedding the engine opts
//! in with
//!
//! ```
//! #[global_allocator]
//! static ALLOC: talus::pages::HugePages = talus::pages::HugePages;
//! ```
//!
//! It changes no result, only where memory comes from. Elsewhere than Linux it is the system
//! allocator; where huge pages are off (`never`) the large blocks are mapped all the same, in
//! small pages, as the system allocator maps large blocks itself.

use std::alloc::{GlobalAlloc, Layout, System};

/// Allocations of at least [`HugePages::MIN_BYTES`] mapped from the kernel with transparent
/// huge pages asked for, the rest from the system allocator (see the [module](self)).
#[derive(Debug, Clone, Copy, Default)]
pub struct HugePages;

impl HugePages {
    /// Allocations from this size on are mapped: below it the arrays are small enough for
    /// the translation caches, and a huge page would be mostly empty.
    pub const MIN_BYTES: usize = 4 << 20;
}

/// True when a block of this size and alignment is (or is to be) mapped by [`HugePages`]
/// itself: on Linux, of at least [`HugePages::MIN_BYTES`], aligned at most to a page (the
/// alignment `mmap` gives). A function of the layout alone, so that `alloc`, `realloc` and
/// `dealloc` of one block agree.
#[inline]
fn mapped(size: usize, align: usize) -> bool {
    cfg!(target_os = "linux") && size >= HugePages::MIN_BYTES && align <= 4096
}

#[cfg(target_os = "linux")]
mod os {
    /// A fresh mapping of `len` bytes (zeroed), huge pages asked for; null when the kernel
    /// refuses.
    pub unsafe fn map(len: usize) -> *mut u8 {
        // SAFETY: an anonymous private mapping at an address of the kernel's choice touches
        // no existing memory.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return std::ptr::null_mut();
        }
        advise(p, len);
        p.cast()
    }

    /// The mapping `p` of `old` bytes grown or shrunk to `new`, moved if need be (contents
    /// kept); null when the kernel refuses (the old mapping is then untouched).
    pub unsafe fn remap(p: *mut u8, old: usize, new: usize) -> *mut u8 {
        // SAFETY: `p` is a mapping of `old` bytes made by `map` or `remap` (the caller's
        // contract); on failure it is left as it was.
        let q = unsafe { libc::mremap(p.cast(), old, new, libc::MREMAP_MAYMOVE) };
        if q == libc::MAP_FAILED {
            return std::ptr::null_mut();
        }
        advise(q, new);
        q.cast()
    }

    /// Returns the mapping `p` of `len` bytes.
    pub unsafe fn unmap(p: *mut u8, len: usize) {
        // SAFETY: `p` is a mapping of `len` bytes made by `map` or `remap`, no longer used.
        unsafe { libc::munmap(p.cast(), len) };
    }

    /// Asks for huge pages over the mapping (advice only: a kernel with transparent huge
    /// pages off answers EINVAL, and nothing changes).
    fn advise(p: *mut libc::c_void, len: usize) {
        // SAFETY: the range is a mapping just made; the advice changes how its pages are
        // backed, never their contents.
        unsafe { libc::madvise(p, len, libc::MADV_HUGEPAGE) };
    }
}

#[cfg(not(target_os = "linux"))]
mod os {
    pub unsafe fn map(_: usize) -> *mut u8 {
        unreachable!("nothing is mapped off Linux")
    }
    pub unsafe fn remap(_: *mut u8, _: usize, _: usize) -> *mut u8 {
        unreachable!("nothing is mapped off Linux")
    }
    pub unsafe fn unmap(_: *mut u8, _: usize) {
        unreachable!("nothing is mapped off Linux")
    }
}

/// A new block of `layout` (zeroed when `zeroed`): mapped, or from the system allocator.
#[inline]
unsafe fn get(layout: Layout, zeroed: bool) -> *mut u8 {
    if mapped(layout.size(), layout.align()) {
        // SAFETY: a mapping of the layout's size (fresh mappings are zeroed).
        unsafe { os::map(layout.size()) }
    } else if zeroed {
        // SAFETY: the caller's contract for `GlobalAlloc::alloc_zeroed`, passed on.
        unsafe { System.alloc_zeroed(layout) }
    } else {
        // SAFETY: the caller's contract for `GlobalAlloc::alloc`, passed on.
        unsafe { System.alloc(layout) }
    }
}

// SAFETY: a block is mapped exactly when `mapped` says so of its layout, and each call goes
// to the side that made the block: mappings are page-aligned (at least the layout's alignment)
// and zeroed, the rest is the system allocator's with its own contract.
unsafe impl GlobalAlloc for HugePages {
    #[inline]
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract for `GlobalAlloc::alloc`, passed on.
        unsafe { get(layout, false) }
    }

    #[inline]
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as for `alloc`.
        unsafe { get(layout, true) }
    }

    #[inline]
    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        if mapped(layout.size(), layout.align()) {
            // SAFETY: a block of this layout was mapped by `alloc` or `realloc`.
            unsafe { os::unmap(p, layout.size()) }
        } else {
            // SAFETY: the block came from `System` with this layout.
            unsafe { System.dealloc(p, layout) }
        }
    }

    #[inline]
    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let (was, will) = (mapped(layout.size(), layout.align()), mapped(new_size, layout.align()));
        match (was, will) {
            // SAFETY: `p` is a mapping of the old size.
            (true, true) => unsafe { os::remap(p, layout.size(), new_size) },
            // SAFETY: the caller's contract for `GlobalAlloc::realloc`, passed on.
            (false, false) => unsafe { System.realloc(p, layout, new_size) },
            _ => {
                // Across the threshold: a new block on the other side, the contents copied.
                // SAFETY: the caller guarantees a valid non-zero `new_size` for this
                // alignment; the old block holds `layout.size()` bytes and is freed once.
                unsafe {
                    let new = Layout::from_size_align_unchecked(new_size, layout.align());
                    let q = self.alloc(new);
                    if !q.is_null() {
                        std::ptr::copy_nonoverlapping(p, q, layout.size().min(new_size));
                        self.dealloc(p, layout);
                    }
                    q
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocations_of_every_size_work_and_keep_their_contents() {
        let a = HugePages;
        let min = HugePages::MIN_BYTES;
        // Grown and shrunk below, across and above the threshold.
        for (size, to) in [(8, 4096), (4096, min + 8), (min - 8, min), (min, 3 * min + 24), (3 * min, min - 4096)] {
            let layout = Layout::from_size_align(size, 8).unwrap();
            // SAFETY: non-zero sizes; the pointers are used within their layouts.
            unsafe {
                let p = a.alloc(layout);
                assert!(!p.is_null());
                p.write_bytes(0xab, size);
                let q = a.realloc(p, layout, to);
                assert!(!q.is_null());
                assert!((0..size.min(to)).step_by(997).all(|k| *q.add(k) == 0xab), "{size} -> {to}");
                q.write_bytes(0xcd, to);
                a.dealloc(q, Layout::from_size_align(to, 8).unwrap());
                let z = a.alloc_zeroed(layout);
                assert!((0..size).step_by(997).all(|k| *z.add(k) == 0), "{size}");
                a.dealloc(z, layout);
            }
        }
    }

    /// The flags the kernel lists for the mapping that holds `p` (`VmFlags` of
    /// /proc/self/smaps; `hg`: huge pages advised), none when no mapping holds it.
    #[cfg(target_os = "linux")]
    fn vm_flags(p: *const u8) -> Option<String> {
        let smaps = std::fs::read_to_string("/proc/self/smaps").expect("smaps readable");
        let a = p as usize;
        let mut inside = false;
        for line in smaps.lines() {
            let range = line.split_whitespace().next().and_then(|r| r.split_once('-'));
            if let Some((lo, hi)) = range
                .and_then(|(lo, hi)| Some((usize::from_str_radix(lo, 16).ok()?, usize::from_str_radix(hi, 16).ok()?)))
            {
                inside = (lo..hi).contains(&a);
            } else if inside {
                if let Some(flags) = line.strip_prefix("VmFlags:") {
                    return Some(flags.trim().to_string());
                }
            }
        }
        None
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn large_blocks_are_mappings_of_their_own_with_huge_pages_asked_for() {
        let a = HugePages;
        let layout = Layout::from_size_align(2 * HugePages::MIN_BYTES, 8).unwrap();
        // SAFETY: a non-zero size, the block used within it and freed once.
        unsafe {
            let p = a.alloc(layout);
            assert!(!p.is_null());
            let flags = vm_flags(p).expect("the block is mapped");
            // A kernel built without transparent huge pages refuses the advice.
            if std::path::Path::new("/sys/kernel/mm/transparent_hugepage").exists() {
                assert!(flags.split_whitespace().any(|f| f == "hg"), "VmFlags: {flags}");
            }
            a.dealloc(p, layout);
        }
        // A small block is the system allocator's: no advice on its mapping.
        let small = Layout::from_size_align(4096, 8).unwrap();
        // SAFETY: as above.
        unsafe {
            let q = a.alloc(small);
            let flags = vm_flags(q).expect("the heap is mapped");
            assert!(!flags.split_whitespace().any(|f| f == "hg"), "VmFlags of the heap: {flags}");
            a.dealloc(q, small);
        }
    }
}
