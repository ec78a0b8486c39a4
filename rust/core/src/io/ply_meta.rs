//! What AsBuilt keeps in PLY `comment` lines: the source unit and the stations with their poses.
//!
//! ```text
//! comment asbuilt units ft
//! comment asbuilt station 0 1200 1 0 0 0 12.5 -3 0.25 Station 1
//! ```
//! A station line holds its point range `start end`, the pose rotation as a unit quaternion
//! `w x y z` and its translation in the file's unit and frame, then the name (rest of the line).
//! Other programs see ordinary comments; the reader uses the lines only when they are well formed
//! and the stations tile the vertex element, and otherwise warns and ignores them.
use std::fmt::Write as _;

use nalgebra::{Isometry3, Quaternion, Translation3, Vector3};

use crate::cloud::{PointCloud, SourceUnits, Station};

/// Comment lines (each ending in `\n`) for `cloud` written with `shift` added back, in `units`.
pub(crate) fn comments(cloud: &PointCloud, shift: &Vector3<f64>, units: SourceUnits) -> String {
    let k = units.to_mm();
    let mut h = String::new();
    if units != SourceUnits::Unknown {
        let _ = writeln!(h, "comment asbuilt units {}", units.name());
    }
    for s in &cloud.stations {
        let q = s.pose.rotation.quaternion();
        let t = super::source_coords::output_point(&s.pose.translation.vector.into(), shift, k);
        let name: String = s.name.chars().map(|c| if c.is_control() { ' ' } else { c }).collect();
        let _ = writeln!(
            h,
            "comment asbuilt station {} {} {} {} {} {} {} {} {} {}",
            s.range.start, s.range.end, q.w, q.i, q.j, q.k, t[0], t[1], t[2], name
        );
    }
    h
}

/// The unit and stations stated by `comments` (line number, text), for a vertex element of `n`
/// records; problems become warnings.
pub(crate) fn parse(
    comments: &[(u64, String)],
    n: usize,
    warnings: &mut Vec<String>,
) -> (Option<SourceUnits>, Vec<Station>) {
    let mut units = None;
    let mut stations = Vec::new();
    let mut bad = None;
    for (line, text) in comments {
        let mut words = text.splitn(3, ' ');
        if words.next() != Some("asbuilt") {
            continue;
        }
        match (words.next(), words.next()) {
            (Some("units"), Some(u)) => match u.parse::<SourceUnits>() {
                Ok(u) => units = Some(u),
                Err(e) => bad = bad.or(Some(format!("line {line}: {e}"))),
            },
            (Some("station"), Some(rest)) => match parse_station(rest) {
                Some(s) => stations.push(s),
                None => bad = bad.or(Some(format!("line {line}: malformed station comment"))),
            },
            _ => {}
        }
    }
    let mut next = 0;
    for s in &stations {
        if s.range.start != next || s.range.end < s.range.start {
            bad = bad.or(Some(format!("station `{}` does not continue at point {next}", s.name)));
        }
        next = s.range.end;
    }
    if !stations.is_empty() && next != n {
        bad = bad.or(Some(format!("stations cover {next} of {n} points")));
    }
    if let Some(why) = bad {
        warnings.push(format!("AsBuilt station comments ignored ({why})"));
        stations.clear();
    }
    (units, stations)
}

fn parse_station(rest: &str) -> Option<Station> {
    let mut w = rest.splitn(10, ' ');
    let mut next_usize = || w.next()?.parse::<usize>().ok();
    let (start, end) = (next_usize()?, next_usize()?);
    let mut v = [0.0f64; 7];
    for x in &mut v {
        *x = w.next()?.parse::<f64>().ok().filter(|x| x.is_finite())?;
    }
    let name = w.next().unwrap_or("").to_owned();
    let rotation = crate::transform::unit_quaternion(Quaternion::new(v[0], v[1], v[2], v[3]))?;
    let pose = Isometry3::from_parts(Translation3::new(v[4], v[5], v[6]), rotation);
    Some(Station { name, pose, range: start..end })
}
