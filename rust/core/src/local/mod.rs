//! Local geometry: kNN and radius neighbourhoods, PCA normals with their orientation, surface
//! variation (curvature), feature degree and feature points (seed 001 §3.2.2, eq. 1–5).
//!
//! [`Neighbourhoods`] is built once per point set and shared by every stage here and by the
//! filters of [`crate::clean`].
mod batch;
mod feature;
mod kdtree;
mod neighbours;
mod normals;
mod orient;
pub(crate) mod par;

pub use feature::{feature_degree, FeatureDegree, FeatureParams};
pub(crate) use neighbours::median_in_place;
pub use neighbours::{check_points, median_spacing, NeighbourParams, Neighbourhoods, SpatialIndex};
pub(crate) use normals::plane_of;
pub use normals::{estimate_normals, NormalParams, Normals, Orientation, Viewpoint};
pub use orient::{orient_consistent, orient_mean_neighbour, orient_towards, ConsistentParams};
