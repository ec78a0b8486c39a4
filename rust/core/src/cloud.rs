//! The point cloud type shared by every stage.
//!
//! Structure of arrays: one `Vec` per attribute, all of the same length as `points` (checked by
//! [`PointCloud::validate`]). Coordinates are millimetres in `f64`; when a source file held large
//! coordinates (e.g. national grid), [`PointCloud::global_shift`] was subtracted at load so that
//! the stored values stay small, and writers add it back.
use std::ops::Range;
use std::path::PathBuf;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Length unit of a source file (the cloud itself is always in millimetres).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceUnits {
    /// Millimetres.
    Millimetre,
    /// Metres (×1000 to mm).
    Metre,
    /// International inch (×25.4 to mm).
    Inch,
    /// International foot (×304.8 to mm).
    Foot,
    /// US survey foot (1200/3937 m, ×304.800 609 6 to mm), used by many US State Plane systems.
    UsSurveyFoot,
    /// The file does not say; values are taken as millimetres.
    #[default]
    Unknown,
}

impl SourceUnits {
    /// Factor that converts a length in this unit to millimetres (1 for `Unknown`).
    pub fn to_mm(self) -> f64 {
        match self {
            SourceUnits::Millimetre | SourceUnits::Unknown => 1.0,
            SourceUnits::Metre => 1000.0,
            SourceUnits::Inch => 25.4,
            SourceUnits::Foot => 304.8,
            SourceUnits::UsSurveyFoot => 1_200_000.0 / 3937.0,
        }
    }
    /// Short name as used in configs and messages (`mm`, `m`, `in`, `ft`, `unknown`).
    pub fn name(self) -> &'static str {
        match self {
            SourceUnits::Millimetre => "mm",
            SourceUnits::Metre => "m",
            SourceUnits::Inch => "in",
            SourceUnits::Foot => "ft",
            SourceUnits::UsSurveyFoot => "us_ft",
            SourceUnits::Unknown => "unknown",
        }
    }
}

impl std::str::FromStr for SourceUnits {
    type Err = String;

    /// Parses `mm`, `m`, `in`, `ft`, `us_ft`, `unknown` (or the long names), case-blind: the
    /// one spelling the CLI, Python and configs share.
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s.trim().to_ascii_lowercase().as_str() {
            "mm" | "millimetre" | "millimeter" => SourceUnits::Millimetre,
            "m" | "metre" | "meter" => SourceUnits::Metre,
            "in" | "inch" => SourceUnits::Inch,
            "ft" | "foot" | "feet" => SourceUnits::Foot,
            "us_ft" | "us-ft" | "usft" | "us_survey_foot" => SourceUnits::UsSurveyFoot,
            "unknown" => SourceUnits::Unknown,
            other => return Err(format!("unit `{other}`: expected mm, m, in, ft, us_ft or unknown")),
        })
    }
}

/// One scanner set-up: a contiguous range of points acquired from one position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Station {
    /// Station name (file stem or the name stored in the scan file).
    pub name: String,
    /// Scanner pose: maps scanner-local coordinates into the cloud frame (mm). Its translation is
    /// the scanner origin, in the cloud's (shifted) frame.
    pub pose: Isometry3<f64>,
    /// Indices of this station's points in the cloud.
    pub range: Range<usize>,
}

impl Station {
    /// A station with identity pose covering `range`.
    pub fn new(name: impl Into<String>, range: Range<usize>) -> Self {
        Station { name: name.into(), pose: Isometry3::identity(), range }
    }
}

/// A point cloud in millimetres, structure-of-arrays.
///
/// Every optional attribute, every named scalar and the station ranges cover exactly
/// `points.len()` points (see [`PointCloud::validate`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointCloud {
    /// Point coordinates, mm, in the shifted frame (source coordinate = point + `global_shift`).
    pub points: Vec<Point3<f64>>,
    /// Unit normals, if known.
    pub normals: Option<Vec<Vector3<f64>>>,
    /// 8-bit RGB colours, if known.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Return intensity as stored by the source (no normalisation), if known.
    pub intensity: Option<Vec<f32>>,
    /// Other per-point fields, kept by their source name, in source order.
    pub scalars: Vec<(String, Vec<f64>)>,
    /// Scanner stations, in point order; contiguous, non-overlapping, covering all points.
    pub stations: Vec<Station>,
    /// Length unit of the file the cloud came from (the cloud itself is in mm).
    pub units: SourceUnits,
    /// Offset (mm) subtracted from the source coordinates at load; writers add it back.
    pub global_shift: Vector3<f64>,
    /// File the cloud was read from, if any; writers refuse to replace it.
    pub source_path: Option<PathBuf>,
}

impl Default for PointCloud {
    fn default() -> Self {
        PointCloud::new(Vec::new())
    }
}

impl PointCloud {
    /// A cloud with coordinates only, one station `"scan"` covering all points, no shift.
    pub fn new(points: Vec<Point3<f64>>) -> Self {
        let n = points.len();
        PointCloud {
            points,
            normals: None,
            colors: None,
            intensity: None,
            scalars: Vec::new(),
            stations: vec![Station::new("scan", 0..n)],
            units: SourceUnits::Millimetre,
            global_shift: Vector3::zeros(),
            source_path: None,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Axis-aligned bounds `(min, max)` of the points in `range`, in the cloud's (shifted)
    /// frame; `None` when the range holds no point.
    pub fn bounds(&self, range: Range<usize>) -> Option<(Point3<f64>, Point3<f64>)> {
        let mut it = self.points.get(range)?.iter();
        let first = *it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
    }

    /// The named scalar field, if present.
    pub fn scalar(&self, name: &str) -> Option<&[f64]> {
        self.scalars.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice())
    }

    /// Checks that every attribute has one entry per point and that the stations tile `0..len`.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming the attribute whose length differs, or the station whose
    /// range does not continue the previous one.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        let check = |what: &str, len: usize| {
            if len == n {
                Ok(())
            } else {
                Err(Error::input("point cloud", format!("{what} has {len} entries for {n} points")))
            }
        };
        if let Some(v) = &self.normals {
            check("normals", v.len())?;
        }
        if let Some(v) = &self.colors {
            check("colors", v.len())?;
        }
        if let Some(v) = &self.intensity {
            check("intensity", v.len())?;
        }
        for (name, v) in &self.scalars {
            check(&format!("scalar `{name}`"), v.len())?;
        }
        let mut next = 0;
        for s in &self.stations {
            if s.range.start != next || s.range.end < s.range.start {
                return Err(Error::input(
                    "point cloud",
                    format!("station `{}` covers {:?}, expected to start at {next}", s.name, s.range),
                ));
            }
            next = s.range.end;
        }
        if next != n {
            return Err(Error::input("point cloud", format!("stations cover {next} of {n} points")));
        }
        if !self.global_shift.iter().all(|c| c.is_finite()) {
            return Err(Error::input("point cloud", "global shift is not finite"));
        }
        Ok(())
    }

    /// The cloud moved by `pose`, which maps its source coordinates (point + shift) to the new
    /// frame: every point and attribute kept, in order; normals and station poses turn with it.
    /// The shift moves with the pose so the stored offsets stay small; the source path is dropped
    /// (the result is a new cloud).
    pub fn transformed(&self, pose: &Isometry3<f64>) -> PointCloud {
        let shift = pose * Point3::from(self.global_shift);
        // p' + shift' = pose (p + shift)  ⇒  p' = R p (the translations cancel).
        let points = self.points.iter().map(|p| Point3::from(pose.rotation * p.coords)).collect();
        let normals = self.normals.as_ref().map(|v| v.iter().map(|n| pose.rotation * n).collect());
        let moved = Isometry3::from_parts(nalgebra::Translation3::identity(), pose.rotation);
        let stations = self.stations.iter().map(|s| Station { pose: moved * s.pose, ..s.clone() }).collect();
        PointCloud {
            points,
            normals,
            colors: self.colors.clone(),
            intensity: self.intensity.clone(),
            scalars: self.scalars.clone(),
            stations,
            units: self.units,
            global_shift: shift.coords,
            source_path: None,
        }
    }

    /// A new cloud with the points at `indices` (in that order), keeping every attribute.
    ///
    /// Stations keep their name and pose; each one's new range holds the selected points that came
    /// from it. If the selection interleaves stations (indices not grouped by station), ranges
    /// cannot stay contiguous, so the result has one station, named after the stations joined by
    /// `+`, with the first station's pose. Units, shift and source path are kept. O(len + k).
    ///
    /// # Panics
    /// If an index is `>= self.len()` (a programming error, not a data error).
    pub fn select(&self, indices: &[usize]) -> PointCloud {
        let pick = |v: &[f64]| indices.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        let points = indices.iter().map(|&i| self.points[i]).collect();
        let normals = self.normals.as_ref().map(|v| indices.iter().map(|&i| v[i]).collect());
        let colors = self.colors.as_ref().map(|v| indices.iter().map(|&i| v[i]).collect());
        let intensity = self.intensity.as_ref().map(|v| indices.iter().map(|&i| v[i]).collect());
        let scalars = self.scalars.iter().map(|(n, v)| (n.clone(), pick(v))).collect();
        PointCloud {
            points,
            normals,
            colors,
            intensity,
            scalars,
            stations: self.select_stations(indices),
            units: self.units,
            global_shift: self.global_shift,
            source_path: self.source_path.clone(),
        }
    }

    fn select_stations(&self, indices: &[usize]) -> Vec<Station> {
        let k = indices.len();
        if self.stations.len() <= 1 {
            let mut s = self.stations.first().cloned().unwrap_or_else(|| Station::new("scan", 0..0));
            s.range = 0..k;
            return vec![s];
        }
        // Station of each source point, by walking the (sorted, contiguous) ranges.
        let station_of = |i: usize| self.stations.partition_point(|s| s.range.end <= i);
        let mut counts = vec![0usize; self.stations.len()];
        let mut last = 0;
        let mut grouped = true;
        for &i in indices {
            let s = station_of(i).min(self.stations.len() - 1);
            grouped &= s >= last;
            last = s;
            counts[s] += 1;
        }
        if !grouped {
            let name = self.stations.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join("+");
            return vec![Station { name, pose: self.stations[0].pose, range: 0..k }];
        }
        let mut start = 0;
        self.stations
            .iter()
            .zip(counts)
            .map(|(s, c)| {
                let st = Station { name: s.name.clone(), pose: s.pose, range: start..start + c };
                start += c;
                st
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_names_parse_and_round_trip() {
        for u in [SourceUnits::Millimetre, SourceUnits::Metre, SourceUnits::Inch, SourceUnits::Foot, SourceUnits::UsSurveyFoot, SourceUnits::Unknown] {
            assert_eq!(u.name().parse::<SourceUnits>(), Ok(u));
        }
        assert_eq!(" Feet ".parse::<SourceUnits>(), Ok(SourceUnits::Foot));
        let e = "furlong".parse::<SourceUnits>().unwrap_err();
        assert!(e.contains("furlong") && e.contains("us_ft"), "{e}");
    }

    #[test]
    fn select_keeps_attributes_and_stations() {
        let pts: Vec<_> = (0..6).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        let mut c = PointCloud::new(pts);
        c.intensity = Some((0..6).map(|i| i as f32).collect());
        c.scalars.push(("t".into(), (0..6).map(|i| 10.0 * i as f64).collect()));
        c.stations = vec![Station::new("a", 0..3), Station::new("b", 3..6)];
        c.validate().unwrap();
        let s = c.select(&[1, 2, 4]);
        s.validate().unwrap();
        assert_eq!(s.points[2].x, 4.0);
        assert_eq!(s.intensity.as_ref().unwrap()[1], 2.0);
        assert_eq!(s.scalar("t").unwrap(), &[10.0, 20.0, 40.0]);
        assert_eq!(s.stations[0].range, 0..2);
        assert_eq!(s.stations[1].range, 2..3);
        let mixed = c.select(&[4, 0]);
        mixed.validate().unwrap();
        assert_eq!(mixed.stations.len(), 1);
        c.colors = Some(vec![[0; 3]; 5]);
        assert!(c.validate().is_err());
    }
}
