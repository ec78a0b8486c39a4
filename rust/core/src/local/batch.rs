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
const BATCH: usize = 24;
/// Points per prefilter mask.
const LANES: usize = 16;
/// Margin on the k-th distance carried from one leaf to the next.
const GROW: f64 = 1.15;
/// Relative widening of the gather radius: covers the rounding of `h + t − |q − c|`.
const WIDEN: f64 = 1.0 + 1e-9;

/// Reusable buffers of one thread's batches.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// Gathered slots, and their coordinates relative to the batch centre in `f32`.
    slots: Vec<u32>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    /// Exact candidates of the current query as [`key`]s.
    cand: Vec<u128>,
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
                    self.cand.push(key(d, tree.ids[s]));
                }
            }
            base = end;
        }
    }
}

/// `(dist2, id)` as one integer with the same order (`dist2 >= +0`, so its bits sort as it does).
#[inline]
fn key(d: f64, id: u32) -> u128 {
    (u128::from(d.to_bits()) << 32) | u128::from(id)
}

#[inline]
fn key_id(k: u128) -> u32 {
    k as u32
}

#[inline]
fn key_dist2(k: u128) -> f64 {
    f64::from_bits((k >> 32) as u64)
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

    /// Gathers the points within `g` of `c` (at most `cap`) and loads them; false if more.
    fn load_ball(&self, leaf: Range<usize>, t: f64, cap: usize, sc: &mut Scratch) -> Option<Ball> {
        let (c, h) = self.leaf_ball(leaf);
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
        let mut ball = None;
        if let Some(r) = r_est {
            ball = self.load_ball(leaf.clone(), r * GROW, cap, sc).map(|b| (b, r * GROW));
        }
        if ball.is_none() {
            // No estimate, or it was off: take this batch's own from its first point.
            let r = single(start, sc, out);
            start += 1;
            ball = self.load_ball(leaf, r * GROW, cap, sc).map(|b| (b, r * GROW));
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
            // Mostly a few more than k: sorting them all beats a selection first.
            if sc.cand.len() > 2 * k {
                sc.cand.select_nth_unstable(k - 1);
                sc.cand[..k].sort_unstable();
            } else {
                sc.cand.sort_unstable();
            }
            let best = &sc.cand[..k];
            sc.dk2.push(key_dist2(best[k - 1]));
            out.extend(best.iter().map(|&x| key_id(x)));
        }
        if 2 * singles > qs.len() {
            return None;
        }
        // The median: one outlier among the batch must not widen the next gather.
        let m = sc.dk2.len() / 2;
        let (_, d, _) = sc.dk2.select_nth_unstable_by(m, f64::total_cmp);
        Some(d.sqrt())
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
        for (leaf, qs) in self.batches_in(range) {
            let Some(b) = self.load_ball(leaf, radius, usize::MAX, sc) else {
                // Only for coordinates beyond 1e15 mm: single queries.
                let mut hits = Vec::new();
                for s in qs {
                    hits.clear();
                    self.within(&self.pts[s], radius * radius, s, &mut hits);
                    hits.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                    ids.extend(hits.iter().map(|x| x.1));
                    lens.push(hits.len() as u32);
                }
                continue;
            };
            let slack = b.slack();
            for s in qs {
                let q = self.pts[s];
                sc.filter(self, &q, &b.c, radius, slack, s);
                sc.cand.sort_unstable();
                ids.extend(sc.cand.iter().map(|&x| key_id(x)));
                lens.push(sc.cand.len() as u32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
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
        let tree = KdTree::new(pts.iter().copied());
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
    fn tiny_sets() {
        for n in 2..30 {
            let mut s = n as u64;
            let pts: Vec<[f64; 3]> = (0..n).map(|_| [lcg(&mut s), lcg(&mut s), 0.0]).collect();
            check(&pts, &[1, n - 1], &[0.3]);
        }
    }
}
