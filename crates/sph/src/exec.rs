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
