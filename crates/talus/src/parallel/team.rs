//! The split of work among threads ([`Runs`]) and the threads kept awake through a run of
//! steps ([`Team`]).

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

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
/// A rayon thread with nothing to do sleeps after some thirty yields, and a sleeping core can
/// take tens of microseconds to wake (on virtual machines especially): a noticeable part of a
/// stage that lasts a few hundred microseconds, as a step's stages do for systems of 10⁴ to
/// 10⁵ spheres (docs/benchmarks.md). A team leader (the thread that runs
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

fn pack(s: usize, e: usize) -> u64 {
    ((s as u64) << 32) | e as u64
}

fn unpack(r: u64) -> (usize, usize) {
    ((r >> 32) as usize, (r & 0xffff_ffff) as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
