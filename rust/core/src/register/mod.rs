//! Registration of a scan to its design.
//!
//! - [`icp`]: fine registration, point-to-plane ICP against the exact trimmed faces (closest
//!   points from the deviation engine), robust (Tukey) weights, locked degrees of freedom,
//!   datum faces, a per-iteration log.
//! - [`align`]: scan → design with no initial guess: [`coarse`] (FPFH descriptors of
//!   [`fpfh`], RANSAC) then ICP, with a verdict (success, ambiguous, failed).
//! - [`pose_from_pairs`]: the rigid pose of three or more point pairs (Kabsch), e.g. the
//!   initial pose from picked points.
//! - Station to station ([`join_stations`]): sphere targets ([`detect_spheres`],
//!   [`match_targets`]), pairwise cloud ICP ([`icp_pair`]), the pose graph ([`adjust_poses`]).
mod align;
mod coarse;
pub mod fpfh;
mod icp;
mod orient;
mod pairs;
mod primitive;
mod icp_pair;
mod join_result;
mod joint;
mod multistart;
mod pose_graph;
mod stations;
mod targets;

pub use align::{align, align_from, align_to_design, AlignParams, Alignment, Alternative, Verdict};
pub use coarse::{coarse, coarse_samples, CoarseParams, DesignSamples, Hypothesis, Samples};

pub use icp::{icp, Dof, FaceResidual, IcpIteration, IcpParams, IcpResult, WeakMotion};
pub use orient::orient_by_design;
pub use pairs::pose_from_pairs;
pub use primitive::{cylinder_poses, fit_cylinder, refine_cylinder, CylinderFit};
pub use icp_pair::{icp_pair, PairIcpParams, PairIcpResult};
pub use multistart::MultiStartParams;
pub use pose_graph::{adjust_poses, PoseEdge, PoseGraphParams, PoseGraphResult};
pub use stations::{join_cloud, join_stations, EdgeIcp, EdgeReport, JoinParams, JoinResult, JoinVerdict, Start, StationReport, TargetResidual};
pub use targets::{detect_spheres, detect_spheres_explained, match_targets, RejectedSphere, Sphere, SphereParams, TargetMatch};
