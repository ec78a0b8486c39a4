//! The closest-point model of a design: BVH over the tessellation, trim regions, sampled edges
//! and vertex pseudo-normals, built once and queried per point.
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::analytic::{AnalyticFace, Feet};
use super::bvh::{closest_on_triangle, triangle_normal, BoxBvh, TriangleBvh};
use super::params::EngineParams;
use super::project::{project_curve, project_surface};
use super::trim::TrimRegion;
use crate::design::Design;
use crate::{Error, Result};

/// Where on the face the foot point lies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "on", content = "index", rename_all = "snake_case")]
pub enum Location {
    /// Inside the face; the sign comes from the face's outward normal.
    Face,
    /// On edge `Design::edges[i]`; the sign comes from the sum of the adjacent faces' normals.
    Edge(u32),
    /// On vertex `Design::vertices[i]`; the sign comes from the angle-weighted pseudo-normal.
    Vertex(u32),
}

/// The exact closest point of the design to one query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    /// Signed distance (mm): positive outside the material (along the outward normal).
    pub distance: f64,
    /// Face id (MapShapes index) of the foot.
    pub face: u32,
    /// Foot point (mm, design frame).
    pub foot: Point3<f64>,
    /// Parameters of the foot on the face's NURBS.
    pub uv: [f64; 2],
    /// Interior, edge or vertex.
    pub location: Location,
}

/// Sampled edge curve for seeding the curve Newton.
#[derive(Clone, Debug)]
struct EdgeGeom {
    samples: Vec<(f64, Point3<f64>)>,
    lo: Point3<f64>,
    hi: Point3<f64>,
    /// How far the curve strays from its sample polyline (twice the largest gap measured at
    /// the quarter points of the chords; mm).
    bulge: f64,
}

/// A candidate foot during a query.
#[derive(Clone, Copy, Debug)]
struct Cand {
    d2: f64,
    face: u32,
    point: Point3<f64>,
    uv: [f64; 2],
    location: Location,
    /// Curve parameter for an edge foot.
    t: f64,
    /// Side of the surface when known in closed form (+1 outside, -1 inside), 0 otherwise
    /// (then the pseudo-normal decides).
    side: f64,
}

/// Closest-point models built in this process (every [`DeviationModel::new`] and
/// [`DeviationModel::new_newton_only`] that got past its parameter check): for the tests that a
/// job builds its model once.
static MODELS_BUILT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// How many closest-point models this process has built so far (see [`DeviationModel::new`]).
pub fn models_built() -> usize {
    MODELS_BUILT.load(std::sync::atomic::Ordering::Relaxed)
}

/// The closest-point structure of one design. Build once, query from many threads.
#[derive(Debug)]
pub struct DeviationModel<'a> {
    design: &'a Design,
    params: EngineParams,
    bvh: TriangleBvh,
    tri_face: Vec<u32>,
    tri_uv: Vec<[[f64; 2]; 3]>,
    tri_len: Vec<f64>,
    face_delta: Vec<f64>,
    trims: Vec<TrimRegion>,
    face_edges: Vec<Vec<u32>>,
    face_points: Vec<Vec<u32>>,
    edge_geom: Vec<Option<EdgeGeom>>,
    /// (face, wire, use) of the first use of each edge in each of its faces.
    edge_uses: Vec<Vec<(u32, u32, u32)>>,
    vertex_normals: Vec<Vector3<f64>>,
    unmeshed: Vec<usize>,
    /// Triangle range `[start, end)` of each face.
    face_tris: Vec<[u32; 2]>,
    /// Closed form per face (None: Newton from the tessellation).
    analytic: Vec<Option<AnalyticFace>>,
    /// Faces with a closed form, and their boxes (exact face, padded) in a hierarchy.
    analytic_faces: Vec<u32>,
    face_tree: BoxBvh,
    /// How much closer than its untrimmed surface a face's boundary may be (edge and vertex
    /// tolerances; mm).
    face_slack: Vec<f64>,
    /// Triangles of the faces without a closed form (None when there are none).
    newton_bvh: Option<TriangleBvh>,
    /// Largest deflection bound of those faces.
    newton_delta_max: f64,
}

impl<'a> DeviationModel<'a> {
    /// Builds the model: O(triangles · log) for the BVH plus a bounded number of surface
    /// evaluations per triangle (deflection bound) and per edge (samples).
    ///
    /// Faces without a tessellation cannot be found and are listed in
    /// [`Self::unmeshed_faces`].
    ///
    /// # Errors
    /// [`Error::InvalidParam`] from [`EngineParams::validate`]; [`Error::InvalidInput`] when
    /// no face has a tessellation, or a triangle refers to a missing vertex.
    pub fn new(design: &'a Design, params: &EngineParams) -> Result<Self> {
        Self::build(design, params, true)
    }

    /// As [`Self::new`], but every face is projected on by Newton from its tessellation, none in
    /// closed form (planes, cylinders, cones, spheres and tori included): the reference the
    /// closed forms are tested against.
    ///
    /// # Errors
    /// As [`Self::new`].
    pub fn new_newton_only(design: &'a Design, params: &EngineParams) -> Result<Self> {
        Self::build(design, params, false)
    }

    fn build(design: &'a Design, params: &EngineParams, closed_form: bool) -> Result<Self> {
        params.validate()?;
        MODELS_BUILT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let nf = design.faces.len();
        let mut tris = Vec::new();
        let mut tri_face = Vec::new();
        let mut tri_uv = Vec::new();
        let mut unmeshed = Vec::new();
        let mut face_tris = vec![[0u32; 2]; nf];
        for (fi, f) in design.faces.iter().enumerate() {
            face_tris[fi] = [tris.len() as u32; 2];
            let Some(m) = f.mesh.as_ref().filter(|m| !m.triangles.is_empty()) else {
                unmeshed.push(fi);
                continue;
            };
            if m.uv.len() != m.vertices.len() {
                return Err(Error::input(
                    format!("tessellation of face {fi}"),
                    format!("{} uv for {} vertices", m.uv.len(), m.vertices.len()),
                ));
            }
            for (ti, t) in m.triangles.iter().enumerate() {
                if t.iter().any(|&k| k as usize >= m.vertices.len()) {
                    return Err(Error::input(
                        format!("tessellation of face {fi}"),
                        format!("triangle {ti} refers to a missing vertex"),
                    ));
                }
                tris.push(t.map(|k| m.vertices[k as usize]));
                tri_uv.push(t.map(|k| [m.uv[k as usize].x, m.uv[k as usize].y]));
                tri_face.push(fi as u32);
            }
            face_tris[fi][1] = tris.len() as u32;
        }
        if tris.is_empty() {
            return Err(Error::input(
                "design",
                "no face has a tessellation (export it with mesh_deflection > 0)",
            ));
        }
        // Per-triangle gap between the mesh and the exact surface, sampled at 10 barycentric
        // points: every S(uv(b)) lies within that of T(b).
        const BARY: [[f64; 3]; 10] = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.5, 0.5, 0.0],
            [0.0, 0.5, 0.5],
            [0.5, 0.0, 0.5],
            [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
            [2.0 / 3.0, 1.0 / 6.0, 1.0 / 6.0],
            [1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0],
            [1.0 / 6.0, 1.0 / 6.0, 2.0 / 3.0],
        ];
        let gaps: Vec<f64> = (0..tris.len())
            .into_par_iter()
            .with_min_len(1024)
            .map(|i| {
                let s = &design.faces[tri_face[i] as usize].surface;
                let (t, uv) = (&tris[i], &tri_uv[i]);
                BARY.iter()
                    .map(|b| {
                        let p = t[0].coords * b[0] + t[1].coords * b[1] + t[2].coords * b[2];
                        let u = uv[0][0] * b[0] + uv[1][0] * b[1] + uv[2][0] * b[2];
                        let v = uv[0][1] * b[0] + uv[1][1] * b[1] + uv[2][1] * b[2];
                        (s.point(u, v).coords - p).norm()
                    })
                    .fold(0.0, f64::max)
            })
            .collect();
        let tri_len: Vec<f64> = tris
            .iter()
            .map(|t| {
                (t[1] - t[0])
                    .norm()
                    .max((t[2] - t[1]).norm())
                    .max((t[0] - t[2]).norm())
            })
            .collect();
        let mut face_delta = vec![0.0f64; nf];
        let mut face_tri_len = vec![0.0f64; nf];
        for (i, g) in gaps.iter().enumerate() {
            let f = tri_face[i] as usize;
            face_delta[f] = face_delta[f].max(*g);
            face_tri_len[f] = face_tri_len[f].max(tri_len[i]);
        }
        let bvh = TriangleBvh::new(tris.clone());

        let ranges: Vec<[f64; 2]> = design.edges.iter().map(|e| e.range).collect();
        let trims: Vec<TrimRegion> = design
            .faces
            .par_iter()
            .map(|f| TrimRegion::new(f, &ranges))
            .collect();

        // The trimmed face also reaches past its mesh: between boundary nodes the true edge
        // bulges out of the mesh's boundary chords (by up to the mesh deflection). Measure it
        // at the edge samples and half-way between them.
        let boundary_gap: Vec<f64> = (0..nf)
            .into_par_iter()
            .map(|f| {
                let mut gap: f64 = 0.0;
                let r = face_tri_len[f] + 1e-9;
                let mut seen: Vec<usize> = Vec::new();
                for w in &design.faces[f].wires {
                    for u in &w.edges {
                        let e = &design.edges[u.edge];
                        let Some(c) = e.curve.as_ref().filter(|_| !e.degenerate) else {
                            continue;
                        };
                        if seen.contains(&u.edge) {
                            continue;
                        }
                        seen.push(u.edge);
                        let [a, b] = e.range;
                        let spans = c.knots.iter().filter(|k| **k > a && **k < b).count() + 1;
                        let n = (spans * (c.degree + 1) * 8).clamp(32, 8192);
                        for k in 0..=n {
                            let q = c.point(a + (b - a) * k as f64 / n as f64);
                            // The face's own nearest triangle (a radius search would visit
                            // every triangle within the face's longest edge: slow on big faces).
                            if let Some(h) = bvh.nearest_where(&q, r, |t| tri_face[t as usize] as usize == f) {
                                gap = gap.max(h.dist2.sqrt());
                            }
                        }
                    }
                }
                gap
            })
            .collect();
        for (f, d) in face_delta.iter_mut().enumerate() {
            let face = &design.faces[f];
            *d = params.deflection_safety * d.max(boundary_gap[f])
                + face.tolerance.max(face.nurbs_tolerance)
                + 1e-9;
        }

        let ne = design.edges.len();
        let mut edge_uses = vec![Vec::new(); ne];
        let mut face_edges = vec![Vec::new(); nf];
        let mut face_points = vec![Vec::new(); nf];
        for (fi, f) in design.faces.iter().enumerate() {
            for (wi, w) in f.wires.iter().enumerate() {
                for (ui, u) in w.edges.iter().enumerate() {
                    let Some(e) = design.edges.get(u.edge) else {
                        return Err(Error::input(
                            format!("face {fi}"),
                            format!("wire {wi} uses missing edge {}", u.edge),
                        ));
                    };
                    let uses: &mut Vec<(u32, u32, u32)> = &mut edge_uses[u.edge];
                    if !uses.iter().any(|x| x.0 == fi as u32) {
                        uses.push((fi as u32, wi as u32, ui as u32));
                    }
                    if e.curve.is_some() && !e.degenerate {
                        if !face_edges[fi].contains(&(u.edge as u32)) {
                            face_edges[fi].push(u.edge as u32);
                        }
                    } else {
                        for &v in &e.vertices {
                            if v < design.vertices.len() && !face_points[fi].contains(&(v as u32)) {
                                face_points[fi].push(v as u32);
                            }
                        }
                    }
                }
            }
        }
        let edge_geom: Vec<Option<EdgeGeom>> = design
            .edges
            .par_iter()
            .map(|e| {
                let c = e.curve.as_ref().filter(|_| !e.degenerate)?;
                let [a, b] = e.range;
                let spans = c.knots.iter().filter(|k| **k > a && **k < b).count() + 1;
                let n = (spans * (c.degree + 1) * 4).clamp(16, 4096);
                let samples: Vec<(f64, Point3<f64>)> = (0..=n)
                    .map(|k| {
                        let t = if k == n {
                            b
                        } else {
                            a + (b - a) * k as f64 / n as f64
                        };
                        (t, c.point(t))
                    })
                    .collect();
                let mut lo = samples[0].1;
                let mut hi = samples[0].1;
                let mut seg: f64 = 0.0;
                for w in samples.windows(2) {
                    lo = lo.inf(&w[1].1);
                    hi = hi.sup(&w[1].1);
                    seg = seg.max((w[1].1 - w[0].1).norm());
                }
                // The curve bulges out of its sample box by at most about a chord's sagitta.
                let pad = Vector3::repeat(0.5 * seg + e.tolerance);
                let mut sag: f64 = 0.0;
                for w in samples.windows(2) {
                    let ((ta, a), (tb, b)) = (w[0], w[1]);
                    for f in [0.25, 0.5, 0.75] {
                        let q = c.point(ta + (tb - ta) * f);
                        let ab = b - a;
                        let l2 = ab.norm_squared();
                        let s = if l2 > 0.0 { ((q - a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
                        sag = sag.max((q - (a + ab * s)).norm());
                    }
                }
                Some(EdgeGeom {
                    samples,
                    lo: lo - pad,
                    hi: hi + pad,
                    bulge: 2.0 * sag + 1e-9 * (hi - lo).norm() + 1e-12,
                })
            })
            .collect();

        // Angle-weighted pseudo-normals at the vertices from the triangles of every face that
        // meet there (Bærentzen & Aanæs 2005, doi:10.1109/TVCG.2005.49).
        let mut vertex_normals = vec![Vector3::zeros(); design.vertices.len()];
        for f in design.faces.iter() {
            let Some(m) = f.mesh.as_ref() else { continue };
            let mut verts: Vec<usize> = Vec::new();
            for w in &f.wires {
                for u in &w.edges {
                    for &v in &design.edges[u.edge].vertices {
                        if v < design.vertices.len() && !verts.contains(&v) {
                            verts.push(v);
                        }
                    }
                }
            }
            if verts.is_empty() {
                continue;
            }
            // Mesh nodes at a vertex, nearest vertex within its tolerance.
            let node_vertex: Vec<Option<usize>> = m
                .vertices
                .iter()
                .map(|p| {
                    verts
                        .iter()
                        .map(|&v| (v, (p - design.vertices[v].point).norm()))
                        .filter(|&(v, d)| d <= design.vertices[v].tolerance.max(1e-7) * 2.0 + 1e-7)
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .map(|x| x.0)
                })
                .collect();
            for t in &m.triangles {
                let tp = t.map(|k| m.vertices[k as usize]);
                let n = triangle_normal(&tp);
                for k in 0..3 {
                    if let Some(v) = node_vertex[t[k] as usize] {
                        let e1 = tp[(k + 1) % 3] - tp[k];
                        let e2 = tp[(k + 2) % 3] - tp[k];
                        let l = e1.norm() * e2.norm();
                        if l > 0.0 {
                            let ang = (e1.dot(&e2) / l).clamp(-1.0, 1.0).acos();
                            vertex_normals[v] += ang * n;
                        }
                    }
                }
            }
        }
        // Closed forms, verified per face against its NURBS.
        let analytic: Vec<Option<AnalyticFace>> = design
            .faces
            .par_iter()
            .enumerate()
            .map(|(fi, f)| {
                let meshed = face_tris[fi][1] > face_tris[fi][0];
                (closed_form && meshed).then(|| AnalyticFace::new(f)).flatten()
            })
            .collect();
        let mut face_slack = vec![0.0f64; nf];
        for (fi, f) in design.faces.iter().enumerate() {
            let mut t = f.tolerance;
            for w in &f.wires {
                for u in &w.edges {
                    let e = &design.edges[u.edge];
                    t = t.max(e.tolerance);
                    for &v in &e.vertices {
                        if let Some(v) = design.vertices.get(v) {
                            t = t.max(v.tolerance);
                        }
                    }
                }
            }
            face_slack[fi] = 2.0 * t + f.nurbs_tolerance + 1e-9;
        }
        let mut analytic_faces = Vec::new();
        let mut boxes = Vec::new();
        for (fi, a) in analytic.iter().enumerate() {
            if a.is_none() {
                continue;
            }
            // The exact face lies within its deflection bound of the mesh; its edges within
            // their (padded) sample boxes.
            let m = design.faces[fi].mesh.as_ref().expect("meshed");
            let (mut lo, mut hi) = (m.vertices[0], m.vertices[0]);
            for q in &m.vertices {
                lo = lo.inf(q);
                hi = hi.sup(q);
            }
            for &e in &face_edges[fi] {
                if let Some(g) = &edge_geom[e as usize] {
                    lo = lo.inf(&g.lo);
                    hi = hi.sup(&g.hi);
                }
            }
            for &v in &face_points[fi] {
                lo = lo.inf(&design.vertices[v as usize].point);
                hi = hi.sup(&design.vertices[v as usize].point);
            }
            let pad = Vector3::repeat(2.0 * face_delta[fi] + face_slack[fi] + 1e-9 * (hi - lo).norm());
            analytic_faces.push(fi as u32);
            boxes.push((lo - pad, hi + pad));
        }
        let face_tree = BoxBvh::new(&boxes);
        let newton: Vec<u32> = (0..tri_face.len() as u32)
            .filter(|&t| analytic[tri_face[t as usize] as usize].is_none())
            .collect();
        let newton_delta_max = newton
            .iter()
            .map(|&t| face_delta[tri_face[t as usize] as usize])
            .fold(0.0, f64::max);
        let newton_bvh = if newton.is_empty() {
            None
        } else if newton.len() == tri_face.len() {
            Some(bvh.clone())
        } else {
            Some(TriangleBvh::new_subset(tris, newton))
        };
        Ok(DeviationModel {
            design,
            params: params.clone(),
            bvh,
            tri_face,
            tri_uv,
            tri_len,
            face_delta,
            trims,
            face_edges,
            face_points,
            edge_geom,
            edge_uses,
            vertex_normals,
            unmeshed,
            face_tris,
            analytic,
            analytic_faces,
            face_tree,
            face_slack,
            newton_bvh,
            newton_delta_max,
        })
    }

    /// The design this model measures against.
    pub fn design(&self) -> &Design {
        self.design
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &EngineParams {
        &self.params
    }

    /// Faces without a tessellation (never reported as the nearest face).
    pub fn unmeshed_faces(&self) -> &[usize] {
        &self.unmeshed
    }

    /// Per face: the bound (mm) on the gap between its tessellation and its exact surface used
    /// to select candidate faces.
    pub fn face_deflection_bounds(&self) -> &[f64] {
        &self.face_delta
    }

    /// Faces projected on in closed form (plane, cylinder, cone, sphere, ring torus whose
    /// analytic parameters were verified against the NURBS); the others use Newton.
    pub fn closed_form_faces(&self) -> Vec<usize> {
        self.analytic_faces.iter().map(|&f| f as usize).collect()
    }

    /// Number of triangles in the BVH.
    pub fn triangle_count(&self) -> usize {
        self.bvh.len()
    }

    /// The trim region of face `face`.
    pub fn trim_region(&self, face: usize) -> &TrimRegion {
        &self.trims[face]
    }

    /// True when the trimmed face `face` contains the parameters `uv` (exact near the boundary).
    pub fn face_contains(&self, face: usize, uv: [f64; 2]) -> bool {
        self.trims[face].contains(&self.design.faces[face], uv)
    }

    /// The exact closest point of the design to `p`, or None when it is farther than
    /// `max_distance` (mm) from every meshed face ("no data").
    ///
    /// Every face whose tessellation comes within `best + δ_face` of `p` (δ from
    /// [`Self::face_deflection_bounds`]) is projected on, so a closer face is not missed
    /// because of the tessellation.
    pub fn closest_point(&self, p: &Point3<f64>, max_distance: f64) -> Option<ClosestPoint> {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return None;
        }
        let mut q = Query::default();
        if !self.face_tree.is_empty() {
            // Faces in closed form, nearest box first; a face is skipped once its box or its
            // untrimmed surface is farther than the best so far.
            let limit2 = if max_distance.is_finite() {
                let m = max_distance * (1.0 + 1e-12);
                m * m
            } else {
                f64::INFINITY
            };
            // Interior feet right away; boundary searches (costly) once the best interior foot
            // is known, nearest lower bound first.
            let mut deferred = [(0.0f64, 0u32); MAX_DEFERRED];
            let mut nd = 0;
            self.face_tree.visit(p, limit2, |k, box_d2| {
                let f = self.analytic_faces[k as usize];
                if let Some(lb) = self.analytic_candidate(&mut q, f, p, limit2) {
                    let lb = lb.max(box_d2.sqrt());
                    if nd < MAX_DEFERRED {
                        deferred[nd] = (lb, f);
                        nd += 1;
                    } else {
                        self.analytic_boundary(&mut q, f, p, limit2);
                    }
                }
                q.best.map_or(limit2, |b| b.d2.min(limit2))
            });
            let deferred = &mut deferred[..nd];
            deferred.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for &(lb, f) in deferred.iter() {
                if lb * lb > q.best.map_or(limit2, |b| b.d2) {
                    break;
                }
                self.analytic_boundary(&mut q, f, p, limit2);
            }
        }
        if let Some(bvh) = &self.newton_bvh {
            self.newton_candidates(&mut q, bvh, p, max_distance);
        }
        let b = q.best?;
        let dist = b.d2.sqrt();
        if dist > max_distance {
            return None;
        }
        let negative = if b.side != 0.0 {
            b.side < 0.0
        } else {
            (p - b.point).dot(&self.pseudo_normal(&b)) < 0.0
        };
        Some(ClosestPoint {
            distance: if negative { -dist } else { dist },
            face: b.face,
            foot: b.point,
            uv: b.uv,
            location: b.location,
        })
    }

    /// Closed-form candidate of face `f`: the nearest local minimum of its untrimmed surface
    /// when that lies inside the trim. Otherwise the other minimum if inside, and the face's
    /// boundary must be searched too: then returns a lower bound of the face's distance (mm)
    /// for [`Self::analytic_boundary`]. Points in a degenerate zone (axis, pole, apex) go to
    /// Newton.
    fn analytic_candidate(&self, q: &mut Query, f: u32, p: &Point3<f64>, limit2: f64) -> Option<f64> {
        let fi = f as usize;
        let af = self.analytic[fi].as_ref()?;
        let cur = q.best.map_or(limit2, |b| b.d2);
        let (feet, count, lower_bound) = match af.surface().feet(p) {
            Feet::Found { feet, count, lower_bound } => (feet, count, lower_bound),
            Feet::Degenerate => {
                self.newton_face(q, f, p);
                return None;
            }
        };
        // Every point of the face is at least this far (its edges and vertices lie within
        // their tolerances of the surface).
        let mut lb = (lower_bound - self.face_slack[fi]).max(0.0);
        if lb * lb > cur {
            return None;
        }
        let face = &self.design.faces[fi];
        let mut best: Option<Cand> = None;
        let mut boundary = true;
        let mut in_domain = false;
        for (i, ft) in feet[..count].iter().enumerate() {
            if ft.dist2 > cur {
                // Farther minima cannot win; the domain test below must not count them out.
                in_domain = true;
                break;
            }
            let Some(uv) = af.nurbs_uv(ft.params) else {
                continue;
            };
            in_domain = true;
            if !self.trims[fi].contains(face, uv) {
                continue;
            }
            best = Some(Cand {
                d2: ft.dist2,
                face: f,
                point: ft.point,
                uv,
                location: Location::Face,
                t: 0.0,
                side: if af.orientation() * ft.signed < 0.0 { -1.0 } else { 1.0 },
            });
            // The global minimum of the surface is inside: nothing on the face is closer.
            boundary = i > 0;
            break;
        }
        if let Some(c) = best {
            q.offer(c);
        }
        if !boundary {
            return None;
        }
        if !in_domain {
            // No minimum inside the NURBS domain: the face is no closer than the domain's
            // sides (a hole's wall seen from above the top face).
            lb = lb.max(af.outside_lower_bound(p) - self.face_slack[fi]);
            if lb * lb > cur {
                return None;
            }
        }
        Some(lb)
    }

    /// The boundary part of [`Self::analytic_candidate`]: the nearest edge or vertex of face
    /// `f` when nearer than the best.
    fn analytic_boundary(&self, q: &mut Query, f: u32, p: &Point3<f64>, limit2: f64) {
        let b2 = q.best.map_or(limit2, |b| b.d2);
        if let Some(c) = self.boundary_closest(f, p, b2) {
            q.offer(c);
        }
    }

    /// Newton candidates of face `f` from its own triangles (the nearest first, then others
    /// within the deflection bound): the fallback of the closed form in its degenerate zones.
    fn newton_face(&self, q: &mut Query, f: u32, p: &Point3<f64>) {
        let [s, e] = self.face_tris[f as usize];
        let mut cands: Vec<(f64, u32, [f64; 3])> = (s..e)
            .map(|ti| {
                let (d2, bary) = closest_on_triangle(p, self.bvh.triangle(ti));
                (d2.sqrt(), ti, bary)
            })
            .collect();
        cands.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut lq = Query { best: q.best, ..Query::default() };
        self.run_candidates(&mut lq, p, &cands);
        if let Some(c) = lq.best {
            q.offer(c);
        }
    }

    /// Seeds Newton from candidate triangles `(distance, triangle, bary)` sorted by distance,
    /// skipping those that cannot beat the best (deflection bound) or fall in the basin of an
    /// earlier seed of the same face.
    fn run_candidates(&self, q: &mut Query, p: &Point3<f64>, cands: &[(f64, u32, [f64; 3])]) {
        for &(d, ti, bary) in cands {
            let f = self.tri_face[ti as usize];
            let cur = q.best.map_or(f64::INFINITY, |b| b.d2.sqrt());
            if d - self.face_delta[f as usize] >= cur {
                continue;
            }
            if q.nseeds >= MAX_SEEDS {
                break;
            }
            // Same basin as an earlier seed of this face: skip.
            let t = self.bvh.triangle(ti);
            let c = Point3::from(t[0].coords * bary[0] + t[1].coords * bary[1] + t[2].coords * bary[2]);
            let reach = 2.0 * self.tri_len[ti as usize] + self.face_delta[f as usize];
            if q.seeds[..q.nseeds]
                .iter()
                .any(|(sf, sp)| *sf == f && (sp - c).norm() <= reach)
            {
                continue;
            }
            self.run_seed(q, p, ti, bary);
        }
    }

    /// Candidates of the faces without a closed form: Newton from the nearest triangle, then
    /// from every other triangle within `best + δ_face`.
    fn newton_candidates(&self, q: &mut Query, bvh: &TriangleBvh, p: &Point3<f64>, max_distance: f64) {
        let reach = q.best.map_or(max_distance, |b| b.d2.sqrt().min(max_distance));
        let Some(first) = bvh.nearest(p, reach + self.newton_delta_max) else {
            return;
        };
        let delta_max = self.newton_delta_max;
        self.run_seed(q, p, first.triangle, first.bary);
        let d_best = q.best.map_or(first.dist2.sqrt() + delta_max, |b| b.d2.sqrt());
        CANDS.with_borrow_mut(|cands| {
            cands.clear();
            bvh.for_each_within(p, d_best + delta_max, |h| {
                if h.triangle != first.triangle {
                    let d = h.dist2.sqrt();
                    let f = self.tri_face[h.triangle as usize] as usize;
                    // A triangle of a face already seeded within its own reach is skipped below
                    // anyway; most candidates are such neighbours of the first triangle.
                    if d - self.face_delta[f] < d_best {
                        cands.push((d, h.triangle, h.bary));
                    }
                }
            });
            cands.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            self.run_candidates(q, p, cands);
        });
    }

    /// Runs one Newton seed from triangle `ti` at barycentric `bary`.
    fn run_seed(&self, q: &mut Query, p: &Point3<f64>, ti: u32, bary: [f64; 3]) {
        let f = self.tri_face[ti as usize];
        let uv = &self.tri_uv[ti as usize];
        let uv0 = [
            uv[0][0] * bary[0] + uv[1][0] * bary[1] + uv[2][0] * bary[2],
            uv[0][1] * bary[0] + uv[1][1] * bary[1] + uv[2][1] * bary[2],
        ];
        let done = q.boundary_done[..q.nbd].contains(&f);
        let (cand, newton_point, did_boundary) =
            self.face_candidate(f, p, uv0, done, q.best.map_or(f64::INFINITY, |b| b.d2));
        if did_boundary && q.nbd < MAX_SEEDS {
            q.boundary_done[q.nbd] = f;
            q.nbd += 1;
        }
        if q.nseeds < MAX_SEEDS {
            q.seeds[q.nseeds] = (f, newton_point);
            q.nseeds += 1;
        }
        if let Some(c) = cand {
            q.offer(c);
        }
    }

    /// Local projection onto face `f` from `uv0`; the boundary when the foot leaves the face.
    /// Returns the candidate, the point the Newton went to, and whether the boundary was run.
    fn face_candidate(
        &self,
        f: u32,
        p: &Point3<f64>,
        uv0: [f64; 2],
        boundary_done: bool,
        bound2: f64,
    ) -> (Option<Cand>, Point3<f64>, bool) {
        let face = &self.design.faces[f as usize];
        let foot = project_surface(&face.surface, p, uv0, self.params.newton_tolerance);
        let inside = self.trims[f as usize].contains(face, foot.uv);
        let mut best = if inside {
            Some(Cand {
                d2: foot.dist2,
                face: f,
                point: foot.point,
                uv: foot.uv,
                location: Location::Face,
                t: 0.0,
                side: 0.0,
            })
        } else {
            None
        };
        let mut did = false;
        if !(inside && foot.stationary) && !boundary_done {
            did = true;
            let b2 = best.map_or(bound2, |b| b.d2.min(bound2));
            // A foot held by the domain bound lies on the boundary itself: the boundary's
            // answer (edge or vertex, with its pseudo-normal) wins a tie within rounding.
            // (Edge curves and surface agree to the tolerances only.)
            let slack = if foot.stationary {
                0.0
            } else {
                let dd = 2.0 * face.tolerance + 1e-9;
                2.0 * foot.dist2.sqrt() * dd + dd * dd
            };
            if let Some(c) = self.boundary_closest(f, p, b2 + slack) {
                if best.is_none_or(|b| c.d2 < b.d2 + slack) {
                    best = Some(c);
                }
            }
        }
        (best, foot.point, did)
    }

    /// Closest point on the boundary edges and vertices of face `f`, if closer than `bound2`.
    fn boundary_closest(&self, f: u32, p: &Point3<f64>, bound2: f64) -> Option<Cand> {
        let mut best: Option<Cand> = None;
        let mut b2 = bound2;
        let tol = self.params.newton_tolerance;
        for &e in &self.face_edges[f as usize] {
            let Some(g) = &self.edge_geom[e as usize] else {
                continue;
            };
            let mut box_d2 = 0.0;
            for a in 0..3 {
                let x = (g.lo[a] - p[a]).max(p[a] - g.hi[a]).max(0.0);
                box_d2 += x * x;
            }
            if box_d2 > b2 {
                continue;
            }
            let edge = &self.design.edges[e as usize];
            let Some(c) = edge.curve.as_ref() else {
                continue;
            };
            // Nearest sample chord seeds the Newton.
            let mut seed = (f64::INFINITY, edge.range[0]);
            for w in g.samples.windows(2) {
                let (ta, a) = w[0];
                let (tb, bpt) = w[1];
                let ab = bpt - a;
                let l2 = ab.norm_squared();
                let s = if l2 > 0.0 {
                    ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let d2 = (p - (a + ab * s)).norm_squared();
                if d2 < seed.0 {
                    seed = (d2, ta + (tb - ta) * s);
                }
            }
            // The curve is no nearer than its polyline less the bulge.
            let lb = (seed.0.sqrt() - g.bulge).max(0.0);
            if lb * lb >= b2 {
                continue;
            }
            let cf = project_curve(c, p, seed.1, edge.range, tol);
            if cf.dist2 < b2 {
                let [r0, r1] = edge.range;
                let eps = 1e-12 * (r1 - r0).abs().max(1e-300);
                let location = if cf.t <= r0 + eps && edge.vertices[0] < self.design.vertices.len()
                {
                    Location::Vertex(edge.vertices[0] as u32)
                } else if cf.t >= r1 - eps && edge.vertices[1] < self.design.vertices.len() {
                    Location::Vertex(edge.vertices[1] as u32)
                } else {
                    Location::Edge(e)
                };
                let uv = self.edge_uv(e, f, cf.t).unwrap_or([f64::NAN; 2]);
                b2 = cf.dist2;
                best = Some(Cand {
                    d2: cf.dist2,
                    face: f,
                    point: cf.point,
                    uv,
                    location,
                    t: cf.t,
                    side: 0.0,
                });
            }
        }
        for &v in &self.face_points[f as usize] {
            let q = self.design.vertices[v as usize].point;
            let d2 = (p - q).norm_squared();
            if d2 < b2 {
                b2 = d2;
                // (u, v) of a collapsed edge: its pcurve at the middle of the range.
                let uv = self
                    .design
                    .edges
                    .iter()
                    .enumerate()
                    .find(|(_, e)| {
                        e.degenerate
                            && e.vertices.contains(&(v as usize))
                            && e.faces.contains(&(f as usize))
                    })
                    .and_then(|(ei, e)| self.edge_uv(ei as u32, f, 0.5 * (e.range[0] + e.range[1])))
                    .unwrap_or([f64::NAN; 2]);
                best = Some(Cand {
                    d2,
                    face: f,
                    point: q,
                    uv,
                    location: Location::Vertex(v),
                    t: 0.0,
                    side: 0.0,
                });
            }
        }
        best
    }

    /// Parameters on face `f` of the point at `t` on edge `e`.
    fn edge_uv(&self, e: u32, f: u32, t: f64) -> Option<[f64; 2]> {
        let &(_, w, u) = self.edge_uses[e as usize].iter().find(|x| x.0 == f)?;
        let q = self.design.faces[f as usize].wires[w as usize].edges[u as usize]
            .pcurve
            .point(t);
        Some([q.x, q.y])
    }

    /// Outward unit normal of face `f` at `uv` (face orientation applied), zero if undefined.
    fn face_normal(&self, f: u32, uv: [f64; 2]) -> Vector3<f64> {
        let face = &self.design.faces[f as usize];
        match face.surface.normal(uv[0], uv[1]) {
            Some(n) if face.reversed => -n.into_inner(),
            Some(n) => n.into_inner(),
            None => Vector3::zeros(),
        }
    }

    /// The normal that decides the sign at a foot.
    fn pseudo_normal(&self, c: &Cand) -> Vector3<f64> {
        match c.location {
            Location::Face => self.face_normal(c.face, c.uv),
            Location::Edge(e) => {
                let mut n = Vector3::zeros();
                for &(f, _, _) in &self.edge_uses[e as usize] {
                    if let Some(uv) = self.edge_uv(e, f, c.t) {
                        n += self.face_normal(f, uv);
                    }
                }
                n
            }
            Location::Vertex(v) => self.vertex_normals[v as usize],
        }
    }
}

/// Newton seeds per query point at most.
const MAX_SEEDS: usize = 8;

/// Boundary searches held back per query point until the interior feet are known (more run
/// at once).
const MAX_DEFERRED: usize = 16;

thread_local! {
    /// Candidate triangles of the current query (reused: no allocation per point).
    static CANDS: std::cell::RefCell<Vec<(f64, u32, [f64; 3])>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Per-query state: best candidate, seeds run, faces whose boundary was projected on.
struct Query {
    best: Option<Cand>,
    seeds: [(u32, Point3<f64>); MAX_SEEDS],
    nseeds: usize,
    boundary_done: [u32; MAX_SEEDS],
    nbd: usize,
}

impl Query {
    /// Keeps `c` if it is nearer than the best (ties: the lower face).
    #[inline]
    fn offer(&mut self, c: Cand) {
        if self
            .best
            .is_none_or(|b| c.d2 < b.d2 || (c.d2 == b.d2 && c.face < b.face))
        {
            self.best = Some(c);
        }
    }
}

impl Default for Query {
    fn default() -> Self {
        Query {
            best: None,
            seeds: [(u32::MAX, Point3::origin()); MAX_SEEDS],
            nseeds: 0,
            boundary_done: [u32::MAX; MAX_SEEDS],
            nbd: 0,
        }
    }
}
