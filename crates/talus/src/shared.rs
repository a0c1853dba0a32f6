//! Arrays that threads share while each writes its own part of them, at times a schedule keeps
//! apart, and the schedule's split of work among threads ([`Runs`]).
//!
//! The threaded force stage opens a block of particles (kicks, drifts) while other threads
//! still run pair passes that read the state of later particles in the same arrays. A Rust
//! slice cannot be shared and partly written at once, even when no element is touched by two
//! threads; a slice of [`Shared`] cells can (as [`std::cell::Cell::as_slice_of_cells`], made
//! `Sync`). Reading a cell is safe; writing goes through [`Shared::slice_mut`], whose caller
//! promises that nothing else reads or writes those elements while the returned slice lives.
//! `pair_forces` in `sim.rs` keeps that promise by its block schedule: a block is opened only
//! once every pair pass that reads it is over, and a pass never reads a block before its own.

use std::cell::UnsafeCell;
use std::ops::Range;

/// One element of an array shared by threads that write disjoint parts of it.
#[repr(transparent)]
pub(crate) struct Shared<T>(UnsafeCell<T>);

// SAFETY: a `Shared` is written only through `Shared::slice_mut`, whose contract excludes any
// other access to the written elements while the mutable slice lives; reads of the other
// elements are then reads of memory that no thread writes.
unsafe impl<T: Send + Sync> Sync for Shared<T> {}

impl<T: Copy> Shared<T> {
    /// The slice as cells, for as long as it is borrowed.
    pub(crate) fn cells(s: &mut [T]) -> &[Shared<T>] {
        // SAFETY: `Shared<T>` is `repr(transparent)` over `UnsafeCell<T>`, which has the layout
        // of `T`; the exclusive borrow is held for the lifetime of the result (what
        // `Cell::from_mut(s).as_slice_of_cells()` does).
        unsafe { &*(s as *mut [T] as *const [Shared<T>]) }
    }

    /// The value.
    #[inline(always)]
    pub(crate) fn get(&self) -> T {
        // SAFETY: no write to this element can be under way (see `slice_mut`).
        unsafe { *self.0.get() }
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

/// Work split among threads as runs of consecutive indices: thread t starts on its own run
/// (t·n/T up to (t + 1)·n/T) from the front, and once that is done takes single indices from
/// the end of the longest run left. A thread thus keeps to the same stretch of particles from
/// stage to stage and step to step (its cache holds them), and none waits while work is left.
/// Each index is handed out once.
pub(crate) struct Runs {
    runs: Vec<std::sync::atomic::AtomicU64>,
}

impl Runs {
    /// `n` indices among `threads` runs (at most 2³² − 1 indices).
    pub(crate) fn new(n: usize, threads: usize) -> Runs {
        let threads = threads.max(1);
        assert!(n < u32::MAX as usize, "{n} pieces of work");
        let runs =
            (0..threads).map(|t| std::sync::atomic::AtomicU64::new(pack(t * n / threads, (t + 1) * n / threads)));
        Runs { runs: runs.collect() }
    }

    /// The next index for thread `t`, if any is left.
    pub(crate) fn next(&self, t: usize) -> Option<usize> {
        use std::sync::atomic::Ordering::SeqCst;
        let take = |run: &std::sync::atomic::AtomicU64, front: bool| loop {
            let r = run.load(SeqCst);
            let (s, e) = unpack(r);
            if s >= e {
                return None;
            }
            let (new, got) = if front { (pack(s + 1, e), s) } else { (pack(s, e - 1), e - 1) };
            if run.compare_exchange(r, new, SeqCst, SeqCst).is_ok() {
                return Some(got);
            }
        };
        if let Some(i) = self.runs.get(t).and_then(|run| take(run, true)) {
            return Some(i);
        }
        loop {
            let (s, e) = self.runs.iter().map(|r| unpack(r.load(SeqCst))).max_by_key(|&(s, e)| e.saturating_sub(s))?;
            if s >= e {
                return None;
            }
            let longest = self.runs.iter().find(|r| unpack(r.load(SeqCst)) == (s, e));
            if let Some(i) = longest.and_then(|run| take(run, false)) {
                return Some(i);
            }
        }
    }

    /// Runs `work(t)` on `threads` threads of `pool` (t = 0 on the calling thread).
    pub(crate) fn on_threads(pool: &rayon::ThreadPool, threads: usize, work: impl Fn(usize) + Sync) {
        pool.install(|| {
            rayon::scope(|s| {
                for t in 1..threads {
                    let work = &work;
                    s.spawn(move |_| work(t));
                }
                work(0);
            })
        });
    }
}

/// `work(c, piece)` for every piece c (each once) on the pool's threads, the results merged
/// by `merge` (which must not depend on the order). The pieces go out in runs of consecutive
/// ones per thread ([`Runs`]), as the force stage's blocks do: a thread works on the
/// particles whose forces it has just computed, still in its cache.
pub(crate) fn on_pieces<P: Send, R: Send + Default>(
    pool: &rayon::ThreadPool,
    pieces: Vec<P>,
    work: impl Fn(usize, P) -> R + Sync,
    merge: impl Fn(R, R) -> R + Sync,
) -> R {
    use std::sync::Mutex;
    let threads = pool.current_num_threads().clamp(1, pieces.len().max(1));
    let runs = Runs::new(pieces.len(), threads);
    let pieces: Vec<Mutex<Option<P>>> = pieces.into_iter().map(|p| Mutex::new(Some(p))).collect();
    let whole = "a worker thread panicked";
    let out = Mutex::new(R::default());
    Runs::on_threads(pool, threads, |t| {
        let mut acc = R::default();
        while let Some(c) = runs.next(t) {
            let piece = pieces[c].lock().expect(whole).take().expect("each piece handed out once");
            acc = merge(acc, work(c, piece));
        }
        let mut out = out.lock().expect(whole);
        *out = merge(std::mem::take(&mut *out), acc);
    });
    out.into_inner().expect(whole)
}

fn pack(s: usize, e: usize) -> u64 {
    ((s as u64) << 32) | e as u64
}

fn unpack(r: u64) -> (usize, usize) {
    ((r >> 32) as usize, (r & 0xffff_ffff) as usize)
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

    /// Every index once, each thread's run from its front, then the longest run's end.
    #[test]
    fn runs_hand_out_every_index_once() {
        let runs = Runs::new(10, 3);
        assert_eq!(runs.next(0), Some(0));
        assert_eq!(runs.next(2), Some(6));
        let mut seen = vec![0, 6];
        // Thread 0 empties its run 0..3, then takes from the end of the longest (6..10).
        for _ in 0..2 {
            seen.push(runs.next(0).unwrap());
        }
        assert_eq!(seen[2..], [1, 2]);
        assert_eq!(runs.next(0), Some(9));
        while let Some(i) = runs.next(1) {
            seen.push(i);
        }
        seen.push(9);
        seen.sort_unstable();
        assert_eq!(seen, (0..10).collect::<Vec<_>>());
        assert_eq!((runs.next(0), runs.next(2)), (None, None));
        // In parallel: four threads, every index handed out exactly once.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
        let runs = Runs::new(1000, 4);
        let got = std::sync::Mutex::new(Vec::new());
        Runs::on_threads(&pool, 4, |t| {
            while let Some(i) = runs.next(t) {
                got.lock().unwrap().push(i);
            }
        });
        let mut got = got.into_inner().unwrap();
        got.sort_unstable();
        assert_eq!(got, (0..1000).collect::<Vec<_>>());
    }
}
