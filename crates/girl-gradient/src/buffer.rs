//! [`HugeBuffer`]: the workspace's large per-call arrays, on transparent huge pages where the
//! system offers them.
//!
//! The first touch of fresh memory costs one page fault per 4 KiB page. On the virtual machines
//! we measure on that is 2.2 µs per page (docs/performance.md), so the 12 MB a 20-D GB
//! `estimate` on 1000 × 50 steps writes (per-episode contributions, running scores, chunk
//! partials) cost 6–7 ms of faults in a fresh process, more than the estimate itself. Mapped
//! with `madvise(MADV_HUGEPAGE)`, the same memory faults once per 2 MiB.

use std::ops::{Deref, DerefMut};

/// Buffers of at least this many bytes are mapped (Linux); smaller ones live on the heap.
#[cfg(target_os = "linux")]
const MAPPED_MIN_BYTES: usize = 1 << 20;

/// The transparent huge page size the mappings are aligned to (x86-64 and aarch64 with 4 KiB
/// base pages; elsewhere the advice is harmless and the pages stay small).
#[cfg(target_os = "linux")]
const HUGE_PAGE_BYTES: usize = 2 << 20;

/// A growable `f64` array. From [`MAPPED_MIN_BYTES`] on Linux its storage is an anonymous memory
/// mapping advised for transparent huge pages and aligned to them; otherwise, when the mapping
/// is refused and on other systems, a `Vec`. The contents after [`resize`](Self::resize) are
/// unspecified (callers write before reading; a new mapping is not filled), after
/// [`zeroed`](Self::zeroed) all zero.
#[derive(Default)]
pub(crate) struct HugeBuffer {
    heap: Vec<f64>,
    #[cfg(target_os = "linux")]
    mapped: Option<Mapped>,
    len: usize,
}

/// A mapping and the part of it, aligned to [`HUGE_PAGE_BYTES`], that holds the values.
#[cfg(target_os = "linux")]
struct Mapped {
    map: memmap2::MmapMut,
    offset: usize,
    /// Values that fit from `offset` on.
    capacity: usize,
}

impl HugeBuffer {
    /// Values the storage holds without growing.
    pub(crate) fn capacity(&self) -> usize {
        #[cfg(target_os = "linux")]
        if let Some(m) = &self.mapped {
            return m.capacity;
        }
        self.heap.len()
    }

    /// Sets the length to `len`, growing the storage if needed; the contents are unspecified.
    pub(crate) fn resize(&mut self, len: usize) {
        self.reserve(len);
    }

    /// Sets the length to `len` with every value zero (fresh mapped pages are zero already and
    /// are not written).
    pub(crate) fn zeroed(&mut self, len: usize) {
        if !self.reserve(len) {
            self.fill(0.0);
        }
    }

    /// Sets the length to `len`; `true` when the storage is a fresh mapping (all zero).
    fn reserve(&mut self, len: usize) -> bool {
        self.len = len;
        if len <= self.capacity() {
            return false;
        }
        #[cfg(target_os = "linux")]
        if let Some(mapped) = len
            .checked_mul(8)
            .filter(|&bytes| bytes >= MAPPED_MIN_BYTES)
            .and_then(Mapped::new)
        {
            self.mapped = Some(mapped);
            self.heap = Vec::new();
            return true;
        }
        #[cfg(target_os = "linux")]
        {
            self.mapped = None;
        }
        self.heap.resize(len, 0.0);
        false
    }
}

#[cfg(target_os = "linux")]
impl Mapped {
    /// An anonymous mapping with room for `bytes` from a huge-page boundary on, advised for
    /// huge pages; `None` when the system refuses the mapping (the caller falls back to the
    /// heap). A refused advice leaves ordinary pages, which is still correct.
    fn new(bytes: usize) -> Option<Self> {
        let rounded = bytes.checked_next_multiple_of(HUGE_PAGE_BYTES)?;
        let map = memmap2::MmapMut::map_anon(rounded.checked_add(HUGE_PAGE_BYTES)?).ok()?;
        // Advice only: with THP off (or `never`) the pages stay 4 KiB.
        let _ = map.advise(memmap2::Advice::HugePage);
        let addr = map.as_ptr() as usize;
        let offset = addr.next_multiple_of(HUGE_PAGE_BYTES) - addr;
        Some(Self {
            map,
            offset,
            capacity: rounded / 8,
        })
    }
}

impl Deref for HugeBuffer {
    type Target = [f64];

    fn deref(&self) -> &[f64] {
        #[cfg(target_os = "linux")]
        if let Some(m) = &self.mapped {
            // Page-aligned bytes, a multiple of 8 long: the cast cannot fail.
            return bytemuck::cast_slice(&m.map[m.offset..m.offset + self.len * 8]);
        }
        &self.heap[..self.len]
    }
}

impl DerefMut for HugeBuffer {
    fn deref_mut(&mut self) -> &mut [f64] {
        #[cfg(target_os = "linux")]
        if let Some(m) = &mut self.mapped {
            return bytemuck::cast_slice_mut(&mut m.map[m.offset..m.offset + self.len * 8]);
        }
        &mut self.heap[..self.len]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Growing, shrinking and zeroing keep the length and the values a `Vec` would, on the
    /// heap and mapped alike (3·2¹⁸ values = 6 MiB is mapped on Linux).
    #[test]
    fn behaves_as_a_vec_across_sizes() {
        let mut b = HugeBuffer::default();
        for len in [0, 10, 3 << 18, 100, 3 << 18, 1 << 19, 7] {
            b.zeroed(len);
            assert_eq!(b.len(), len);
            assert!(b.iter().all(|&v| v == 0.0));
            for (i, v) in b.iter_mut().enumerate() {
                *v = i as f64;
            }
            b.resize(len);
            assert!(b.iter().enumerate().all(|(i, &v)| v == i as f64));
            assert!(b.capacity() >= len);
        }
    }

    /// On Linux a large buffer is mapped, aligned to a huge page, and holds its values.
    #[cfg(target_os = "linux")]
    #[test]
    fn large_buffers_are_mapped_at_huge_page_boundaries() {
        let mut b = HugeBuffer::default();
        b.zeroed(MAPPED_MIN_BYTES / 8);
        let m = b.mapped.as_ref().expect("a mapping");
        assert_eq!((m.map.as_ptr() as usize + m.offset) % HUGE_PAGE_BYTES, 0);
        assert_eq!(b.as_ptr() as usize % HUGE_PAGE_BYTES, 0);
        b.zeroed(10);
        assert!(b.mapped.is_some(), "a smaller length keeps the mapping");
    }
}
