//! Reading and writing point clouds.
//!
//! [`read_cloud`] picks the format from the extension (or [`ReadParams::format`]), parses the
//! file into a [`PointCloud`] in millimetres, drops non-finite points, applies the global shift
//! and returns a [`Loaded`] with the warnings. [`write_cloud`] writes atomically: a temporary
//! file next to the target, renamed over it only when complete.
//!
//! | format | read | write | notes |
//! |---|---|---|---|
//! | PLY (`.ply`) | ascii, binary LE/BE, any scalar types | binary LE | [`ply`] |
//! | text (`.xyz .asc .txt .csv`) | delimiter and columns detected | yes | [`xyz`] |
//! | E57 (`.e57`) | every scan a station with its pose; cartesian/spherical, invalid flags | a scan per station, with pose | [`e57`], [`e57_write`] |
//! | PCD (`.pcd`) | ascii, binary, binary_compressed (LZF); organised with NaNs | no | [`pcd`] |
//! | LAS/LAZ (`.las .laz`) | 1.0–1.4, scale/offset, CRS units | no | [`las`] |
//! | PTX (`.ptx`) | several scans, per-scan transform, zero points dropped | no | [`ptx`] |
//! | PTS (`.pts`) | count line, `x y z [i [r g b]]` | no | [`pts`] |
//!
//! Malformed input is an [`Error::Parse`] naming the file and the line or
//! byte, or an [`Error::Io`]; no input makes a reader panic, and no header makes
//! it allocate more than the file can hold.
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::cloud::PointCloud;
use crate::{Error, Result};

mod atomic;
pub mod e57;
mod e57_section;
pub mod e57_write;
mod finish;
pub mod las;
mod lzf;
mod params;
pub mod pcd;
pub mod ply;
mod ply_header;
mod ply_meta;
pub mod pts;
pub mod ptx;
mod source;
mod source_coords;
pub mod xyz;

pub(crate) use atomic::write_atomic;
pub use atomic::refuse_input;

/// Writes `bytes` to `path` atomically (a sibling temporary file renamed over it once flushed;
/// removed on failure, such as a full disk), replacing an existing file only with `overwrite`.
///
/// # Errors
/// [`Error::Io`] naming `path`.
pub fn write_bytes(path: &Path, bytes: &[u8], overwrite: bool) -> Result<()> {
    atomic::write_atomic(path, &[], overwrite, |w| w.write_all(bytes))
}
pub use params::{GlobalShift, Loaded, ReadParams, WriteParams, SHIFT_ROUNDING_MM, SHIFT_THRESHOLD_MM};

/// A point-cloud file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// Stanford PLY (vertex element).
    Ply,
    /// Delimited text: XYZ, ASC, TXT, CSV.
    Xyz,
    /// ASTM E57.
    E57,
    /// PCL point cloud data.
    Pcd,
    /// ASPRS LAS, or LAZ (compressed).
    Las,
    /// Leica PTX (gridded scans with per-scan transform).
    Ptx,
    /// Leica PTS (count line, then points).
    Pts,
}

impl Format {
    /// Format implied by a file extension (case-insensitive), if known.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "ply" => Some(Format::Ply),
            "xyz" | "asc" | "txt" | "csv" => Some(Format::Xyz),
            "e57" => Some(Format::E57),
            "pcd" => Some(Format::Pcd),
            "las" | "laz" => Some(Format::Las),
            "ptx" => Some(Format::Ptx),
            "pts" => Some(Format::Pts),
            _ => None,
        }
    }
}

/// Reads a point cloud from `path`.
///
/// The result is in millimetres (converted from [`ReadParams::units`]), with points that have a
/// NaN or infinite coordinate removed (counted in [`Loaded::dropped_non_finite`]) and large
/// coordinates shifted (see [`GlobalShift`]). One station named after the file stem covers all
/// points.
///
/// # Errors
/// [`Error::Io`] when the file cannot be opened or read (or is a directory);
/// [`Error::Parse`] with the line or byte for malformed content; [`Error::InvalidParam`] when the
/// format cannot be determined or a parameter is invalid.
pub fn read_cloud(path: impl AsRef<Path>, params: &ReadParams) -> Result<Loaded> {
    let path = path.as_ref();
    let format = match params.format.or_else(|| Format::from_path(path)) {
        Some(f) => f,
        None => sniff(path)?,
    };
    let raw = match format {
        Format::Ply => ply::read_ply(path)?,
        Format::Xyz => {
            let (cloud, warnings) = xyz::read_xyz(path, &params.xyz)?;
            finish::Raw::plain(cloud, warnings)
        }
        Format::E57 => e57::read_e57(path)?,
        Format::Pcd => pcd::read_pcd(path, params.units)?,
        Format::Las => las::read_las(path, params.units)?,
        Format::Ptx => ptx::read_ptx(path, params.units)?,
        Format::Pts => pts::read_pts(path, params.units)?,
    };
    finish::finish_raw(raw, path, params)
}

/// Writes `cloud` to `path`, atomically (temporary file in the same directory, then rename).
///
/// Coordinates are written as source coordinates (shift added back, unless
/// [`WriteParams::apply_shift`] is false) in [`WriteParams::units`]; E57 is always metres.
///
/// # Errors
/// [`Error::InvalidInput`] when the cloud fails [`PointCloud::validate`];
/// [`Error::InvalidParam`] for an unknown extension without [`WriteParams::format`];
/// [`Error::Io`] when the target exists and [`WriteParams::overwrite`] is false, when it is the
/// cloud's own source file or one of [`WriteParams::inputs`], or on any write failure (the
/// target is then untouched).
///
/// # Examples
/// ```
/// use asbuilt_core::cloud::{PointCloud, SourceUnits};
/// use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};
/// use nalgebra::Point3;
/// let dir = std::env::temp_dir().join(format!("asbuilt_doc_io_{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("three.ply");
/// let _ = std::fs::remove_file(&path);
/// let pts = vec![Point3::new(1.0, 2.0, 3.0), Point3::new(-0.5, 0.0, 1e-9), Point3::new(7.0, 8.0, 9.0)];
/// write_cloud(&path, &PointCloud::new(pts.clone()), &WriteParams::default()).unwrap();
/// let loaded = read_cloud(&path, &ReadParams { units: SourceUnits::Millimetre, ..Default::default() }).unwrap();
/// assert_eq!(loaded.cloud.points, pts);
/// assert_eq!(loaded.dropped_non_finite, 0);
/// # std::fs::remove_dir_all(&dir).unwrap();
/// ```
pub fn write_cloud(path: impl AsRef<Path>, cloud: &PointCloud, params: &WriteParams) -> Result<()> {
    let path = path.as_ref();
    cloud.validate()?;
    let format = params.format.or_else(|| Format::from_path(path)).ok_or_else(|| {
        Error::param("format", path.display(), "a .ply, .e57, .xyz, .asc, .txt or .csv path, or WriteParams.format")
    })?;
    if !matches!(format, Format::Ply | Format::Xyz | Format::E57) {
        return Err(Error::param("format", format!("{format:?}"), "a writable format: ply, e57, xyz/csv"));
    }
    let unit = params.units.to_mm();
    let shift = if params.apply_shift { cloud.global_shift } else { nalgebra::Vector3::zeros() };
    let inputs: Vec<&Path> = cloud.source_path.as_deref().into_iter().chain(params.inputs.iter().map(PathBuf::as_path)).collect();
    if format == Format::E57 {
        return atomic::write_atomic_file(path, &inputs, params.overwrite, |f| {
            e57_write::write_e57(f, cloud, shift)
        });
    }
    atomic::write_atomic(path, &inputs, params.overwrite, |w| match format {
        Format::Ply => ply::write_ply(w, cloud, shift, params.units),
        Format::Xyz => xyz::write_xyz(w, cloud, shift, unit, &params.xyz, path),
        _ => Err(std::io::Error::other("no writer for this format")),
    })
}

/// Format from the first bytes of a file with an unknown extension.
fn sniff(path: &Path) -> Result<Format> {
    let mut src = source::Source::open(path)?;
    let head = src.fill(64)?;
    if ply_header::is_magic(head) {
        return Ok(Format::Ply);
    }
    let head = src.fill(8)?;
    if head.starts_with(b"ASTM-E57") {
        return Ok(Format::E57);
    }
    if head.starts_with(b"LASF") {
        return Ok(Format::Las);
    }
    Err(Error::param("format", path.display(), "a .ply, .xyz, .asc, .txt or .csv file, or ReadParams.format"))
}
