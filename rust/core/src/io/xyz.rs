//! Delimited text clouds (XYZ, ASC, TXT, CSV): one point per line.
//!
//! Reading: lines starting with `#` or `//` are comments, blank lines are skipped. The delimiter
//! is detected on the first data line (`;`, else `,`, else tab or spaces; runs of spaces and tabs
//! count as one). A first line whose fields are not all numbers is a header naming the columns
//! (`x y z nx ny nz r g b intensity`, also `red green blue`, `i`, any case, other names kept as
//! scalars); a comment line just before the data is taken as the header when it has as many names
//! as the data has columns. Without a header the layout follows the column count:
//!
//! | columns | layout |
//! |---|---|
//! | 3 | x y z |
//! | 4 | x y z i |
//! | 6 | x y z + (r g b if all integers 0–255, some > 1; else nx ny nz if unit length; else scalars) |
//! | 7 | as 6, then i |
//! | 9 | x y z nx ny nz r g b |
//! | 10 | x y z nx ny nz r g b i |
//! | other | x y z, then scalars `c3`, `c4`, ... (with a warning) |
//!
//! [`XyzReadParams`] overrides the delimiter, header handling and layout. Every data line must
//! have as many fields as the first one (or, with an explicit layout, at least as many as it
//! names).
use std::io::Write;
use std::path::Path;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::source::Source;
use crate::cloud::PointCloud;
use crate::{Error, Result};

/// Field separator of a text cloud.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Delimiter {
    /// Runs of spaces and/or tabs.
    Whitespace,
    /// Tab (runs of spaces and tabs also accepted when reading).
    Tab,
    /// Comma (spaces around fields are trimmed).
    Comma,
    /// Semicolon (spaces around fields are trimmed).
    Semicolon,
}

impl Delimiter {
    fn char(self) -> char {
        match self {
            Delimiter::Whitespace => ' ',
            Delimiter::Tab => '\t',
            Delimiter::Comma => ',',
            Delimiter::Semicolon => ';',
        }
    }
}

/// Meaning of one text column.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum XyzField {
    /// X coordinate.
    X,
    /// Y coordinate.
    Y,
    /// Z coordinate.
    Z,
    /// Normal X.
    Nx,
    /// Normal Y.
    Ny,
    /// Normal Z.
    Nz,
    /// Red, 0–255 (read as 0–1 if every colour value is at most 1 and some are fractional).
    R,
    /// Green, as [`XyzField::R`].
    G,
    /// Blue, as [`XyzField::R`].
    B,
    /// Intensity.
    Intensity,
    /// A named scalar.
    Scalar(String),
    /// Ignored column.
    Skip,
}

/// Text reading options; every `None` means "detect".
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct XyzReadParams {
    /// Field separator (default: detected on the first data line).
    pub delimiter: Option<Delimiter>,
    /// Column meanings (default: from the header, else from the column count).
    pub columns: Option<Vec<XyzField>>,
    /// Lines skipped before anything else is looked at (default 0).
    pub skip_lines: usize,
    /// Whether the first non-comment line is a header (default: detected).
    pub header: Option<bool>,
}

/// Text writing options.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct XyzWriteParams {
    /// Separator (default: comma for `.csv`, space otherwise).
    pub delimiter: Option<Delimiter>,
    /// Write a header line with the column names (default: for `.csv`, or when the cloud has
    /// named scalars, so that a re-read keeps the names).
    pub header: Option<bool>,
    /// Digits after the decimal point for coordinates and normals (default: shortest text that
    /// reads back to the same `f64`).
    pub decimals: Option<usize>,
}

fn field_from_name(name: &str) -> XyzField {
    match name.to_ascii_lowercase().as_str() {
        "x" => XyzField::X,
        "y" => XyzField::Y,
        "z" => XyzField::Z,
        "nx" | "normal_x" => XyzField::Nx,
        "ny" | "normal_y" => XyzField::Ny,
        "nz" | "normal_z" => XyzField::Nz,
        "r" | "red" => XyzField::R,
        "g" | "green" => XyzField::G,
        "b" | "blue" => XyzField::B,
        "i" | "intensity" | "scalar_intensity" => XyzField::Intensity,
        _ => XyzField::Scalar(name.to_string()),
    }
}

fn detect_delimiter(line: &str) -> Delimiter {
    if line.contains(';') {
        Delimiter::Semicolon
    } else if line.contains(',') {
        Delimiter::Comma
    } else if line.contains('\t') {
        Delimiter::Tab
    } else {
        Delimiter::Whitespace
    }
}

/// Calls `f` on each field of `line`.
fn for_each_field<'a>(line: &'a str, d: Delimiter, mut f: impl FnMut(&'a str)) {
    match d {
        Delimiter::Whitespace | Delimiter::Tab => line.split_ascii_whitespace().for_each(f),
        Delimiter::Comma | Delimiter::Semicolon => {
            let t = line.trim();
            // A trailing separator (common in exported CSV) does not make an extra column.
            let t = t.strip_suffix(d.char()).unwrap_or(t);
            t.split(d.char()).for_each(|x| f(x.trim()));
        }
    }
}

/// The fields of `line` (used for the first lines only).
fn split(line: &str, d: Delimiter) -> Vec<&str> {
    let mut out = Vec::new();
    for_each_field(line, d, |t| out.push(t));
    out
}

fn is_comment(line: &str) -> Option<&str> {
    let t = line.trim_start();
    t.strip_prefix("//").or_else(|| t.strip_prefix('#'))
}

/// Reads a text cloud into a raw cloud (source units, unshifted) plus warnings.
pub(crate) fn read_xyz(path: &Path, params: &XyzReadParams) -> Result<(PointCloud, Vec<String>)> {
    let mut src = Source::open(path)?;
    if src.len == 0 {
        return Err(src.err_at_byte(0, "empty file"));
    }
    let perr =
        |line: u64, msg: String| Error::Parse { path: path.to_path_buf(), location: format!("line {line}"), msg };
    let mut warnings = Vec::new();
    let mut delim = params.delimiter;
    let mut names: Option<Vec<String>> = None;
    let mut last_comment: Option<(u64, String)> = None;
    let mut ncols = 0usize;
    // Column-major values; meanings are assigned once all rows are in (the 6-column layout
    // decision looks at every row).
    let mut cols: Vec<Vec<f64>> = Vec::new();
    let mut first_data = true;
    let mut extra_warned = false;
    let mut header_line = 1;
    let mut used = 0usize;
    while let Some(l) = src.line()? {
        let (raw, n, remaining) = (l.text, l.no, l.remaining);
        if (n as usize) <= params.skip_lines {
            continue;
        }
        if raw.contains(&0) {
            return Err(perr(n, "binary data (NUL byte) in a text file".into()));
        }
        let line = std::str::from_utf8(raw).map_err(|_| perr(n, "not UTF-8 text".into()))?;
        // A UTF-8 byte-order mark (Windows editors) is not part of the first value or name.
        let line = if n == 1 { line.strip_prefix('\u{feff}').unwrap_or(line) } else { line };
        if line.trim().is_empty() {
            continue;
        }
        if let Some(c) = is_comment(line) {
            if first_data {
                last_comment = Some((n, c.to_string()));
            }
            continue;
        }
        let d = *delim.get_or_insert_with(|| detect_delimiter(line));
        if first_data {
            first_data = false;
            let toks = split(line, d);
            let numeric = toks.iter().all(|t| t.parse::<f64>().is_ok());
            if params.header.unwrap_or(!numeric) {
                names = Some(toks.iter().map(|s| s.to_string()).collect());
                header_line = n;
                continue;
            }
            if let Some((cn, c)) = last_comment.take() {
                let ct = split(&c, d);
                if params.header.is_none() && ct.len() == toks.len() && ct.iter().all(|t| t.parse::<f64>().is_err()) {
                    names = Some(ct.iter().map(|s| s.to_string()).collect());
                    header_line = cn;
                }
            }
        }
        if ncols == 0 {
            ncols = split(line, d).len();
            let need = params.columns.as_ref().map_or(3, |c| c.len());
            if let Some(h) = &names {
                if h.len() != ncols && params.columns.is_none() {
                    let msg =
                        format!("the header (line {header_line}) names {} columns but this line has {ncols}", h.len());
                    return Err(perr(n, msg));
                }
            }
            if ncols < need {
                return Err(perr(n, format!("{ncols} fields, need at least {need}")));
            }
            let cap = (remaining / (2 * ncols as u64)).min(1 << 24) as usize + 1;
            // With an explicit layout, columns past it are not parsed.
            used = params.columns.as_ref().map_or(ncols, |c| c.len());
            cols = (0..used).map(|_| Vec::with_capacity(cap)).collect();
        }
        let mut k = 0;
        let mut bad = None;
        for_each_field(line, d, |t| {
            if k < used && bad.is_none() {
                match t.parse::<f64>() {
                    Ok(v) => cols[k].push(v),
                    Err(_) => bad = Some(t.chars().take(40).collect::<String>()),
                }
            }
            k += 1;
        });
        if let Some(t) = bad {
            return Err(perr(n, format!("`{t}` is not a number")));
        }
        let explicit = params.columns.is_some();
        if (explicit && k < used) || (!explicit && k != ncols) {
            let expected = if explicit {
                format!("at least {used} (the given layout)")
            } else {
                format!("{ncols} as on the first data line")
            };
            return Err(perr(n, format!("{k} fields, expected {expected}")));
        }
        if k > used && !extra_warned {
            warnings.push(format!("line {n}: extra fields after the {used} of the given layout ignored"));
            extra_warned = true;
        }
    }
    if ncols == 0 {
        return Ok((PointCloud::new(Vec::new()), warnings));
    }
    let layout = match (&params.columns, &names) {
        (Some(c), _) => c.clone(),
        (None, Some(h)) => h.iter().map(|s| field_from_name(s)).collect(),
        (None, None) => guess_layout(&cols, &mut warnings),
    };
    let cloud = assemble(cols, &layout).map_err(|m| perr(header_line, m))?;
    Ok((cloud, warnings))
}

fn all_bytes(cols: &[Vec<f64>]) -> bool {
    let mut big = false;
    let ok = cols.iter().flatten().all(|&v| {
        big |= v > 1.0;
        (0.0..=255.0).contains(&v) && v.fract() == 0.0
    });
    ok && big
}

fn unit_length(cols: &[Vec<f64>]) -> bool {
    (0..cols[0].len()).all(|i| {
        let l2 = cols[0][i].powi(2) + cols[1][i].powi(2) + cols[2][i].powi(2);
        (l2 - 1.0).abs() < 0.02 || l2 == 0.0
    })
}

/// Column meanings from the column count alone (see the module table).
fn guess_layout(cols: &[Vec<f64>], warnings: &mut Vec<String>) -> Vec<XyzField> {
    use XyzField::*;
    let xyz = vec![X, Y, Z];
    let n = cols.len();
    let three = |w: &mut Vec<String>| {
        if all_bytes(&cols[3..6]) {
            vec![R, G, B]
        } else if unit_length(&cols[3..6]) {
            vec![Nx, Ny, Nz]
        } else {
            w.push("columns 4-6 are neither colours nor unit normals: kept as scalars c3..c5".into());
            vec![Scalar("c3".into()), Scalar("c4".into()), Scalar("c5".into())]
        }
    };
    let mut out = xyz;
    match n {
        3 => {}
        4 => out.push(Intensity),
        6 => out.extend(three(warnings)),
        7 => {
            out.extend(three(warnings));
            out.push(Intensity);
        }
        9 | 10 => {
            out.extend([Nx, Ny, Nz, R, G, B]);
            if n == 10 {
                out.push(Intensity);
            }
        }
        _ => {
            warnings.push(format!("{n} columns: no standard layout, columns after z kept as scalars c3.."));
            out.extend((3..n).map(|k| Scalar(format!("c{k}"))));
        }
    }
    out
}

/// Builds the cloud from columns and their meanings; `Err` holds the message.
fn assemble(mut cols: Vec<Vec<f64>>, layout: &[XyzField]) -> std::result::Result<PointCloud, String> {
    use XyzField::*;
    let pos = |f: &XyzField| layout.iter().position(|g| g == f);
    let (Some(ix), Some(iy), Some(iz)) = (pos(&X), pos(&Y), pos(&Z)) else {
        return Err(format!("the column layout {layout:?} lacks x, y or z"));
    };
    for (k, f) in layout.iter().enumerate() {
        if *f != Skip && !matches!(f, Scalar(_)) && pos(f) != Some(k) {
            return Err(format!("column {f:?} appears twice in the layout"));
        }
    }
    let n = cols[0].len();
    let take = |cols: &mut Vec<Vec<f64>>, k: usize| std::mem::take(&mut cols[k]);
    let (x, y, z) = (take(&mut cols, ix), take(&mut cols, iy), take(&mut cols, iz));
    let points = (0..n).map(|i| Point3::new(x[i], y[i], z[i])).collect();
    drop((x, y, z));
    let mut c = PointCloud::new(points);
    if let (Some(a), Some(b), Some(d)) = (pos(&Nx), pos(&Ny), pos(&Nz)) {
        let (a, b, d) = (take(&mut cols, a), take(&mut cols, b), take(&mut cols, d));
        c.normals = Some((0..n).map(|i| Vector3::new(a[i], b[i], d[i])).collect());
    } else if pos(&Nx).or(pos(&Ny)).or(pos(&Nz)).is_some() {
        return Err("the layout names some but not all of nx, ny, nz".into());
    }
    if let (Some(r), Some(g), Some(b)) = (pos(&R), pos(&G), pos(&B)) {
        let rgb = [take(&mut cols, r), take(&mut cols, g), take(&mut cols, b)];
        // 0–1 floats when every value is at most 1 and some are fractional; else 0–255.
        let max = rgb.iter().flatten().fold(0.0f64, |m, &v| m.max(v));
        let fractional = rgb.iter().flatten().any(|v| v.fract() != 0.0);
        let k = if max <= 1.0 && fractional { 255.0 } else { 1.0 };
        let to8 = |v: f64| (v * k).round().clamp(0.0, 255.0) as u8;
        c.colors = Some((0..n).map(|i| [to8(rgb[0][i]), to8(rgb[1][i]), to8(rgb[2][i])]).collect());
    } else if pos(&R).or(pos(&G)).or(pos(&B)).is_some() {
        return Err("the layout names some but not all of r, g, b".into());
    }
    if let Some(k) = pos(&Intensity) {
        c.intensity = Some(cols[k].iter().map(|&v| v as f32).collect());
    }
    for (k, f) in layout.iter().enumerate() {
        if let (Scalar(name), Some(col)) = (f, cols.get_mut(k)) {
            c.scalars.push((name.clone(), std::mem::take(col)));
        }
    }
    Ok(c)
}

/// Writes `cloud` as delimited text: `x y z [nx ny nz] [r g b] [intensity] [scalars...]`;
/// coordinates become `(p + shift) / unit` (`unit` = mm per output unit).
pub(crate) fn write_xyz(
    w: &mut dyn Write,
    cloud: &PointCloud,
    shift: Vector3<f64>,
    unit: f64,
    params: &XyzWriteParams,
    path: &Path,
) -> std::io::Result<()> {
    let csv = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let d = params.delimiter.unwrap_or(if csv { Delimiter::Comma } else { Delimiter::Whitespace }).char();
    let header = params.header.unwrap_or(csv || !cloud.scalars.is_empty());
    if header {
        let mut names: Vec<String> = vec!["x".into(), "y".into(), "z".into()];
        if cloud.normals.is_some() {
            names.extend(["nx", "ny", "nz"].map(String::from));
        }
        if cloud.colors.is_some() {
            names.extend(["r", "g", "b"].map(String::from));
        }
        if cloud.intensity.is_some() {
            names.push("intensity".into());
        }
        for (k, (s, _)) in cloud.scalars.iter().enumerate() {
            let clean: String =
                s.chars().map(|c| if c.is_whitespace() || c == ',' || c == ';' { '_' } else { c }).collect();
            // A scalar named like a fixed column, or a number, would be misread: rename it.
            let clash = !matches!(field_from_name(&clean), XyzField::Scalar(_)) || clean.parse::<f64>().is_ok();
            names.push(if clean.is_empty() || clash { format!("scalar_{k}_{clean}") } else { clean });
        }
        writeln!(w, "{}", names.join(&d.to_string()))?;
    }
    let num = |w: &mut dyn Write, v: f64| match params.decimals {
        Some(p) => write!(w, "{v:.p$}"),
        None => write!(w, "{v}"),
    };
    for i in 0..cloud.len() {
        let p = super::source_coords::output_point(&cloud.points[i], &shift, unit);
        num(w, p[0])?;
        for v in [p[1], p[2]] {
            write!(w, "{d}")?;
            num(w, v)?;
        }
        if let Some(n) = &cloud.normals {
            for v in n[i].iter() {
                write!(w, "{d}")?;
                num(w, *v)?;
            }
        }
        if let Some(c) = &cloud.colors {
            let [r, g, b] = c[i];
            write!(w, "{d}{r}{d}{g}{d}{b}")?;
        }
        if let Some(v) = &cloud.intensity {
            // Through f64: its shortest text reads back to the same f32 without double rounding.
            write!(w, "{d}{}", v[i] as f64)?;
        }
        for (_, v) in &cloud.scalars {
            write!(w, "{d}{}", v[i])?;
        }
        writeln!(w)?;
    }
    Ok(())
}
