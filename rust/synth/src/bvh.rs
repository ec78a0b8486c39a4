//! A bounding-volume hierarchy over triangles for occlusion rays (any-hit segment queries) and
//! the distance from a point to the nearest triangle.
use nalgebra::{Point3, Vector3};

/// Axis-aligned box.
#[derive(Clone, Copy, Debug)]
struct Aabb {
    min: Point3<f64>,
    max: Point3<f64>,
}

impl Aabb {
    fn empty() -> Self {
        Aabb { min: Point3::from([f64::INFINITY; 3]), max: Point3::from([f64::NEG_INFINITY; 3]) }
    }
    fn grow(&mut self, p: &Point3<f64>) {
        self.min = self.min.inf(p);
        self.max = self.max.sup(p);
    }
    /// Slab test of the segment `o + t d`, `t in [t0, t1]`, with `inv = 1 / d`.
    fn hit(&self, o: &Point3<f64>, inv: &Vector3<f64>, t0: f64, t1: f64) -> bool {
        let (mut lo, mut hi) = (t0, t1);
        for a in 0..3 {
            let mut ta = (self.min[a] - o[a]) * inv[a];
            let mut tb = (self.max[a] - o[a]) * inv[a];
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            // NaN (0 * inf on a slab face) keeps the previous bound: conservative.
            if ta > lo {
                lo = ta;
            }
            if tb < hi {
                hi = tb;
            }
            if lo > hi {
                return false;
            }
        }
        true
    }
    /// Squared distance from `p` to the box (0 inside).
    fn dist2(&self, p: &Point3<f64>) -> f64 {
        (0..3).map(|a| (self.min[a] - p[a]).max(p[a] - self.max[a]).max(0.0).powi(2)).sum()
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Aabb,
    /// Leaf: first triangle index into `order`; inner: index of the left child (right = +1).
    start: u32,
    /// Leaf: triangle count (> 0); inner: 0.
    count: u32,
}

/// Triangles in a BVH (median split on the longest axis, leaves of at most 4 triangles).
#[derive(Clone, Debug, Default)]
pub struct TriangleBvh {
    tris: Vec<[Point3<f64>; 3]>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

const LEAF: usize = 4;

impl TriangleBvh {
    /// Builds the hierarchy; O(n log² n).
    pub fn new(tris: Vec<[Point3<f64>; 3]>) -> Self {
        let mut bvh = TriangleBvh { order: (0..tris.len() as u32).collect(), tris, nodes: Vec::new() };
        if !bvh.tris.is_empty() {
            let centroids: Vec<Point3<f64>> =
                bvh.tris.iter().map(|t| Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0)).collect();
            bvh.nodes.push(Node { bounds: Aabb::empty(), start: 0, count: 0 });
            bvh.build(0, 0, bvh.tris.len(), &centroids);
        }
        bvh
    }

    fn build(&mut self, node: usize, lo: usize, hi: usize, centroids: &[Point3<f64>]) {
        let mut b = Aabb::empty();
        let mut cb = Aabb::empty();
        for &i in &self.order[lo..hi] {
            for p in &self.tris[i as usize] {
                b.grow(p);
            }
            cb.grow(&centroids[i as usize]);
        }
        self.nodes[node].bounds = b;
        if hi - lo <= LEAF {
            self.nodes[node].start = lo as u32;
            self.nodes[node].count = (hi - lo) as u32;
            return;
        }
        let ext = cb.max - cb.min;
        let axis = if ext.x >= ext.y && ext.x >= ext.z { 0 } else if ext.y >= ext.z { 1 } else { 2 };
        let mid = (lo + hi) / 2;
        self.order[lo..hi].select_nth_unstable_by(mid - lo, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis]).then(a.cmp(&b))
        });
        let left = self.nodes.len();
        self.nodes.push(Node { bounds: Aabb::empty(), start: 0, count: 0 });
        self.nodes.push(Node { bounds: Aabb::empty(), start: 0, count: 0 });
        self.nodes[node].start = left as u32;
        self.nodes[node].count = 0;
        self.build(left, lo, mid, centroids);
        self.build(left + 1, mid, hi, centroids);
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// True if the segment `origin + t dir`, `t in (t0, t1)`, crosses any triangle.
    pub fn segment_hits(&self, origin: &Point3<f64>, dir: &Vector3<f64>, t0: f64, t1: f64) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let inv = Vector3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !node.bounds.hit(origin, &inv, t0, t1) {
                continue;
            }
            if node.count > 0 {
                let s = node.start as usize;
                for &i in &self.order[s..s + node.count as usize] {
                    if let Some(t) = ray_triangle(origin, dir, &self.tris[i as usize]) {
                        if t > t0 && t < t1 {
                            return true;
                        }
                    }
                }
            } else {
                stack.push(node.start);
                stack.push(node.start + 1);
            }
        }
        false
    }

    /// Distance (mm) from `p` to the nearest triangle; infinite when there is none.
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        let mut best2 = f64::INFINITY;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        if !self.nodes.is_empty() {
            stack.push(0);
        }
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if node.bounds.dist2(p) >= best2 {
                continue;
            }
            if node.count > 0 {
                let s = node.start as usize;
                for &i in &self.order[s..s + node.count as usize] {
                    best2 = best2.min((closest_on_triangle(p, &self.tris[i as usize]) - p).norm_squared());
                }
            } else {
                stack.push(node.start);
                stack.push(node.start + 1);
            }
        }
        best2.sqrt()
    }
}

/// The point of triangle `t` nearest to `p` (Ericson, Real-Time Collision Detection, 5.1.5).
fn closest_on_triangle(p: &Point3<f64>, t: &[Point3<f64>; 3]) -> Point3<f64> {
    let [a, b, c] = *t;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if !(denom.abs() > 0.0) {
        // Degenerate (zero-area) triangle: the nearest of its corners.
        return *[a, b, c].iter().min_by(|x, y| (*x - p).norm_squared().total_cmp(&(*y - p).norm_squared())).unwrap_or(&a);
    }
    a + ab * (vb / denom) + ac * (vc / denom)
}

/// Möller–Trumbore: ray parameter of the hit with triangle `tri`, if any (both sides).
fn ray_triangle(o: &Point3<f64>, d: &Vector3<f64>, tri: &[Point3<f64>; 3]) -> Option<f64> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - tri[0];
    let u = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = d.dot(&q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(&q) * inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Oracle: the BVH answers as a linear scan over all triangles.
    #[test]
    fn agrees_with_brute_force() {
        let mut tris = Vec::new();
        let mut s = 12345u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 10.0 - 5.0
        };
        for _ in 0..300 {
            let c = Point3::new(rnd(), rnd(), rnd());
            let t = [c, c + Vector3::new(rnd(), rnd(), rnd()) * 0.1, c + Vector3::new(rnd(), rnd(), rnd()) * 0.1];
            tris.push(t);
        }
        let bvh = TriangleBvh::new(tris.clone());
        let mut agree = 0;
        for _ in 0..500 {
            let o = Point3::new(rnd(), rnd(), rnd());
            let d = Vector3::new(rnd(), rnd(), rnd());
            let brute = tris.iter().any(|t| ray_triangle(&o, &d, t).is_some_and(|x| x > 0.0 && x < 1.0));
            assert_eq!(bvh.segment_hits(&o, &d, 0.0, 1.0), brute);
            agree += brute as usize;
        }
        assert!(agree > 5, "too few hits to mean anything: {agree}");
    }

    /// Oracle: the nearest-triangle distance equals a linear scan, and each closest point is no
    /// farther than dense barycentric samples of its triangle.
    #[test]
    fn distance_agrees_with_brute_force() {
        let mut s = 777u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 10.0 - 5.0
        };
        let tris: Vec<[Point3<f64>; 3]> = (0..200)
            .map(|_| {
                let c = Point3::new(rnd(), rnd(), rnd());
                [c, c + Vector3::new(rnd(), rnd(), rnd()) * 0.3, c + Vector3::new(rnd(), rnd(), rnd()) * 0.3]
            })
            .collect();
        let bvh = TriangleBvh::new(tris.clone());
        for _ in 0..300 {
            let p = Point3::new(rnd(), rnd(), rnd()) * 1.5;
            let brute = tris.iter().map(|t| (closest_on_triangle(&p, t) - p).norm()).fold(f64::INFINITY, f64::min);
            assert!((bvh.distance(&p) - brute).abs() < 1e-12);
        }
        for t in tris.iter().take(20) {
            let p = Point3::new(rnd(), rnd(), rnd());
            let d = (closest_on_triangle(&p, t) - p).norm();
            for i in 0..=40 {
                for j in 0..=(40 - i) {
                    let (u, v) = (i as f64 / 40.0, j as f64 / 40.0);
                    let q = t[0] + (t[1] - t[0]) * u + (t[2] - t[0]) * v;
                    assert!(d <= (q - p).norm() + 1e-12);
                }
            }
        }
        assert_eq!(TriangleBvh::new(Vec::new()).distance(&Point3::origin()), f64::INFINITY);
    }
}
