//! Checks of CAD files that OCCT mishandles, run in Rust before OCCT reads them.
//!
//! OCCT 7.6 loops on a BREP whose table count is larger than the file (about 100 ns per
//! missing entry, up to 2^31 of them, at constant memory) and allocates gigabytes for a
//! triangulation or B-spline whose node or pole count is ([`check_brep_counts`]); it reads the first half of an
//! IGES file as a valid, smaller model ([`check_iges_complete`]). Both checks are pure
//! functions of the bytes, O(n), and pass anything they do not recognise, so that OCCT still
//! gives its own message for other faults.
//! [`Shape::read`](crate::Shape::read) and [`Shape::from_brep_string`](crate::Shape::from_brep_string)
//! run them; the fuzz targets in `rust/occt/fuzz` exercise them.
mod brep;
mod iges;

pub use brep::{check_brep_counts, BrepPrecheckError, BREP_MAX_WORD, BREP_TABLES};
pub use iges::{check_iges_complete, IgesPrecheckError};
