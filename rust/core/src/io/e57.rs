//! ASTM E57 (read), through the `e57` crate.
//!
//! Every `data3D` scan becomes its own [`Station`], in file order, named after the scan's `name`
//! (or `scan<i>`). Its E57 pose (unit quaternion + translation, metres) becomes
//! [`Station::pose`], and the scan's points are **transformed into the file frame** with it, so
//! that all stations share one frame; `pose.inverse()` gives the scanner-local coordinates back.
//! Cartesian and spherical coordinates are read (spherical converted to Cartesian in the scanner
//! frame, then posed). Points whose coordinates are flagged invalid (`cartesianInvalidState` /
//! `sphericalInvalidState` 1 = direction only, or 2) are dropped and counted in
//! [`Loaded::dropped_invalid`](super::Loaded::dropped_invalid); [`Loaded::records`](super::Loaded::records)
//! is the record count of all scans.
//!
//! Attributes: intensity as stored (not normalised); colour normalised by the scan's colour
//! limits to 0–255; `rowIndex`/`columnIndex` as the named scalars `row` and `column`. When scans
//! differ in their fields, a field present in any scan is kept for all: missing intensity and
//! colour become 0, missing row/column −1, with a warning. E57 is metres by definition.
use std::fs::File;
use std::io::BufReader;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use e57::{CartesianCoordinate, E57Reader};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

use super::finish::Raw;
use crate::cloud::{PointCloud, SourceUnits, Station};
use crate::{Error, Result};

/// Fewer than one bit per record cannot be real data: such a count is rejected before reading.
const MAX_RECORDS_PER_BYTE: u64 = 8;

fn parse_err(path: &Path, location: impl Into<String>, e: impl std::fmt::Display) -> Error {
    Error::Parse { path: path.to_path_buf(), location: location.into(), msg: e.to_string() }
}

/// Message of an `e57` error with its source chain.
fn describe(e: &e57::Error) -> String {
    let mut msg = e.to_string();
    let mut src = std::error::Error::source(e);
    while let Some(s) = src {
        msg.push_str(": ");
        msg.push_str(&s.to_string());
        src = s.source();
    }
    msg
}

/// Reads an E57 file (all scans) into a raw cloud in metres.
pub(crate) fn read_e57(path: &Path) -> Result<Raw> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a directory, not a point-cloud file"),
        ));
    }
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    // NOTE: the decoder is third-party; a panic on hostile input must not reach the caller.
    match catch_unwind(AssertUnwindSafe(|| read_from(BufReader::new(file), meta.len(), path))) {
        Ok(r) => r,
        Err(p) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            Err(parse_err(path, "E57 data", format!("E57 decoder failed on malformed data ({what})")))
        }
    }
}

/// Which attributes the output cloud carries (union over the scans).
#[derive(Default)]
struct Fields {
    color: bool,
    intensity: bool,
    grid: bool,
}

/// Reads from any seekable byte source; `file_len` bounds the record counts.
pub(crate) fn read_from<R: std::io::Read + std::io::Seek>(src: R, file_len: u64, path: &Path) -> Result<Raw> {
    let mut reader = E57Reader::new(src).map_err(|e| parse_err(path, "header", describe(&e)))?;
    let scans = reader.pointclouds();
    let mut warnings = Vec::new();
    let mut total: u64 = 0;
    for (i, pc) in scans.iter().enumerate() {
        total = total.saturating_add(pc.records);
        if total > file_len.saturating_mul(MAX_RECORDS_PER_BYTE) {
            return Err(parse_err(
                path,
                format!("scan {i}"),
                format!("{} records claimed in a file of {file_len} bytes", pc.records),
            ));
        }
    }
    let any = |f: fn(&e57::PointCloud) -> bool| scans.iter().any(f);
    let all = |f: fn(&e57::PointCloud) -> bool| scans.iter().all(f);
    let fields = Fields {
        color: any(|p| p.has_color()),
        intensity: any(|p| p.has_intensity()),
        grid: any(|p| p.has_row_column()),
    };
    for (on, has, name, fill) in [
        (fields.color, all(|p| p.has_color()), "colour", "0"),
        (fields.intensity, all(|p| p.has_intensity()), "intensity", "0"),
        (fields.grid, all(|p| p.has_row_column()), "row/column", "-1"),
    ] {
        if on && !has {
            warnings.push(format!("some scans have no {name}: their points get {fill}"));
        }
    }

    let cap = (total as usize).min(1 << 24);
    let mut points: Vec<Point3<f64>> = Vec::with_capacity(cap);
    let mut colors: Vec<[u8; 3]> = Vec::with_capacity(if fields.color { cap } else { 0 });
    let mut intensity: Vec<f32> = Vec::with_capacity(if fields.intensity { cap } else { 0 });
    let (mut rows, mut cols): (Vec<f64>, Vec<f64>) = if fields.grid {
        (Vec::with_capacity(cap), Vec::with_capacity(cap))
    } else {
        (Vec::new(), Vec::new())
    };
    let mut stations = Vec::with_capacity(scans.len());
    let mut invalid = 0usize;
    let mut non_finite_intensity = 0usize;

    for (i, pc) in scans.iter().enumerate() {
        let pose = pose_of(pc);
        let name = pc.name.clone().filter(|n| !n.trim().is_empty()).unwrap_or_else(|| format!("scan{i}"));
        let start = points.len();
        let (has_color, has_int, has_grid) = (pc.has_color(), pc.has_intensity(), pc.has_row_column());
        let mut it = reader.pointcloud_simple(pc).map_err(|e| parse_err(path, format!("scan {i}"), describe(&e)))?;
        it.apply_pose(false);
        it.spherical_to_cartesian(true);
        it.intensity_to_color(false);
        it.normalize_intensity(false);
        it.normalize_color(true);
        for (k, p) in it.enumerate() {
            let p = p.map_err(|e| parse_err(path, format!("scan {i} record {k}"), describe(&e)))?;
            let CartesianCoordinate::Valid { x, y, z } = p.cartesian else {
                invalid += 1;
                continue;
            };
            points.push(pose * Point3::new(x, y, z));
            if fields.color {
                let c = if has_color { p.color.as_ref() } else { None };
                colors.push(c.map_or([0; 3], |c| [to_u8(c.red), to_u8(c.green), to_u8(c.blue)]));
            }
            if fields.intensity {
                let v = if has_int { p.intensity.unwrap_or(0.0) } else { 0.0 };
                if !v.is_finite() {
                    non_finite_intensity += 1;
                }
                intensity.push(v);
            }
            if fields.grid {
                rows.push(if has_grid { p.row as f64 } else { -1.0 });
                cols.push(if has_grid { p.column as f64 } else { -1.0 });
            }
        }
        stations.push(Station { name, pose, range: start..points.len() });
    }
    if invalid > 0 {
        warnings.push(format!("dropped {invalid} of {total} records flagged invalid (no valid coordinates)"));
    }
    if non_finite_intensity > 0 {
        warnings.push(format!("{non_finite_intensity} points have a non-finite intensity"));
    }
    let mut cloud = PointCloud::new(points);
    cloud.colors = fields.color.then_some(colors);
    cloud.intensity = fields.intensity.then_some(intensity);
    if fields.grid {
        cloud.scalars.push(("row".into(), rows));
        cloud.scalars.push(("column".into(), cols));
    }
    if !stations.is_empty() {
        cloud.stations = stations;
    }
    Ok(Raw {
        cloud,
        warnings,
        units: Some(SourceUnits::Metre),
        keep_stations: true,
        records: Some(total as usize),
        dropped_invalid: invalid,
    })
}

/// Colour normalised to 0–1 by the reader → 0–255 (values outside the limits are clamped).
fn to_u8(v: f32) -> u8 {
    (v * 255.0).round().clamp(0.0, 255.0) as u8
}

/// The scan's E57 pose (station → file frame, metres); the quaternion is normalised.
fn pose_of(pc: &e57::PointCloud) -> Isometry3<f64> {
    let Some(t) = &pc.transform else { return Isometry3::identity() };
    let q = Quaternion::new(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z);
    let rot = if q.norm() > 0.0 && q.coords.iter().all(|c| c.is_finite()) {
        UnitQuaternion::from_quaternion(q)
    } else {
        UnitQuaternion::identity()
    };
    let tr = Translation3::new(t.translation.x, t.translation.y, t.translation.z);
    Isometry3::from_parts(tr, rot)
}
