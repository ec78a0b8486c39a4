//! AsBuilt core: the pure-Rust stages that turn a scan and a design into a deviation map and an
//! as-built model. No C++ and no Python here; the OCCT bridge (`asbuilt-occt`) fills the plain
//! design data of [`design`], and the Python module and CLI call the stages.
//!
//! Conventions (see `shared/DESIGN.md`): millimetres and `f64` everywhere; a face is identified
//! by its `TopExp::MapShapes(shape, TopAbs_FACE)` index (FreeCAD's `FaceN` is index + 1); one
//! transform convention, a row-major 4x4 mapping scan coordinates into the design frame.
#![warn(missing_docs)]

pub mod clean;
pub mod cloud;
pub mod design;
pub mod deviation;
pub mod error;
pub mod io;
pub mod local;
pub mod nurbs;
pub mod progress;
pub mod rebuild;
pub mod register;
pub mod report;
pub mod section;
pub mod segment;
pub mod transform;

pub use error::{Error, Result};
pub use progress::Progress;
