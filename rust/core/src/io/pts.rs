//! Leica PTS (read): a point-count line, then `x y z [intensity [r g b]]` (or `x y z r g b`)
//! per line. Several count + points blocks may follow each other (one per scan, as Cyclone
//! exports them); they are read into one station. The counts are checked against the data.
//! PTS is metres (Leica convention) unless [`ReadParams::units`](super::ReadParams::units) says
//! otherwise.
use std::path::Path;

use nalgebra::Point3;

use super::finish::Raw;
use super::ptx::parse_numbers;
use super::source::Source;
use crate::cloud::{PointCloud, SourceUnits};
use crate::Result;

/// Reads a PTS file into a raw cloud.
pub(crate) fn read_pts(path: &Path, units: SourceUnits) -> Result<Raw> {
    let mut src = Source::open(path)?;
    let mut warnings = Vec::new();
    let mut points: Vec<Point3<f64>> = Vec::new();
    let mut intensity: Vec<f32> = Vec::new();
    let mut colors: Vec<[u8; 3]> = Vec::new();
    let mut layout: Option<usize> = None;
    let mut v = [0f64; 8];
    let mut blocks = 0usize;
    let mut expected = 0u64; // points left in the current block
    let mut claimed_total = 0u64;
    while let Some(line) = src.line()? {
        if line.text.iter().all(|b| b.is_ascii_whitespace()) {
            continue;
        }
        let (no, remaining) = (line.no, line.remaining);
        let k = match parse_numbers(line.text, &mut v) {
            Ok(k) => k,
            Err(m) => return Err(src.err_at_line(no, m)),
        };
        if expected == 0 {
            let c = v[0];
            if blocks > 0 && k >= 3 {
                // More point lines than the count declares (e.g. PDAL's bunny_8.pts): keep the
                // declared points, say how many lines were left.
                let mut extra = 1usize;
                while let Some(l) = src.line()? {
                    extra += usize::from(!l.text.iter().all(|b| b.is_ascii_whitespace()));
                }
                warnings.push(format!(
                    "{extra} lines from line {no} on follow the {claimed_total} declared points: ignored"
                ));
                break;
            }
            if k != 1 || !(c >= 0.0 && c.fract() == 0.0 && c < 1e15) {
                let what = if blocks == 0 { "not a PTS file: " } else { "" };
                return Err(src.err_at_line(
                    no,
                    format!("{what}expected a point-count line, got {k} values (count lines must match the data)"),
                ));
            }
            let c = c as u64;
            // Shortest point line: `0 0 0\n`.
            if c.saturating_mul(6) > remaining.saturating_add(6) {
                return Err(src.err_at_line(no, format!("{c} points cannot fit in the {remaining} bytes left")));
            }
            expected = c;
            claimed_total += c;
            blocks += 1;
            let r = (c as usize).min(1 << 20);
            points.reserve(r);
            continue;
        }
        match layout {
            None => {
                if !matches!(k, 3 | 4 | 6 | 7) {
                    return Err(src.err_at_line(no, format!("expected x y z [i] [r g b], got {k} values")));
                }
                layout = Some(k);
            }
            Some(l) if l != k => {
                return Err(src.err_at_line(no, format!("{k} values where earlier lines have {l}")));
            }
            _ => {}
        }
        points.push(Point3::new(v[0], v[1], v[2]));
        if k == 4 || k == 7 {
            intensity.push(v[3] as f32);
        }
        if k >= 6 {
            let o = k - 3;
            let c = |x: f64| x.round().clamp(0.0, 255.0) as u8;
            colors.push([c(v[o]), c(v[o + 1]), c(v[o + 2])]);
        }
        expected -= 1;
    }
    if blocks == 0 {
        return Err(src.err_at_line(1, "no point-count line: empty or not a PTS file"));
    }
    if expected > 0 {
        let no = src.line_no + 1;
        return Err(src.err_at_line(
            no,
            format!("file ends after {} of the {claimed_total} points its count lines declare", points.len()),
        ));
    }
    let mut cloud = PointCloud::new(points);
    if matches!(layout, Some(4 | 7)) {
        cloud.intensity = Some(intensity);
    }
    if matches!(layout, Some(6 | 7)) {
        cloud.colors = Some(colors);
    }
    let stated = if units == SourceUnits::Unknown {
        warnings.push("PTS states no length unit: metres assumed (Leica convention)".into());
        Some(SourceUnits::Metre)
    } else {
        None
    };
    Ok(Raw { cloud, warnings, units: stated, keep_stations: false, records: None, dropped_invalid: 0, float32: false })
}
