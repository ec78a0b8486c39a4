//! AsBuilt's pipeline: one [`Job`] per design that reads and exports the design once, keeps
//! the [`Design`](asbuilt_core::design::Design), its closest-point model
//! ([`DeviationModel`](asbuilt_core::deviation::DeviationModel)) and the scan in the design
//! frame, and runs the stages on what it holds: clean → normals → register → inspect →
//! sections → segment → rebuild → report.
//!
//! The CLI (`asbuilt`) and the Python module (`asbuilt._native`) call only this crate for
//! work that involves a design, so a headless run and a FreeCAD run give the same numbers.
//! The OCCT bridge (`asbuilt-occt`) keeps OCCT I/O, conversion, build, sew and check.
//!
//! The one-shot functions ([`inspect`], [`register_scan`], [`rebuild_scan`], ...) make a job
//! for one stage, with the request's own tessellation deflection: they are what the CLI verbs
//! and the Python functions of one stage run.
#![warn(missing_docs)]

mod clean;
mod error;
mod frame;
mod inspect;
mod job;
mod params;
mod rebuild;
mod register;
mod report;
mod run;
mod sections;
mod segment;

pub use clean::{clean_scan, estimate_scan_normals, mean_shift_scan, removed_counts, CleanRun, ScanNormals};
pub use error::{Error, Result};
pub use frame::{design_frame_normals, design_frame_points, pose_of};
pub use inspect::{inspect, inspect_exported, inspect_files, modeling_error, read_job, Inspection};
pub use job::{Job, JobOptions, Scan};
pub use params::{AlignRequest, InspectParams, RebuildRequest, RegisterParams, ScaleRequest, SegmentRequest};
pub use rebuild::{modeling_error_of, rebuild_scan, AsBuilt, RebuildReport};
pub use register::{refine_pose, register_scan, ScanRegistration};
pub use run::{as_built_summary, run_job, seconds_map, JobFile, RunOutcome};
pub use sections::{sections, SECTION_DEFLECTION};
pub use segment::segment_scan;
