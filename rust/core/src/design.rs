//! A design model as plain data: every face as an exact NURBS surface with its analytic type,
//! trim loops (edges with their 3-D curves and pcurves), tessellation and adjacency.
//!
//! The OCCT bridge (`asbuilt-occt`) fills these structs from a STEP/IGES/BREP shape; every later
//! stage works on them in Rust, in parallel. Coordinates are in millimetres in the design frame
//! with each face's `TopLoc_Location` already applied.
//!
//! Identity: `faces[i].id == i` is the index of the face in `TopExp::MapShapes(shape,
//! TopAbs_FACE)` (FreeCAD's `Face{i+1}`); `edges[j].id == j` likewise for `TopAbs_EDGE`.
use nalgebra::{Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::nurbs::{BSplineCurve2, BSplineCurve3, BSplineSurface};
use crate::{Error, Result};

/// A right- or left-handed frame (OCCT `gp_Ax3`): origin and three unit axes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Origin (mm).
    pub origin: Point3<f64>,
    /// X direction.
    pub x: Vector3<f64>,
    /// Y direction.
    pub y: Vector3<f64>,
    /// Main (Z) direction: the plane normal, the cylinder/cone/torus axis, the sphere pole.
    pub z: Vector3<f64>,
}

/// The geometric type of a face's surface with its analytic parameters, when it has any.
///
/// The parameters describe the surface as OCCT holds it (before NURBS conversion); they let
/// later stages project points in closed form.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum SurfaceKind {
    /// Plane through `frame.origin` with normal `frame.z`.
    Plane {
        /// Plane frame.
        frame: Frame,
    },
    /// Cylinder about `frame.z`.
    Cylinder {
        /// Axis frame.
        frame: Frame,
        /// Radius (mm).
        radius: f64,
    },
    /// Cone about `frame.z`; radius `ref_radius` at the origin, opening `semi_angle` (rad).
    Cone {
        /// Axis frame.
        frame: Frame,
        /// Radius in the reference plane (mm).
        ref_radius: f64,
        /// Half opening angle (rad), signed as in OCCT.
        semi_angle: f64,
    },
    /// Sphere centred at `frame.origin`.
    Sphere {
        /// Centre frame.
        frame: Frame,
        /// Radius (mm).
        radius: f64,
    },
    /// Torus about `frame.z`.
    Torus {
        /// Axis frame.
        frame: Frame,
        /// Distance from the axis to the tube centre (mm).
        major_radius: f64,
        /// Tube radius (mm).
        minor_radius: f64,
    },
    /// A B-spline (or Bézier) surface: the NURBS data is the surface itself.
    BSpline,
    /// Surface of revolution, extrusion, offset or other: only the NURBS data is exact or
    /// approximated (see [`DesignFace::nurbs_tolerance`]).
    Other {
        /// OCCT type name (e.g. `Geom_SurfaceOfRevolution`).
        occt_type: String,
    },
}

/// How a design edge joins its two faces.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeContinuity {
    /// Normals differ across the edge (a crease).
    Sharp,
    /// G1: the faces are tangent along the edge.
    Tangent,
    /// Bounds a single face (free edge of an open shell), or is a seam.
    Boundary,
}

/// One edge (`TopAbs_EDGE` index `id`) with its exact 3-D curve.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DesignEdge {
    /// MapShapes edge index.
    pub id: usize,
    /// 3-D curve as NURBS (None for a degenerate edge, e.g. a sphere pole).
    pub curve: Option<BSplineCurve3>,
    /// Parameter range [first, last] of the edge on `curve` (and on each pcurve).
    pub range: [f64; 2],
    /// Edge tolerance (mm).
    pub tolerance: f64,
    /// True for a degenerate edge (collapsed to a point).
    pub degenerate: bool,
    /// Start and end vertices (indices in `Design::vertices`).
    pub vertices: [usize; 2],
    /// Faces using this edge (a seam edge lists its one face once).
    pub faces: Vec<usize>,
    /// Sharp or tangent where two faces meet.
    pub continuity: EdgeContinuity,
}

/// One use of an edge in a face's wire.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EdgeUse {
    /// Index into `Design::edges`.
    pub edge: usize,
    /// True when the edge is used reversed (TopAbs_REVERSED) in this wire.
    pub reversed: bool,
    /// True for one of the two uses of a seam edge on a closed surface.
    pub seam: bool,
    /// The pcurve in the parameter space of the face's NURBS surface
    /// ([`DesignFace::surface`]), on the same parameter range as the edge.
    pub pcurve: BSplineCurve2,
    /// Largest 3-D gap measured between S(pcurve(t)) and the edge curve (mm): 0 where the
    /// pcurve is exact, the interpolation error where it had to be recomputed.
    pub pcurve_error: f64,
    /// True when the pcurve was recomputed (interpolated on the NURBS parameters) rather than
    /// converted exactly from the source pcurve.
    pub recomputed: bool,
    /// The same gap for the source model's own pcurve (mm): what the source already had,
    /// within its edge tolerance.
    pub source_gap: f64,
    /// Largest 3-D distance between this pcurve on the NURBS and the source's pcurve on the
    /// source surface (mm): what the export added (0 for an exact conversion).
    pub pcurve_deviation: f64,
}

/// A closed loop of edge uses; the first wire of a face is the outer one.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Wire {
    /// Edge uses in wire order.
    pub edges: Vec<EdgeUse>,
}

/// A triangulation of one face, made on a copy of the shape.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Tessellation {
    /// Vertex positions (mm, design frame).
    pub vertices: Vec<Point3<f64>>,
    /// Per-vertex parameters on the face's NURBS surface.
    pub uv: Vec<Point2<f64>>,
    /// Triangles, counter-clockwise seen from outside the material (face orientation applied).
    pub triangles: Vec<[u32; 3]>,
}

/// One design face (`TopAbs_FACE` index `id`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DesignFace {
    /// MapShapes face index (FreeCAD `Face{id+1}`).
    pub id: usize,
    /// Analytic type and parameters.
    pub kind: SurfaceKind,
    /// True when the face is TopAbs_REVERSED: the outward normal is −(∂S/∂u × ∂S/∂v).
    pub reversed: bool,
    /// The surface as exact NURBS (rational where needed), location applied.
    pub surface: BSplineSurface,
    /// Largest distance between `surface` and the original surface: 0 for an exact
    /// conversion, the approximation tolerance otherwise.
    pub nurbs_tolerance: f64,
    /// Parameter bounds of the face on `surface`: [umin, umax, vmin, vmax].
    pub uv_bounds: [f64; 4],
    /// Trim loops: outer first, then holes.
    pub wires: Vec<Wire>,
    /// Index of the solid that owns the face (None for a free shell/face).
    pub solid: Option<usize>,
    /// Face tolerance (mm).
    pub tolerance: f64,
    /// Triangulation, when requested.
    pub mesh: Option<Tessellation>,
}

impl DesignFace {
    /// Points on the exact surface spread uniformly by area over the face's tessellation
    /// (`floor(area × density + U)` per triangle, uniform barycentric points mapped through the
    /// triangle's (u, v) onto the NURBS), with their outward unit normals; seeded per face, so
    /// the same on any thread count. Empty without a tessellation.
    pub fn sample_by_area(&self, density: f64, seed: u64) -> Vec<(Point3<f64>, Vector3<f64>)> {
        self.sample_uv_by_area(density, seed)
            .into_iter()
            .filter_map(|uv| {
                let n = self.surface.normal(uv.x, uv.y)?;
                let n = if self.reversed { -n.into_inner() } else { n.into_inner() };
                Some((self.surface.point(uv.x, uv.y), n))
            })
            .collect()
    }

    /// Area of the face's tessellation (mm²; 0 without one).
    pub fn mesh_area(&self) -> f64 {
        let Some(m) = &self.mesh else { return 0.0 };
        m.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| i as usize);
                0.5 * (m.vertices[b] - m.vertices[a]).cross(&(m.vertices[c] - m.vertices[a])).norm()
            })
            .sum()
    }

    /// The parameters of [`Self::sample_by_area`]'s points (those where the normal is not
    /// defined, such as a cone's apex, included).
    pub fn sample_uv_by_area(&self, density: f64, seed: u64) -> Vec<Point2<f64>> {
        use rand::{Rng, SeedableRng};
        let mut out = Vec::new();
        let Some(m) = &self.mesh else { return out };
        let mut rng =
            rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ (self.id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| i as usize);
            let area = 0.5 * (m.vertices[b] - m.vertices[a]).cross(&(m.vertices[c] - m.vertices[a])).norm();
            let count = (area * density + rng.random::<f64>()) as usize;
            for _ in 0..count {
                let (r1, r2): (f64, f64) = (rng.random::<f64>().sqrt(), rng.random());
                let (wa, wb, wc) = (1.0 - r1, r1 * (1.0 - r2), r1 * r2);
                out.push(Point2::from(m.uv[a].coords * wa + m.uv[b].coords * wb + m.uv[c].coords * wc));
            }
        }
        out
    }
}

/// A vertex with its tolerance.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DesignVertex {
    /// Position (mm).
    pub point: Point3<f64>,
    /// Vertex tolerance (mm).
    pub tolerance: f64,
}

/// A whole design shape as plain data.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Design {
    /// Faces by MapShapes index.
    pub faces: Vec<DesignFace>,
    /// Edges by MapShapes index.
    pub edges: Vec<DesignEdge>,
    /// Vertices by MapShapes index.
    pub vertices: Vec<DesignVertex>,
    /// Number of solids in the shape (faces refer to them by index).
    pub solid_count: usize,
}

/// Some faces of a design as a design of their own ([`Design::subset`]), and where each of its
/// faces, edges and vertices came from.
#[derive(Clone, Debug)]
pub struct DesignSubset {
    /// The faces kept, with the edges and vertices they use; ids are positions again.
    pub design: Design,
    /// Per face of `design`: its id in the whole design.
    pub faces: Vec<usize>,
    /// Per edge of `design`: its id in the whole design.
    pub edges: Vec<usize>,
    /// Per vertex of `design`: its index in the whole design.
    pub vertices: Vec<usize>,
}

impl Design {
    /// The faces `faces` (ids; order and repeats do not matter) with the edges and vertices they
    /// use, renumbered so that ids are positions again. An edge that loses its other face
    /// becomes a boundary edge; a solid stays one only when all its faces are kept.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for an empty list or naming the first face id out of range.
    pub fn subset(&self, faces: &[usize]) -> Result<DesignSubset> {
        if faces.is_empty() {
            return Err(Error::input("faces", "no face selected"));
        }
        if let Some(&f) = faces.iter().find(|&&f| f >= self.faces.len()) {
            return Err(Error::input("faces", format!("Face{} is not in the design ({} faces)", f + 1, self.faces.len())));
        }
        let mut sorted = faces.to_vec();
        sorted.sort_unstable();
        let (face_ids, face_new) = first_seen(sorted.into_iter(), self.faces.len());
        let keep: Vec<bool> = face_new.iter().map(|&k| k != usize::MAX).collect();

        let uses = face_ids.iter().flat_map(|&f| self.faces[f].wires.iter().flat_map(|w| w.edges.iter().map(|u| u.edge)));
        let (edge_ids, edge_new) = first_seen(uses, self.edges.len());
        let ends = edge_ids.iter().flat_map(|&e| self.edges[e].vertices);
        let (vertex_ids, vertex_new) = first_seen(ends, self.vertices.len());
        // Solids all of whose faces are kept, renumbered in order.
        let mut whole = vec![true; self.solid_count];
        for (f, face) in self.faces.iter().enumerate() {
            if let Some(s) = face.solid.filter(|&s| s < whole.len()) {
                whole[s] &= keep[f];
            }
        }
        let mut solid_new = vec![None; self.solid_count];
        let mut solid_count = 0;
        for (s, w) in whole.iter().enumerate() {
            if *w {
                solid_new[s] = Some(solid_count);
                solid_count += 1;
            }
        }

        let faces = face_ids
            .iter()
            .enumerate()
            .map(|(k, &f)| {
                let mut face = self.faces[f].clone();
                face.id = k;
                face.solid = face.solid.and_then(|s| solid_new.get(s).copied().flatten());
                for u in face.wires.iter_mut().flat_map(|w| w.edges.iter_mut()) {
                    u.edge = edge_new[u.edge];
                }
                face
            })
            .collect();
        let edges = edge_ids
            .iter()
            .enumerate()
            .map(|(k, &e)| {
                let mut edge = self.edges[e].clone();
                edge.id = k;
                edge.vertices = edge.vertices.map(|v| vertex_new[v]);
                edge.faces = edge.faces.iter().filter(|&&f| keep[f]).map(|&f| face_new[f]).collect();
                if edge.faces.len() < 2 {
                    edge.continuity = EdgeContinuity::Boundary;
                }
                edge
            })
            .collect();
        let vertices = vertex_ids.iter().map(|&v| self.vertices[v].clone()).collect();
        Ok(DesignSubset {
            design: Design { faces, edges, vertices, solid_count },
            faces: face_ids,
            edges: edge_ids,
            vertices: vertex_ids,
        })
    }
}

/// The distinct ids of `ids` (all below `n`) in the order first seen, and each id's position
/// among them (`usize::MAX` for one not seen).
fn first_seen(ids: impl Iterator<Item = usize>, n: usize) -> (Vec<usize>, Vec<usize>) {
    let (mut seen, mut position) = (Vec::new(), vec![usize::MAX; n]);
    for i in ids {
        if position[i] == usize::MAX {
            position[i] = seen.len();
            seen.push(i);
        }
    }
    (seen, position)
}
