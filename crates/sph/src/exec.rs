//! Execution policy: the particle loops in gather form, parallel (rayon) or sequential.
//!
//! Each loop body computes the outputs of ONE particle from its neighbours and writes them once;
//! the returned reduction (a max) is exact in any order, so both policies give identical results.

use crate::config::Execution;
use rayon::prelude::*;

/// Runs `f(i, &mut out[i])` for every `i`, returning the max of the returned values (>= `init`).
pub(crate) fn fill_max<T, F>(exec: Execution, out: &mut [T], init: f64, f: F) -> f64
where
    T: Send,
    F: Fn(usize, &mut T) -> f64 + Sync + Send,
{
    match exec {
        Execution::Sequential => out
            .iter_mut()
            .enumerate()
            .fold(init, |m, (i, o)| m.max(f(i, o))),
        Execution::Parallel => out
            .par_iter_mut()
            .enumerate()
            .map(|(i, o)| f(i, o))
            .reduce(|| init, f64::max),
    }
}

/// Like [`fill_max`] with two outputs per particle.
pub(crate) fn fill2_max<T, U, F>(exec: Execution, a: &mut [T], b: &mut [U], init: f64, f: F) -> f64
where
    T: Send,
    U: Send,
    F: Fn(usize, &mut T, &mut U) -> f64 + Sync + Send,
{
    match exec {
        Execution::Sequential => a
            .iter_mut()
            .zip(b.iter_mut())
            .enumerate()
            .fold(init, |m, (i, (x, y))| m.max(f(i, x, y))),
        Execution::Parallel => a
            .par_iter_mut()
            .zip(b.par_iter_mut())
            .enumerate()
            .map(|(i, (x, y))| f(i, x, y))
            .reduce(|| init, f64::max),
    }
}

/// Runs `f(lo, &mut a[lo..hi], &mut b[lo..hi], &mut states[c])` for the fixed chunks
/// `lo = c * chunk`, `hi = min(lo + chunk, n)` of two per-particle outputs, each chunk with its
/// own state (written by the chunk's task only, in index order): the same states and outputs
/// under either policy and any thread count, as the chunk boundaries do not depend on them.
pub(crate) fn fill2_chunks<T, U, S, F>(
    exec: Execution,
    a: &mut [T],
    b: &mut [U],
    chunk: usize,
    states: &mut [S],
    f: F,
) where
    T: Send,
    U: Send,
    S: Send,
    F: Fn(usize, &mut [T], &mut [U], &mut S) + Sync + Send,
{
    assert_eq!(a.len(), b.len(), "two outputs per particle");
    assert_eq!(states.len(), a.len().div_ceil(chunk), "one state per chunk");
    match exec {
        Execution::Sequential => {
            for (c, ((x, y), st)) in a
                .chunks_mut(chunk)
                .zip(b.chunks_mut(chunk))
                .zip(states.iter_mut())
                .enumerate()
            {
                f(c * chunk, x, y, st);
            }
        }
        Execution::Parallel => a
            .par_chunks_mut(chunk)
            .zip(b.par_chunks_mut(chunk))
            .zip(states.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((x, y), st))| f(c * chunk, x, y, st)),
    }
}

/// Runs `f(lo, &mut a[lo..hi], &states[c])` for the fixed chunks of [`fill2_chunks`], each
/// chunk reading its own state.
pub(crate) fn fill_chunks<T, S, F>(exec: Execution, a: &mut [T], chunk: usize, states: &[S], f: F)
where
    T: Send,
    S: Sync,
    F: Fn(usize, &mut [T], &S) + Sync + Send,
{
    assert_eq!(states.len(), a.len().div_ceil(chunk), "one state per chunk");
    match exec {
        Execution::Sequential => {
            for (c, (x, st)) in a.chunks_mut(chunk).zip(states.iter()).enumerate() {
                f(c * chunk, x, st);
            }
        }
        Execution::Parallel => a
            .par_chunks_mut(chunk)
            .zip(states.par_iter())
            .enumerate()
            .for_each(|(c, (x, st))| f(c * chunk, x, st)),
    }
}

/// Min over `0..n` of `f(i)` (>= nothing: returns `init` for n = 0).
pub(crate) fn min_over<F>(exec: Execution, n: usize, init: f64, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync + Send,
{
    match exec {
        Execution::Sequential => (0..n).fold(init, |m, i| m.min(f(i))),
        Execution::Parallel => (0..n).into_par_iter().map(f).reduce(|| init, f64::min),
    }
}

/// Runs `f(s, start, end)` for the slabs `s`, `bounds[s]..bounds[s + 1]`, of a symmetric pair
/// pass: first every even slab, then every odd one, each slab sequentially in index order (in
/// parallel, the slabs of one parity on the rayon pool). A slab may write to its own particles
/// and to those of the next slab only, so that no two running slabs write the same particle;
/// the order of the writes to each particle is the same under either policy and any number of
/// threads (bitwise the same sums).
pub(crate) fn for_each_slab<F>(exec: Execution, bounds: &[usize], f: F)
where
    F: Fn(usize, usize, usize) + Sync + Send,
{
    let n = bounds.len().saturating_sub(1);
    for parity in 0..2 {
        match exec {
            Execution::Sequential => {
                for s in (parity..n).step_by(2) {
                    f(s, bounds[s], bounds[s + 1]);
                }
            }
            Execution::Parallel => (parity..n)
                .into_par_iter()
                .step_by(2)
                .for_each(|s| f(s, bounds[s], bounds[s + 1])),
        }
    }
}

/// Per-particle accumulators written by the slabs of [`for_each_slab`] through a shared
/// pointer (lock-free: the slab discipline keeps the writers of one particle apart in time).
#[derive(Debug, Clone, Copy)]
pub(crate) struct SlabAccumulators<T> {
    ptr: *mut T,
    len: usize,
}

// SAFETY: the pointer is only dereferenced through `add`, whose callers keep concurrent writes
// to distinct elements (the slab discipline of `for_each_slab`).
unsafe impl<T: Send> Send for SlabAccumulators<T> {}
// SAFETY: as above.
unsafe impl<T: Send> Sync for SlabAccumulators<T> {}

impl<T> SlabAccumulators<T> {
    /// Shares `out` (borrowed mutably for the lifetime of the pass by the caller).
    pub(crate) fn new(out: &mut [T]) -> Self {
        Self {
            ptr: out.as_mut_ptr(),
            len: out.len(),
        }
    }

    /// The accumulator of particle `i`.
    ///
    /// # Safety
    /// `i < len`, the shared slice is alive and not otherwise borrowed, and no other thread
    /// accesses element `i` at the same time.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)] // exclusive per element by the slab discipline
    pub(crate) unsafe fn get(&self, i: usize) -> &mut T {
        debug_assert!(i < self.len);
        // SAFETY: see the contract.
        unsafe { &mut *self.ptr.add(i) }
    }
}
