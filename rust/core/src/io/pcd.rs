//! PCL point cloud data (`.pcd`, v0.5–0.7): read `ascii`, `binary` and `binary_compressed` (LZF).
//!
//! Fields (roles in any case: PDAL writes `X Y Z Intensity`): `x y z` (required);
//! `normal_x normal_y normal_z` become normals; `rgb`/`rgba` (packed
//! 0x00RRGGBB in a `F` or `U` 4-byte field) become colours; `intensity` becomes intensity; every
//! other single-count field is kept as a named scalar (padding fields `_` and multi-count fields
//! such as descriptors are skipped with a warning). Organised clouds (`HEIGHT > 1`) get the named
//! scalars `row` and `column` (pixel of each point), so that the NaN points PCL writes for
//! invalid pixels can be dropped (counted in `dropped_non_finite`) without losing the grid.
//!
//! `VIEWPOINT tx ty tz qw qx qy qz` becomes the station pose (PCL's sensor origin and orientation
//! in the cloud frame); the points are not moved. PCD states no unit: PCL's convention, metres,
//! is assumed unless [`ReadParams::units`](super::ReadParams::units) says otherwise.
//!
//! The declared `POINTS` (which must equal `WIDTH × HEIGHT`) is checked against the bytes left in
//! the file, and a compressed block's sizes against the file length and LZF's largest ratio,
//! before anything is allocated. Data after the declared points is ignored, as PCL does, with a
//! warning.
use std::path::Path;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::finish::Raw;
use super::lzf;
use super::source::Source;
use crate::cloud::{PointCloud, SourceUnits, Station};
use crate::Result;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    X,
    Y,
    Z,
    Nx,
    Ny,
    Nz,
    Rgb,
    Intensity,
    Scalar(usize),
    Skip,
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    ty: u8,
    count: usize,
    /// Byte offset of the field inside a binary record.
    offset: usize,
    role: Role,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Data {
    Ascii,
    Binary,
    Compressed,
}

struct Header {
    fields: Vec<Field>,
    width: u64,
    height: u64,
    points: u64,
    viewpoint: [f64; 7],
    data: Data,
    record: usize,
    n_scalars: usize,
    lines: u64,
}

fn parse_header(src: &mut Source, warnings: &mut Vec<String>) -> Result<Header> {
    let mut names: Vec<String> = Vec::new();
    let (mut sizes, mut types, mut counts): (Vec<usize>, Vec<u8>, Vec<usize>) = (vec![], vec![], vec![]);
    let (mut width, mut height, mut points) = (None, None, None);
    let mut viewpoint = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let data;
    loop {
        let Some(line) = src.line()? else {
            let n = src.line_no;
            return Err(src.err_at_line(n.max(1), "file ends inside the PCD header (no DATA line)"));
        };
        let no = line.no;
        let Ok(text) = String::from_utf8(line.text.to_vec()) else {
            return Err(src.err_at_line(no, "PCD header line is not text: not a PCD file"));
        };
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let mut words = text.split_ascii_whitespace();
        let key = words.next().unwrap_or("").to_ascii_uppercase();
        let rest: Vec<&str> = words.collect();
        let num = |w: &str| -> Result<u64> {
            w.parse::<u64>().map_err(|_| src.err_at_line(no, format!("`{key}` expects a whole number, got `{w}`")))
        };
        let one = |v: &[&str]| -> Result<u64> {
            match v {
                [w] => num(w),
                _ => Err(src.err_at_line(no, format!("`{key}` expects one number"))),
            }
        };
        match key.as_str() {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => names = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = rest.iter().map(|w| num(w).map(|v| v as usize)).collect::<Result<_>>()?,
            "TYPE" => {
                types = rest
                    .iter()
                    .map(|w| match *w {
                        "F" | "f" => Ok(b'F'),
                        "U" | "u" => Ok(b'U'),
                        "I" | "i" => Ok(b'I'),
                        _ => Err(src.err_at_line(no, format!("TYPE `{w}` is not F, U or I"))),
                    })
                    .collect::<Result<_>>()?
            }
            "COUNT" => counts = rest.iter().map(|w| num(w).map(|v| v as usize)).collect::<Result<_>>()?,
            "WIDTH" => width = Some(one(&rest)?),
            "HEIGHT" => height = Some(one(&rest)?),
            "POINTS" => points = Some(one(&rest)?),
            "VIEWPOINT" => {
                let v: Vec<f64> = rest.iter().filter_map(|w| w.parse::<f64>().ok()).collect();
                if v.len() != 7 || rest.len() != 7 || v.iter().any(|x| !x.is_finite()) {
                    return Err(src.err_at_line(no, "VIEWPOINT expects 7 finite numbers: tx ty tz qw qx qy qz"));
                }
                viewpoint.copy_from_slice(&v);
            }
            "DATA" => {
                data = match rest.first().map(|s| s.to_ascii_lowercase()).as_deref() {
                    Some("ascii") => Data::Ascii,
                    Some("binary") => Data::Binary,
                    Some("binary_compressed") => Data::Compressed,
                    other => {
                        return Err(src.err_at_line(
                            no,
                            format!("DATA `{}`: expected ascii, binary or binary_compressed", other.unwrap_or("")),
                        ))
                    }
                };
                break;
            }
            _ => return Err(src.err_at_line(no, format!("unknown PCD header keyword `{key}`: not a PCD file"))),
        }
    }
    let lines = src.line_no;
    let err = |msg: String| src.err_at_line(lines, msg);
    let nf = names.len();
    if nf == 0 {
        return Err(err("header has no FIELDS".into()));
    }
    if counts.is_empty() {
        counts = vec![1; nf];
    }
    if sizes.len() != nf || types.len() != nf || counts.len() != nf {
        return Err(err(format!(
            "FIELDS lists {nf} fields but SIZE has {}, TYPE {}, COUNT {}",
            sizes.len(),
            types.len(),
            counts.len()
        )));
    }
    let width = width.ok_or_else(|| err("header has no WIDTH".into()))?;
    let height = height.unwrap_or(1);
    let expect = width.checked_mul(height).ok_or_else(|| err("WIDTH × HEIGHT overflows".into()))?;
    let points = points.unwrap_or(expect);
    if points != expect {
        return Err(err(format!("POINTS {points} differs from WIDTH × HEIGHT = {width} × {height}")));
    }
    let mut fields = Vec::with_capacity(nf);
    let mut offset = 0usize;
    let mut n_scalars = 0;
    for i in 0..nf {
        let (size, ty, count) = (sizes[i], types[i], counts[i]);
        let ok = match ty {
            b'F' => size == 4 || size == 8,
            _ => matches!(size, 1 | 2 | 4 | 8),
        };
        if !ok || count == 0 || count > 1 << 16 {
            return Err(err(format!("field `{}`: SIZE {size} TYPE {} COUNT {count} is not valid", names[i], ty as char)));
        }
        let name = names[i].clone();
        let role = if count != 1 {
            warnings.push(format!("field `{name}` has COUNT {count}: skipped"));
            Role::Skip
        } else {
            // PDAL writes `X Y Z Intensity`: roles ignore case, names are kept as written.
            match name.to_ascii_lowercase().as_str() {
                "x" => Role::X,
                "y" => Role::Y,
                "z" => Role::Z,
                "normal_x" => Role::Nx,
                "normal_y" => Role::Ny,
                "normal_z" => Role::Nz,
                "rgb" | "rgba" if size == 4 => Role::Rgb,
                "intensity" => Role::Intensity,
                "_" => Role::Skip,
                _ => {
                    n_scalars += 1;
                    Role::Scalar(n_scalars - 1)
                }
            }
        };
        fields.push(Field { name, size, ty, count, offset, role });
        offset += size * count;
    }
    for (r, name) in [(Role::X, "x"), (Role::Y, "y"), (Role::Z, "z")] {
        if fields.iter().filter(|f| f.role == r).count() != 1 {
            return Err(err(format!("fields must include exactly one `{name}`")));
        }
    }
    let normals = [Role::Nx, Role::Ny, Role::Nz].map(|r| fields.iter().any(|f| f.role == r));
    if normals.iter().any(|&b| b) && !normals.iter().all(|&b| b) {
        warnings.push("incomplete normal fields: kept as scalars".into());
        for f in &mut fields {
            if matches!(f.role, Role::Nx | Role::Ny | Role::Nz) {
                n_scalars += 1;
                f.role = Role::Scalar(n_scalars - 1);
            }
        }
    }
    Ok(Header { fields, width, height, points, viewpoint, data, record: offset, n_scalars, lines })
}

/// Per-point columns being filled.
struct Acc {
    points: Vec<Point3<f64>>,
    normals: Option<Vec<Vector3<f64>>>,
    colors: Option<Vec<[u8; 3]>>,
    intensity: Option<Vec<f32>>,
    scalars: Vec<Vec<f64>>,
    // One point's values while it is assembled.
    p: [f64; 3],
    n: [f64; 3],
    rgb: [u8; 3],
    i: f32,
}

impl Acc {
    fn new(h: &Header, cap: usize) -> Acc {
        let has = |r: Role| h.fields.iter().any(|f| f.role == r);
        Acc {
            points: Vec::with_capacity(cap),
            normals: has(Role::Nx).then(|| Vec::with_capacity(cap)),
            colors: has(Role::Rgb).then(|| Vec::with_capacity(cap)),
            intensity: has(Role::Intensity).then(|| Vec::with_capacity(cap)),
            scalars: (0..h.n_scalars).map(|_| Vec::with_capacity(cap)).collect(),
            p: [0.0; 3],
            n: [0.0; 3],
            rgb: [0; 3],
            i: 0.0,
        }
    }

    #[inline]
    fn set(&mut self, role: Role, v: f64, bits: u32) {
        match role {
            Role::X => self.p[0] = v,
            Role::Y => self.p[1] = v,
            Role::Z => self.p[2] = v,
            Role::Nx => self.n[0] = v,
            Role::Ny => self.n[1] = v,
            Role::Nz => self.n[2] = v,
            Role::Rgb => self.rgb = [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8],
            Role::Intensity => self.i = v as f32,
            Role::Scalar(k) => self.scalars[k].push(v),
            Role::Skip => {}
        }
    }

    #[inline]
    fn end_point(&mut self) {
        self.points.push(Point3::from(self.p));
        if let Some(n) = &mut self.normals {
            n.push(Vector3::from(self.n));
        }
        if let Some(c) = &mut self.colors {
            c.push(self.rgb);
        }
        if let Some(i) = &mut self.intensity {
            i.push(self.i);
        }
    }
}

/// Value (as f64) and raw low 32 bits of one little-endian binary field value.
#[inline]
fn decode(b: &[u8], ty: u8) -> (f64, u32) {
    let mut raw = [0u8; 8];
    raw[..b.len()].copy_from_slice(b);
    let u = u64::from_le_bytes(raw);
    let v = match (ty, b.len()) {
        (b'F', 4) => f32::from_bits(u as u32) as f64,
        (b'F', _) => f64::from_bits(u),
        (b'U', _) => u as f64,
        (_, 1) => u as u8 as i8 as f64,
        (_, 2) => u as u16 as i16 as f64,
        (_, 4) => u as u32 as i32 as f64,
        _ => u as i64 as f64,
    };
    (v, u as u32)
}

/// Reads a PCD file into a raw cloud (source units, unshifted).
pub(crate) fn read_pcd(path: &Path, units: SourceUnits) -> Result<Raw> {
    let mut src = Source::open(path)?;
    let mut warnings = Vec::new();
    let h = parse_header(&mut src, &mut warnings)?;
    let n = h.points;
    let remaining = src.len.saturating_sub(src.pos());
    let cap = match h.data {
        Data::Ascii => {
            // Shortest ascii record: one digit and a separator per field.
            let min = 2 * h.fields.len() as u64;
            if n.saturating_mul(min) > remaining.saturating_add(1) {
                return Err(src.err_at_line(h.lines, format!("POINTS {n} cannot fit in the {remaining} bytes left")));
            }
            n.min(1 << 20)
        }
        Data::Binary => {
            let need = n.saturating_mul(h.record as u64);
            if need > remaining {
                return Err(src.err_at_line(
                    h.lines,
                    format!("POINTS {n} × {} bytes = {need} bytes, but only {remaining} follow the header", h.record),
                ));
            }
            n
        }
        Data::Compressed => {
            let need = n.saturating_mul(h.record as u64);
            if need > remaining.saturating_mul(lzf::MAX_RATIO) {
                return Err(src.err_at_line(
                    h.lines,
                    format!("POINTS {n} × {} bytes = {need} bytes cannot come from the {remaining} compressed bytes left", h.record),
                ));
            }
            n
        }
    } as usize;
    let mut acc = Acc::new(&h, cap);
    match h.data {
        Data::Ascii => read_ascii(&mut src, &h, &mut acc, &mut warnings)?,
        Data::Binary => {
            read_binary(&mut src, &h, &mut acc)?;
            // As PCL: the declared points are read; more records after them are named.
            let left = src.len.saturating_sub(src.pos());
            if left >= h.record as u64 && h.record > 0 {
                warnings.push(format!(
                    "data after the {} declared points: {left} bytes ({} more records' worth) ignored",
                    h.points,
                    left / h.record as u64
                ));
            }
        }
        Data::Compressed => read_compressed(&mut src, &h, &mut acc)?,
    }
    // Binary float32 coordinates are quantised in the file; text ones are parsed in full.
    let float32 = h.data != Data::Ascii
        && h.fields.iter().any(|f| matches!(f.role, Role::X | Role::Y | Role::Z) && f.ty == b'F' && f.size == 4);

    let count = acc.points.len();
    let mut cloud = PointCloud::new(acc.points);
    cloud.normals = acc.normals;
    cloud.colors = acc.colors;
    cloud.intensity = acc.intensity;
    let scalar_names = h.fields.iter().filter(|f| matches!(f.role, Role::Scalar(_))).map(|f| f.name.clone());
    cloud.scalars = scalar_names.zip(acc.scalars).collect();
    if h.height > 1 {
        let w = h.width.max(1) as usize;
        cloud.scalars.push(("row".into(), (0..count).map(|i| (i / w) as f64).collect()));
        cloud.scalars.push(("column".into(), (0..count).map(|i| (i % w) as f64).collect()));
    }
    let v = h.viewpoint;
    let q = Quaternion::new(v[3], v[4], v[5], v[6]);
    let rot = if q.norm() > 0.0 { UnitQuaternion::from_quaternion(q) } else { UnitQuaternion::identity() };
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scan".into());
    cloud.stations =
        vec![Station { name, pose: Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), rot), range: 0..count }];
    let stated = if units == SourceUnits::Unknown {
        warnings.push("PCD states no length unit: metres assumed (PCL convention)".into());
        Some(SourceUnits::Metre)
    } else {
        None
    };
    Ok(Raw { cloud, warnings, units: stated, keep_stations: true, records: None, dropped_invalid: 0, float32 })
}

fn read_ascii(src: &mut Source, h: &Header, acc: &mut Acc, warnings: &mut Vec<String>) -> Result<()> {
    let mut got = 0u64;
    let total_words: usize = h.fields.iter().map(|f| f.count).sum();
    let path = src.path().to_path_buf();
    let at = |no: u64, msg: String| crate::Error::Parse { path: path.clone(), location: format!("line {no}"), msg };
    while got < h.points {
        let Some(line) = src.line()? else {
            let no = src.line_no + 1;
            return Err(src.err_at_line(no, format!("file ends after {got} of {} points", h.points)));
        };
        let no = line.no;
        let Ok(text) = std::str::from_utf8(line.text) else {
            return Err(at(no, "point line is not text".into()));
        };
        if text.trim().is_empty() {
            continue;
        }
        let mut words = text.split_ascii_whitespace();
        for f in &h.fields {
            for _ in 0..f.count {
                let Some(w) = words.next() else {
                    return Err(at(no, format!("{total_words} values expected, the line ends at `{}`", f.name)));
                };
                let v: f64 = match w.parse() {
                    Ok(v) => v,
                    Err(_) if w.eq_ignore_ascii_case("nan") => f64::NAN,
                    Err(_) => return Err(at(no, format!("`{w}` is not a number (field `{}`)", f.name))),
                };
                if f.count == 1 {
                    let bits = match f.ty {
                        b'F' => (v as f32).to_bits(),
                        _ => v as u32,
                    };
                    acc.set(f.role, v, bits);
                }
            }
        }
        if words.next().is_some() {
            return Err(at(no, format!("more than the {total_words} values the header declares")));
        }
        acc.end_point();
        got += 1;
    }
    while let Some(line) = src.line()? {
        if !line.text.iter().all(|b| b.is_ascii_whitespace()) {
            let no = line.no;
            warnings.push(format!("data after the {} declared points (from line {no}) ignored", h.points));
            break;
        }
    }
    Ok(())
}

fn read_binary(src: &mut Source, h: &Header, acc: &mut Acc) -> Result<()> {
    let rec = h.record;
    let batch = ((1usize << 20) / rec.max(1)).max(1);
    let mut left = h.points as usize;
    while left > 0 {
        let k = left.min(batch);
        let at = src.pos();
        let buf = src.fill(k * rec)?;
        if buf.len() < k * rec {
            return Err(src.err_at_byte(at, "file ends inside the point data"));
        }
        for r in buf[..k * rec].chunks_exact(rec) {
            for f in &h.fields {
                if f.count == 1 && f.role != Role::Skip {
                    let (v, bits) = decode(&r[f.offset..f.offset + f.size], f.ty);
                    acc.set(f.role, v, bits);
                }
            }
            acc.end_point();
        }
        src.consume(k * rec);
        left -= k;
    }
    Ok(())
}

fn read_compressed(src: &mut Source, h: &Header, acc: &mut Acc) -> Result<()> {
    let at = src.pos();
    let head = src.fill(8)?;
    if head.len() < 8 {
        return Err(src.err_at_byte(at, "file ends before the compressed block sizes"));
    }
    let csize = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as u64;
    let usize_ = u32::from_le_bytes([head[4], head[5], head[6], head[7]]) as u64;
    src.consume(8);
    let need = h.points.saturating_mul(h.record as u64);
    if usize_ != need {
        return Err(src.err_at_byte(
            at,
            format!("uncompressed size {usize_} differs from POINTS {} × {} bytes = {need}", h.points, h.record),
        ));
    }
    let remaining = src.len.saturating_sub(at + 8);
    if csize > remaining {
        return Err(src.err_at_byte(at, format!("compressed size {csize} exceeds the {remaining} bytes left")));
    }
    if usize_ > csize.saturating_mul(lzf::MAX_RATIO) {
        return Err(src.err_at_byte(at, format!("{usize_} bytes cannot come from {csize} compressed LZF bytes")));
    }
    let input = src.fill(csize as usize)?;
    if (input.len() as u64) < csize {
        return Err(src.err_at_byte(at + 8, "file ends inside the compressed block"));
    }
    let mut out = vec![0u8; usize_ as usize];
    lzf::decompress(&input[..csize as usize], &mut out)
        .map_err(|m| src.err_at_byte(at + 8, format!("LZF data corrupt: {m}")))?;
    src.consume(csize as usize);
    // Decompressed data is field-major: all values of field 0, then of field 1, ...
    let n = h.points as usize;
    let used: Vec<&Field> = h.fields.iter().filter(|f| f.count == 1 && f.role != Role::Skip).collect();
    for i in 0..n {
        for f in &used {
            let o = n * f.offset + i * f.size;
            let (v, bits) = decode(&out[o..o + f.size], f.ty);
            acc.set(f.role, v, bits);
        }
        acc.end_point();
    }
    Ok(())
}
