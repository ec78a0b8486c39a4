//! Fixed-chunk parallel helpers: work is split into chunks of [`CHUNK`] points whatever the
//! thread count, and results are joined in chunk order, so one and two threads give the same
//! bits. Each chunk polls the [`Progress`] before it starts.
use std::ops::Range;

use rayon::prelude::*;

use crate::{Progress, Result};

/// Points per chunk of parallel work (fixed: results never depend on the thread count).
pub(crate) const CHUNK: usize = 2048;

/// Runs `f` on consecutive ranges of `0..n` in parallel and returns the results in range order.
pub(crate) fn map_chunks<R, F>(n: usize, progress: &Progress, f: F) -> Result<Vec<R>>
where
    R: Send,
    F: Fn(Range<usize>) -> R + Sync,
{
    let chunks = n.div_ceil(CHUNK);
    (0..chunks)
        .into_par_iter()
        .map(|c| {
            progress.check()?;
            let r = c * CHUNK..((c + 1) * CHUNK).min(n);
            let len = r.len() as u64;
            let out = f(r);
            progress.advance(len);
            Ok(out)
        })
        .collect()
}

/// Maps every index of `0..n` through `f` in parallel (fixed chunks), in index order.
pub(crate) fn map_points<T, F>(n: usize, progress: &Progress, f: F) -> Result<Vec<T>>
where
    T: Send,
    F: Fn(usize) -> T + Sync,
{
    let parts = map_chunks(n, progress, |r| r.map(&f).collect::<Vec<T>>())?;
    let mut out = Vec::with_capacity(n);
    for p in parts {
        out.extend(p);
    }
    Ok(out)
}

/// Sum in index order (the same bits on any thread count).
pub(crate) fn ordered_sum(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0, |a, b| a + b)
}

/// Fills `n` rows of `k` values in parallel, chunk by chunk (as [`map_chunks`]): `f` gets a
/// per-thread state made by `init`, the chunk's range of `0..n` and its rows to write.
pub(crate) fn fill_rows<T, S, I, F>(n: usize, k: usize, progress: &Progress, init: I, f: F) -> Result<Vec<T>>
where
    T: Copy + Default + Send,
    I: Fn() -> S + Sync + Send,
    F: Fn(&mut S, Range<usize>, &mut [T]) + Sync + Send,
{
    let mut out = vec![T::default(); n * k];
    if k == 0 {
        return Ok(out);
    }
    out.par_chunks_mut(CHUNK * k).enumerate().try_for_each_init(init, |state, (c, rows)| {
        progress.check()?;
        let r = c * CHUNK..((c + 1) * CHUNK).min(n);
        let len = r.len() as u64;
        f(state, r, rows);
        progress.advance(len);
        Ok(())
    })?;
    Ok(out)
}

/// The slices one after the other, copied in parallel.
pub(crate) fn concat<T: Copy + Default + Send + Sync>(parts: &[&[T]]) -> Vec<T> {
    let mut out = vec![T::default(); parts.iter().map(|p| p.len()).sum()];
    let mut dst = Vec::with_capacity(parts.len());
    let mut rest = &mut out[..];
    for p in parts {
        let (a, b) = rest.split_at_mut(p.len());
        dst.push(a);
        rest = b;
    }
    dst.into_par_iter().zip(parts).for_each(|(d, p)| d.copy_from_slice(p));
    out
}
