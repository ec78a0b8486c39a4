//! Accuracy of the deviation engine on real STEP files through the bridge, against truth that
//! does not come from the engine:
//! - **offset points** `p = S(u,v) + d n` at face interiors with `|d| < 0.8 R_min` (and
//!   <= 50 mm): the signed distance is `d` whenever no other part of the design comes within
//!   `|d| + h` of `p` (checked on a dense sampling of the exact faces with spacing `h`);
//! - **points near edges, vertices and inside concave corners**: an oracle of dense samples
//!   of the exact faces and edge curves, refined by local Newton from the nearest sample of
//!   every face that comes close (interior feet accepted by a plain crossing test on dense
//!   (u, v), an independent trim test), and on the edges and vertices;
//! - the sign against ray-parity inside/outside on the tessellation, away from the surface.
use std::path::PathBuf;

use asbuilt_core::design::Design;
use asbuilt_core::deviation::project::{project_curve, project_surface};
use asbuilt_core::deviation::{deviation, DeviationModel, DeviationParams, EngineParams, Location};
use asbuilt_occt::{export_design, ExportOptions, Shape};
use nalgebra::{Point3, Vector3};

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(self.f() * 2.0 - 1.0, self.f() * 2.0 - 1.0, self.f() * 2.0 - 1.0);
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

struct Sample {
    p: Point3<f64>,
    face: usize,
    uv: [f64; 2],
}

/// Dense samples of every face (uv-interpolated inside its mesh triangles, evaluated on the
/// exact NURBS) and of every edge curve, with spacing about `h`.
fn dense(d: &Design, h: f64) -> (Vec<Sample>, Vec<(usize, f64, Point3<f64>)>) {
    let mut s = Vec::new();
    for (fi, f) in d.faces.iter().enumerate() {
        let Some(m) = &f.mesh else { continue };
        for t in &m.triangles {
            let p = t.map(|k| m.vertices[k as usize]);
            let uv = t.map(|k| m.uv[k as usize]);
            let e = (p[1] - p[0]).norm().max((p[2] - p[1]).norm()).max((p[0] - p[2]).norm());
            let l = ((e / h).ceil() as usize).clamp(1, 60);
            for i in 0..=l {
                for j in 0..=(l - i) {
                    let (b1, b2) = (i as f64 / l as f64, j as f64 / l as f64);
                    let b0 = 1.0 - b1 - b2;
                    let u = uv[0].x * b0 + uv[1].x * b1 + uv[2].x * b2;
                    let v = uv[0].y * b0 + uv[1].y * b1 + uv[2].y * b2;
                    s.push(Sample { p: f.surface.point(u, v), face: fi, uv: [u, v] });
                }
            }
        }
    }
    let mut es = Vec::new();
    for (ei, e) in d.edges.iter().enumerate() {
        let Some(c) = &e.curve else { continue };
        if e.degenerate {
            continue;
        }
        let [a, b] = e.range;
        let len: f64 = (0..64).map(|k| (c.point(a + (b - a) * (k + 1) as f64 / 64.0) - c.point(a + (b - a) * k as f64 / 64.0)).norm()).sum();
        let n = ((len / h).ceil() as usize).clamp(8, 20000);
        for k in 0..=n {
            let t = a + (b - a) * k as f64 / n as f64;
            es.push((ei, t, c.point(t)));
        }
    }
    (s, es)
}

/// Dense uniform polygons of every face's pcurves (uv chords), for a plain crossing-number
/// trim test independent of the engine's adaptive polygons and exact band.
fn dense_loops(d: &Design) -> Vec<Vec<[f64; 4]>> {
    d.faces
        .iter()
        .map(|f| {
            let mut ch = Vec::new();
            for w in &f.wires {
                for u in &w.edges {
                    let [a, b] = d.edges[u.edge].range;
                    let n = 20000;
                    let mut prev = u.pcurve.point(a);
                    for k in 1..=n {
                        let q = u.pcurve.point(a + (b - a) * k as f64 / n as f64);
                        ch.push([prev.x, prev.y, q.x, q.y]);
                        prev = q;
                    }
                }
            }
            ch
        })
        .collect()
}

fn in_loops(loops: &[Vec<[f64; 4]>], face: usize, uv: [f64; 2]) -> bool {
    let mut inside = false;
    for c in &loops[face] {
        if (c[1] > uv[1]) != (c[3] > uv[1]) {
            let x = c[0] + (uv[1] - c[1]) / (c[3] - c[1]) * (c[2] - c[0]);
            if x > uv[0] {
                inside = !inside;
            }
        }
    }
    inside || loops[face].is_empty()
}

/// Oracle distance (unsigned) by dense samples + local Newton.
fn oracle(d: &Design, loops: &[Vec<[f64; 4]>], s: &[Sample], es: &[(usize, f64, Point3<f64>)], h: f64, p: &Point3<f64>, verbose: bool) -> f64 {
    let mut ds = f64::INFINITY;
    let mut near_face: Vec<(f64, usize)> = vec![(f64::INFINITY, usize::MAX); d.faces.len()];
    for (i, q) in s.iter().enumerate() {
        let dd = (q.p - p).norm();
        ds = ds.min(dd);
        if dd < near_face[q.face].0 {
            near_face[q.face] = (dd, i);
        }
    }
    // Samples only pick the candidates: near a concave trim a mesh triangle's uv may reach
    // past the true boundary, so a sample need not lie on the face.
    let mut best = f64::INFINITY;
    let mut edges = Vec::new();
    for (fi, &(dd, i)) in near_face.iter().enumerate() {
        if dd > ds + 4.0 * h {
            continue;
        }
        let f = &d.faces[fi];
        let foot = project_surface(&f.surface, p, s[i].uv, 1e-10);
        if verbose {
            eprintln!("  oracle Face{}: sample {dd:.6} uv {:?} -> {:?} {:.9} stationary {} in {}", fi + 1, s[i].uv, foot.uv, foot.dist2.sqrt(), foot.stationary, in_loops(loops, fi, foot.uv));
        }
        if foot.stationary && in_loops(loops, fi, foot.uv) {
            best = best.min(foot.dist2.sqrt());
        }
        for w in &f.wires {
            for u in &w.edges {
                if !edges.contains(&u.edge) {
                    edges.push(u.edge);
                }
            }
        }
    }
    for &e in &edges {
        let edge = &d.edges[e];
        for &v in &edge.vertices {
            best = best.min((d.vertices[v].point - p).norm());
        }
        let Some(c) = &edge.curve else { continue };
        let mut seed = (f64::INFINITY, 0.0);
        for (ei, t, q) in es {
            if *ei == e && (q - p).norm() < seed.0 {
                seed = ((q - p).norm(), *t);
            }
        }
        if seed.0.is_finite() {
            best = best.min(project_curve(c, p, seed.1, edge.range, 1e-10).dist2.sqrt());
        }
    }
    best
}

/// Inside the material by ray parity on the tessellation (valid away from the surface).
fn inside_mesh(d: &Design, p: &Point3<f64>) -> bool {
    let dir = Vector3::new(0.5773, 0.5774, 0.5775).normalize();
    let mut n = 0;
    for f in &d.faces {
        let Some(m) = &f.mesh else { continue };
        for t in &m.triangles {
            let [a, b, c] = t.map(|k| m.vertices[k as usize]);
            let (e1, e2) = (b - a, c - a);
            let pv = dir.cross(&e2);
            let det = e1.dot(&pv);
            if det.abs() < 1e-300 {
                continue;
            }
            let tv = p - a;
            let u = tv.dot(&pv) / det;
            if !(0.0..=1.0).contains(&u) {
                continue;
            }
            let qv = tv.cross(&e1);
            let v = dir.dot(&qv) / det;
            if v < 0.0 || u + v > 1.0 {
                continue;
            }
            if e2.dot(&qv) / det > 0.0 {
                n += 1;
            }
        }
    }
    n % 2 == 1
}

/// Largest principal curvature at (u, v) (first and second fundamental forms).
fn max_curvature(f: &asbuilt_core::design::DesignFace, uv: [f64; 2]) -> f64 {
    let dv = f.surface.derivatives(uv[0], uv[1]);
    let Some(n) = f.surface.normal(uv[0], uv[1]) else { return f64::INFINITY };
    let (e, ff, g) = (dv.du.dot(&dv.du), dv.du.dot(&dv.dv), dv.dv.dot(&dv.dv));
    let (l, m, nn) = (dv.duu.dot(&n), dv.duv.dot(&n), dv.dvv.dot(&n));
    let det1 = e * g - ff * ff;
    if det1 <= 0.0 {
        return f64::INFINITY;
    }
    let hmean = (e * nn - 2.0 * ff * m + g * l) / (2.0 * det1);
    let k = (l * nn - m * m) / det1;
    let disc = (hmean * hmean - k).max(0.0).sqrt();
    (hmean.abs() + disc).abs()
}

struct Report {
    offset_points: usize,
    offset_max_err: f64,
    oracle_points: usize,
    oracle_max_err: f64,
    sign_checked: usize,
}

fn run(rel: &str, seed: u64, per_face: usize, near_points: usize) -> Report {
    let shape = Shape::read(real(rel)).unwrap();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    let model = DeviationModel::new(&d, &EngineParams::default()).unwrap();
    let (mut lo, mut hi) = (Point3::from([f64::INFINITY; 3]), Point3::from([f64::NEG_INFINITY; 3]));
    for f in &d.faces {
        for p in &f.mesh.as_ref().unwrap().vertices {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
    }
    let diag = (hi - lo).norm();
    let h = (diag / 300.0).max(0.02);
    let (s, es) = dense(&d, h);
    let loops = dense_loops(&d);
    eprintln!("{rel}: {} faces, {} triangles, diag {diag:.1} mm, {} face + {} edge samples (h {h:.3})", d.faces.len(), model.triangle_count(), s.len(), es.len());
    let mut rng = Rng(seed);
    let mut rep = Report { offset_points: 0, offset_max_err: 0.0, oracle_points: 0, oracle_max_err: 0.0, sign_checked: 0 };
    let far = DeviationParams { max_distance: 100.0, ..Default::default() };

    // Offset points with known signed distance.
    let mut pts = Vec::new();
    let mut truth = Vec::new();
    for (fi, f) in d.faces.iter().enumerate() {
        let m = f.mesh.as_ref().unwrap();
        let mut made = 0;
        for _ in 0..per_face * 20 {
            if made == per_face {
                break;
            }
            let t = m.triangles[(rng.f() * m.triangles.len() as f64) as usize % m.triangles.len()];
            let (b1, b2) = (rng.f(), rng.f());
            let (b1, b2) = if b1 + b2 > 1.0 { (1.0 - b1, 1.0 - b2) } else { (b1, b2) };
            let b0 = 1.0 - b1 - b2;
            let q = t.map(|k| m.uv[k as usize]);
            let uv = [q[0].x * b0 + q[1].x * b1 + q[2].x * b2, q[0].y * b0 + q[1].y * b1 + q[2].y * b2];
            if !model.face_contains(fi, uv) {
                continue;
            }
            let Some(n) = f.surface.normal(uv[0], uv[1]) else { continue };
            let n = if f.reversed { -n.into_inner() } else { n.into_inner() };
            let rmin = 1.0 / max_curvature(f, uv);
            let dmax = (0.8 * rmin).min(50.0);
            if dmax < 1e-3 {
                continue;
            }
            let mag = 1e-3 * (dmax / 1e-3).powf(rng.f());
            let dist = if rng.f() < 0.5 { -mag } else { mag };
            let foot = f.surface.point(uv[0], uv[1]);
            let p = foot + n * dist;
            // No other part of the design within |d| + h.
            let excl = (8.0 * mag * h + h * h).sqrt() + 2.0 * h;
            let competing = s.iter().any(|x| (x.face != fi || (x.p - foot).norm() > excl) && (x.p - p).norm() < mag + h)
                || es.iter().any(|(_, _, x)| (x - foot).norm() > excl && (x - p).norm() < mag + h);
            if competing {
                continue;
            }
            pts.push(p);
            truth.push((dist, fi));
            made += 1;
        }
    }
    let r = deviation(&d, &pts, &far, &Default::default()).unwrap();
    let mut worst = (0.0, 0);
    for (i, &(t, fi)) in truth.iter().enumerate() {
        let err = (r.distance[i] - t).abs();
        if err > worst.0 {
            worst = (err, i);
        }
        if err > 1e-6 {
            eprintln!("point {:?}", pts[i]);
        }
        assert!(err <= 1e-6, "{rel}: offset point {i} on Face{} d {t:.6}: got {:.9} (Face{}, {:?}), error {err:.2e}", fi + 1, r.distance[i], r.face[i] + 1, r.location[i]);
    }
    rep.offset_points = pts.len();
    rep.offset_max_err = worst.0;

    // Near edges, vertices, concave corners: oracle.
    let edges: Vec<usize> = (0..d.edges.len()).filter(|&e| d.edges[e].curve.is_some() && !d.edges[e].degenerate).collect();
    let mut pts = Vec::new();
    for k in 0..near_points {
        let base = if k % 4 == 3 && !d.vertices.is_empty() {
            d.vertices[(rng.f() * d.vertices.len() as f64) as usize % d.vertices.len()].point
        } else {
            let e = &d.edges[edges[(rng.f() * edges.len() as f64) as usize % edges.len()]];
            let c = e.curve.as_ref().unwrap();
            c.point(e.range[0] + (e.range[1] - e.range[0]) * rng.f())
        };
        let r = 1e-3 * (3000.0f64).powf(rng.f());
        pts.push(base + rng.unit() * r);
    }
    let r = deviation(&d, &pts, &far, &Default::default()).unwrap();
    // Deterministic: the chunking (and so the thread schedule) does not change a bit.
    let r1 = deviation(&d, &pts, &DeviationParams { chunk_size: 1, ..far.clone() }, &Default::default()).unwrap();
    assert!(r.distance.iter().zip(&r1.distance).all(|(a, b)| a.to_bits() == b.to_bits()) && r.face == r1.face && r.location == r1.location);
    let mut locs = [0usize; 3];
    let mut worst = (0.0, 0usize);
    for (i, p) in pts.iter().enumerate() {
        let o = oracle(&d, &loops, &s, &es, h, p, false);
        let got = r.distance[i].abs();
        let err = (got - o).abs();
        if err > worst.0 {
            worst = (err, i);
        }
        match r.location[i] {
            Some(Location::Face) => locs[0] += 1,
            Some(Location::Edge(_)) => locs[1] += 1,
            Some(Location::Vertex(_)) => locs[2] += 1,
            None => panic!("{rel}: near point {i} has no data"),
        }
        if err > 1e-6 {
            oracle(&d, &loops, &s, &es, h, p, true);
        }
        assert!(err <= 1e-6, "{rel}: near point {i} {p:?}: engine {:.9} ({:?} Face{}) vs oracle {o:.9}: {err:.2e}", r.distance[i], r.location[i], r.face[i] + 1);
        // The sign, where the tessellation (deflection 0.05 mm) decides it safely.
        if got > 0.2 {
            let inside = inside_mesh(&d, p);
            assert_eq!(r.distance[i] < 0.0, inside, "{rel}: near point {i} {p:?}: d {:.6} but mesh says inside={inside}", r.distance[i]);
            rep.sign_checked += 1;
        }
    }
    eprintln!("{rel}: near points: {locs:?} (face, edge, vertex feet), worst {:.2e} at {}", worst.0, worst.1);
    rep.oracle_points = pts.len();
    rep.oracle_max_err = worst.0;
    eprintln!(
        "{rel}: offset {} points max err {:.2e} mm; oracle {} points max err {:.2e} mm; {} signs checked",
        rep.offset_points, rep.offset_max_err, rep.oracle_points, rep.oracle_max_err, rep.sign_checked
    );
    rep
}

#[test]
fn screw_offsets_and_edges_match_truth() {
    // Planes, cones, cylinders and tori.
    let r = run("step/screw.step", 11, 12, 300);
    assert!(r.offset_points > 100 && r.oracle_points == 300 && r.sign_checked > 50);
}

#[test]
fn pawn_sphere_and_revolved_faces_match_truth() {
    let r = run("scanner_sim_pawn/PawnTargetv6.step", 5, 15, 200);
    assert!(r.offset_points > 50 && r.sign_checked > 20);
}
