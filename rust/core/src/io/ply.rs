//! Stanford PLY: read ascii / binary little- and big-endian, write binary little-endian.
//!
//! Vertex properties: `x y z` (required); `nx ny nz` or `normal_x normal_y normal_z` become
//! normals; `red green blue` (also `diffuse_*`, `r g b`) become colours (integer types are taken
//! as 0–255, `ushort` as 0–65535, float types as 0–1 unless a value exceeds 1); `intensity` or
//! `scalar_intensity` (any case) becomes intensity; every other scalar property is kept as a named
//! scalar. List properties of the vertex element are skipped with a warning. Elements before the
//! vertex element (faces, range grids, ...) are skipped record by record, lists included; elements
//! after it are not read.
//!
//! Sizes are checked against the file length before anything is allocated: a header that
//! declares more records than the file can hold is a [`crate::Error::Parse`] at the header. Data
//! beyond what the header declares is not read (as other PLY readers do) and is named in a
//! warning. The magic line `ply` may carry trailing whitespace.
//!
//! The writer stores coordinates and normals as `double` (so a round trip is bit-exact),
//! colours as `uchar`, intensity as `float` and scalars as `double`, and records the source unit
//! and the stations with their poses in `comment asbuilt ...` lines (see [`ply_meta`](super::ply_meta)),
//! which the reader honours.
use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};

use super::finish::Raw;
use super::ply_header::{parse_header, Element, Encoding, Header, Kind, ScalarType};
use super::source::Source;
use crate::cloud::{PointCloud, SourceUnits};
use crate::{Error, Result};

/// How a colour property's values map to 0–255.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ColorScale {
    Byte,
    Short,
    Float,
}

/// What the reader does with each vertex property value.
#[derive(Debug, Default)]
struct Plan {
    xyz: [usize; 3],
    normals: Option<[usize; 3]>,
    colors: Option<([usize; 3], ColorScale)>,
    intensity: Option<usize>,
    scalars: Vec<(String, usize)>,
    /// Property indices whose value is decoded (the rest are skipped).
    used: Vec<bool>,
}

fn find(e: &Element, names: &[&str]) -> Option<usize> {
    e.props.iter().position(|p| matches!(p.kind, Kind::Scalar(_)) && names.contains(&p.name.as_str()))
}

fn plan_vertex(e: &Element, src: &Source, warnings: &mut Vec<String>) -> Result<Plan> {
    let n = e.props.len();
    let mut taken = vec![false; n];
    let mut plan = Plan { used: vec![false; n], ..Default::default() };
    for (k, c) in ["x", "y", "z"].iter().enumerate() {
        match find(e, &[c]) {
            Some(i) => {
                plan.xyz[k] = i;
                taken[i] = true;
            }
            None => {
                return Err(src.err_at_line(e.line, format!("element `vertex` has no scalar property `{c}`")));
            }
        }
    }
    let triple = |a: [&[&str]; 3]| -> Option<[usize; 3]> { Some([find(e, a[0])?, find(e, a[1])?, find(e, a[2])?]) };
    if let Some(ix) = triple([&["nx", "normal_x"], &["ny", "normal_y"], &["nz", "normal_z"]]) {
        ix.iter().for_each(|&i| taken[i] = true);
        plan.normals = Some(ix);
    }
    if let Some(ix) =
        triple([&["red", "diffuse_red", "r"], &["green", "diffuse_green", "g"], &["blue", "diffuse_blue", "b"]])
    {
        let types: Vec<ScalarType> = ix
            .iter()
            .map(|&i| match e.props[i].kind {
                Kind::Scalar(t) => t,
                Kind::List { item, .. } => item,
            })
            .collect();
        let scale = if types.iter().any(|t| t.is_float()) {
            ColorScale::Float
        } else if types.iter().any(|t| t.size() > 1) {
            ColorScale::Short
        } else {
            ColorScale::Byte
        };
        ix.iter().for_each(|&i| taken[i] = true);
        plan.colors = Some((ix, scale));
    }
    for (i, p) in e.props.iter().enumerate() {
        if taken[i] {
            continue;
        }
        match p.kind {
            Kind::List { .. } => warnings.push(format!("vertex list property `{}` ignored", p.name)),
            Kind::Scalar(_) => {
                let lower = p.name.to_ascii_lowercase();
                if plan.intensity.is_none() && (lower == "intensity" || lower == "scalar_intensity") {
                    plan.intensity = Some(i);
                } else {
                    plan.scalars.push((p.name.clone(), i));
                }
                taken[i] = true;
            }
        }
    }
    for (i, p) in e.props.iter().enumerate() {
        plan.used[i] = taken[i] && matches!(p.kind, Kind::Scalar(_));
    }
    Ok(plan)
}

/// Per-point output columns.
struct Acc {
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    colors: Vec<[u8; 3]>,
    colors_f: Vec<[f64; 3]>,
    intensity: Vec<f32>,
    scalars: Vec<Vec<f64>>,
}

impl Acc {
    fn new(plan: &Plan, cap: usize) -> Acc {
        let opt = |on: bool| if on { cap } else { 0 };
        let float_colors = matches!(plan.colors, Some((_, ColorScale::Float)));
        Acc {
            points: Vec::with_capacity(cap),
            normals: Vec::with_capacity(opt(plan.normals.is_some())),
            colors: Vec::with_capacity(opt(plan.colors.is_some() && !float_colors)),
            colors_f: Vec::with_capacity(opt(float_colors)),
            intensity: Vec::with_capacity(opt(plan.intensity.is_some())),
            scalars: plan.scalars.iter().map(|_| Vec::with_capacity(cap)).collect(),
        }
    }

    #[inline]
    fn push(&mut self, plan: &Plan, v: &[f64]) {
        let [x, y, z] = plan.xyz;
        self.points.push(Point3::new(v[x], v[y], v[z]));
        if let Some([a, b, c]) = plan.normals {
            self.normals.push(Vector3::new(v[a], v[b], v[c]));
        }
        if let Some(([r, g, b], scale)) = plan.colors {
            match scale {
                ColorScale::Byte => self.colors.push([v[r] as u8, v[g] as u8, v[b] as u8]),
                ColorScale::Short => {
                    self.colors.push([(v[r] / 257.0) as u8, (v[g] / 257.0) as u8, (v[b] / 257.0) as u8])
                }
                ColorScale::Float => self.colors_f.push([v[r], v[g], v[b]]),
            }
        }
        if let Some(i) = plan.intensity {
            self.intensity.push(v[i] as f32);
        }
        for (col, &(_, i)) in self.scalars.iter_mut().zip(&plan.scalars) {
            col.push(v[i]);
        }
    }

    fn into_cloud(self, plan: Plan) -> PointCloud {
        let mut c = PointCloud::new(self.points);
        c.normals = plan.normals.map(|_| self.normals);
        c.colors = match plan.colors {
            None => None,
            Some((_, ColorScale::Float)) => {
                // 0–1 unless some value says the writer used 0–255 in a float type.
                let max = self.colors_f.iter().flatten().fold(0.0f64, |m, &v| m.max(v));
                let k = if max > 1.0 { 1.0 } else { 255.0 };
                Some(self.colors_f.iter().map(|c| c.map(|v| (v * k).round() as u8)).collect())
            }
            Some(_) => Some(self.colors),
        };
        c.intensity = plan.intensity.map(|_| self.intensity);
        c.scalars = plan.scalars.into_iter().map(|(n, _)| n).zip(self.scalars).collect();
        c
    }
}

/// Reads a PLY file into a raw cloud (source units, unshifted) plus warnings.
pub(crate) fn read_ply(path: &Path) -> Result<Raw> {
    let mut src = Source::open(path)?;
    let header = parse_header(&mut src)?;
    let mut warnings = Vec::new();
    let Some(vi) = header.elements.iter().position(|e| e.name == "vertex") else {
        return Err(src.err_at_line(header.lines, "header declares no `vertex` element"));
    };
    check_sizes(&src, &header, vi, &mut warnings)?;
    for e in &header.elements[..vi] {
        read_element(&mut src, &header, e, None)?;
    }
    let e = &header.elements[vi];
    let plan = plan_vertex(e, &src, &mut warnings)?;
    // Binary: check_sizes proved the file holds `count` records. Text records vary in length,
    // so there the vectors grow as lines arrive beyond a modest reserve.
    let cap = match header.encoding {
        Encoding::Ascii => e.count.min(1 << 20),
        _ => e.count,
    };
    let cap = usize::try_from(cap).map_err(|_| src.err_at_line(e.line, "vertex count too large"))?;
    let mut acc = Acc::new(&plan, cap);
    read_element(&mut src, &header, e, Some((&plan, &mut acc)))?;
    check_trailing(&mut src, &header, vi, &mut warnings)?;
    let mut cloud = acc.into_cloud(plan);
    let (units, stations) = super::ply_meta::parse(&header.comments, cloud.len(), &mut warnings);
    let keep_stations = !stations.is_empty();
    if keep_stations {
        cloud.stations = stations;
    }
    // Binary float coordinates are quantised in the file; text ones are parsed in full.
    let float32 = header.encoding != Encoding::Ascii
        && e.props.iter().filter(|p| ["x", "y", "z"].contains(&p.name.as_str())).any(|p| p.kind == Kind::Scalar(ScalarType::F32));
    Ok(Raw { cloud, warnings, units, keep_stations, records: None, dropped_invalid: 0, float32 })
}

/// Fails if the elements up to the vertex element cannot fit in the file; warns for later ones.
fn check_sizes(src: &Source, h: &Header, vi: usize, warnings: &mut Vec<String>) -> Result<()> {
    let avail = src.len.saturating_sub(h.body_start);
    let mut need: u64 = 0;
    for (i, e) in h.elements.iter().enumerate() {
        let mut min = e.min_record_size(h.encoding).checked_mul(e.count);
        if h.encoding == Encoding::Ascii {
            // The last line may lack its line end.
            min = min.map(|m| m.saturating_sub(1));
        }
        need = min.and_then(|m| need.checked_add(m)).unwrap_or(u64::MAX);
        if need > avail {
            let msg = format!(
                "header declares {} `{}` records, needing at least {} bytes in all, but only {} bytes follow the header",
                e.count,
                e.name,
                if need == u64::MAX { "2^64".to_string() } else { need.to_string() },
                avail
            );
            if i <= vi {
                return Err(src.err_at_line(e.line, msg));
            }
            warnings.push(format!("{msg} (element not read)"));
            return Ok(());
        }
    }
    Ok(())
}

/// After the vertex element: warns when the file holds more than the header declares (a vertex
/// count lower than the data). The declared records are what is read, as other PLY readers do.
/// Text: the lines left against the later elements' counts; binary: the bytes left against the
/// later elements' sizes (not checked when a later element has lists).
fn check_trailing(src: &mut Source, h: &Header, vi: usize, warnings: &mut Vec<String>) -> Result<()> {
    let e = &h.elements[vi];
    let later = &h.elements[vi + 1..];
    let what = format!("data after the {} declared `{}` records", e.count, e.name);
    if h.encoding == Encoding::Ascii {
        let expected: u64 = later.iter().map(|l| l.count).sum();
        let (mut lines, mut first) = (0u64, None);
        while let Some(l) = src.line()? {
            if !l.text.iter().all(|b| b.is_ascii_whitespace()) {
                lines += 1;
                first.get_or_insert(l.no);
            }
        }
        if lines > expected {
            let extra = lines - expected;
            let from = if later.is_empty() { format!(" (from line {})", first.unwrap_or(0)) } else { String::new() };
            let s = if extra == 1 { "" } else { "s" };
            warnings.push(format!("{what}: {extra} more line{s}{from} not read"));
        }
        return Ok(());
    }
    let sizes: Option<Vec<u64>> = later.iter().map(|l| l.fixed_size().map(|r| r as u64 * l.count)).collect();
    let Some(sizes) = sizes else {
        return Ok(());
    };
    let expected = sizes.iter().fold(0u64, |a, &b| a.saturating_add(b));
    let left = src.len.saturating_sub(src.pos());
    if left > expected {
        let extra = left - expected;
        let records = e.fixed_size().map(|r| extra / r.max(1) as u64).unwrap_or(0);
        let worth = if records > 0 { format!(" ({records} more records' worth)") } else { String::new() };
        warnings.push(format!("{what}: {extra} bytes{worth} not read"));
    }
    Ok(())
}

/// Reads (`out` given) or skips one element.
fn read_element(src: &mut Source, h: &Header, e: &Element, out: Option<(&Plan, &mut Acc)>) -> Result<()> {
    match (h.encoding, e.fixed_size()) {
        (Encoding::Ascii, _) => read_ascii(src, e, out),
        (_, Some(r)) if out.is_none() => {
            let at = src.pos();
            let total = (r as u64).saturating_mul(e.count);
            if src.skip(total)? {
                Ok(())
            } else {
                Err(src.err_at_byte(at, format!("file ends inside element `{}`", e.name)))
            }
        }
        (Encoding::BinaryLe, Some(r)) => read_fixed::<false>(src, e, r, out),
        (Encoding::BinaryBe, Some(r)) => read_fixed::<true>(src, e, r, out),
        (Encoding::BinaryLe, None) => read_variable::<false>(src, e, out),
        (Encoding::BinaryBe, None) => read_variable::<true>(src, e, out),
    }
}

fn truncated(src: &Source, at: u64, e: &Element, done: u64) -> Error {
    src.err_at_byte(at, format!("file ends inside `{}` record {} of {}", e.name, done + 1, e.count))
}

/// Binary records of fixed size `r`: decoded straight from the buffer, many at a time.
fn read_fixed<const BE: bool>(src: &mut Source, e: &Element, r: usize, out: Option<(&Plan, &mut Acc)>) -> Result<()> {
    let Some((plan, acc)) = out else {
        return Ok(());
    };
    let mut ops = Vec::new();
    let mut off = 0;
    for (i, p) in e.props.iter().enumerate() {
        if let Kind::Scalar(t) = p.kind {
            if plan.used[i] {
                ops.push((off, t, i));
            }
            off += t.size();
        }
    }
    // Decoded a block of records at a time, one property at a time, so the type dispatch sits
    // outside the per-record loop.
    const BLOCK: usize = 1024;
    let np = e.props.len();
    let mut stage = vec![0.0; BLOCK * np];
    let mut done = 0u64;
    while done < e.count {
        let at = src.pos();
        let buf = src.fill(r)?;
        if buf.len() < r {
            return Err(truncated(src, at, e, done));
        }
        let k = ((buf.len() / r) as u64).min(e.count - done) as usize;
        for block in buf[..k * r].chunks(BLOCK * r) {
            let m = block.len() / r;
            for &(o, t, i) in &ops {
                decode_column::<BE>(t, block, r, o, &mut stage[..m * np], np, i);
            }
            for vals in stage[..m * np].chunks_exact(np) {
                acc.push(plan, vals);
            }
        }
        src.consume(k * r);
        done += k as u64;
    }
    Ok(())
}

/// `stage[j * np + i]` = property at byte `o` of record `j` of `block` (records of `r` bytes).
#[inline(never)]
fn decode_column<const BE: bool>(
    t: ScalarType,
    block: &[u8],
    r: usize,
    o: usize,
    stage: &mut [f64],
    np: usize,
    i: usize,
) {
    macro_rules! col {
        ($ty:ty, $n:literal) => {
            for (rec, out) in block.chunks_exact(r).zip(stage.chunks_exact_mut(np)) {
                let mut a = [0u8; $n];
                a.copy_from_slice(&rec[o..o + $n]);
                out[i] = (if BE { <$ty>::from_be_bytes(a) } else { <$ty>::from_le_bytes(a) }) as f64;
            }
        };
    }
    match t {
        ScalarType::I8 => col!(i8, 1),
        ScalarType::U8 => col!(u8, 1),
        ScalarType::I16 => col!(i16, 2),
        ScalarType::U16 => col!(u16, 2),
        ScalarType::I32 => col!(i32, 4),
        ScalarType::U32 => col!(u32, 4),
        ScalarType::F32 => col!(f32, 4),
        ScalarType::F64 => col!(f64, 8),
    }
}

/// Binary records with list properties: one property at a time.
fn read_variable<const BE: bool>(src: &mut Source, e: &Element, mut out: Option<(&Plan, &mut Acc)>) -> Result<()> {
    let mut vals = vec![0.0; e.props.len()];
    for done in 0..e.count {
        for (i, p) in e.props.iter().enumerate() {
            let at = src.pos();
            let t = match p.kind {
                Kind::Scalar(t) | Kind::List { count: t, .. } => t,
            };
            let b = src.fill(t.size())?;
            if b.len() < t.size() {
                return Err(truncated(src, at, e, done));
            }
            let v = t.get::<BE>(b);
            src.consume(t.size());
            vals[i] = v;
            if let Kind::List { item, .. } = p.kind {
                if v < 0.0 {
                    return Err(src.err_at_byte(at, format!("negative list length {v} in `{}.{}`", e.name, p.name)));
                }
                if !src.skip(v as u64 * item.size() as u64)? {
                    return Err(truncated(src, at, e, done));
                }
            }
        }
        if let Some((plan, acc)) = out.as_mut() {
            acc.push(plan, &vals);
        }
    }
    Ok(())
}

fn line_err(path: &Path, line: u64, msg: String) -> Error {
    Error::Parse { path: path.to_path_buf(), location: format!("line {line}"), msg }
}

/// ASCII records, one per line (blank lines are ignored).
fn read_ascii(src: &mut Source, e: &Element, mut out: Option<(&Plan, &mut Acc)>) -> Result<()> {
    let path: PathBuf = src.path().to_path_buf();
    let mut vals = vec![0.0; e.props.len()];
    let mut done = 0u64;
    while done < e.count {
        let last = src.line_no;
        let Some(line) = src.line()? else {
            let msg = format!("file ends after {done} of {} `{}` records", e.count, e.name);
            return Err(line_err(&path, last, msg));
        };
        let (raw, n) = (line.text, line.no);
        if raw.iter().all(|b| b.is_ascii_whitespace()) {
            continue;
        }
        done += 1;
        let Some((plan, acc)) = out.as_mut() else {
            continue;
        };
        let text = std::str::from_utf8(raw).map_err(|_| line_err(&path, n, "not text".into()))?;
        let mut toks = text.split_ascii_whitespace();
        for (i, p) in e.props.iter().enumerate() {
            let missing = || line_err(&path, n, format!("line ends before property `{}` of `{}`", p.name, e.name));
            let tok = toks.next().ok_or_else(missing)?;
            let v: f64 = tok
                .parse()
                .map_err(|_| line_err(&path, n, format!("`{tok}` is not a number (property `{}`)", p.name)))?;
            vals[i] = v;
            if let Kind::List { .. } = p.kind {
                if v < 0.0 || v.fract() != 0.0 {
                    return Err(line_err(&path, n, format!("bad list length `{tok}` (property `{}`)", p.name)));
                }
                for _ in 0..v as u64 {
                    toks.next().ok_or_else(missing)?;
                }
            }
        }
        if let Some(extra) = toks.next() {
            return Err(line_err(&path, n, format!("unexpected value `{extra}` after the last `{}` property", e.name)));
        }
        acc.push(plan, &vals);
    }
    Ok(())
}

/// Property names for the written file: unique, no whitespace, not clashing with fixed names.
fn scalar_names(cloud: &PointCloud) -> Vec<String> {
    const FIXED: [&str; 10] = ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "intensity"];
    let mut out: Vec<String> = Vec::new();
    for (k, (name, _)) in cloud.scalars.iter().enumerate() {
        let mut s: String = name.chars().map(|c| if c.is_whitespace() || c.is_control() { '_' } else { c }).collect();
        if s.is_empty() {
            s = format!("scalar_{k}");
        }
        let lower = s.to_ascii_lowercase();
        if FIXED.contains(&s.as_str()) || lower == "intensity" || lower == "scalar_intensity" {
            s = format!("asbuilt_{s}");
        }
        let base = s.clone();
        let mut j = 2;
        while out.contains(&s) {
            s = format!("{base}_{j}");
            j += 1;
        }
        out.push(s);
    }
    out
}

/// Writes `cloud` as binary little-endian PLY; coordinates become `(p + shift) / unit`
/// (`unit` = mm per output unit).
pub(crate) fn write_ply(
    w: &mut dyn Write,
    cloud: &PointCloud,
    shift: Vector3<f64>,
    units: SourceUnits,
) -> std::io::Result<()> {
    let names = scalar_names(cloud);
    let unit = units.to_mm();
    let mut h = String::from("ply\nformat binary_little_endian 1.0\ncomment written by AsBuilt\n");
    h += &super::ply_meta::comments(cloud, &shift, units);
    h += &format!("element vertex {}\n", cloud.len());
    h += "property double x\nproperty double y\nproperty double z\n";
    if cloud.normals.is_some() {
        h += "property double nx\nproperty double ny\nproperty double nz\n";
    }
    if cloud.colors.is_some() {
        h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    }
    if cloud.intensity.is_some() {
        h += "property float intensity\n";
    }
    for n in &names {
        h += &format!("property double {n}\n");
    }
    h += "end_header\n";
    w.write_all(h.as_bytes())?;
    // Records are assembled in a local block so the (dynamic) writer sees few large writes.
    let mut block: Vec<u8> = Vec::with_capacity(1 << 16);
    for i in 0..cloud.len() {
        let p = super::source_coords::output_point(&cloud.points[i], &shift, unit);
        for c in p {
            block.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(n) = &cloud.normals {
            for c in n[i].iter() {
                block.extend_from_slice(&c.to_le_bytes());
            }
        }
        if let Some(c) = &cloud.colors {
            block.extend_from_slice(&c[i]);
        }
        if let Some(v) = &cloud.intensity {
            block.extend_from_slice(&v[i].to_le_bytes());
        }
        for (_, v) in &cloud.scalars {
            block.extend_from_slice(&v[i].to_le_bytes());
        }
        if block.len() >= (1 << 16) - 1024 {
            w.write_all(&block)?;
            block.clear();
        }
    }
    w.write_all(&block)?;
    Ok(())
}
