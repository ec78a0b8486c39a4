//! What every reader's output goes through: non-finite removal, unit conversion, global shift,
//! and the warning for float32 coordinates quantised by the file.
use std::path::Path;

use nalgebra::Vector3;

use super::params::{GlobalShift, Loaded, ReadParams, SHIFT_ROUNDING_MM, SHIFT_THRESHOLD_MM};
use crate::cloud::{PointCloud, SourceUnits, Station};
use crate::Result;

/// Largest |coordinate| kept (mm): far beyond any scan, and small enough that the centre, the
/// shift and the shifted coordinates stay finite.
const MAX_ABS_MM: f64 = 1e300;

/// What a reader produced, before [`finish_raw`]: source units, unshifted.
pub(crate) struct Raw {
    /// The cloud (station poses, if kept, have translations in source units).
    pub cloud: PointCloud,
    /// Reader warnings.
    pub warnings: Vec<String>,
    /// Length unit the file itself states (E57: metres; LAS: from its CRS), if any.
    pub units: Option<SourceUnits>,
    /// Keep the reader's stations (multi-scan formats) instead of one named after the file.
    pub keep_stations: bool,
    /// Records in the file, valid or not; `None` means `cloud.len()`.
    pub records: Option<usize>,
    /// Records the format flags invalid, already left out of `cloud`.
    pub dropped_invalid: usize,
    /// The coordinates were stored as float32 (binary PLY/PCD `float`, E57 single precision):
    /// far from the origin the file itself has quantised them (see [`FLOAT32_STEP_WARN_MM`]).
    pub float32: bool,
}

/// A float32 spacing (mm) at the largest coordinate above this gets a warning.
pub(crate) const FLOAT32_STEP_WARN_MM: f64 = 0.1;

impl Raw {
    /// A single-station result with no stated unit (PLY, XYZ).
    pub fn plain(cloud: PointCloud, warnings: Vec<String>) -> Raw {
        Raw { cloud, warnings, units: None, keep_stations: false, records: None, dropped_invalid: 0, float32: false }
    }
}

/// Turns a reader's raw cloud (source units, unshifted) into the loaded cloud: non-finite
/// points dropped, unit converted (the file's own unit wins over [`ReadParams::units`]), station
/// poses scaled and shifted along with the points.
pub(crate) fn finish_raw(raw: Raw, path: &Path, params: &ReadParams) -> Result<Loaded> {
    let Raw { mut cloud, mut warnings, units: stated, keep_stations, records, dropped_invalid, float32 } = raw;
    let n = cloud.len();
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scan".into());
    if !keep_stations || cloud.stations.is_empty() {
        cloud.stations = vec![Station::new(name, 0..n)];
    }
    cloud.validate()?;

    let units = match stated {
        Some(u) => {
            if params.units != SourceUnits::Unknown && params.units != u {
                warnings.push(format!(
                    "the file states its unit ({}): the requested unit {} is ignored",
                    u.name(),
                    params.units.name()
                ));
            }
            u
        }
        None => params.units,
    };
    cloud.units = units;
    if units == SourceUnits::Unknown {
        warnings.push("the file states no length unit: coordinates taken as millimetres".into());
    }
    let k = units.to_mm();
    // A coordinate that is not finite in millimetres (NaN, infinite, or overflowing when scaled)
    // or so large that the shift could overflow is dropped and counted.
    let finite = |p: &nalgebra::Point3<f64>| p.iter().all(|c| c.is_finite() && (c * k).abs() <= MAX_ABS_MM);
    let dropped = cloud.points.iter().filter(|p| !finite(p)).count();
    if dropped > 0 {
        let keep: Vec<usize> = (0..n).filter(|&i| finite(&cloud.points[i])).collect();
        cloud = cloud.select(&keep);
        warnings.push(format!(
            "dropped {dropped} of {n} points with NaN or infinite coordinates (or beyond ±{MAX_ABS_MM:e} mm)"
        ));
    }
    if float32 {
        float32_warning(&cloud, k, &mut warnings);
    }
    if k != 1.0 {
        for p in &mut cloud.points {
            p.coords *= k;
        }
        for s in &mut cloud.stations {
            s.pose.translation.vector *= k;
        }
    }

    let shift = match params.global_shift {
        GlobalShift::Off => {
            let big = max_abs(&cloud);
            if big > SHIFT_THRESHOLD_MM {
                warnings.push(format!(
                    "coordinates up to {big:.0} mm and no global shift: single-precision consumers lose accuracy"
                ));
            }
            Vector3::zeros()
        }
        GlobalShift::Fixed(s) => s,
        GlobalShift::Auto => {
            if max_abs(&cloud) > SHIFT_THRESHOLD_MM {
                let s = rounded_centre(&cloud);
                warnings.push(format!("large coordinates: global shift ({}, {}, {}) mm subtracted", s.x, s.y, s.z));
                s
            } else {
                Vector3::zeros()
            }
        }
    };
    if shift != Vector3::zeros() {
        for p in &mut cloud.points {
            p.coords -= shift;
        }
        for s in &mut cloud.stations {
            s.pose.translation.vector -= shift;
        }
    }
    cloud.global_shift = shift;
    cloud.source_path = Some(path.to_path_buf());
    if cloud.is_empty() {
        warnings.push("the file holds no points".into());
    }
    let records = records.unwrap_or(n + dropped_invalid);
    Ok(Loaded { cloud, warnings, dropped_non_finite: dropped, records, dropped_invalid })
}

/// Warns when float32 coordinates (source units, `k` mm per unit) reach values where
/// consecutive float32 numbers are more than [`FLOAT32_STEP_WARN_MM`] apart.
fn float32_warning(cloud: &PointCloud, k: f64, warnings: &mut Vec<String>) {
    let big = max_abs(cloud);
    if !(big.is_finite() && big < f32::MAX as f64) {
        return;
    }
    // Spacing of float32 values at `big`: one unit in the last place.
    let b = (big as f32).abs();
    let step = (f32::from_bits(b.to_bits() + 1) - b) as f64 * k;
    if step > FLOAT32_STEP_WARN_MM {
        warnings.push(format!(
            "coordinates are stored as float32 and reach {:.3e} mm, where float32 values are {} mm apart: \
             the file holds them only to within ±{} mm (precision lost when it was written)",
            big * k,
            short(step),
            short(step / 2.0)
        ));
    }
}

/// A length for a message: at most 4 significant digits, no trailing zeros.
fn short(v: f64) -> String {
    let s = format!("{v:.*}", (3 - v.abs().log10().floor().min(3.0) as i32).max(0) as usize);
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn max_abs(cloud: &PointCloud) -> f64 {
    cloud.points.iter().fold(0.0f64, |m, p| m.max(p.coords.amax()))
}

/// Bounding-box centre rounded to [`SHIFT_ROUNDING_MM`] per axis.
fn rounded_centre(cloud: &PointCloud) -> Vector3<f64> {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in &cloud.points {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    (lo * 0.5 + hi * 0.5).map(|c| (c / SHIFT_ROUNDING_MM).round() * SHIFT_ROUNDING_MM)
}
