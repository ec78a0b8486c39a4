//! kNN and radius lists of every point of a [`KdTree`], one leaf at a time.
//!
//! The points of a leaf are close together, so one tree walk gathers the candidates of all of
//! them: every point within `h + t` of the leaf's centre `c`, `h` the leaf's radius about `c`
//! and `t` the search radius. For a query `q` of the leaf that set holds every point within
//! `h + t − |q − c| >= t` of `q`, so a filter of the gathered points by distance is exact. The
//! gathered points are copied to flat coordinate arrays, where the distances of a query to all
//! of them vectorise.
//!
//! For kNN, `t` is the largest k-th distance of the previous leaf times [`GROW`]: when fewer than
//! `k` points lie within it the query widens to its full guarantee radius, then falls back to a
//! single tree search, so results stay exact whatever the estimate.
use std::ops::Range;

use super::kdtree::{dist2, Best, KdTree};

/// Most slots queried from one gather.
const BATCH: usize = 32;
/// Points per prefilter mask.
const LANES: usize = 16;
/// Margin on the k-th distance carried from one leaf to the next.
const GROW: f64 = 1.15;
/// Relative widening of the gather radius: covers the rounding of `h + t − |q − c|`.
const WIDEN: f64 = 1.0 + 1e-9;
/// A batch whose radius `h` exceeds this many search radii `t` is split into its leaves: it
/// mostly joins a leaf of the surface to one of scattered outliers, and one gather about both
/// would load a wide ball for every query of the surface leaf.
const SPREAD: f64 = 2.0;

/// Reusable buffers of one thread's batches.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// Gathered slots, and their coordinates relative to the batch centre in `f32`.
    slots: Vec<u32>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    /// Exact candidates of the current query as [`key`]s.
    cand: Vec<u64>,
    dk2: Vec<f64>,
    best: Best,
}

/// A gather: centre and radius.
#[derive(Debug, Clone, Copy)]
struct Ball {
    c: [f64; 3],
    g: f64,
}

impl Ball {
    /// Bound on the error of an `f32` distance between points within `g` of `c`, plus margin.
    fn slack(&self) -> f64 {
        1e-5 * self.g + 1e-30
    }
}

/// A candidate as one integer: its distance rounded to `f32` (rounding keeps the order, and the
/// bits of a float >= +0 sort as it does) above its index in the gather. Sorting these is
/// cheaper than sorting `(f64, id)`; [`Scratch::sort_exact`] then orders the rare candidates
/// whose rounded distances tie.
#[inline]
fn key(d: f64, j: usize) -> u64 {
    (u64::from((d as f32).to_bits()) << 32) | j as u64
}

#[inline]
fn key_rounded(k: u64) -> u32 {
    (k >> 32) as u32
}

#[inline]
fn key_slot(k: u64) -> usize {
    k as u32 as usize
}

impl Scratch {
    /// Copies the gathered slots' coordinates, relative to `c`, to the flat `f32` arrays.
    fn load(&mut self, tree: &KdTree, c: &[f64; 3]) {
        self.xs.clear();
        self.ys.clear();
        self.zs.clear();
        for &s in &self.slots {
            let p = &tree.pts[s as usize];
            self.xs.push((p[0] - c[0]) as f32);
            self.ys.push((p[1] - c[1]) as f32);
            self.zs.push((p[2] - c[2]) as f32);
        }
    }

    /// Loaded points within `r` of `q` (exact `f64` test after an `f32` prefilter, relative to
    /// the centre `c`, widened by `slack`), slot `skip` left out, into `cand` as [`key`]s.
    fn filter(&mut self, tree: &KdTree, q: &[f64; 3], c: &[f64; 3], r: f64, slack: f64, skip: usize) {
        let t = ((r + slack) * (r + slack)) as f32 * (1.0 + 1e-6);
        let qr = [(q[0] - c[0]) as f32, (q[1] - c[1]) as f32, (q[2] - c[2]) as f32];
        let r2 = r * r;
        self.cand.clear();
        let (xs, ys, zs) = (&self.xs, &self.ys, &self.zs);
        let m = xs.len();
        let mut base = 0;
        while base < m {
            let end = (base + LANES).min(m);
            // A mask of the lanes that pass (vectorises; most chunks have none).
            let mut mask = 0u32;
            for (i, ((x, y), z)) in xs[base..end].iter().zip(&ys[base..end]).zip(&zs[base..end]).enumerate() {
                let (dx, dy, dz) = (x - qr[0], y - qr[1], z - qr[2]);
                mask |= u32::from(dx * dx + dy * dy + dz * dz <= t) << i;
            }
            while mask != 0 {
                let j = base + mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let s = self.slots[j] as usize;
                let d = dist2(&tree.pts[s], q);
                if d <= r2 && s != skip {
                    self.cand.push(key(d, j));
                }
            }
            base = end;
        }
    }

    /// Slot of gathered candidate `c`.
    #[inline]
    fn slot(&self, c: u64) -> usize {
        self.slots[key_slot(c)] as usize
    }

    /// Sorts `cand[..m]` by exact `(dist2, id)` to `q`.
    fn sort_exact(&mut self, tree: &KdTree, q: &[f64; 3], m: usize) {
        self.cand[..m].sort_unstable();
        // Sorted by rounded distance: only runs of equal rounded distances can be out of the
        // exact order. Each run is sorted on its own, in O(r log r): coincident points make one
        // run of all of them (an insertion sort there made a pile of n duplicates cost n³).
        let (slots, ids, pts) = (&self.slots, &tree.ids, &tree.pts);
        let exact = |c: &u64| {
            let s = slots[key_slot(*c)] as usize;
            (dist2(&pts[s], q), ids[s])
        };
        let mut start = 0;
        while start < m {
            let r = key_rounded(self.cand[start]);
            let end = start + self.cand[start..m].iter().take_while(|&&c| key_rounded(c) == r).count();
            if end - start > 1 {
                self.cand[start..end].sort_unstable_by(|a, b| {
                    let (a, b) = (exact(a), exact(b));
                    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
                });
            }
            start = end;
        }
    }

    /// Leaves the `k` nearest candidates to `q` at the front of `cand`, in exact order.
    fn take_nearest(&mut self, tree: &KdTree, q: &[f64; 3], k: usize) {
        let n = self.cand.len();
        // Mostly a few more than k: sorting them all beats a selection first.
        let m = if n > 2 * k {
            self.cand.select_nth_unstable(k - 1);
            // Candidates whose rounded distance ties the k-th's may still come first.
            let h = key_rounded(self.cand[k - 1]);
            let mut m = k;
            for i in k..n {
                if key_rounded(self.cand[i]) == h {
                    self.cand.swap(m, i);
                    m += 1;
                }
            }
            m
        } else {
            n
        };
        self.sort_exact(tree, q, m);
    }
}

impl KdTree {
    /// Centre of the bounding box of slots `leaf` and the largest distance from it to them.
    fn leaf_ball(&self, leaf: Range<usize>) -> ([f64; 3], f64) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.pts[leaf.clone()] {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let c = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])];
        let h2 = self.pts[leaf].iter().fold(0.0f64, |m, p| m.max(dist2(p, &c)));
        (c, h2.sqrt())
    }

    /// True when the run of leaves `run` holds more than one leaf.
    fn several_leaves(&self, run: &Range<usize>) -> bool {
        let next = self.leaves.partition_point(|&st| st as usize <= run.start);
        next < self.leaves.len() && (self.leaves[next] as usize) < run.end
    }

    /// The leaves of the run `run`, each with its part of `qs`.
    fn leaves_of(&self, run: Range<usize>, qs: Range<usize>) -> Vec<(Range<usize>, Range<usize>)> {
        let first = self.leaves.partition_point(|&st| st as usize <= run.start) - 1;
        let mut out = Vec::new();
        for w in self.leaves[first..].windows(2) {
            let (a, b) = (w[0] as usize, w[1] as usize);
            if a >= run.end {
                break;
            }
            out.push((a..b, a.max(qs.start)..b.min(qs.end)));
        }
        out
    }

    /// Runs of whole leaves of at most [`BATCH`] slots (a single leaf if larger) overlapping
    /// `range`: (the run, its part in `range`).
    fn batches_in(&self, range: Range<usize>) -> Vec<(Range<usize>, Range<usize>)> {
        let mut out = Vec::new();
        let nl = self.leaves.len();
        let mut l = self.leaves.partition_point(|&st| st as usize <= range.start).saturating_sub(1);
        while l + 1 < nl && (self.leaves[l] as usize) < range.end {
            let a = self.leaves[l] as usize;
            let mut m = l + 1;
            while m + 1 < nl && self.leaves[m + 1] as usize - a <= BATCH && (self.leaves[m] as usize) < range.end {
                m += 1;
            }
            let b = self.leaves[m] as usize;
            out.push((a..b, a.max(range.start)..b.min(range.end)));
            l = m;
        }
        out
    }

    /// Appends the `k` nearest other points of every slot in `range` (`k` ids per slot, nearest
    /// first, ties by id, slot order) to `out`. `k` must be below [`KdTree::len`].
    pub(crate) fn knn_slots(&self, range: Range<usize>, k: usize, sc: &mut Scratch, out: &mut Vec<u32>) {
        if k == 0 {
            return;
        }
        let mut r_est = None;
        for (leaf, qs) in self.batches_in(range) {
            r_est = self.knn_leaf(leaf, qs, k, r_est, sc, out);
        }
    }

    /// One slot by a tree search; returns its k-th squared distance.
    fn knn_single(&self, s: usize, k: usize, sc: &mut Scratch, out: &mut Vec<u32>) -> f64 {
        self.nearest(&self.pts[s], k, s, &mut sc.best);
        out.extend_from_slice(&sc.best.id);
        sc.best.d2.last().copied().unwrap_or(0.0)
    }

    /// Gathers the points within `g = h + t` of `c` (at most `cap`) and loads them; None if
    /// more.
    fn load_ball(&self, (c, h): ([f64; 3], f64), t: f64, cap: usize, sc: &mut Scratch) -> Option<Ball> {
        let g = h + t;
        // Beyond 1e15 mm the f32 prefilter would overflow: such batches go singly.
        if !(g < 1e15) {
            return None;
        }
        sc.slots.clear();
        let gw = g * WIDEN;
        if !self.gather(&c, gw * gw, cap, &mut sc.slots) {
            return None;
        }
        sc.load(self, &c);
        Some(Ball { c, g })
    }

    /// The slots `qs` of the batch `leaf`; returns the k-th distance estimate for the next
    /// batch (None when this one mostly went to single searches).
    fn knn_leaf(
        &self,
        leaf: Range<usize>,
        qs: Range<usize>,
        k: usize,
        r_est: Option<f64>,
        sc: &mut Scratch,
        out: &mut Vec<u32>,
    ) -> Option<f64> {
        if qs.is_empty() {
            return r_est;
        }
        // A batch worth its gather holds some tens of points per query.
        let cap = 16 * (k + 1) + 8 * leaf.len() + 64;
        sc.dk2.clear();
        let mut start = qs.start;
        let single = |s: usize, sc: &mut Scratch, out: &mut Vec<u32>| {
            let d = self.knn_single(s, k, sc, out);
            sc.dk2.push(d);
            d.sqrt()
        };
        let several = self.several_leaves(&leaf);
        let lb = self.leaf_ball(leaf.clone());
        let try_ball = |t: f64, sc: &mut Scratch| {
            if several && lb.1 > SPREAD * t {
                return None;
            }
            self.load_ball(lb, t, cap, sc).map(|b| (b, t))
        };
        let mut ball = r_est.and_then(|r| try_ball(r * GROW, sc));
        if ball.is_none() && several {
            return self.knn_leaves(leaf, qs, k, r_est, sc, out);
        }
        if ball.is_none() {
            // No estimate, or it was off: take this batch's own from its first point.
            let r = single(start, sc, out);
            start += 1;
            ball = try_ball(r * GROW, sc);
        }
        let Some((b, t)) = ball else {
            for s in start..qs.end {
                single(s, sc, out);
            }
            return None;
        };
        let slack = b.slack();
        let mut singles = 0;
        for s in start..qs.end {
            let q = self.pts[s];
            sc.filter(self, &q, &b.c, t, slack, s);
            if sc.cand.len() < k {
                // Every point within `g - |q - c|` of `q` was gathered.
                let gq = b.g - dist2(&q, &b.c).sqrt();
                sc.filter(self, &q, &b.c, gq, slack, s);
                if sc.cand.len() < k {
                    single(s, sc, out);
                    singles += 1;
                    continue;
                }
            }
            sc.take_nearest(self, &q, k);
            let kth = sc.slot(sc.cand[k - 1]);
            sc.dk2.push(dist2(&self.pts[kth], &q));
            out.extend(sc.cand[..k].iter().map(|&c| self.ids[sc.slot(c)]));
        }
        if 2 * singles > qs.len() {
            return None;
        }
        // The median: one outlier among the batch must not widen the next gather.
        let m = sc.dk2.len() / 2;
        let (_, d, _) = sc.dk2.select_nth_unstable_by(m, f64::total_cmp);
        Some(d.sqrt())
    }

    /// As [`Self::knn_leaf`], one leaf of the run `run` at a time.
    fn knn_leaves(
        &self,
        run: Range<usize>,
        qs: Range<usize>,
        k: usize,
        mut r_est: Option<f64>,
        sc: &mut Scratch,
        out: &mut Vec<u32>,
    ) -> Option<f64> {
        for (leaf, part) in self.leaves_of(run, qs) {
            r_est = self.knn_leaf(leaf, part, k, r_est, sc, out);
        }
        r_est
    }

    /// Appends the other points within `radius` of every slot in `range` to `ids` (nearest
    /// first, ties by id, slot order), and each slot's count to `lens`.
    pub(crate) fn within_slots(
        &self,
        range: Range<usize>,
        radius: f64,
        sc: &mut Scratch,
        ids: &mut Vec<u32>,
        lens: &mut Vec<u32>,
    ) {
        for (run, qs) in self.batches_in(range) {
            self.within_run(run, qs, radius, sc, ids, lens);
        }
    }

    /// As [`Self::within_slots`] for the slots `qs` of the run of leaves `run`.
    fn within_run(
        &self,
        run: Range<usize>,
        qs: Range<usize>,
        radius: f64,
        sc: &mut Scratch,
        ids: &mut Vec<u32>,
        lens: &mut Vec<u32>,
    ) {
        let lb = self.leaf_ball(run.clone());
        let spread = lb.1 > SPREAD * radius;
        if spread && self.several_leaves(&run) {
            for (leaf, part) in self.leaves_of(run, qs) {
                self.within_run(leaf, part, radius, sc, ids, lens);
            }
            return;
        }
        let ball = if spread { None } else { self.load_ball(lb, radius, usize::MAX, sc) };
        let Some(b) = ball else {
            // A leaf wider than the radius (scattered points), or coordinates beyond 1e15 mm:
            // single queries.
            let mut hits = Vec::new();
            for s in qs {
                hits.clear();
                self.within(&self.pts[s], radius * radius, s, &mut hits);
                hits.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                ids.extend(hits.iter().map(|x| x.1));
                lens.push(hits.len() as u32);
            }
            return;
        };
        let slack = b.slack();
        for s in qs {
            let q = self.pts[s];
            sc.filter(self, &q, &b.c, radius, slack, s);
            sc.sort_exact(self, &q, sc.cand.len());
            ids.extend(sc.cand.iter().map(|&c| self.ids[sc.slot(c)]));
            lens.push(sc.cand.len() as u32);
        }
    }
}

#[cfg(test)]
mod tests {
    use rayon::prelude::*;

    use super::*;

    fn lcg(s: &mut u64) -> f64 {
        *s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

    fn brute(pts: &[[f64; 3]], i: usize) -> Vec<(f64, u32)> {
        let mut v: Vec<(f64, u32)> =
            (0..pts.len()).filter(|&j| j != i).map(|j| (dist2(&pts[j], &pts[i]), j as u32)).collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        v
    }

    /// Batches over odd ranges against brute force, kNN and radius.
    fn check(pts: &[[f64; 3]], ks: &[usize], radii: &[f64]) {
        let tree = KdTree::new(pts.par_iter().copied());
        let n = pts.len();
        let mut sc = Scratch::default();
        let mut cuts: Vec<usize> = [0, 1, 37, n / 3, n / 2 + 5, n].iter().map(|&c| c.min(n)).collect();
        cuts.sort_unstable();
        for w in cuts.windows(2) {
            let range = w[0]..w[1];
            for &k in ks {
                let mut out = Vec::new();
                tree.knn_slots(range.clone(), k, &mut sc, &mut out);
                assert_eq!(out.len(), range.len() * k);
                for (row, s) in out.chunks(k).zip(range.clone()) {
                    let want: Vec<u32> = brute(pts, tree.id(s) as usize).iter().take(k).map(|x| x.1).collect();
                    assert_eq!(row, &want[..], "slot {s} k {k}");
                }
            }
            for &r in radii {
                let (mut ids, mut lens) = (Vec::new(), Vec::new());
                tree.within_slots(range.clone(), r, &mut sc, &mut ids, &mut lens);
                let mut a = 0;
                for (s, &l) in range.clone().zip(&lens) {
                    let want: Vec<u32> =
                        brute(pts, tree.id(s) as usize).iter().filter(|x| x.0 <= r * r).map(|x| x.1).collect();
                    assert_eq!(&ids[a..a + l as usize], &want[..], "slot {s} r {r}");
                    a += l as usize;
                }
            }
        }
    }

    #[test]
    fn scan_like_points_match_brute_force() {
        // A wavy sheet with noise and scattered outliers off it: batches, widening and singles.
        let mut s = 11;
        let mut pts: Vec<[f64; 3]> = (0..2500)
            .map(|i| {
                let (x, y) = ((i % 50) as f64 + 0.6 * lcg(&mut s), (i / 50) as f64 + 0.6 * lcg(&mut s));
                [x, y, (x / 7.0).sin() + 0.05 * lcg(&mut s)]
            })
            .collect();
        for _ in 0..40 {
            pts.push([50.0 * lcg(&mut s), 50.0 * lcg(&mut s), 30.0 * lcg(&mut s) - 15.0]);
        }
        check(&pts, &[1, 5, 20], &[0.5, 2.0]);
    }

    #[test]
    fn grid_with_ties_and_duplicates_matches_brute_force() {
        let mut pts: Vec<[f64; 3]> =
            (0..1500).map(|i| [(i % 15) as f64, ((i / 15) % 10) as f64, (i / 150) as f64]).collect();
        for i in 0..40 {
            pts.push(pts[i * 31]);
        }
        pts.extend(std::iter::repeat([3.0, 3.0, 3.0]).take(45));
        check(&pts, &[1, 6, 20, 26], &[0.0, 1.0, 1.5]);
    }

    #[test]
    fn distances_tied_in_f32_sort_by_their_exact_values() {
        // Distances a few ulps of f64 apart round to one f32; ids run against their order.
        let mut pts = vec![[0.0, 0.0, 0.0]];
        for i in 0..60 {
            let e = (60 - i) as f64 * 1e-13;
            pts.push([1.0 + e, 0.0, 0.0]);
            pts.push([0.0, -(1.0 + e), 0.0]);
        }
        for i in 0..200 {
            pts.push([5.0 + (i % 20) as f64, (i / 20) as f64, 0.0]);
        }
        check(&pts, &[1, 7, 20, 70], &[1.0 + 3e-12, 2.0]);
    }

    #[test]
    fn tiny_sets() {
        for n in 2..30 {
            let mut s = n as u64;
            let pts: Vec<[f64; 3]> = (0..n).map(|_| [lcg(&mut s), lcg(&mut s), 0.0]).collect();
            check(&pts, &[1, n - 1], &[0.3]);
        }
    }
}
