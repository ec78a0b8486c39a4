//! AsBuilt synthetic test data: design parts built with OCCT and simulated multi-station scans
//! of deformed copies, with the truth of every point.
//!
//! Deterministic from a seed (ChaCha8 streams keyed by purpose, station and face), and
//! independent of the thread count.
pub mod bvh;
pub mod error;
pub mod field;
pub mod params;
pub mod scan;

pub use error::{Error, Result};
pub use field::DeformationField;
pub use params::{CaseParams, DeformationParams, DesignParams, Hole, InletParams, MachinedParams, NozzleParams, ScanParams};
pub use scan::{simulate, PointKind, PointTruth, ScanSim, StationScan, Target};
