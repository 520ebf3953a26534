//! Hands a pass's chunks to the pool's threads so that each thread gets the same chunks
//! step after step.
//!
//! Why not a plain rayon `par_iter`: at N ≈ 10⁴ a step touches ≈ 3 MB, more than one core's
//! L2 (2 MB here) but about two halves of it. rayon gives a chunk to whichever thread is free
//! first, so from pass to pass a chunk's data moves between the cores' caches. Here thread t
//! owns the t-th of T equal ranges of chunks and takes them from the front; a thread that
//! has run out takes chunks from the back of another's range. On a quiet machine every
//! thread keeps its own range (its data stays in its L2); on a noisy one a delayed thread
//! loses chunks from the end of its range only.
//!
//! Against rayon jobs of one chunk each: 2 threads, N = 9261, median 0.760 → 0.729 s per 3000
//! steps (one join per pass instead of one per chunk, and the affinity).
//!
//! Results never depend on who ran a chunk: each chunk writes only its own outputs, and
//! per-chunk results are combined afterwards in chunk order.

use std::marker::PhantomData;
use std::sync::atomic::{AtomicU64, Ordering};

/// One thread's range of chunks, `front .. back` packed as `back << 32 | front`, on its own
/// cache line (the owner and the thieves write it).
#[repr(align(128))]
struct Range(AtomicU64);

impl Range {
    fn new(front: usize, back: usize) -> Range {
        Range(AtomicU64::new(((back as u64) << 32) | front as u64))
    }

    /// The first chunk left (the owner's end).
    fn take_front(&self) -> Option<usize> {
        self.take(|f, b| (f < b).then(|| (f, f + 1, b)))
    }

    /// The last chunk left (a thief's end).
    fn take_back(&self) -> Option<usize> {
        self.take(|f, b| (f < b).then(|| (b - 1, f, b - 1)))
    }

    fn take(&self, pick: impl Fn(u64, u64) -> Option<(u64, u64, u64)>) -> Option<usize> {
        let mut cur = self.0.load(Ordering::Acquire);
        loop {
            let (f, b) = (cur & 0xffff_ffff, cur >> 32);
            let (got, f2, b2) = pick(f, b)?;
            match self.0.compare_exchange_weak(
                cur,
                (b2 << 32) | f2,
                Ordering::AcqRel,
                Ordering::Acquire,
            ) {
                Ok(_) => return Some(got as usize),
                Err(now) => cur = now,
            }
        }
    }
}

/// Runs `f(c)` once for every chunk `c < chunks`, on all of the current rayon pool's threads
/// (on the calling thread alone when `serial` or when there is one thread or one chunk).
/// Each index is handed out exactly once: this is what makes [`SplitMut::chunk`] sound.
pub fn for_each_chunk(chunks: usize, serial: bool, f: impl Fn(usize) + Sync) {
    let threads = rayon::current_num_threads().min(chunks);
    assert!(chunks < u32::MAX as usize, "{chunks} chunks");
    if serial || threads <= 1 {
        (0..chunks).for_each(f);
        return;
    }
    let ranges: Vec<Range> = (0..threads)
        .map(|t| Range::new(t * chunks / threads, (t + 1) * chunks / threads))
        .collect();
    let work = || {
        // rayon's thread index is stable for the pool's lifetime: the same thread owns the
        // same range every pass. A worker started on a thread that already ran one (a late
        // steal) finds every range empty and returns.
        let me = rayon::current_thread_index().unwrap_or(0) % threads;
        while let Some(c) = ranges[me].take_front() {
            f(c);
        }
        for k in 1..threads {
            let other = &ranges[(me + k) % threads];
            while let Some(c) = other.take_back() {
                f(c);
            }
        }
    };
    spawn(threads, &work);
}

/// `f(c)` for every chunk `c < chunks` as [`for_each_chunk`] runs it, the results in chunk
/// order.
pub fn map_chunks<R: Send>(chunks: usize, serial: bool, f: impl Fn(usize) -> R + Sync) -> Vec<R> {
    let mut out: Vec<Option<R>> = (0..chunks).map(|_| None).collect();
    let slots = SplitMut::new(&mut out, 1);
    for_each_chunk(chunks, serial, |c| {
        // SAFETY: `c` comes from for_each_chunk, which hands out each index once.
        let slot = unsafe { slots.chunk(c) };
        slot[0] = Some(f(c));
    });
    out.into_iter()
        .map(|r| r.expect("for_each_chunk runs every chunk"))
        .collect()
}

/// `copies` calls of `work`, spread over the pool by nested joins.
fn spawn(copies: usize, work: &(impl Fn() + Sync)) {
    if copies <= 1 {
        work();
    } else {
        let half = copies / 2;
        rayon::join(|| spawn(copies - half, work), || spawn(half, work));
    }
}

/// A mutable slice cut into chunks of `size` that threads may take one at a time.
pub struct SplitMut<'a, T> {
    ptr: *mut T,
    len: usize,
    size: usize,
    _slice: PhantomData<&'a mut [T]>,
}

// SAFETY: a SplitMut only hands out disjoint chunks (see `chunk`); it is a `&mut [T]`
// shared between threads, so it needs what sending the elements needs.
unsafe impl<T: Send> Sync for SplitMut<'_, T> {}
unsafe impl<T: Send> Send for SplitMut<'_, T> {}

impl<'a, T> SplitMut<'a, T> {
    pub fn new(slice: &'a mut [T], size: usize) -> SplitMut<'a, T> {
        assert!(size > 0);
        SplitMut {
            ptr: slice.as_mut_ptr(),
            len: slice.len(),
            size,
            _slice: PhantomData,
        }
    }

    /// Chunks of `size` (the last may be shorter).
    pub fn chunks(&self) -> usize {
        self.len.div_ceil(self.size)
    }

    /// Chunk `c`.
    ///
    /// # Safety
    /// No two live references to the same chunk: call it at most once per chunk index while
    /// the result is in use, as inside [`for_each_chunk`] with the index it hands out.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn chunk(&self, c: usize) -> &mut [T] {
        let start = c * self.size;
        assert!(start < self.len, "chunk {c} of {}", self.chunks());
        let n = self.size.min(self.len - start);
        std::slice::from_raw_parts_mut(self.ptr.add(start), n)
    }

    /// Elements `start .. end`, for chunks of varying length.
    ///
    /// # Safety
    /// No two live references to overlapping ranges.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn range(&self, start: usize, end: usize) -> &mut [T] {
        assert!(
            start <= end && end <= self.len,
            "{start}..{end} of {}",
            self.len
        );
        std::slice::from_raw_parts_mut(self.ptr.add(start), end - start)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_chunk_runs_once_on_any_thread_count() {
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for chunks in [0, 1, 2, 5, 37, 1000] {
                let mut hits = vec![0u32; chunks];
                pool.install(|| {
                    let split = SplitMut::new(&mut hits, 1);
                    for_each_chunk(chunks, false, |c| {
                        // SAFETY: `c` comes from for_each_chunk.
                        let slot = unsafe { split.chunk(c) };
                        slot[0] += 1;
                    });
                });
                assert!(hits.iter().all(|&h| h == 1), "{threads} threads, {chunks}");
            }
        }
    }

    #[test]
    fn a_split_covers_the_slice_with_a_short_last_chunk() {
        let mut v: Vec<usize> = (0..10).collect();
        let s = SplitMut::new(&mut v, 4);
        assert_eq!(s.chunks(), 3);
        // SAFETY: each chunk once.
        let (a, b, c) = unsafe { (s.chunk(0), s.chunk(1), s.chunk(2)) };
        assert_eq!((a.len(), b.len(), c.len()), (4, 4, 2));
        assert_eq!(c, &[8, 9]);
    }
}
