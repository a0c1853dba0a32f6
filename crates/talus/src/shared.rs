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
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard, PoisonError};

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

/// Arrays cut into pieces that threads take by number, each at most once ([`on_pieces`]):
/// what `chunks_mut` gives, without collecting the pieces into a vector at every call (a
/// steady step allocates nothing, with threads too).
pub(crate) trait Pieces: Sync {
    /// One piece.
    type Piece<'p>
    where
        Self: 'p;
    /// How many pieces there are.
    fn count(&self) -> usize;
    /// Piece `c` (below [`Pieces::count`]).
    ///
    /// # Safety
    /// Each piece is taken at most once while `self` lives.
    unsafe fn piece(&self, c: usize) -> Self::Piece<'_>;
}

/// A slice in chunks of `size` elements (the last one shorter), as pieces.
pub(crate) struct Chunks<'a, T> {
    cells: &'a [Shared<T>],
    size: usize,
}

impl<'a, T> Chunks<'a, T> {
    pub(crate) fn new(s: &'a mut [T], size: usize) -> Self {
        assert!(size > 0, "chunks of at least one element");
        Chunks { cells: Shared::cells(s), size }
    }
}

impl<T: Send + Sync> Pieces for Chunks<'_, T> {
    type Piece<'p>
        = &'p mut [T]
    where
        Self: 'p;

    fn count(&self) -> usize {
        self.cells.len().div_ceil(self.size)
    }

    unsafe fn piece(&self, c: usize) -> &mut [T] {
        let lo = c * self.size;
        // SAFETY: the chunks are disjoint and each is taken once (the caller's promise); the
        // slice is exclusively borrowed for as long as `self` lives.
        unsafe { Shared::slice_mut(self.cells, lo..(lo + self.size).min(self.cells.len())) }
    }
}

/// Two arrays' pieces side by side (as `zip`), both cut into as many pieces.
impl<A: Pieces, B: Pieces> Pieces for (A, B) {
    type Piece<'p>
        = (A::Piece<'p>, B::Piece<'p>)
    where
        Self: 'p;

    fn count(&self) -> usize {
        let n = self.0.count();
        assert_eq!(n, self.1.count(), "arrays in as many pieces");
        n
    }

    unsafe fn piece(&self, c: usize) -> Self::Piece<'_> {
        // SAFETY: piece c of each, taken once as the pair is (the caller's promise).
        unsafe { (self.0.piece(c), self.1.piece(c)) }
    }
}

/// Buffers that threads (or force blocks) take one each by number, kept from step to step so
/// that no step allocates them. Scratch, not state: a clone starts with none.
pub(crate) struct Buffers<T>(Vec<Mutex<T>>);

impl<T: Default> Buffers<T> {
    /// Exactly `n` buffers (new ones empty).
    pub(crate) fn resize(&mut self, n: usize) {
        self.0.resize_with(n, Default::default);
    }

    /// At least `n` buffers.
    pub(crate) fn at_least(&mut self, n: usize) {
        if self.0.len() < n {
            self.resize(n);
        }
    }
}

impl<T> Buffers<T> {
    /// Buffer `k`, for a thread that shares the buffers with others. A panic on another
    /// thread while it held a buffer does not matter: its content is overwritten before use.
    pub(crate) fn lock(&self, k: usize) -> MutexGuard<'_, T> {
        self.0[k].lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Buffer `k`, with no other thread about.
    pub(crate) fn get_mut(&mut self, k: usize) -> &mut T {
        self.0[k].get_mut().unwrap_or_else(PoisonError::into_inner)
    }

    pub(crate) fn len(&self) -> usize {
        self.0.len()
    }

    /// Bytes held: the buffers themselves and what `inner` says each holds.
    pub(crate) fn bytes(&self, inner: impl Fn(&T) -> usize) -> usize {
        self.0.capacity() * std::mem::size_of::<Mutex<T>>()
            + (0..self.len()).map(|k| inner(&self.lock(k))).sum::<usize>()
    }
}

impl<T> Default for Buffers<T> {
    fn default() -> Self {
        Buffers(Vec::new())
    }
}

impl<T> Clone for Buffers<T> {
    fn clone(&self) -> Self {
        Buffers::default()
    }
}

impl<T> std::fmt::Debug for Buffers<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Buffers({})", self.0.len())
    }
}

/// Work split among threads as runs of consecutive indices: thread t starts on its own run
/// (t·n/T up to (t + 1)·n/T) from the front, and once that is done takes single indices from
/// the end of the longest run left. A thread thus keeps to the same stretch of particles from
/// stage to stage and step to step (its cache holds them), and none waits while work is left.
/// Each index is handed out once. At most [`MAX_RUNS`] runs, held in place (no allocation):
/// threads beyond that many start on the longest run left, as the others do once through
/// their own.
pub(crate) struct Runs {
    runs: [std::sync::atomic::AtomicU64; MAX_RUNS],
    len: usize,
}

/// The most runs a [`Runs`] holds.
pub(crate) const MAX_RUNS: usize = 64;

impl Runs {
    /// `n` indices among `threads` runs (at most [`MAX_RUNS`]; at most 2³² − 1 indices).
    pub(crate) fn new(n: usize, threads: usize) -> Runs {
        let len = threads.clamp(1, MAX_RUNS);
        assert!(n < u32::MAX as usize, "{n} pieces of work");
        let runs = std::array::from_fn(|t| {
            let (s, e) = if t < len { (t * n / len, (t + 1) * n / len) } else { (0, 0) };
            std::sync::atomic::AtomicU64::new(pack(s, e))
        });
        Runs { runs, len }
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
        let runs = &self.runs[..self.len];
        if let Some(i) = runs.get(t).and_then(|run| take(run, true)) {
            return Some(i);
        }
        loop {
            let (s, e) = runs.iter().map(|r| unpack(r.load(SeqCst))).max_by_key(|&(s, e)| e.saturating_sub(s))?;
            if s >= e {
                return None;
            }
            let longest = runs.iter().find(|r| unpack(r.load(SeqCst)) == (s, e));
            if let Some(i) = longest.and_then(|run| take(run, false)) {
                return Some(i);
            }
        }
    }

    /// Runs `work(t)` for t in 0..`threads` on the threads of `pool`, t = 0 on the calling
    /// thread, the others as the pool's threads take them: by the calling thread's [`Team`]
    /// when it leads one, otherwise by `rayon::join`, which (from a thread of the pool)
    /// allocates nothing, unlike a scope's spawns. Some t may run late, one after another on
    /// one thread, or not at all (a team member busy elsewhere), so `work` must never wait
    /// for work that no running `work` has taken (a [`Runs`] hands out only to a thread that
    /// asks), and must get all done from t = 0 alone.
    pub(crate) fn on_threads(pool: &rayon::ThreadPool, threads: usize, work: impl Fn(usize) + Sync) {
        if Team::post(threads, &work) {
            return;
        }
        fn fork(lo: usize, hi: usize, work: &(impl Fn(usize) + Sync)) {
            if hi - lo <= 1 {
                work(lo);
            } else {
                let mid = lo + (hi - lo) / 2;
                rayon::join(|| fork(lo, mid, work), || fork(mid, hi, work));
            }
        }
        pool.install(|| fork(0, threads.max(1), &work));
    }
}

/// A pool's threads kept awake through a run of steps, waiting for its parallel stages.
///
/// A rayon thread with nothing to do sleeps after some thirty yields, and on a virtual machine a
/// sleeping core takes tens of microseconds to wake: at every stage, the other threads of a
/// pool joined the 32,000-sphere chute's force stage 40 µs after it began (of 840 µs), and the
/// stages of a bed of 10⁴ spheres 20 µs late (of 200 µs). A team leader (the thread that runs
/// the steps, [`Team::lead`]) instead posts each stage ([`Team::stage`]) to members that spin
/// between stages, running any rayon work of the pool meanwhile (the neighbour build's parallel
/// loops): what OpenMP runtimes call an active wait policy. Members join a stage while it is
/// open; the leader runs its own share, closes the stage and waits for those that joined. A
/// member busy with other work may miss a stage: a stage's work must get done by whoever
/// takes part ([`Runs`] hands work only to threads that ask). Nothing is allocated per stage.
pub(crate) struct Team {
    /// The stage word: the stage's number (high 32 bits), whether it is open to members (bit
    /// 31), how many members joined it (low 31 bits).
    state: AtomicU64,
    /// The open stage's work, valid until every member that joined it is through.
    work: UnsafeCell<Option<*const (dyn Fn(usize) + Sync)>>,
    /// The stage's thread count and the next thread number to hand a member.
    threads: AtomicUsize,
    next: AtomicUsize,
    /// Members through the stage.
    finished: AtomicUsize,
    stop: AtomicBool,
    /// A member's panic, resumed by the leader.
    panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
}

// SAFETY: `work` is written only by the leader, while no member reads it (before a stage opens,
// after every member of the last one is through), and read by members only between joining
// an open stage (after the leader's release of the stage word) and finishing it.
unsafe impl Sync for Team {}

const OPEN: u64 = 1 << 31;

thread_local! {
    /// The team that this thread leads, if any.
    static LED: std::cell::Cell<*const Team> = const { std::cell::Cell::new(std::ptr::null()) };
}

impl Team {
    /// Runs `lead` on a thread of `pool` (the calling one when it is of the pool) as the
    /// leader of a team of the pool's other threads, which wait for its stages until `lead`
    /// returns. Without spare cores (the pool's threads and those of the teams the process
    /// already runs, a sweep's other runs or other tests, more than the machine has), members
    /// spinning would take cores from leaders: `lead` then runs on the pool as by `install`,
    /// its stages by `rayon::join`. Other processes are not counted. Allocates (the broadcast
    /// to the pool's threads) once per call, never per stage.
    pub(crate) fn lead<R: Send>(pool: &rayon::ThreadPool, lead: impl FnOnce() -> R + Send) -> R {
        /// Threads that the process's teams hold.
        static HELD: AtomicUsize = AtomicUsize::new(0);
        struct Held(usize);
        impl Drop for Held {
            fn drop(&mut self) {
                HELD.fetch_sub(self.0, Ordering::AcqRel);
            }
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = pool.current_num_threads();
        if threads < 2 {
            return pool.install(lead);
        }
        let _held = Held(threads);
        if HELD.fetch_add(threads, Ordering::AcqRel) + threads > cores {
            return pool.install(lead);
        }
        let team = Team {
            state: AtomicU64::new(0),
            work: UnsafeCell::new(None),
            threads: AtomicUsize::new(0),
            next: AtomicUsize::new(0),
            finished: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            panic: Mutex::new(None),
        };
        let leader = pool.current_thread_index().unwrap_or(0);
        let lead = Mutex::new(Some(lead));
        let out = Mutex::new(None);
        pool.broadcast(|ctx| {
            if ctx.index() != leader {
                return team.serve();
            }
            let lead = lead.lock().unwrap_or_else(PoisonError::into_inner).take().expect("one leader");
            // Whatever happens in `lead`, the members are let go and the thread leads no more.
            struct Done<'t>(&'t Team);
            impl Drop for Done<'_> {
                fn drop(&mut self) {
                    LED.set(std::ptr::null());
                    self.0.stop.store(true, Ordering::Release);
                }
            }
            let _done = Done(&team);
            LED.set(&team);
            *out.lock().unwrap_or_else(PoisonError::into_inner) = Some(lead());
        });
        out.into_inner().unwrap_or_else(PoisonError::into_inner).expect("the leader ran")
    }

    /// When the calling thread leads a team, runs `work` as a stage of it ([`Team::stage`])
    /// and returns true; otherwise false, having run nothing.
    fn post(threads: usize, work: &(dyn Fn(usize) + Sync)) -> bool {
        let t = LED.get();
        if t.is_null() {
            return false;
        }
        // SAFETY: `LED` points to a team only while `lead` runs on this thread, inside which
        // this call returns; the team outlives `lead`.
        unsafe { &*t }.stage(threads, work);
        true
    }

    /// Runs `work(t)` for t in 0..`threads`: t = 0 here, the others on the members that join
    /// the stage while it is open; returns once all of them are through.
    fn stage(&self, threads: usize, work: &(dyn Fn(usize) + Sync)) {
        // SAFETY (lifetime): the pointer is cleared, and every member that could read it is
        // through, before this function returns, while `work` still lives.
        let erased: *const (dyn Fn(usize) + Sync) = unsafe { std::mem::transmute(work) };
        // SAFETY: no member reads `work` now (the last stage's are all through, see above).
        unsafe { *self.work.get() = Some(erased) };
        self.threads.store(threads, Ordering::Relaxed);
        self.next.store(1, Ordering::Relaxed);
        self.finished.store(0, Ordering::Relaxed);
        let number = (self.state.load(Ordering::Relaxed) >> 32).wrapping_add(1) & 0xffff_ffff;
        self.state.store((number << 32) | OPEN, Ordering::Release);
        let mine = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(0)));
        // Closed: no member joins from now on; wait for those that did.
        let joined = (self.state.fetch_and(!OPEN, Ordering::AcqRel) & (OPEN - 1)) as usize;
        while self.finished.load(Ordering::Acquire) < joined {
            std::hint::spin_loop();
        }
        // SAFETY: every member of the stage is through.
        unsafe { *self.work.get() = None };
        if let Err(p) = mine {
            std::panic::resume_unwind(p);
        }
        if let Some(p) = self.panic.lock().unwrap_or_else(PoisonError::into_inner).take() {
            std::panic::resume_unwind(p);
        }
    }

    /// A member's loop: join every open stage not yet joined, run the rayon work of the pool
    /// in between, until the leader is done.
    fn serve(&self) {
        let mut seen = None;
        let mut idle = 0u32;
        while !self.stop.load(Ordering::Acquire) {
            let s = self.state.load(Ordering::Acquire);
            let number = s >> 32;
            if s & OPEN != 0 && seen != Some(number) {
                if self.state.compare_exchange_weak(s, s + 1, Ordering::AcqRel, Ordering::Relaxed).is_ok() {
                    seen = Some(number);
                    let t = self.next.fetch_add(1, Ordering::Relaxed);
                    if t < self.threads.load(Ordering::Relaxed) {
                        // SAFETY: joined while open, so the leader keeps `work` alive until this
                        // member is counted through below.
                        let work = unsafe { &*(*self.work.get()).expect("an open stage has work") };
                        if let Err(p) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(t))) {
                            *self.panic.lock().unwrap_or_else(PoisonError::into_inner) = Some(p);
                        }
                    }
                    self.finished.fetch_add(1, Ordering::Release);
                    idle = 0;
                }
                continue;
            }
            if matches!(rayon::yield_now(), Some(rayon::Yield::Executed)) {
                idle = 0;
            } else {
                idle = idle.wrapping_add(1);
                if idle % 64 == 0 {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
        }
    }
}

/// `work(t, c, piece)` for every piece c (each once) on the pool's threads (t the thread's
/// number, below the pool's thread count), the results merged by `merge` (which must not
/// depend on the order). The pieces go out in runs of consecutive ones per thread ([`Runs`]),
/// as the force stage's blocks do: a thread works on the particles whose forces it has just
/// computed, still in its cache. Allocates nothing.
pub(crate) fn on_pieces<'a, P: Pieces, R: Send + Default>(
    pool: &rayon::ThreadPool,
    pieces: &'a P,
    work: impl Fn(usize, usize, P::Piece<'a>) -> R + Sync,
    merge: impl Fn(R, R) -> R + Sync,
) -> R {
    let count = pieces.count();
    let threads = pool.current_num_threads().clamp(1, count.max(1));
    let runs = Runs::new(count, threads);
    let whole = "a worker thread panicked";
    let out = Mutex::new(R::default());
    Runs::on_threads(pool, threads, |t| {
        let mut acc = R::default();
        while let Some(c) = runs.next(t) {
            // SAFETY: `runs` hands out every index below `count` once.
            let piece = unsafe { pieces.piece(c) };
            acc = merge(acc, work(t, c, piece));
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
        // More threads than runs: those beyond MAX_RUNS take from the end of the longest run
        // left (of 100 indices in 64 runs, the last is one of the longest: 98..100).
        let runs = Runs::new(100, MAX_RUNS + 6);
        assert_eq!(runs.next(MAX_RUNS + 5), Some(99));
        let mut seen: Vec<usize> = std::iter::from_fn(|| runs.next(MAX_RUNS)).collect();
        seen.push(99);
        seen.sort_unstable();
        assert_eq!(seen, (0..100).collect::<Vec<_>>());
    }

    /// A team's stages hand out all their work, once, whoever joins; rayon work between stages
    /// gets done (members run it); a panic in a member's share reaches the leader's caller,
    /// and the pool serves again afterwards.
    #[test]
    fn team_stages_do_all_their_work() {
        use rayon::prelude::*;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let total = Team::lead(&pool, || {
            let mut total = 0usize;
            for stage in 0..2000 {
                let runs = Runs::new(64, 2);
                let seen: Vec<AtomicUsize> = (0..64).map(|_| AtomicUsize::new(0)).collect();
                Runs::on_threads(&pool, 2, |t| {
                    while let Some(i) = runs.next(t) {
                        seen[i].fetch_add(stage + 1, Ordering::Relaxed);
                    }
                });
                assert!(seen.iter().all(|s| s.load(Ordering::Relaxed) == stage + 1), "stage {stage}");
                if stage % 100 == 0 {
                    total += (0..10_000usize).into_par_iter().map(|i| i % 7).sum::<usize>();
                }
            }
            total
        });
        assert_eq!(total, 20 * (0..10_000usize).map(|i| i % 7).sum::<usize>());
        let joined = AtomicBool::new(false);
        let hit = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            Team::lead(&pool, || {
                Runs::on_threads(&pool, 2, |t| {
                    if t == 1 {
                        joined.store(true, Ordering::Release);
                        panic!("member");
                    }
                    // Give the member a second to join (it may be slow to wake).
                    let t0 = std::time::Instant::now();
                    while !joined.load(Ordering::Acquire) && t0.elapsed().as_secs_f64() < 1.0 {
                        std::hint::spin_loop();
                    }
                })
            })
        }));
        // The member's panic reaches the caller whenever a member ran t = 1 (a team's member
        // may miss the stage; by `rayon::join`, without spare cores, t = 1 always runs).
        assert_eq!(hit.is_err(), joined.load(Ordering::Acquire));
        assert_eq!(pool.install(|| (0..100usize).into_par_iter().sum::<usize>()), 4950);
    }

    /// Every chunk of two arrays side by side once, with its number and its thread's.
    #[test]
    fn pieces_go_out_once_each() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
        let (mut a, mut b) = (vec![0usize; 1000], vec![0u8; 1000]);
        let pieces = (Chunks::new(&mut a, 64), Chunks::new(&mut b, 64));
        assert_eq!(pieces.count(), 16);
        let total = on_pieces(
            &pool,
            &pieces,
            |t, c, (xs, ys)| {
                assert!(t < 3 && xs.len() == ys.len() && xs.len() == if c == 15 { 1000 - 15 * 64 } else { 64 });
                xs.iter_mut().for_each(|x| *x += c + 1);
                ys.iter_mut().for_each(|y| *y += 1);
                xs.len()
            },
            |x, y| x + y,
        );
        assert_eq!(total, 1000);
        assert!(a.iter().enumerate().all(|(i, &x)| x == i / 64 + 1) && b.iter().all(|&y| y == 1));
    }
}
