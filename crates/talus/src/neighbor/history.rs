//! The contact histories the neighbour list keeps beside its pairs: per listed pair, stored
//! by part ([`PairHistory`] and its views), and per particle–wall pair ([`WallSlots`]).

use glam::DVec3;

use crate::contact::History;
use crate::parallel::Shared;
use crate::util::heap_bytes as held;

/// Most contacts one particle can have with one wall (a mesh corner holds several).
pub const MAX_WALL_CONTACTS: usize = 4;

/// The histories of one particle's contacts with one wall, each tagged with the contact's
/// normal so that it follows the same surface patch from step to step (and from triangle to
/// triangle of a mesh).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WallSlots {
    /// The contacts' normals (the first `n`).
    pub normal: [DVec3; MAX_WALL_CONTACTS],
    /// Their histories.
    pub hist: [History; MAX_WALL_CONTACTS],
    /// How many are stored.
    pub n: u8,
}

impl WallSlots {
    /// The history of the stored contact whose normal is closest to `n` (within 45°), if any.
    pub fn matching(&self, n: DVec3) -> History {
        let mut best = (std::f64::consts::FRAC_1_SQRT_2, None);
        for k in 0..self.n as usize {
            let c = self.normal[k].dot(n);
            if c > best.0 {
                best = (c, Some(k));
            }
        }
        best.1.map_or(History::default(), |k| self.hist[k])
    }

    /// Adds a contact (ignored beyond the capacity).
    pub fn push(&mut self, n: DVec3, h: History) {
        let k = self.n as usize;
        if k < MAX_WALL_CONTACTS {
            self.normal[k] = n;
            self.hist[k] = h;
            self.n += 1;
        }
    }

    /// True when no stored contact has any history.
    pub fn is_empty(&self) -> bool {
        self.hist[..self.n as usize].iter().all(|h| h.is_empty())
    }
}

/// The parts of a pair's history that only some laws use: the rolling spring (EPSD), the
/// twist angle and the bond of JKR and liquid bridges.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Extra {
    pub rolling: DVec3,
    pub twist: f64,
    pub bonded: bool,
}

/// The contact history of the listed pairs, one entry per pair, stored by part so that the
/// force loop reads only what it needs: a flag per pair (`live`: false means the history is
/// empty and need not be read, which is the case for most listed pairs, within the skin but
/// apart), the tangential spring (24 B), and the rest ([`Extra`], 40 B) only when some law of
/// the simulation uses it (`full`). Without rolling springs, twist and bonds a listed pair
/// costs 29 B of history instead of 64.
#[derive(Debug, Clone, Default)]
pub(crate) struct PairHistory {
    pub live: Vec<bool>,
    pub tangential: Vec<DVec3>,
    /// Empty unless `full`.
    pub extra: Vec<Extra>,
    pub full: bool,
}

impl PairHistory {
    pub fn len(&self) -> usize {
        self.live.len()
    }

    pub fn clear(&mut self) {
        self.live.clear();
        self.tangential.clear();
        self.extra.clear();
    }

    /// Appends a pair's history (without `full`, its parts beyond the tangential spring are
    /// dropped: no law of the simulation uses them).
    pub fn push(&mut self, h: History) {
        self.live.push(if self.full { !h.is_empty() } else { h.tangential != DVec3::ZERO });
        self.tangential.push(h.tangential);
        if self.full {
            self.extra.push(Extra { rolling: h.rolling, twist: h.twist, bonded: h.bonded });
        }
    }

    /// Resizes to `n` pairs, new ones empty.
    pub fn resize_empty(&mut self, n: usize) {
        self.live.resize(n, false);
        self.tangential.resize(n, DVec3::ZERO);
        if self.full {
            self.extra.resize(n, Extra::default());
        }
    }

    /// Empties the store and fills it with `n` empty histories, in parallel on the current
    /// rayon pool (the same content as [`PairHistory::resize_empty`] from empty).
    pub fn resize_empty_parallel(&mut self, n: usize) {
        use rayon::prelude::*;
        self.clear();
        (0..n).into_par_iter().map(|_| false).collect_into_vec(&mut self.live);
        (0..n).into_par_iter().map(|_| DVec3::ZERO).collect_into_vec(&mut self.tangential);
        if self.full {
            (0..n).into_par_iter().map(|_| Extra::default()).collect_into_vec(&mut self.extra);
        }
    }

    /// Empties the store, keeping its capacity and growing it to `n` pairs, with every part
    /// of a history when `full`.
    pub fn reset(&mut self, full: bool, n: usize) {
        self.clear();
        self.full = full;
        self.live.reserve_exact(n);
        self.tangential.reserve_exact(n);
        if self.full {
            self.extra.reserve_exact(n);
        }
    }

    /// Bytes held (capacities).
    pub fn bytes(&self) -> usize {
        held(&self.live) + held(&self.tangential) + held(&self.extra)
    }

    /// An empty store of the same kind with room for `n` pairs.
    pub fn with_capacity_like(&self, n: usize) -> PairHistory {
        PairHistory {
            live: Vec::with_capacity(n),
            tangential: Vec::with_capacity(n),
            extra: Vec::with_capacity(if self.full { n } else { 0 }),
            full: self.full,
        }
    }

    pub fn get(&self, k: usize) -> History {
        self.view().get(k)
    }

    #[cfg(test)]
    pub fn set(&mut self, k: usize, h: History) {
        self.view_mut().set(k, h)
    }

    pub(super) fn swap(&mut self, a: usize, b: usize) {
        self.live.swap(a, b);
        self.tangential.swap(a, b);
        if self.full {
            self.extra.swap(a, b);
        }
    }

    /// Drops spare capacity beyond an eighth of the length.
    pub(super) fn trim(&mut self) {
        let n = self.len();
        if self.live.capacity() > n + n / 4 + 1024 {
            self.live.shrink_to(n + n / 8);
            self.tangential.shrink_to(n + n / 8);
            if self.full {
                self.extra.shrink_to(n + n / 8);
            }
        }
    }

    pub fn view(&self) -> HistView<'_> {
        HistView { live: &self.live, tangential: &self.tangential, extra: &self.extra }
    }

    pub fn view_mut(&mut self) -> HistMut<'_> {
        HistMut { live: &mut self.live, tangential: &mut self.tangential, extra: &mut self.extra, full: self.full }
    }

    /// The store as cells, from which threads take disjoint ranges ([`HistCells::range`]).
    pub fn cells(&mut self) -> HistCells<'_> {
        HistCells {
            live: Shared::cells(&mut self.live),
            tangential: Shared::cells(&mut self.tangential),
            extra: Shared::cells(&mut self.extra),
            full: self.full,
        }
    }
}

/// A [`PairHistory`] shared by threads that each write their own ranges of it.
pub(crate) struct HistCells<'a> {
    live: &'a [Shared<bool>],
    tangential: &'a [Shared<DVec3>],
    extra: &'a [Shared<Extra>],
    full: bool,
}

impl HistCells<'_> {
    /// Write access to the pairs `r`.
    ///
    /// # Safety
    /// While the result lives, nothing else reads or writes those pairs' history.
    pub unsafe fn range(&self, r: std::ops::Range<usize>) -> HistMut<'_> {
        let extra = if self.full { r.clone() } else { 0..0 };
        // SAFETY: the caller's promise, for every part of the pairs' history.
        unsafe {
            HistMut {
                live: Shared::slice_mut(self.live, r.clone()),
                tangential: Shared::slice_mut(self.tangential, r),
                extra: Shared::slice_mut(self.extra, extra),
                full: self.full,
            }
        }
    }
}

/// Read access to a [`PairHistory`].
#[derive(Clone, Copy)]
pub(crate) struct HistView<'a> {
    live: &'a [bool],
    tangential: &'a [DVec3],
    extra: &'a [Extra],
}

impl HistView<'_> {
    #[inline]
    pub fn get(&self, k: usize) -> History {
        if !self.live[k] {
            return History::default();
        }
        let e = self.extra.get(k).copied().unwrap_or_default();
        History { tangential: self.tangential[k], rolling: e.rolling, twist: e.twist, bonded: e.bonded }
    }

    /// True when pair k holds a bond (JKR, liquid bridge) that may act across a gap.
    #[inline]
    pub fn bonded(&self, k: usize) -> bool {
        self.live[k] && self.extra.get(k).is_some_and(|e| e.bonded)
    }
}

/// Write access to a contiguous range of a [`PairHistory`] (indices relative to the range), so
/// that threads can own disjoint pieces of the list.
pub(crate) struct HistMut<'a> {
    live: &'a mut [bool],
    tangential: &'a mut [DVec3],
    extra: &'a mut [Extra],
    full: bool,
}

impl<'a> HistMut<'a> {
    /// Whether each pair holds history.
    #[inline]
    pub fn live_flags(&self) -> &[bool] {
        self.live
    }

    #[inline]
    pub fn live(&self, k: usize) -> bool {
        self.live[k]
    }

    #[inline]
    pub fn get(&self, k: usize) -> History {
        HistView { live: self.live, tangential: self.tangential, extra: self.extra }.get(k)
    }

    #[inline]
    pub fn bonded(&self, k: usize) -> bool {
        HistView { live: self.live, tangential: self.tangential, extra: self.extra }.bonded(k)
    }

    /// Stores `h` as pair k's history (without `full`, only its tangential spring).
    #[inline]
    pub fn set(&mut self, k: usize, h: History) {
        let live = if self.full { !h.is_empty() } else { h.tangential != DVec3::ZERO };
        if !live && !self.live[k] {
            return;
        }
        self.live[k] = live;
        self.tangential[k] = h.tangential;
        if self.full {
            self.extra[k] = Extra { rolling: h.rolling, twist: h.twist, bonded: h.bonded };
        }
    }

    /// Pair k's tangential spring (zero without history).
    #[inline(always)]
    pub fn tangential(&self, k: usize) -> DVec3 {
        if self.live[k] {
            self.tangential[k]
        } else {
            DVec3::ZERO
        }
    }

    /// Sets pair k's tangential spring, keeping the rest of its history: what
    /// `set(k, History { tangential: xi, ..self.get(k) })` does, without building a
    /// [`History`] for the store that holds only springs (the fast path writes one spring per
    /// contact, and a whole history built and split again costs it measurably).
    #[inline(always)]
    pub fn set_tangential(&mut self, k: usize, xi: DVec3) {
        if self.full {
            let h = self.get(k);
            self.set(k, History { tangential: xi, ..h });
            return;
        }
        let live = xi != DVec3::ZERO;
        if !live && !self.live[k] {
            return;
        }
        self.live[k] = live;
        self.tangential[k] = xi;
    }

    /// Copies `src` (of the same length and kind) into this range.
    pub fn copy_from(&mut self, src: &PairHistory) {
        self.live.copy_from_slice(&src.live);
        self.tangential.copy_from_slice(&src.tangential);
        if self.full {
            self.extra.copy_from_slice(&src.extra);
        }
    }

    /// Splits off the first `len` pairs.
    pub fn split_at(self, len: usize) -> (HistMut<'a>, HistMut<'a>) {
        let (l, lr) = self.live.split_at_mut(len);
        let (t, tr) = self.tangential.split_at_mut(len);
        let (e, er) = if self.full { self.extra.split_at_mut(len) } else { (&mut [][..], &mut [][..]) };
        (
            HistMut { live: l, tangential: t, extra: e, full: self.full },
            HistMut { live: lr, tangential: tr, extra: er, full: self.full },
        )
    }
}
