//! Small helpers that several modules need and no one module owns.

/// Sorts `v[from..]` and keeps each value there once (the items before `from` untouched).
pub(crate) fn sort_dedup_tail(v: &mut Vec<u32>, from: usize) {
    v[from..].sort_unstable();
    let mut kept = from;
    for k in from..v.len() {
        if k == from || v[k] != v[kept - 1] {
            v[kept] = v[k];
            kept += 1;
        }
    }
    v.truncate(kept);
}

/// Bytes a vector holds on the heap (its capacity).
pub(crate) fn heap_bytes<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}
