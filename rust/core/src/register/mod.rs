//! Registration of a scan to its design.
//!
//! - [`icp`]: fine registration, point-to-plane ICP against the exact trimmed faces (closest
//!   points from the deviation engine), robust (Tukey) weights, locked degrees of freedom,
//!   datum faces, a per-iteration log.
mod icp;

pub use icp::{icp, Dof, FaceResidual, IcpIteration, IcpParams, IcpResult};
