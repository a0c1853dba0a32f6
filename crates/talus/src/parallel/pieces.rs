//! Arrays cut into pieces that threads take by number ([`Pieces`], [`on_pieces`]).

use std::sync::Mutex;

use super::cells::Shared;
use super::team::Runs;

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

#[cfg(test)]
mod tests {
    use super::*;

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
