//! Leica PTX (read): one or more gridded scans, each with its own header.
//!
//! A scan header is ten lines: columns, rows, scanner position (3), scanner axes (3 × 3), and a
//! 4 × 4 registration matrix written for row vectors (`[x y z 1] · M`: the last line is the
//! translation). Then `columns × rows` lines `x y z intensity [r g b]`, column by column.
//!
//! Each scan becomes a [`Station`](crate::cloud::Station) whose pose is the registration, and its
//! points are transformed into that common frame with the matrix exactly as written (a
//! non-rigid matrix, e.g. a z scale, is applied too, and the pose then keeps only its
//! translation, with a warning). Points written as `0 0 0` (no return) are dropped and counted in
//! [`Loaded::dropped_invalid`](super::Loaded::dropped_invalid); the grid position of every kept
//! point is the named scalars `row` and `column`. PTX is metres (Leica convention) unless
//! [`ReadParams::units`](super::ReadParams::units) says otherwise.
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion};

use super::finish::Raw;
use super::source::Source;
use crate::cloud::{PointCloud, SourceUnits, Station};
use crate::Result;

/// Shortest possible point line (`0 0 0 0\n`): bounds a claimed grid size by the bytes left.
const MIN_POINT_LINE: u64 = 8;

/// Parses up to `out.len()` whitespace-separated numbers; returns how many there were.
pub(crate) fn parse_numbers(text: &[u8], out: &mut [f64]) -> std::result::Result<usize, String> {
    let text = std::str::from_utf8(text).map_err(|_| "line is not text".to_string())?;
    let mut k = 0;
    for w in text.split_ascii_whitespace() {
        if k == out.len() {
            return Err(format!("more than {} values", out.len()));
        }
        out[k] = w.parse::<f64>().map_err(|_| format!("`{}` is not a number", w.chars().take(40).collect::<String>()))?;
        k += 1;
    }
    Ok(k)
}

/// Next non-blank line's numbers, or `None` at end of file.
fn next_numbers(src: &mut Source, out: &mut [f64]) -> Result<Option<(usize, u64)>> {
    loop {
        let Some(line) = src.line()? else { return Ok(None) };
        if line.text.iter().all(|b| b.is_ascii_whitespace()) {
            continue;
        }
        let no = line.no;
        return match parse_numbers(line.text, out) {
            Ok(k) => Ok(Some((k, no))),
            Err(m) => Err(src.err_at_line(no, m)),
        };
    }
}

fn expect_numbers(src: &mut Source, out: &mut [f64], need: usize, what: &str) -> Result<u64> {
    match next_numbers(src, out)? {
        Some((k, no)) if k == need => Ok(no),
        Some((k, no)) => Err(src.err_at_line(no, format!("{what}: expected {need} numbers, got {k}"))),
        None => {
            let no = src.line_no + 1;
            Err(src.err_at_line(no, format!("file ends where the scan header expects {what}")))
        }
    }
}

/// Reads a PTX file (all scans) into a raw cloud.
pub(crate) fn read_ptx(path: &Path, units: SourceUnits) -> Result<Raw> {
    let mut src = Source::open(path)?;
    let mut warnings = Vec::new();
    let mut points: Vec<Point3<f64>> = Vec::new();
    let mut intensity: Vec<f32> = Vec::new();
    let mut colors: Vec<[u8; 3]> = Vec::new();
    let (mut rows_s, mut cols_s): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut stations = Vec::new();
    let mut has_color: Option<bool> = None;
    let (mut records, mut invalid) = (0usize, 0usize);
    let mut v = [0f64; 8];
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scan".into());

    // Scan header: columns and rows.
    while let Some((k, no)) = next_numbers(&mut src, &mut v)? {
        let whole = |x: f64| x >= 0.0 && x.fract() == 0.0 && x < 1e15;
        if k != 1 || !whole(v[0]) {
            let what = if stations.is_empty() { "not a PTX file: " } else { "" };
            return Err(src.err_at_line(no, format!("{what}expected the column count of a scan header")));
        }
        let cols = v[0] as u64;
        let no = expect_numbers(&mut src, &mut v, 1, "the row count")?;
        if !whole(v[0]) {
            return Err(src.err_at_line(no, "row count must be a whole number"));
        }
        let rows = v[0] as u64;
        for what in ["the scanner position", "scanner axis 1", "scanner axis 2", "scanner axis 3"] {
            expect_numbers(&mut src, &mut v, 3, what)?;
        }
        let mut m = [0f64; 16];
        let mut mline = 0;
        for r in 0..4 {
            mline = expect_numbers(&mut src, &mut v, 4, "a line of the 4×4 transform")?;
            m[r * 4..r * 4 + 4].copy_from_slice(&v[..4]);
        }
        if m.iter().any(|x| !x.is_finite()) {
            return Err(src.err_at_line(mline, "transform has a non-finite value"));
        }
        // Written for row vectors: the column-vector matrix is its transpose.
        let t = Matrix4::from_row_slice(&m).transpose();
        let n = cols.saturating_mul(rows);
        let left = src.len.saturating_sub(src.pos());
        if n.saturating_mul(MIN_POINT_LINE) > left.saturating_add(MIN_POINT_LINE) {
            return Err(src.err_at_line(mline, format!("{cols} × {rows} points cannot fit in the {left} bytes left")));
        }
        let pose = rigid_part(&t, stations.len(), &mut warnings);
        let start = points.len();
        let reserve = (n as usize).min(1 << 20);
        points.reserve(reserve);
        intensity.reserve(reserve);
        for j in 0..n {
            let Some((k, no)) = next_numbers(&mut src, &mut v)? else {
                let no = src.line_no + 1;
                return Err(src.err_at_line(no, format!("file ends after {j} of {n} points of scan {}", stations.len())));
            };
            if k != 4 && k != 7 && k != 3 && k != 6 {
                return Err(src.err_at_line(no, format!("expected x y z i [r g b], got {k} values")));
            }
            let with_i = k == 4 || k == 7;
            let with_c = k >= 6;
            match has_color {
                None => has_color = Some(with_c),
                Some(c) if c != with_c => {
                    return Err(src.err_at_line(no, "colour columns present on some lines only"));
                }
                _ => {}
            }
            records += 1;
            if v[0] == 0.0 && v[1] == 0.0 && v[2] == 0.0 {
                invalid += 1;
                continue;
            }
            let p = t * nalgebra::Vector4::new(v[0], v[1], v[2], 1.0);
            points.push(Point3::new(p.x, p.y, p.z));
            intensity.push(if with_i { v[3] as f32 } else { 0.0 });
            if with_c {
                let o = if with_i { 4 } else { 3 };
                let c = |x: f64| x.round().clamp(0.0, 255.0) as u8;
                colors.push([c(v[o]), c(v[o + 1]), c(v[o + 2])]);
            }
            rows_s.push((j % rows.max(1)) as f64);
            cols_s.push((j / rows.max(1)) as f64);
        }
        let name = format!("{stem}#{}", stations.len());
        stations.push(Station { name, pose, range: start..points.len() });
    }
    if stations.is_empty() {
        return Err(src.err_at_line(1, "no scan header: empty or not a PTX file"));
    }
    if invalid > 0 {
        warnings.push(format!("dropped {invalid} of {records} points written as 0 0 0 (no return)"));
    }
    let mut cloud = PointCloud::new(points);
    cloud.intensity = Some(intensity);
    if has_color == Some(true) {
        cloud.colors = Some(colors);
    }
    cloud.scalars.push(("row".into(), rows_s));
    cloud.scalars.push(("column".into(), cols_s));
    cloud.stations = stations;
    let stated = if units == SourceUnits::Unknown {
        warnings.push("PTX states no length unit: metres assumed (Leica convention)".into());
        Some(SourceUnits::Metre)
    } else {
        None
    };
    Ok(Raw { cloud, warnings, units: stated, keep_stations: true, records: Some(records), dropped_invalid: invalid, float32: false })
}

/// The registration as an isometry; a non-rigid matrix keeps only its translation.
fn rigid_part(t: &Matrix4<f64>, scan: usize, warnings: &mut Vec<String>) -> Isometry3<f64> {
    let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into();
    let tr = Translation3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
    let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
    // PTX prints 6 decimals, so a rigid matrix is orthonormal to about 1e-5 only.
    let rigid = ortho <= 1e-4 && r.determinant() > 0.0 && t[(3, 0)] == 0.0 && t[(3, 1)] == 0.0 && t[(3, 2)] == 0.0;
    if !rigid {
        // NOTE: no nearest-rotation iteration on an arbitrary matrix: with huge entries it did
        // not finish (fuzz timeout). The pose keeps the translation only.
        warnings.push(format!(
            "scan {scan}: transform is not rigid (|RᵀR−I| = {ortho:.1e}); points use it as written, the station pose keeps only its translation"
        ));
        return Isometry3::from_parts(tr, UnitQuaternion::identity());
    }
    let rot = Rotation3::from_matrix_eps(&r, 1e-12, 100, Rotation3::identity());
    Isometry3::from_parts(tr, UnitQuaternion::from_rotation_matrix(&rot))
}
