//! Point-in-face tests in the (u, v) parameter plane of a face's NURBS: the trim loops'
//! pcurves as polygons, exact near the boundary.
//!
//! The crossing number of a ray in +u against the polygon decides far from the boundary. Within
//! `band` of a chord (the largest measured chord-to-pcurve gap, doubled) the point may sit in the
//! thin lens between chord and pcurve, where chord and pcurve disagree; there the side of the
//! point is taken against the exact pcurve (2-D Newton) and, when it differs from the side of
//! the chord, the parity flips. A ray crosses the closed lens boundary an even number of times,
//! so this makes the count exactly that of the true loops.
use nalgebra::{Point2, Vector2};

use super::project::project_curve2;
use crate::design::DesignFace;

/// One polygon chord of a pcurve.
#[derive(Clone, Copy, Debug)]
struct Chord {
    a: Point2<f64>,
    b: Point2<f64>,
    /// Wire and use index of the pcurve in the face.
    wire: u32,
    use_: u32,
    /// Pcurve parameters of `a` and `b` (`ta < tb`).
    ta: f64,
    tb: f64,
}

/// The trim region of one face.
#[derive(Clone, Debug, Default)]
pub struct TrimRegion {
    chords: Vec<Chord>,
    /// Chord indices per v-slab.
    slabs: Vec<Vec<u32>>,
    v0: f64,
    inv_dv: f64,
    /// Half-width of the uncertain band about the chords (uv units).
    band: f64,
}

/// Chord-to-pcurve gap target relative to the loop size.
const SAG_REL: f64 = 1e-4;

impl TrimRegion {
    /// Polygonises the face's loops; a face without wires gets an empty region that contains
    /// every (u, v) (an untrimmed surface).
    pub fn new(face: &DesignFace, ranges: &[[f64; 2]]) -> Self {
        let _ = ranges;
        let mut chords = Vec::new();
        let [bu0, bu1, bv0, bv1] = face.uv_bounds;
        let size = ((bu1 - bu0).abs() + (bv1 - bv0).abs()).max(1e-300);
        let target = SAG_REL * size;
        let mut band: f64 = 0.0;
        // First and last chord of each edge use: the loop junctions.
        let mut ends: Vec<(usize, usize)> = Vec::new();
        for (wi, w) in face.wires.iter().enumerate() {
            for (ui, eu) in w.edges.iter().enumerate() {
                let c = &eu.pcurve;
                let [t0, t1] = c.domain();
                let Some(&[r0, r1]) = ranges.get(eu.edge) else {
                    continue;
                };
                // The edge range, within the pcurve's domain.
                let (ra, rb) = (r0.max(t0).min(t1), r1.min(t1).max(t0));
                if !(rb > ra) {
                    continue;
                }
                let spans = c.knots.iter().filter(|k| **k > ra && **k < rb).count() + 1;
                let n0 = (spans * (c.degree + 1) * 2).max(8);
                let mut stack: Vec<(f64, f64, u32)> = Vec::new();
                for k in (0..n0).rev() {
                    let ta = ra + (rb - ra) * k as f64 / n0 as f64;
                    let tb = if k + 1 == n0 {
                        rb
                    } else {
                        ra + (rb - ra) * (k + 1) as f64 / n0 as f64
                    };
                    stack.push((ta, tb, 0));
                }
                let first = chords.len();
                while let Some((ta, tb, depth)) = stack.pop() {
                    let a = c.point(ta);
                    let b = c.point(tb);
                    let mut sag: f64 = 0.0;
                    for f in [0.25, 0.5, 0.75] {
                        let q = c.point(ta + (tb - ta) * f);
                        sag = sag.max(dist_to_segment(&q, &a, &b));
                    }
                    if sag > target && depth < 12 {
                        let tm = 0.5 * (ta + tb);
                        stack.push((tm, tb, depth + 1));
                        stack.push((ta, tm, depth + 1));
                        continue;
                    }
                    band = band.max(sag);
                    chords.push(Chord {
                        a,
                        b,
                        wire: wi as u32,
                        use_: ui as u32,
                        ta,
                        tb,
                    });
                }
                if chords.len() > first {
                    ends.push((first, chords.len() - 1));
                }
            }
        }
        if chords.is_empty() {
            return TrimRegion::default();
        }
        // Consecutive pcurves meet only to rounding: snap their end points together so the
        // polygon closes exactly (else a ray along a straight boundary, as from a foot held at
        // the domain bound, can pass through the gap and break the parity).
        let snap = 1e-9 * size;
        let mut junctions: Vec<Point2<f64>> = Vec::new();
        let mut fix = |q: &mut Point2<f64>| match junctions.iter().find(|j| (**j - *q).norm() <= snap) {
            Some(j) => *q = *j,
            None => junctions.push(*q),
        };
        for &(f, l) in &ends {
            fix(&mut chords[f].a);
            fix(&mut chords[l].b);
        }
        let band = 2.0 * band + 1e-12 * size;
        let (mut vmin, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in &chords {
            vmin = vmin.min(c.a.y.min(c.b.y));
            vmax = vmax.max(c.a.y.max(c.b.y));
        }
        let k = (chords.len() / 4).clamp(1, 512);
        let dv = ((vmax - vmin) / k as f64).max(1e-300);
        let inv_dv = 1.0 / dv;
        let mut slabs = vec![Vec::new(); k];
        for (i, c) in chords.iter().enumerate() {
            let lo = c.a.y.min(c.b.y) - band;
            let hi = c.a.y.max(c.b.y) + band;
            let s0 = (((lo - vmin) * inv_dv).floor().max(0.0) as usize).min(k - 1);
            let s1 = (((hi - vmin) * inv_dv).floor().max(0.0) as usize).min(k - 1);
            for s in slabs.iter_mut().take(s1 + 1).skip(s0) {
                s.push(i as u32);
            }
        }
        TrimRegion {
            chords,
            slabs,
            v0: vmin,
            inv_dv,
            band,
        }
    }

    /// The polygon chords `[a, b]` in (u, v), for inspection.
    pub fn chords(&self) -> Vec<[[f64; 2]; 2]> {
        self.chords
            .iter()
            .map(|c| [[c.a.x, c.a.y], [c.b.x, c.b.y]])
            .collect()
    }

    /// Half-width of the band about the chords where the exact pcurves decide (uv units).
    pub fn band(&self) -> f64 {
        self.band
    }

    /// Number of polygon chords.
    pub fn chord_count(&self) -> usize {
        self.chords.len()
    }

    /// True when `(u, v)` lies inside the trimmed face (boundary counts as inside).
    pub fn contains(&self, face: &DesignFace, uv: [f64; 2]) -> bool {
        if self.chords.is_empty() {
            return true;
        }
        let q = Point2::new(uv[0], uv[1]);
        let k = self.slabs.len();
        let sf = (q.y - self.v0) * self.inv_dv;
        if !(sf >= -1.0 && sf < k as f64 + 1.0) {
            return false;
        }
        let s = (sf.floor().max(0.0) as usize).min(k - 1);
        let mut inside = false;
        for &ci in &self.slabs[s] {
            let c = &self.chords[ci as usize];
            if (c.a.y > q.y) != (c.b.y > q.y) {
                let x = c.a.x + (q.y - c.a.y) / (c.b.y - c.a.y) * (c.b.x - c.a.x);
                if x > q.x {
                    inside = !inside;
                }
            }
            // Every chord within `band` of q overlaps this slab (slabs were padded by `band`).
            if q.x < c.a.x.min(c.b.x) - self.band
                || q.x > c.a.x.max(c.b.x) + self.band
                || q.y < c.a.y.min(c.b.y) - self.band
                || q.y > c.a.y.max(c.b.y) + self.band
            {
                continue;
            }
            let d = dist_to_segment(&q, &c.a, &c.b);
            if d <= self.band {
                if d == 0.0 {
                    return true;
                }
                let eu = &face.wires[c.wire as usize].edges[c.use_ as usize];
                let t0 = 0.5 * (c.ta + c.tb);
                let t = project_curve2(&eu.pcurve, &q, t0, [c.ta, c.tb]);
                // A point of the lens between chord and pcurve has its foot inside the piece
                // (the piece turns by little); one whose foot is an end lies beyond the piece,
                // outside the lens, and its side of the end tangent says nothing (a point in
                // line with a straight edge, past its end, is not on it).
                if t <= c.ta || t >= c.tb {
                    continue;
                }
                let cd = eu.pcurve.derivatives(t);
                let side_curve = cross(&cd.d1, &(q - cd.point));
                let side_chord = cross(&(c.b - c.a), &(q - c.a));
                if side_curve == 0.0 {
                    return true;
                }
                if (side_curve > 0.0) != (side_chord > 0.0) {
                    inside = !inside;
                }
            }
        }
        inside
    }
}

#[inline]
fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

#[inline]
fn dist_to_segment(q: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    let t = if l2 > 0.0 {
        ((q - a).dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (q - (a + ab * t)).norm()
}
