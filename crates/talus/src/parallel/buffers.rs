//! Per-thread (or per-block) buffers kept from step to step ([`Buffers`]).

use std::sync::{Mutex, MutexGuard, PoisonError};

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
