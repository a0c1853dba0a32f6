//! Small helpers that several modules need and no one module owns.

/// Bytes a vector holds on the heap (its capacity).
pub(crate) fn heap_bytes<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}
