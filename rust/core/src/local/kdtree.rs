//! Exact kd-tree for the kNN and radius queries of [`super::Neighbourhoods`] and
//! [`super::SpatialIndex`].
//!
//! Points are stored in tree order (median splits, leaves of at most [`LEAF`] points), so a
//! pass over the points in slot order queries spatially close points one after the other and
//! the tree stays in cache. Distances are exact `f64` squared distances; results are the `k`
//! smallest by `(dist2, index)`, so ties are broken by index and never by the tree layout.
use rayon::join;
use rayon::prelude::*;

/// Most points in a leaf.
const LEAF: usize = 16;
/// Subtrees larger than this are built on two threads.
const PAR_BUILD: usize = 1 << 15;
/// Relative slack of the pruning bound: the incremental box distance may round a hair above
/// a point's exact distance, which must not prune a tie.
const SLACK: f64 = 1.0 + 1e-9;

/// A node: inner nodes split on `dim`; the left child follows the node, the right child is
/// `right` nodes after it (0 for a leaf).
#[derive(Debug, Clone, Copy, Default)]
struct Node {
    /// Largest coordinate along `dim` in the left child.
    left_max: f64,
    /// Smallest coordinate along `dim` in the right child.
    right_min: f64,
    start: u32,
    end: u32,
    dim: u32,
    right: u32,
}

/// kd-tree over a point set; slots are tree positions, ids the caller's indices.
#[derive(Debug, Clone)]
pub(crate) struct KdTree {
    pub(super) pts: Vec<[f64; 3]>,
    pub(super) ids: Vec<u32>,
    nodes: Vec<Node>,
    /// First slot of each leaf, in slot order, then `len`.
    pub(super) leaves: Vec<u32>,
}

/// Splits below this depth are medians, so a pathological set cannot make the tree deep.
const MAX_MIDPOINT_DEPTH: usize = 48;

/// Moves the items with `pred` true to the front; returns how many there are.
fn partition(items: &mut [([f64; 3], u32)], pred: impl Fn(f64) -> bool, dim: usize) -> usize {
    let mut i = 0;
    let mut j = items.len();
    loop {
        while i < j && pred(items[i].0[dim]) {
            i += 1;
        }
        while i < j && !pred(items[j - 1].0[dim]) {
            j -= 1;
        }
        if i >= j {
            return i;
        }
        items.swap(i, j - 1);
        i += 1;
        j -= 1;
    }
}

/// Low and high corners of a bounding box.
type Bounds = ([f64; 3], [f64; 3]);

/// Bounding box of `items`.
fn bounds(items: &[([f64; 3], u32)]) -> Bounds {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (p, _) in items {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    (lo, hi)
}

/// Appends the subtree over `items` (slots from `start`, bounding box `lo`, `hi`) to `nodes`
/// in pre-order; `right` offsets are relative to their node, so subtrees built apart
/// concatenate as they are. Each level makes two passes over its items (the partition, then
/// the children's boxes, which also give the split's `left_max` and `right_min`): at the top
/// levels the items are far larger than the caches.
///
/// Sliding-midpoint splits (as nanoflann): the cut is the middle of the widest side of the
/// bounding box, moved towards the median as far as the points equal to it allow. Unlike a
/// median cut this puts sparse outliers in small subtrees of their own instead of stretching
/// every box of the surface around them.
fn build_rec(items: &mut [([f64; 3], u32)], (lo, hi): Bounds, start: usize, depth: usize, nodes: &mut Vec<Node>) {
    let len = items.len();
    if len <= LEAF {
        nodes.push(Node { start: start as u32, end: (start + len) as u32, ..Node::default() });
        return;
    }
    let dim = (0..3).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap_or(0);
    let half = len / 2;
    let mid = if depth >= MAX_MIDPOINT_DEPTH || !(hi[dim] > lo[dim]) {
        items.select_nth_unstable_by(half, |a, b| a.0[dim].total_cmp(&b.0[dim]));
        half
    } else {
        let cut = 0.5 * (lo[dim] + hi[dim]);
        let below = partition(items, |x| x < cut, dim);
        // Points on the cut may go either way: only a median beyond `below` needs them found.
        let upto = if half > below { below + partition(&mut items[below..], |x| x <= cut, dim) } else { below };
        half.clamp(below, upto).clamp(1, len - 1)
    };
    let (lb, rb) = if len > PAR_BUILD {
        join(|| bounds(&items[..mid]), || bounds(&items[mid..]))
    } else {
        (bounds(&items[..mid]), bounds(&items[mid..]))
    };
    let (left_max, right_min) = (lb.1[dim], rb.0[dim]);
    let me = nodes.len();
    nodes.push(Node { left_max, right_min, start: start as u32, end: (start + len) as u32, dim: dim as u32, right: 0 });
    let (l, r) = items.split_at_mut(mid);
    if len > PAR_BUILD && mid > PAR_BUILD / 8 && len - mid > PAR_BUILD / 8 {
        let mut right = Vec::new();
        join(|| build_rec(l, lb, start, depth + 1, nodes), || build_rec(r, rb, start + mid, depth + 1, &mut right));
        nodes[me].right = (nodes.len() - me) as u32;
        nodes.extend(right);
    } else {
        build_rec(l, lb, start, depth + 1, nodes);
        nodes[me].right = (nodes.len() - me) as u32;
        build_rec(r, rb, start + mid, depth + 1, nodes);
    }
}

/// The `k` best `(dist2, id)` so far, ascending; `worst` is the bound for new candidates.
#[derive(Debug, Clone, Default)]
pub(crate) struct Best {
    k: usize,
    pub(crate) d2: Vec<f64>,
    pub(crate) id: Vec<u32>,
    /// Candidates farther than this (dist2) are never taken (∞ unless bounded).
    bound: f64,
}

impl Best {
    pub(crate) fn new(k: usize) -> Self {
        Best { k, d2: Vec::with_capacity(k + 1), id: Vec::with_capacity(k + 1), bound: f64::INFINITY }
    }

    pub(crate) fn clear(&mut self, k: usize) {
        self.k = k;
        self.d2.clear();
        self.id.clear();
        self.bound = f64::INFINITY;
    }

    #[inline]
    fn worst(&self) -> f64 {
        if self.d2.len() < self.k {
            self.bound
        } else {
            self.d2[self.k - 1]
        }
    }

    #[inline]
    fn push(&mut self, d: f64, id: u32) {
        let n = self.d2.len();
        let mut pos = if n == self.k {
            let (wd, wi) = (self.d2[n - 1], self.id[n - 1]);
            if d > wd || (d == wd && id > wi) {
                return;
            }
            n - 1
        } else {
            self.d2.push(d);
            self.id.push(id);
            n
        };
        while pos > 0 && (self.d2[pos - 1] > d || (self.d2[pos - 1] == d && self.id[pos - 1] > id)) {
            self.d2[pos] = self.d2[pos - 1];
            self.id[pos] = self.id[pos - 1];
            pos -= 1;
        }
        self.d2[pos] = d;
        self.id[pos] = id;
    }
}

#[inline]
pub(super) fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let (x, y, z) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    x * x + y * y + z * z
}

impl KdTree {
    /// Builds the tree over finite points (checked by the caller). Parallel at the top levels.
    pub(crate) fn new(points: impl IndexedParallelIterator<Item = [f64; 3]>) -> Self {
        let mut items: Vec<([f64; 3], u32)> = points.enumerate().map(|(i, p)| (p, i as u32)).collect();
        let n = items.len();
        if n == 0 {
            return KdTree { pts: Vec::new(), ids: Vec::new(), nodes: Vec::new(), leaves: vec![0] };
        }
        // Leaves hold 8 points or more on the whole: about one node per 4 points.
        let mut nodes = Vec::with_capacity(n / 4 + 1);
        let b = bounds(&items);
        build_rec(&mut items, b, 0, 0, &mut nodes);
        let pts = items.par_iter().map(|it| it.0).collect();
        let ids = items.par_iter().map(|it| it.1).collect();
        let mut leaves: Vec<u32> = nodes.iter().filter(|nd| nd.right == 0).map(|nd| nd.start).collect();
        leaves.push(n as u32);
        KdTree { pts, ids, nodes, leaves }
    }

    pub(crate) fn len(&self) -> usize {
        self.pts.len()
    }

    /// The point in slot `s`.
    pub(crate) fn point(&self, s: usize) -> &[f64; 3] {
        &self.pts[s]
    }

    /// The caller's index of slot `s`.
    #[cfg(test)]
    pub(crate) fn id(&self, s: usize) -> u32 {
        self.ids[s]
    }

    /// The slot of each of the caller's indices (the inverse of [`Self::id`]).
    pub(crate) fn slots_of_ids(&self) -> Vec<u32> {
        let mut slot = vec![0u32; self.len()];
        for (s, &i) in self.ids.iter().enumerate() {
            slot[i as usize] = s as u32;
        }
        slot
    }

    /// The `k` nearest points to `q` into `best`, ascending by `(dist2, id)`; slot `skip` (a
    /// query's own slot, or `usize::MAX`) is left out.
    /// As [`Self::nearest`], only points with `dist2 <= bound2`: a query far from the points
    /// then prunes at once instead of visiting every cell its nearest-point ball crosses.
    pub(crate) fn nearest_bounded(&self, q: &[f64; 3], k: usize, skip: usize, bound2: f64, best: &mut Best) {
        best.clear(k);
        best.bound = bound2;
        if k == 0 || self.nodes.is_empty() {
            return;
        }
        let mut off = [0.0; 3];
        self.nearest_rec(0, q, 0.0, &mut off, skip, best);
    }

    pub(crate) fn nearest(&self, q: &[f64; 3], k: usize, skip: usize, best: &mut Best) {
        best.clear(k);
        if k == 0 || self.nodes.is_empty() {
            return;
        }
        let mut off = [0.0; 3];
        self.nearest_rec(0, q, 0.0, &mut off, skip, best);
    }

    fn nearest_rec(&self, node: usize, q: &[f64; 3], rd: f64, off: &mut [f64; 3], skip: usize, best: &mut Best) {
        let nd = self.nodes[node];
        if nd.right == 0 {
            let mut worst = best.worst();
            for s in nd.start as usize..nd.end as usize {
                let d = dist2(&self.pts[s], q);
                if d <= worst && s != skip {
                    best.push(d, self.ids[s]);
                    worst = best.worst();
                }
            }
            return;
        }
        let dim = nd.dim as usize;
        let v = q[dim];
        let (d_lo, d_hi) = (v - nd.left_max, v - nd.right_min);
        let (first, second, cut) = if d_lo + d_hi < 0.0 {
            (node + 1, node + nd.right as usize, d_hi)
        } else {
            (node + nd.right as usize, node + 1, d_lo)
        };
        self.nearest_rec(first, q, rd, off, skip, best);
        let old = off[dim];
        let rd2 = rd - old * old + cut * cut;
        if rd2 <= best.worst() * SLACK {
            off[dim] = cut;
            self.nearest_rec(second, q, rd2, off, skip, best);
            off[dim] = old;
        }
    }

    /// Every point with `dist2 <= r2` of `q`, slot `skip` left out, appended to `out` as
    /// `(dist2, id)` in no particular order.
    pub(crate) fn within(&self, q: &[f64; 3], r2: f64, skip: usize, out: &mut Vec<(f64, u32)>) {
        if self.nodes.is_empty() {
            return;
        }
        let mut off = [0.0; 3];
        self.within_rec(0, q, 0.0, &mut off, r2, skip, out);
    }

    #[allow(clippy::too_many_arguments)]
    fn within_rec(
        &self,
        node: usize,
        q: &[f64; 3],
        rd: f64,
        off: &mut [f64; 3],
        r2: f64,
        skip: usize,
        out: &mut Vec<(f64, u32)>,
    ) {
        let nd = self.nodes[node];
        if nd.right == 0 {
            for s in nd.start as usize..nd.end as usize {
                let d = dist2(&self.pts[s], q);
                if d <= r2 && s != skip {
                    out.push((d, self.ids[s]));
                }
            }
            return;
        }
        let dim = nd.dim as usize;
        let v = q[dim];
        let (d_lo, d_hi) = (v - nd.left_max, v - nd.right_min);
        let (first, second, cut) = if d_lo + d_hi < 0.0 {
            (node + 1, node + nd.right as usize, d_hi)
        } else {
            (node + nd.right as usize, node + 1, d_lo)
        };
        let old = off[dim];
        let rd2 = rd - old * old + cut * cut;
        self.within_rec(first, q, rd, off, r2, skip, out);
        if rd2 <= r2 * SLACK {
            off[dim] = cut;
            self.within_rec(second, q, rd2, off, r2, skip, out);
            off[dim] = old;
        }
    }
}

impl KdTree {
    /// Appends to `out` the slots with `dist2 <= r2` of `q`; stops and returns false once
    /// `out` would hold more than `cap`.
    pub(super) fn gather(&self, q: &[f64; 3], r2: f64, cap: usize, out: &mut Vec<u32>) -> bool {
        if self.nodes.is_empty() {
            return true;
        }
        let mut off = [0.0; 3];
        self.gather_rec(0, q, 0.0, &mut off, r2, cap, out)
    }

    #[allow(clippy::too_many_arguments)]
    fn gather_rec(
        &self,
        node: usize,
        q: &[f64; 3],
        rd: f64,
        off: &mut [f64; 3],
        r2: f64,
        cap: usize,
        out: &mut Vec<u32>,
    ) -> bool {
        let nd = self.nodes[node];
        if nd.right == 0 {
            for s in nd.start as usize..nd.end as usize {
                if dist2(&self.pts[s], q) <= r2 {
                    out.push(s as u32);
                }
            }
            return out.len() <= cap;
        }
        let dim = nd.dim as usize;
        let v = q[dim];
        let (d_lo, d_hi) = (v - nd.left_max, v - nd.right_min);
        let (first, second, cut) = if d_lo + d_hi < 0.0 {
            (node + 1, node + nd.right as usize, d_hi)
        } else {
            (node + nd.right as usize, node + 1, d_lo)
        };
        let old = off[dim];
        let rd2 = rd - old * old + cut * cut;
        if !self.gather_rec(first, q, rd, off, r2, cap, out) {
            return false;
        }
        if rd2 <= r2 * SLACK {
            off[dim] = cut;
            let ok = self.gather_rec(second, q, rd2, off, r2, cap, out);
            off[dim] = old;
            return ok;
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CPU time of this thread, s (the machine is shared: wall time is not the cost).
    pub(crate) fn cpu() -> f64 {
        let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap_or_default();
        s.split_whitespace().next().and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0) * 1e-9
    }

    #[test]
    #[ignore]
    fn speed_surface() {
        let mut s = 42;
        let n = 1_000_000;
        let side = 995usize;
        let mut pts = Vec::new();
        let h = |x: f64, y: f64| 5.0 * (x / 40.0).sin() * (y / 30.0).cos();
        for i in 0..990_000 {
            let (x, y) = ((i % side) as f64 + 0.6 * lcg(&mut s) - 0.3, (i / side) as f64 + 0.6 * lcg(&mut s) - 0.3);
            pts.push([x, y, h(x, y) + 0.1 * (lcg(&mut s) - 0.5)]);
        }
        while pts.len() < n {
            let (x, y) = (side as f64 * lcg(&mut s), side as f64 * lcg(&mut s));
            pts.push([x, y, h(x, y) + 60.0 * lcg(&mut s) - 30.0]);
        }
        let t = cpu();
        let tree = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| KdTree::new(pts.par_iter().copied()));
        eprintln!("build {:.3} s cpu nodes {}", cpu() - t, tree.nodes.len());
        let mut best = Best::new(20);
        if std::env::var("SINGLE").is_ok() {
            let t = cpu();
            for s in 0..n {
                tree.nearest(tree.point(s), 20, s, &mut best);
            }
            eprintln!("single: {:.3} us/query", (cpu() - t) * 1e6 / n as f64);
        }
        let mut sc = super::super::batch::Scratch::default();
        let mut out = Vec::new();
        let mut times = Vec::new();
        for _ in 0..3 {
            let t = cpu();
            for c in 0..n.div_ceil(2048) {
                out.clear();
                tree.knn_slots(c * 2048..((c + 1) * 2048).min(n), 20, &mut sc, &mut out);
            }
            times.push((cpu() - t) * 1e6 / n as f64);
        }
        eprintln!("batch k=20: {times:.3?} us/query");
        let (mut ids, mut lens) = (Vec::new(), Vec::new());
        let t = cpu();
        for c in 0..n.div_ceil(2048) {
            ids.clear();
            lens.clear();
            tree.within_slots(c * 2048..((c + 1) * 2048).min(n), 2.0, &mut sc, &mut ids, &mut lens);
        }
        eprintln!("batch r=2: {:.3} us/query", (cpu() - t) * 1e6 / n as f64);
    }

    pub(crate) fn lcg(s: &mut u64) -> f64 {
        *s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Brute force: the `k` smallest `(dist2, id)`, `skip` left out.
    fn brute(pts: &[[f64; 3]], q: &[f64; 3], k: usize, skip: Option<u32>) -> Vec<(f64, u32)> {
        let mut v: Vec<(f64, u32)> =
            (0..pts.len() as u32).filter(|&i| Some(i) != skip).map(|i| (dist2(&pts[i as usize], q), i)).collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        v.truncate(k);
        v
    }

    fn check(pts: &[[f64; 3]]) {
        let tree = KdTree::new(pts.par_iter().copied());
        let mut best = Best::new(0);
        for s in (0..tree.len()).step_by(7) {
            let q = *tree.point(s);
            let id = tree.id(s);
            for k in [1, 4, 20, 33] {
                tree.nearest(&q, k, s, &mut best);
                let got: Vec<(f64, u32)> = best.d2.iter().copied().zip(best.id.iter().copied()).collect();
                assert_eq!(got, brute(pts, &q, k, Some(id)), "slot {s} k {k}");
            }
            for r in [0.0, 1.0, 1.5, 3.2] {
                let mut got = Vec::new();
                tree.within(&q, r * r, s, &mut got);
                got.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut want = brute(pts, &q, pts.len(), Some(id));
                want.retain(|x| x.0 <= r * r);
                assert_eq!(got, want, "slot {s} r {r}");
            }
        }
    }

    #[test]
    fn random_points_match_brute_force() {
        let mut s = 7;
        let pts: Vec<[f64; 3]> = (0..3000).map(|_| [10.0 * lcg(&mut s), 10.0 * lcg(&mut s), lcg(&mut s)]).collect();
        check(&pts);
    }

    #[test]
    fn grid_points_with_ties_match_brute_force() {
        // An integer grid: many equal distances, plus coincident points.
        let mut pts: Vec<[f64; 3]> =
            (0..2000).map(|i| [(i % 20) as f64, ((i / 20) % 10) as f64, (i / 200) as f64]).collect();
        for i in 0..40 {
            pts.push(pts[i * 13]);
        }
        pts.extend(std::iter::repeat([3.0, 3.0, 3.0]).take(30));
        check(&pts);
    }
}
