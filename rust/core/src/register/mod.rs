//! Registration of a scan to its design.
//!
//! - [`icp`]: fine registration, point-to-plane ICP against the exact trimmed faces (closest
//!   points from the deviation engine), robust (Tukey) weights, locked degrees of freedom,
//!   datum faces, a per-iteration log.
//! - [`pose_from_pairs`]: the rigid pose of three or more point pairs (Kabsch), e.g. the
//!   initial pose from picked points.
mod icp;
mod pairs;

pub use icp::{icp, Dof, FaceResidual, IcpIteration, IcpParams, IcpResult};
pub use pairs::pose_from_pairs;
