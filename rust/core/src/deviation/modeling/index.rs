//! A compact kd-tree for the modeling error's nearest-point queries: the points copied once
//! in leaf order (so that a leaf is one run of memory) with their indices (u32), and one split
//! (axis and value) per internal node in heap order; node ranges halve the permutation, so
//! nothing else is stored. 28.6 bytes per point, built in place (no larger while it is built),
//! against 33 (65 while built) for [`crate::local::SpatialIndex`].
use nalgebra::Point3;

/// Points per leaf at most.
const LEAF: usize = 16;
/// Subtrees larger than this are built on two threads.
const PARALLEL: usize = 1 << 15;

/// kd-tree over a point set.
pub(crate) struct PointIndex {
    pts: Vec<[f64; 3]>,
    order: Vec<u32>,
    axis: Vec<u8>,
    split: Vec<f64>,
}

impl PointIndex {
    /// Builds the tree: O(n log n), the upper levels in parallel. Points must be finite; at
    /// most `u32::MAX` of them.
    pub(crate) fn new(points: &[Point3<f64>]) -> Self {
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        let mut depth = 0;
        while points.len().div_ceil(1 << depth) > LEAF {
            depth += 1;
        }
        let nodes = (1usize << depth) - 1;
        let mut splits = Vec::with_capacity(nodes);
        build(points, &mut order, 0, nodes, &mut splits);
        let (mut axis, mut split) = (vec![0u8; nodes], vec![0.0; nodes]);
        for (node, a, s) in splits {
            axis[node] = a;
            split[node] = s;
        }
        let pts = order.iter().map(|&i| points[i as usize].coords.into()).collect();
        PointIndex { pts, order, axis, split }
    }

    /// Bytes held.
    pub(crate) fn bytes(&self) -> usize {
        self.pts.capacity() * 24 + self.order.capacity() * 4 + self.axis.capacity() * 9
    }

    /// Distance to the nearest point within `radius` of `q` (point `skip` left out), if any.
    pub(crate) fn nearest_within(&self, q: &Point3<f64>, radius: f64, skip: u32) -> Option<f64> {
        self.nearest_from(q, radius, skip, None).map(|(d, _)| d)
    }

    /// As [`Self::nearest_within`], starting from `hint` (a point of the set, e.g. the answer
    /// for a query nearby): the search then prunes from the start. Returns the distance and
    /// the point found (`hint` itself when none is nearer).
    pub(crate) fn nearest_from(
        &self,
        q: &Point3<f64>,
        radius: f64,
        skip: u32,
        hint: Option<[f64; 3]>,
    ) -> Option<(f64, [f64; 3])> {
        let q = [q.x, q.y, q.z];
        let mut best2 = radius * radius;
        let mut best = None;
        if let Some(h) = hint {
            let d2 = (h[0] - q[0]).powi(2) + (h[1] - q[1]).powi(2) + (h[2] - q[2]).powi(2);
            if d2 <= best2 {
                best2 = d2;
                best = Some(h);
            }
        }
        let mut found = usize::MAX;
        self.nearest_rec(0, 0, self.order.len(), &q, skip, &mut best2, &mut found);
        let p = if found != usize::MAX { Some(self.pts[found]) } else { best };
        p.map(|p| (best2.sqrt(), p))
    }

    #[allow(clippy::too_many_arguments)]
    fn nearest_rec(
        &self,
        node: usize,
        lo: usize,
        hi: usize,
        q: &[f64; 3],
        skip: u32,
        best2: &mut f64,
        found: &mut usize,
    ) {
        if node >= self.axis.len() || hi - lo <= LEAF {
            for (k, p) in self.pts[lo..hi].iter().enumerate() {
                let (x, y, z) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
                let d2 = x * x + y * y + z * z;
                if d2 < *best2 && self.order[lo + k] != skip
                    || (d2 == *best2 && *found == usize::MAX && self.order[lo + k] != skip)
                {
                    *best2 = d2;
                    *found = lo + k;
                }
            }
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let diff = q[self.axis[node] as usize] - self.split[node];
        let (left, right) = ((2 * node + 1, lo, mid), (2 * node + 2, mid, hi));
        let (near, far) = if diff < 0.0 { (left, right) } else { (right, left) };
        self.nearest_rec(near.0, near.1, near.2, q, skip, best2, found);
        if diff * diff <= *best2 {
            self.nearest_rec(far.0, far.1, far.2, q, skip, best2, found);
        }
    }
}

/// Splits `order` at its median along the widest extent of its points, recursively; node
/// `node` of the heap (of `nodes`) gets the axis and the median's coordinate (points left of it
/// are <= it, right >= it), pushed to `out`.
fn build(points: &[Point3<f64>], order: &mut [u32], node: usize, nodes: usize, out: &mut Vec<(usize, u8, f64)>) {
    if node >= nodes || order.len() <= LEAF {
        return;
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for &i in order.iter() {
        let p = &points[i as usize];
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let a = (0..3).max_by(|&x, &y| (hi[x] - lo[x]).total_cmp(&(hi[y] - lo[y]))).unwrap_or(0);
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&x, &y| points[x as usize][a].total_cmp(&points[y as usize][a]));
    out.push((node, a as u8, points[order[mid] as usize][a]));
    let (left, right) = order.split_at_mut(mid);
    if left.len() > PARALLEL {
        let mut other = Vec::new();
        rayon::join(
            || build(points, left, 2 * node + 1, nodes, out),
            || build(points, right, 2 * node + 2, nodes, &mut other),
        );
        out.append(&mut other);
    } else {
        build(points, left, 2 * node + 1, nodes, out);
        build(points, right, 2 * node + 2, nodes, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(s: &mut u64) -> f64 {
        *s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Against brute force, on a surface-like set with duplicates, for radii that find nothing
    /// and radii that find everything.
    #[test]
    fn nearest_within_matches_brute_force() {
        let mut s = 7;
        let mut pts: Vec<Point3<f64>> =
            (0..5000).map(|_| Point3::new(100.0 * lcg(&mut s), 40.0 * lcg(&mut s), 0.3 * lcg(&mut s))).collect();
        pts.extend_from_within(..50);
        let index = PointIndex::new(&pts);
        assert!(index.bytes() < 30 * pts.len());
        for k in 0..2000 {
            let q = Point3::new(110.0 * lcg(&mut s) - 5.0, 50.0 * lcg(&mut s) - 5.0, 4.0 * lcg(&mut s) - 2.0);
            let skip = if k % 3 == 0 { (k % pts.len()) as u32 } else { u32::MAX };
            let brute = pts
                .iter()
                .enumerate()
                .filter(|(i, _)| *i as u32 != skip)
                .map(|(_, p)| (p - q).norm())
                .fold(f64::INFINITY, f64::min);
            for r in [0.05, 0.5, 3.0, 1e9] {
                let want = (brute <= r).then_some(brute);
                assert_eq!(index.nearest_within(&q, r, skip), want, "query {k} radius {r}");
                // From any point of the set as a start (here the previous query's neighbours).
                let hint = (skip == u32::MAX).then(|| pts[(k * 7) % pts.len()].coords.into());
                assert_eq!(
                    index.nearest_from(&q, r, skip, hint).map(|x| x.0),
                    want,
                    "query {k} radius {r} from a hint"
                );
            }
        }
    }

    #[test]
    fn tiny_sets() {
        let none: Vec<Point3<f64>> = Vec::new();
        assert_eq!(PointIndex::new(&none).nearest_within(&Point3::origin(), 1e9, u32::MAX), None);
        let one = [Point3::new(1.0, 0.0, 0.0)];
        let index = PointIndex::new(&one);
        assert_eq!(index.nearest_within(&Point3::origin(), 2.0, u32::MAX), Some(1.0));
        assert_eq!(index.nearest_within(&Point3::origin(), 2.0, 0), None);
    }
}
