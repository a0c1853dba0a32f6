//! Arrays that threads share while each writes its own part of them, at times a schedule keeps
//! apart.
//!
//! The threaded force stage opens a block of particles (kicks, drifts) while other threads
//! still run pair passes that read the state of later particles in the same arrays. A Rust
//! slice cannot be shared and partly written at once, even when no element is touched by two
//! threads; a slice of [`Shared`] cells can (as [`std::cell::Cell::as_slice_of_cells`], made
//! `Sync`). Reading a cell is safe; writing goes through [`Shared::slice_mut`], whose caller
//! promises that nothing else reads or writes those elements while the returned slice lives.
//! The force stage (`sim/pairs.rs`) keeps that promise by its block schedule: a block is opened
//! only once every pair pass that reads it is over, and a pass never reads a block before its
//! own.

use std::cell::UnsafeCell;
use std::ops::Range;

/// One element of an array shared by threads that write disjoint parts of it.
#[repr(transparent)]
pub(crate) struct Shared<T>(UnsafeCell<T>);

// SAFETY: a `Shared` is written only through `Shared::slice_mut`, whose contract excludes any
// other access to the written elements while the mutable slice lives; reads of the other
// elements are then reads of memory that no thread writes.
unsafe impl<T: Send + Sync> Sync for Shared<T> {}

impl<T> Shared<T> {
    /// The slice as cells, for as long as it is borrowed.
    pub(crate) fn cells(s: &mut [T]) -> &[Shared<T>] {
        // SAFETY: `Shared<T>` is `repr(transparent)` over `UnsafeCell<T>`, which has the layout
        // of `T`; the exclusive borrow is held for the lifetime of the result (what
        // `Cell::from_mut(s).as_slice_of_cells()` does).
        unsafe { &*(s as *mut [T] as *const [Shared<T>]) }
    }

    /// The elements `r` of `cells` as a mutable slice.
    ///
    /// # Safety
    /// While the returned slice lives, no other thread or reference reads or writes those
    /// elements (through [`Shared::get`] or another `slice_mut`).
    #[inline]
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn slice_mut(cells: &[Shared<T>], r: Range<usize>) -> &mut [T] {
        let c = &cells[r];
        // SAFETY: the cells are `UnsafeCell`s, so writing through a pointer derived from a
        // shared reference to them is allowed; exclusivity is the caller's promise.
        unsafe { std::slice::from_raw_parts_mut(UnsafeCell::raw_get(c.as_ptr().cast::<UnsafeCell<T>>()), c.len()) }
    }
}

impl<T: Copy> Shared<T> {
    /// The value.
    #[inline(always)]
    pub(crate) fn get(&self) -> T {
        // SAFETY: no write to this element can be under way (see `slice_mut`).
        unsafe { *self.0.get() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_read_and_write_the_slice() {
        let mut v = vec![1.0, 2.0, 3.0, 4.0];
        {
            let c = Shared::cells(&mut v);
            assert_eq!(c[2].get(), 3.0);
            // SAFETY: nothing else touches elements 1..3 while `m` lives.
            let m = unsafe { Shared::slice_mut(c, 1..3) };
            m[0] = 20.0;
            m[1] = 30.0;
            assert_eq!(c[0].get() + c[3].get(), 5.0);
        }
        assert_eq!(v, [1.0, 20.0, 30.0, 4.0]);
    }
}
