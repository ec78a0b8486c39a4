//! Sections: design and scan cut by planes, for flow and hydraulic studies (seed 000).
//!
//! Per plane, the design profile comes from the exact B-rep (the OCCT bridge gives its curves
//! as fine polylines); the as-built profile is fitted through the scan points within a slab
//! around the plane: each point is projected into the plane and onto the design profile, which
//! gives its arc length `s` and its in-plane offset `e(s)` along the profile's outward normal;
//! the offsets are binned along `s` (median per bin, then a 3-bin moving average), and the
//! as-built profile is the design profile moved by `e(s)`. The deviation along the section is
//! `e(s)`; areas and centroids come from the closed profiles (holes subtract, by nesting).
use nalgebra::{Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// A polyline in 3-D (mm), open or closed (the last point joins the first).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Polyline {
    /// Vertices.
    pub points: Vec<Point3<f64>>,
    /// Whether the last point joins the first.
    pub closed: bool,
}

/// A cutting plane.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SectionPlane {
    /// A point of the plane (mm).
    pub origin: [f64; 3],
    /// Its normal (any length).
    pub normal: [f64; 3],
}

/// Most section planes one run takes (each cuts the B-rep in OCCT: about 0.1 s a plane).
pub const MAX_SECTIONS: usize = 1000;

/// `count` planes normal to `axis`, from `origin` in steps of `step` (mm).
pub fn planes_along_axis(origin: [f64; 3], axis: [f64; 3], step: f64, count: usize) -> Vec<SectionPlane> {
    let a = Vector3::from(axis).normalize();
    (0..count)
        .map(|i| {
            let o = Point3::from(origin) + a * (step * i as f64);
            SectionPlane { origin: [o.x, o.y, o.z], normal: axis }
        })
        .collect()
}

/// `count` planes normal to a path (polyline), evenly spaced by arc length, ends included.
pub fn planes_along_path(path: &[Point3<f64>], count: usize) -> Vec<SectionPlane> {
    if path.len() < 2 || count == 0 {
        return Vec::new();
    }
    let cum = cumulative(path, false);
    let total = *cum.last().unwrap_or(&0.0);
    (0..count)
        .map(|i| {
            let s = if count == 1 { 0.5 * total } else { total * i as f64 / (count - 1) as f64 };
            let k = cum.partition_point(|&c| c <= s).clamp(1, path.len() - 1);
            let (a, b) = (path[k - 1], path[k]);
            let t = if cum[k] > cum[k - 1] { (s - cum[k - 1]) / (cum[k] - cum[k - 1]) } else { 0.0 };
            let o = a + (b - a) * t;
            let n = b - a;
            SectionPlane { origin: [o.x, o.y, o.z], normal: [n.x, n.y, n.z] }
        })
        .collect()
}

/// Options of [`section_profile`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SectionParams {
    /// Scan points within this distance of the plane are used (mm). Default 1.
    pub slab: f64,
    /// Arc-length bin of the fitted profile (mm). Default 1.
    pub bin: f64,
    /// Points farther than this from the design profile (in the plane) are ignored (mm).
    /// Default 5.
    pub max_offset: f64,
}

impl Default for SectionParams {
    fn default() -> Self {
        SectionParams { slab: 1.0, bin: 1.0, max_offset: 5.0 }
    }
}

/// One bin of a fitted profile.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfileSample {
    /// Index of the design polyline.
    pub wire: usize,
    /// Arc length along it (mm), at the bin centre.
    pub s: f64,
    /// The design profile point there.
    pub design: [f64; 3],
    /// In-plane outward normal of the design profile there.
    pub normal: [f64; 3],
    /// Fitted offset (mm, + outward); NaN where the bin has no scan point.
    pub offset: f64,
    /// Scan points in the bin.
    pub count: usize,
}

/// Area and centroid of a set of closed profiles.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AreaCentroid {
    /// Area (mm²): outer profiles minus the holes inside them.
    pub area: f64,
    /// Centroid (mm, 3-D, in the plane).
    pub centroid: [f64; 3],
}

/// The section at one plane.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SectionProfile {
    /// The plane.
    pub plane: SectionPlane,
    /// The design's profile.
    pub design: Vec<Polyline>,
    /// Area and centroid of the design's closed profiles (None without one).
    pub design_area: Option<AreaCentroid>,
    /// The fitted as-built profile, per design wire: the bins in order.
    pub samples: Vec<ProfileSample>,
    /// The as-built profile as polylines (runs of consecutive bins with data).
    pub as_built: Vec<Polyline>,
    /// Area and centroid of the as-built profile, when every closed wire is fully covered.
    pub as_built_area: Option<AreaCentroid>,
    /// Scan points used.
    pub points_used: usize,
}

/// An orthonormal in-plane frame `(u, v)` with `u × v = n`.
fn frame(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = n.cross(&a).normalize();
    (u, n.cross(&u))
}

fn cumulative(p: &[Point3<f64>], closed: bool) -> Vec<f64> {
    let mut c = Vec::with_capacity(p.len() + 1);
    c.push(0.0);
    let n = if closed { p.len() } else { p.len().saturating_sub(1) };
    for k in 0..n {
        let d = (p[(k + 1) % p.len()] - p[k]).norm();
        c.push(c[k] + d);
    }
    c
}

/// Signed area and centroid (in-plane coordinates) of a closed polygon.
fn shoelace(q: &[Point2<f64>]) -> (f64, Point2<f64>) {
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for k in 0..q.len() {
        let (p, r) = (q[k], q[(k + 1) % q.len()]);
        let c = p.x * r.y - r.x * p.y;
        a += c;
        cx += (p.x + r.x) * c;
        cy += (p.y + r.y) * c;
    }
    a *= 0.5;
    if a.abs() < 1e-300 {
        return (0.0, Point2::origin());
    }
    (a, Point2::new(cx / (6.0 * a), cy / (6.0 * a)))
}

fn inside(q: &[Point2<f64>], p: &Point2<f64>) -> bool {
    let mut c = false;
    for k in 0..q.len() {
        let (a, b) = (q[k], q[(k + 1) % q.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            c = !c;
        }
    }
    c
}

/// Area and centroid of closed polylines in a plane: a loop inside an odd number of others is a
/// hole.
pub fn area_centroid(loops: &[Vec<Point3<f64>>], plane: &SectionPlane) -> Option<AreaCentroid> {
    let n = Vector3::from(plane.normal).normalize();
    let o = Point3::from(plane.origin);
    let (u, v) = frame(&n);
    let flat: Vec<Vec<Point2<f64>>> =
        loops.iter().filter(|l| l.len() >= 3).map(|l| l.iter().map(|p| Point2::new((p - o).dot(&u), (p - o).dot(&v))).collect()).collect();
    if flat.is_empty() {
        return None;
    }
    let (mut area, mut mx, mut my) = (0.0, 0.0, 0.0);
    for (i, l) in flat.iter().enumerate() {
        let depth = flat.iter().enumerate().filter(|(j, m)| *j != i && inside(m, &l[0])).count();
        let (a, c) = shoelace(l);
        let w = if depth % 2 == 0 { a.abs() } else { -a.abs() };
        area += w;
        mx += w * c.x;
        my += w * c.y;
    }
    if area.abs() < 1e-300 {
        return None;
    }
    let c = o + u * (mx / area) + v * (my / area);
    Some(AreaCentroid { area, centroid: [c.x, c.y, c.z] })
}

/// Nearest point of `q` (in-plane) on polyline `p`: (arc length, point, segment index).
fn project_on(p: &[Point3<f64>], cum: &[f64], closed: bool, q: &Point3<f64>) -> (f64, f64, Point3<f64>, usize) {
    let segs = if closed { p.len() } else { p.len() - 1 };
    let mut best = (f64::INFINITY, 0.0, p[0], 0);
    for k in 0..segs {
        let (a, b) = (p[k], p[(k + 1) % p.len()]);
        let ab = b - a;
        let t = if ab.norm_squared() > 0.0 { ((q - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
        let f = a + ab * t;
        let d2 = (q - f).norm_squared();
        if d2 < best.0 {
            best = (d2, cum[k] + t * ab.norm(), f, k);
        }
    }
    best
}

/// The section at `plane` of a design profile (`design`: polylines from the B-rep) and of the
/// scan `points` (mm, design frame).
///
/// # Errors
/// [`Error::InvalidParam`] for a zero normal or non-positive `slab`, `bin`, `max_offset`.
pub fn section_profile(
    plane: &SectionPlane,
    design: Vec<Polyline>,
    points: &[Point3<f64>],
    params: &SectionParams,
) -> Result<SectionProfile> {
    let n = Vector3::from(plane.normal);
    if !(n.norm() > 0.0 && n.iter().all(|c| c.is_finite())) {
        return Err(Error::param("plane.normal", format!("{:?}", plane.normal), "finite, non-zero"));
    }
    for (name, v) in [("slab", params.slab), ("bin", params.bin), ("max_offset", params.max_offset)] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(Error::param(name, v, "finite and > 0 (mm)"));
        }
    }
    let n = n.normalize();
    let o = Point3::from(plane.origin);
    let design_loops: Vec<Vec<Point3<f64>>> = design.iter().filter(|w| w.closed).map(|w| w.points.clone()).collect();
    let design_area = area_centroid(&design_loops, plane);

    // Outward in-plane normals: for a closed wire, outward of the loop (holes' normals point
    // into the hole, i.e. out of the material); for an open one, n × tangent.
    struct Wire {
        cum: Vec<f64>,
        sign: f64,
    }
    let (u, v) = frame(&n);
    let wires: Vec<Wire> = design
        .iter()
        .map(|w| {
            let cum = cumulative(&w.points, w.closed);
            let mut sign = 1.0;
            if w.closed && w.points.len() >= 3 {
                let flat: Vec<Point2<f64>> = w.points.iter().map(|p| Point2::new((p - o).dot(&u), (p - o).dot(&v))).collect();
                let (a, _) = shoelace(&flat);
                let others: Vec<&Polyline> = design.iter().filter(|x| x.closed && !std::ptr::eq(*x, w)).collect();
                let depth = others
                    .iter()
                    .filter(|x| {
                        let m: Vec<Point2<f64>> = x.points.iter().map(|p| Point2::new((p - o).dot(&u), (p - o).dot(&v))).collect();
                        inside(&m, &flat[0])
                    })
                    .count();
                // n × tangent points left of the direction of travel: outward for a clockwise
                // loop; a hole's outward (out of the material) is into the hole.
                sign = if a > 0.0 { -1.0 } else { 1.0 };
                if depth % 2 == 1 {
                    sign = -sign;
                }
            }
            Wire { cum, sign }
        })
        .collect();

    // Scan points in the slab, projected into the plane and onto the nearest design wire.
    let mut per_bin: Vec<Vec<Vec<f64>>> = design
        .iter()
        .zip(&wires)
        .map(|(_, w)| vec![Vec::new(); ((w.cum.last().copied().unwrap_or(0.0) / params.bin).ceil() as usize).max(1)])
        .collect();
    let mut used = 0;
    for p in points {
        let h = (p - o).dot(&n);
        if !(h.abs() <= params.slab) {
            continue;
        }
        let q = p - n * h;
        let mut best: Option<(f64, usize, f64, Point3<f64>, usize)> = None;
        for (wi, (pl, w)) in design.iter().zip(&wires).enumerate() {
            if pl.points.len() < 2 {
                continue;
            }
            let (d2, s, f, k) = project_on(&pl.points, &w.cum, pl.closed, &q);
            if best.is_none_or(|b| d2 < b.0) {
                best = Some((d2, wi, s, f, k));
            }
        }
        let Some((d2, wi, s, f, k)) = best else { continue };
        if d2.sqrt() > params.max_offset {
            continue;
        }
        let pl = &design[wi].points;
        let t = pl[(k + 1) % pl.len()] - pl[k];
        let nrm = n.cross(&t).normalize() * wires[wi].sign;
        let e = (q - f).dot(&nrm);
        let bins = &mut per_bin[wi];
        let b = ((s / params.bin) as usize).min(bins.len() - 1);
        bins[b].push(e);
        used += 1;
    }

    // Median per bin, then a 3-bin moving average over bins with data (periodic if closed).
    let mut samples = Vec::new();
    let mut as_built = Vec::new();
    let mut loops_ab: Vec<Vec<Point3<f64>>> = Vec::new();
    let mut all_closed_covered = true;
    for (wi, ((pl, w), bins)) in design.iter().zip(&wires).zip(&mut per_bin).enumerate() {
        if pl.points.len() < 2 {
            continue;
        }
        let total = *w.cum.last().unwrap_or(&0.0);
        let med: Vec<f64> = bins
            .iter_mut()
            .map(|b| {
                if b.is_empty() {
                    return f64::NAN;
                }
                b.sort_by(f64::total_cmp);
                let m = b.len() / 2;
                if b.len() % 2 == 1 { b[m] } else { 0.5 * (b[m - 1] + b[m]) }
            })
            .collect();
        let nb = med.len();
        let smooth: Vec<f64> = (0..nb)
            .map(|i| {
                if med[i].is_nan() {
                    return f64::NAN;
                }
                let mut acc = vec![med[i]];
                for j in [i.wrapping_sub(1), i + 1] {
                    let j = if pl.closed { (j.wrapping_add(nb)) % nb } else { j };
                    if let Some(&x) = med.get(j) {
                        if x.is_finite() {
                            acc.push(x);
                        }
                    }
                }
                acc.iter().sum::<f64>() / acc.len() as f64
            })
            .collect();
        for (i, &e) in smooth.iter().enumerate() {
            let s = ((i as f64 + 0.5) * params.bin).min(total);
            let (f, nrm) = point_at(&pl.points, &w.cum, pl.closed, s, &n, w.sign);
            samples.push(ProfileSample {
                wire: wi,
                s,
                design: [f.x, f.y, f.z],
                normal: [nrm.x, nrm.y, nrm.z],
                offset: e,
                count: bins[i].len(),
            });
        }
        // The as-built profile at every design vertex (offsets interpolated between bin
        // centres), so its chords are as fine as the design's and the area carries no
        // bin-sized chord error.
        let m = pl.points.len();
        let mut run: Vec<Point3<f64>> = Vec::new();
        let mut wire_pts = Vec::with_capacity(m);
        for j in 0..m {
            let e = interpolate(&smooth, w.cum[j], params.bin, pl.closed);
            let prev = if j > 0 { Some(pl.points[j - 1]) } else if pl.closed { Some(pl.points[m - 1]) } else { None };
            let next = if j + 1 < m { Some(pl.points[j + 1]) } else if pl.closed { Some(pl.points[0]) } else { None };
            let t = next.unwrap_or(pl.points[j]) - prev.unwrap_or(pl.points[j]);
            let nrm = if t.norm() > 0.0 { n.cross(&t).normalize() * w.sign } else { Vector3::zeros() };
            if e.is_finite() {
                let a = pl.points[j] + nrm * e;
                run.push(a);
                wire_pts.push(a);
            } else if !run.is_empty() {
                as_built.push(Polyline { points: std::mem::take(&mut run), closed: false });
            }
        }
        let covered = smooth.iter().all(|e| e.is_finite());
        if !run.is_empty() {
            as_built.push(Polyline { points: run, closed: pl.closed && covered });
        }
        if pl.closed {
            if covered {
                loops_ab.push(wire_pts);
            } else {
                all_closed_covered = false;
            }
        }
    }
    let as_built_area = if all_closed_covered { area_centroid(&loops_ab, plane) } else { None };
    Ok(SectionProfile { plane: *plane, design, design_area, samples, as_built, as_built_area, points_used: used })
}

/// Offset at arc length `s` from bin values (bin `i` centred at `(i + ½)·bin`), linear between
/// centres, periodic on a closed wire; NaN next to an empty bin.
fn interpolate(bins: &[f64], s: f64, bin: f64, closed: bool) -> f64 {
    let nb = bins.len();
    let x = s / bin - 0.5;
    let i0 = x.floor();
    let t = x - i0;
    let at = |i: f64| -> f64 {
        let i = i as isize;
        if closed {
            bins[i.rem_euclid(nb as isize) as usize]
        } else {
            bins[i.clamp(0, nb as isize - 1) as usize]
        }
    };
    let (a, b) = (at(i0), at(i0 + 1.0));
    a + (b - a) * t
}

/// Point and outward in-plane normal at arc length `s` of a polyline.
fn point_at(p: &[Point3<f64>], cum: &[f64], closed: bool, s: f64, n: &Vector3<f64>, sign: f64) -> (Point3<f64>, Vector3<f64>) {
    let segs = if closed { p.len() } else { p.len() - 1 };
    let k = cum.partition_point(|&c| c <= s).clamp(1, segs) - 1;
    let (a, b) = (p[k], p[(k + 1) % p.len()]);
    let len = cum[k + 1] - cum[k];
    let t = if len > 0.0 { ((s - cum[k]) / len).clamp(0.0, 1.0) } else { 0.0 };
    let nrm = n.cross(&(b - a)).normalize() * sign;
    (a + (b - a) * t, nrm)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle(r: f64, m: usize, z: f64, ccw: bool) -> Vec<Point3<f64>> {
        (0..m)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / m as f64 * if ccw { 1.0 } else { -1.0 };
                Point3::new(r * t.cos(), r * t.sin(), z)
            })
            .collect()
    }

    #[test]
    fn pipe_section_area_centroid_and_as_built_offset() {
        // A pipe: outer radius 10, bore 6, cut at z = 5; the scan sits 0.2 mm proud outside, and
        // the bore is 0.1 mm larger (material missing: −0.1).
        let plane = SectionPlane { origin: [0.0, 0.0, 5.0], normal: [0.0, 0.0, 1.0] };
        let design = vec![
            Polyline { points: circle(10.0, 2000, 5.0, true), closed: true },
            Polyline { points: circle(6.0, 2000, 5.0, false), closed: true },
        ];
        let mut scan = circle(10.2, 5000, 5.3, true);
        scan.extend(circle(6.1, 5000, 4.8, true));
        scan.push(Point3::new(0.0, 0.0, 50.0)); // outside the slab
        let s = section_profile(&plane, design, &scan, &SectionParams { slab: 0.5, bin: 0.5, max_offset: 1.0 }).unwrap();
        let pi = std::f64::consts::PI;
        let da = s.design_area.unwrap();
        assert!((da.area - pi * (100.0 - 36.0)).abs() < 0.05, "{}", da.area);
        assert!(da.centroid.iter().zip([0.0, 0.0, 5.0]).all(|(a, b)| (a - b).abs() < 1e-6));
        assert_eq!(s.points_used, 10000);
        // Offsets are + outside the material: +0.2 on the outside, −0.1 in the bore.
        for smp in &s.samples {
            let want = if smp.wire == 0 { 0.2 } else { -0.1 };
            assert!((smp.offset - want).abs() < 2e-3, "{smp:?}");
        }
        let aa = s.as_built_area.unwrap();
        let want = pi * (10.2f64.powi(2) - 6.1f64.powi(2));
        assert!((aa.area - want).abs() < 0.1, "{} vs {want}", aa.area);
    }

    #[test]
    fn planes_along_axis_and_path() {
        let p = planes_along_axis([0.0, 0.0, 0.0], [0.0, 0.0, 2.0], 5.0, 3);
        assert_eq!(p[2].origin, [0.0, 0.0, 10.0]);
        let path = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(10.0, 0.0, 0.0), Point3::new(10.0, 10.0, 0.0)];
        let q = planes_along_path(&path, 3);
        assert_eq!(q[1].origin, [10.0, 0.0, 0.0]);
        assert_eq!(q[2].normal, [0.0, 10.0, 0.0]);
    }
}
