//! A bounding-volume hierarchy over triangles for nearest-triangle and ball queries.
//!
//! Median split on the longest centroid axis, leaves of at most [`LEAF`] triangles, nodes in one
//! flat array (left child at `start`, right at `start + 1`). Queries walk the tree with an
//! explicit stack, nearer child first, and prune by the squared box distance; they allocate
//! nothing but the caller's output.
use nalgebra::{Point3, Vector3};

/// Largest leaf.
const LEAF: usize = 4;

/// Axis-aligned box.
#[derive(Clone, Copy, Debug)]
struct Aabb {
    min: Point3<f64>,
    max: Point3<f64>,
}

impl Aabb {
    fn empty() -> Self {
        Aabb {
            min: Point3::from([f64::INFINITY; 3]),
            max: Point3::from([f64::NEG_INFINITY; 3]),
        }
    }
    fn grow(&mut self, p: &Point3<f64>) {
        self.min = self.min.inf(p);
        self.max = self.max.sup(p);
    }
    /// Squared distance from `p` to the box (0 inside).
    #[inline(always)]
    fn dist2(&self, p: &Point3<f64>) -> f64 {
        let mut d = 0.0;
        for a in 0..3 {
            let e = (self.min[a] - p[a]).max(p[a] - self.max[a]).max(0.0);
            d += e * e;
        }
        d
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Aabb,
    /// Leaf: first position in `order`; inner: index of the left child (right = +1).
    start: u32,
    /// Leaf: triangle count (> 0); inner: 0.
    count: u32,
}

/// The closest point of a triangle to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    /// Triangle index (as given to [`TriangleBvh::new`]).
    pub triangle: u32,
    /// Squared distance (mm²).
    pub dist2: f64,
    /// Barycentric coordinates of the closest point.
    pub bary: [f64; 3],
}

/// Triangles in a BVH.
#[derive(Clone, Debug, Default)]
pub struct TriangleBvh {
    tris: Vec<[Point3<f64>; 3]>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

impl TriangleBvh {
    /// Builds the hierarchy; O(n log n).
    pub fn new(tris: Vec<[Point3<f64>; 3]>) -> Self {
        let order: Vec<u32> = (0..tris.len() as u32).collect();
        Self::build(tris, order)
    }

    /// The hierarchy over the triangles `subset` of `tris` only; hits keep their index in
    /// `tris`.
    ///
    /// # Panics
    /// If an index of `subset` is out of range.
    pub fn new_subset(tris: Vec<[Point3<f64>; 3]>, subset: Vec<u32>) -> Self {
        assert!(subset.iter().all(|&i| (i as usize) < tris.len()), "triangle index out of range");
        Self::build(tris, subset)
    }

    fn build(tris: Vec<[Point3<f64>; 3]>, mut order: Vec<u32>) -> Self {
        let centroids: Vec<Point3<f64>> = tris
            .iter()
            .map(|t| Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0))
            .collect();
        let n = order.len();
        let mut nodes = Vec::with_capacity(2 * n / LEAF + 1);
        if n > 0 {
            nodes.push(Node {
                bounds: Aabb::empty(),
                start: 0,
                count: 0,
            });
            // (node, begin, end) of `order`
            let mut stack = vec![(0usize, 0usize, n)];
            while let Some((ni, b, e)) = stack.pop() {
                let mut bounds = Aabb::empty();
                let mut cb = Aabb::empty();
                for &i in &order[b..e] {
                    for p in &tris[i as usize] {
                        bounds.grow(p);
                    }
                    cb.grow(&centroids[i as usize]);
                }
                nodes[ni].bounds = bounds;
                if e - b <= LEAF {
                    nodes[ni].start = b as u32;
                    nodes[ni].count = (e - b) as u32;
                    continue;
                }
                let ext = cb.max - cb.min;
                let axis = if ext.x >= ext.y && ext.x >= ext.z {
                    0
                } else if ext.y >= ext.z {
                    1
                } else {
                    2
                };
                let mid = (b + e) / 2;
                // Ties broken by index: the tree (and so every query) is deterministic.
                order[b..e].select_nth_unstable_by(mid - b, |&i, &j| {
                    centroids[i as usize][axis]
                        .total_cmp(&centroids[j as usize][axis])
                        .then(i.cmp(&j))
                });
                let left = nodes.len();
                nodes.push(Node {
                    bounds: Aabb::empty(),
                    start: 0,
                    count: 0,
                });
                nodes.push(Node {
                    bounds: Aabb::empty(),
                    start: 0,
                    count: 0,
                });
                nodes[ni].start = left as u32;
                nodes[ni].count = 0;
                stack.push((left, b, mid));
                stack.push((left + 1, mid, e));
            }
        }
        TriangleBvh { tris, order, nodes }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Vertices of triangle `i`.
    pub fn triangle(&self, i: u32) -> &[Point3<f64>; 3] {
        &self.tris[i as usize]
    }

    /// The nearest triangle to `p` within `max_dist` (mm); ties go to the lower index.
    pub fn nearest(&self, p: &Point3<f64>, max_dist: f64) -> Option<TriangleHit> {
        self.nearest_where(p, max_dist, |_| true)
    }

    /// As [`Self::nearest`], among the triangles `i` with `keep(i)` only.
    #[inline]
    pub fn nearest_where(&self, p: &Point3<f64>, max_dist: f64, keep: impl Fn(u32) -> bool) -> Option<TriangleHit> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best: Option<TriangleHit> = None;
        let mut best_d2 = max_dist * max_dist;
        let mut stack = [0u32; 64];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if node.bounds.dist2(p) > best_d2 {
                continue;
            }
            if node.count > 0 {
                for &ti in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    if !keep(ti) {
                        continue;
                    }
                    let (d2, bary) = closest_on_triangle(p, &self.tris[ti as usize]);
                    let better = match best {
                        None => d2 <= best_d2,
                        Some(b) => d2 < b.dist2 || (d2 == b.dist2 && ti < b.triangle),
                    };
                    if better {
                        best_d2 = d2;
                        best = Some(TriangleHit {
                            triangle: ti,
                            dist2: d2,
                            bary,
                        });
                    }
                }
            } else {
                let (l, r) = (node.start, node.start + 1);
                let dl = self.nodes[l as usize].bounds.dist2(p);
                let dr = self.nodes[r as usize].bounds.dist2(p);
                // Nearer child last: popped first.
                let (first, second) = if dl <= dr { (r, l) } else { (l, r) };
                stack[sp] = first;
                stack[sp + 1] = second;
                sp += 2;
            }
        }
        best
    }

    /// Calls `f` for every triangle within `radius` (mm) of `p`, in tree order.
    pub fn for_each_within(&self, p: &Point3<f64>, radius: f64, mut f: impl FnMut(TriangleHit)) {
        if self.nodes.is_empty() {
            return;
        }
        let r2 = radius * radius;
        let mut stack = [0u32; 64];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if node.bounds.dist2(p) > r2 {
                continue;
            }
            if node.count > 0 {
                for &ti in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let (d2, bary) = closest_on_triangle(p, &self.tris[ti as usize]);
                    if d2 <= r2 {
                        f(TriangleHit {
                            triangle: ti,
                            dist2: d2,
                            bary,
                        });
                    }
                }
            } else {
                stack[sp] = node.start;
                stack[sp + 1] = node.start + 1;
                sp += 2;
            }
        }
    }
}

/// Axis-aligned boxes (one per item, e.g. per face) in a hierarchy, for nearest-first visits
/// with a shrinking bound. Same layout and split as [`TriangleBvh`], leaves of at most 2 boxes.
#[derive(Clone, Debug, Default)]
pub struct BoxBvh {
    boxes: Vec<Aabb>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

impl BoxBvh {
    /// Builds the hierarchy over boxes `(min, max)`; O(n log n).
    pub fn new(boxes: &[(Point3<f64>, Point3<f64>)]) -> Self {
        let boxes: Vec<Aabb> = boxes.iter().map(|&(min, max)| Aabb { min, max }).collect();
        let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
        let centre = |i: u32| Point3::from((boxes[i as usize].min.coords + boxes[i as usize].max.coords) * 0.5);
        let mut nodes = Vec::with_capacity(2 * boxes.len() + 1);
        if !boxes.is_empty() {
            nodes.push(Node { bounds: Aabb::empty(), start: 0, count: 0 });
            let mut stack = vec![(0usize, 0usize, boxes.len())];
            while let Some((ni, b, e)) = stack.pop() {
                let mut bounds = Aabb::empty();
                let mut cb = Aabb::empty();
                for &i in &order[b..e] {
                    bounds.grow(&boxes[i as usize].min);
                    bounds.grow(&boxes[i as usize].max);
                    cb.grow(&centre(i));
                }
                nodes[ni].bounds = bounds;
                if e - b <= 2 {
                    nodes[ni].start = b as u32;
                    nodes[ni].count = (e - b) as u32;
                    continue;
                }
                let ext = cb.max - cb.min;
                let axis = if ext.x >= ext.y && ext.x >= ext.z {
                    0
                } else if ext.y >= ext.z {
                    1
                } else {
                    2
                };
                let mid = (b + e) / 2;
                order[b..e].select_nth_unstable_by(mid - b, |&i, &j| centre(i)[axis].total_cmp(&centre(j)[axis]).then(i.cmp(&j)));
                let left = nodes.len();
                nodes.push(Node { bounds: Aabb::empty(), start: 0, count: 0 });
                nodes.push(Node { bounds: Aabb::empty(), start: 0, count: 0 });
                nodes[ni].start = left as u32;
                stack.push((left, b, mid));
                stack.push((left + 1, mid, e));
            }
        }
        BoxBvh { boxes, order, nodes }
    }

    /// True when there are no boxes.
    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Calls `f(item, box_dist2)` for the items whose box comes within `bound2` (squared, mm²)
    /// of `p`, nearer subtrees first; `f` returns the new bound (it may only shrink). The order
    /// depends on `p` and the boxes only.
    #[inline]
    pub fn visit(&self, p: &Point3<f64>, mut bound2: f64, mut f: impl FnMut(u32, f64) -> f64) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = [(0u32, 0.0f64); 64];
        stack[0] = (0, self.nodes[0].bounds.dist2(p));
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let (ni, nd2) = stack[sp];
            if nd2 > bound2 {
                continue;
            }
            let node = &self.nodes[ni as usize];
            if node.count > 0 {
                for &i in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let d2 = self.boxes[i as usize].dist2(p);
                    if d2 <= bound2 {
                        bound2 = f(i, d2);
                    }
                }
            } else {
                let (l, r) = (node.start, node.start + 1);
                let dl = self.nodes[l as usize].bounds.dist2(p);
                let dr = self.nodes[r as usize].bounds.dist2(p);
                let (near, far) = if dl <= dr { ((l, dl), (r, dr)) } else { ((r, dr), (l, dl)) };
                if far.1 <= bound2 {
                    stack[sp] = far;
                    sp += 1;
                }
                if near.1 <= bound2 {
                    stack[sp] = near;
                    sp += 1;
                }
            }
        }
    }
}

/// Squared distance from `p` to triangle `t` and the barycentric coordinates of the closest
/// point (Ericson, Real-Time Collision Detection, 5.1.5: Voronoï regions of vertices, edges,
/// face). Degenerate triangles fall into an edge or vertex region and stay finite.
#[inline]
pub fn closest_on_triangle(p: &Point3<f64>, t: &[Point3<f64>; 3]) -> (f64, [f64; 3]) {
    let (a, b, c) = (t[0], t[1], t[2]);
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    let fin = |bary: [f64; 3]| {
        let q = a.coords * bary[0] + b.coords * bary[1] + c.coords * bary[2];
        ((p.coords - q).norm_squared(), bary)
    };
    if d1 <= 0.0 && d2 <= 0.0 {
        return fin([1.0, 0.0, 0.0]); // vertex region a
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return fin([0.0, 1.0, 0.0]); // vertex region b
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return fin([1.0 - v, v, 0.0]); // edge region ab
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return fin([0.0, 0.0, 1.0]); // vertex region c
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return fin([1.0 - w, 0.0, w]); // edge region ac
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return fin([0.0, 1.0 - w, w]); // edge region bc
    }
    let denom = va + vb + vc;
    if !(denom.abs() > 0.0) {
        // NOTE: collinear or NaN: the edge regions above caught every finite case but a
        // zero-area triangle whose point projects inside; take the nearest vertex.
        let da = (p - a).norm_squared();
        let db = (p - b).norm_squared();
        let dc = (p - c).norm_squared();
        return if da <= db && da <= dc {
            fin([1.0, 0.0, 0.0])
        } else if db <= dc {
            fin([0.0, 1.0, 0.0])
        } else {
            fin([0.0, 0.0, 1.0])
        };
    }
    let v = vb / denom;
    let w = vc / denom;
    fin([1.0 - v - w, v, w])
}

/// Unit normal of triangle `t` by its winding (zero for a degenerate one).
pub fn triangle_normal(t: &[Point3<f64>; 3]) -> Vector3<f64> {
    let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
    let l = n.norm();
    if l > 0.0 {
        n / l
    } else {
        Vector3::zeros()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(s: &mut u64) -> f64 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*s >> 11) as f64) / ((1u64 << 53) as f64)
    }

    #[test]
    fn nearest_and_within_match_linear_search() {
        let mut s = 7u64;
        let mut tris = Vec::new();
        for _ in 0..3000 {
            let c = Point3::new(lcg(&mut s) * 100.0, lcg(&mut s) * 100.0, lcg(&mut s) * 10.0);
            let mut t = [c; 3];
            for p in t.iter_mut().skip(1) {
                *p = c + Vector3::new(
                    lcg(&mut s) * 4.0 - 2.0,
                    lcg(&mut s) * 4.0 - 2.0,
                    lcg(&mut s) * 4.0 - 2.0,
                );
            }
            tris.push(t);
        }
        // Degenerate ones too.
        tris.push([Point3::new(1.0, 1.0, 1.0); 3]);
        tris.push([
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
        ]);
        let bvh = TriangleBvh::new(tris.clone());
        for _ in 0..1000 {
            let p = Point3::new(
                lcg(&mut s) * 120.0 - 10.0,
                lcg(&mut s) * 120.0 - 10.0,
                lcg(&mut s) * 40.0 - 15.0,
            );
            let mut lin = (f64::INFINITY, u32::MAX);
            for (i, t) in tris.iter().enumerate() {
                let d = closest_on_triangle(&p, t).0;
                if d < lin.0 {
                    lin = (d, i as u32);
                }
            }
            let hit = bvh.nearest(&p, f64::INFINITY).unwrap();
            assert_eq!((hit.dist2, hit.triangle), lin);
            let r = lin.0.sqrt() + 3.0;
            let mut got = Vec::new();
            bvh.for_each_within(&p, r, |h| got.push(h.triangle));
            got.sort();
            let want: Vec<u32> = (0..tris.len() as u32)
                .filter(|&i| closest_on_triangle(&p, &tris[i as usize]).0 <= r * r)
                .collect();
            assert_eq!(got, want);
        }
        assert!(bvh.nearest(&Point3::new(1e6, 0.0, 0.0), 10.0).is_none());
    }

    #[test]
    fn subset_and_boxes_match_linear_search() {
        let mut s = 11u64;
        let mut tris = Vec::new();
        for _ in 0..500 {
            let c = Point3::new(lcg(&mut s) * 50.0, lcg(&mut s) * 50.0, lcg(&mut s) * 50.0);
            let mut t = [c; 3];
            for p in t.iter_mut().skip(1) {
                *p = c + Vector3::new(lcg(&mut s) * 6.0 - 3.0, lcg(&mut s) * 6.0 - 3.0, lcg(&mut s) * 6.0 - 3.0);
            }
            tris.push(t);
        }
        let subset: Vec<u32> = (0..500).filter(|i| i % 3 != 1).collect();
        let bvh = TriangleBvh::new_subset(tris.clone(), subset.clone());
        let boxes: Vec<(Point3<f64>, Point3<f64>)> = tris
            .iter()
            .map(|t| (t[0].inf(&t[1]).inf(&t[2]), t[0].sup(&t[1]).sup(&t[2])))
            .collect();
        let bb = BoxBvh::new(&boxes);
        for _ in 0..300 {
            let p = Point3::new(lcg(&mut s) * 70.0 - 10.0, lcg(&mut s) * 70.0 - 10.0, lcg(&mut s) * 70.0 - 10.0);
            let lin = subset
                .iter()
                .map(|&i| (closest_on_triangle(&p, &tris[i as usize]).0, i))
                .fold((f64::INFINITY, u32::MAX), |a, b| if b.0 < a.0 { b } else { a });
            let hit = bvh.nearest(&p, f64::INFINITY).unwrap();
            assert_eq!((hit.dist2, hit.triangle), lin);
            // Nearest box by visiting with a shrinking bound; all boxes within a fixed bound.
            let want = boxes
                .iter()
                .map(|b| Aabb { min: b.0, max: b.1 }.dist2(&p))
                .fold(f64::INFINITY, f64::min);
            let mut got = f64::INFINITY;
            bb.visit(&p, f64::INFINITY, |_, d2| {
                got = got.min(d2);
                got
            });
            assert_eq!(got, want);
            let r2 = want + 25.0;
            let mut seen = Vec::new();
            bb.visit(&p, r2, |i, _| {
                seen.push(i);
                r2
            });
            seen.sort();
            let all: Vec<u32> = (0..boxes.len() as u32)
                .filter(|&i| Aabb { min: boxes[i as usize].0, max: boxes[i as usize].1 }.dist2(&p) <= r2)
                .collect();
            assert_eq!(seen, all);
        }
    }

    #[test]
    fn closest_point_regions() {
        let t = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        let (d2, b) = closest_on_triangle(&Point3::new(0.25, 0.25, 2.0), &t);
        assert!(
            (d2 - 4.0).abs() < 1e-15 && (b[1] - 0.25).abs() < 1e-15 && (b[2] - 0.25).abs() < 1e-15
        );
        let (d2, b) = closest_on_triangle(&Point3::new(2.0, 2.0, 0.0), &t);
        assert!((d2 - 4.5).abs() < 1e-12 && (b[1] - 0.5).abs() < 1e-12);
        let (d2, _) = closest_on_triangle(&Point3::new(-1.0, -1.0, 0.0), &t);
        assert!((d2 - 2.0).abs() < 1e-15);
    }
}
