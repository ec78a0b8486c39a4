//! Deviation: signed distances of scan points to the exact trimmed design faces, and their
//! statistics against a tolerance.
//!
//! The closest-point engine ([`DeviationModel`]) is reusable: registration (ICP against the
//! exact design) and rebuild (modeling error) query it too.
//!
//! Method, per point `p`:
//! 1. the nearest tessellation triangle (a [`bvh::TriangleBvh`] over all faces) gives a start
//!    (u, v) by barycentric interpolation of the mesh's uv;
//! 2. Newton on the exact NURBS ([`project::project_surface`]) finds the foot; if it leaves the
//!    face's trim region ([`trim::TrimRegion`]: polygonised pcurves, exact near the boundary)
//!    or is held by the domain bound, the foot is the nearest point of the face's boundary edges
//!    (Newton on the exact 3-D edge curves) and vertices — clamping (u, v) would give a wrong
//!    foot;
//! 3. every other triangle within `best + δ_face` seeds another projection (δ bounds how much
//!    closer the exact face can be than its mesh, measured per face at build time), so no closer
//!    face is missed;
//! 4. the sign comes from the outward normal at an interior foot, from the sum of the adjacent
//!    faces' normals on an edge, and from the angle-weighted pseudo-normal at a vertex
//!    (Bærentzen & Aanæs 2005).
//!
//! [`statistics`] gives per-face and overall count, min, max, mean, RMS, std, P5/P50/P95,
//! share within tolerance (symmetric or +upper/−lower, per-face overrides), a histogram, the
//! worst points and pass/fail. [`modeling_error`] measures both directions between a shape
//! and a cloud (model samples → nearest point, points → exact surface).
mod analytic;
pub mod bvh;
mod model;
mod modeling;
mod params;
pub mod project;
mod stage;
mod stats;
pub mod trim;

pub use model::{models_built, ClosestPoint, DeviationModel, Location};
pub use modeling::{modeling_error, modeling_error_from_feet, modeling_error_on, DistanceSummary, FaceModelingError, ModelingError, ModelingParams};
pub use params::{DeviationMode, DeviationParams, EngineParams, FaceTolerance, StatsParams, Tolerance};
pub use stage::{deviation, measure, PointDeviations, NO_FACE};
pub use stats::{statistics, DeviationStats, FaceStats, Histogram, Summary, Verdict, WorstPoint};
