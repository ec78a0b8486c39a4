//! ASPRS LAS 1.0–1.4 and LAZ (read), through the `las` crate (with its `laz` feature).
//!
//! Coordinates have the header's scale and offset applied (by `las`). Intensity (u16) becomes
//! intensity; `classification`, `return_number`, `number_of_returns` and, where the point format
//! has it, `gps_time` are kept as named scalars; RGB becomes colour (16-bit values scaled to
//! 8 bits, unless every value is ≤ 255, as some writers store 8-bit colour).
//!
//! Units come from the coordinate system: the GeoTIFF `ProjLinearUnitsGeoKey` (3076: 9001 metre,
//! 9002 foot, 9003 US survey foot) or the first linear `UNIT`/`LENGTHUNIT` of a WKT CRS. A file
//! without a CRS (such as the classic `simple.las`) takes [`ReadParams::units`](super::ReadParams::units),
//! and when that is unknown too, metres are assumed with a warning. Survey coordinates are large,
//! so the automatic global shift normally applies.
//!
//! Before the `las` crate sees the file, the header is checked against the file length: the
//! point data of an uncompressed file must fit, a LAZ file may not claim more than
//! [`MAX_LAZ_POINTS_PER_BYTE`] points per byte, and an extended VLR must lie inside the file.
//! Corrupt compressed point data cannot be checked up front (LAZ has no checksums): a panic of
//! the decoder on it is caught and reported with the point it failed on.
//!
//! Header faults that mature readers (laspy, PDAL) get past are handled as they do, with a
//! warning: VLRs that do not end by the offset to the point data are ignored (PDAL's
//! `bad_vlr_count.las`), and records after the declared count are left unread. A scale factor
//! of 0 (or not finite) is refused: every point would sit on the offset. The old pointwise
//! LASzip compressor (1.x, chunk size 0) is shown to `laz` with a fixed chunk size, which it
//! needs to decode such a file without panicking.
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use nalgebra::Point3;

use super::finish::Raw;
use crate::cloud::{PointCloud, SourceUnits};
use crate::{Error, Result};

/// A LAZ file claiming more points than this per byte of file is rejected (real ratios are < 20).
pub const MAX_LAZ_POINTS_PER_BYTE: u64 = 64;
const BATCH: u64 = 1 << 16;

fn perr(path: &Path, location: impl Into<String>, msg: impl std::fmt::Display) -> Error {
    Error::Parse { path: path.to_path_buf(), location: location.into(), msg: msg.to_string() }
}

/// Header facts checked before decoding.
struct Pre {
    points: u64,
    compressed: bool,
    /// Header bytes the decoder sees changed: (file offset, bytes) (a VLR count cut down).
    patches: Vec<(u64, Vec<u8>)>,
    warnings: Vec<String>,
}

/// A reader that shows some bytes of the file changed (the header fields the precheck
/// corrected), so that the `las` crate reads the file as laspy and PDAL do.
struct Patched<R> {
    inner: R,
    pos: u64,
    patches: Vec<(u64, Vec<u8>)>,
}

impl<R: Read> Read for Patched<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(out)?;
        let (start, end) = (self.pos, self.pos + n as u64);
        for (at, bytes) in &self.patches {
            for (k, &b) in bytes.iter().enumerate() {
                let o = at + k as u64;
                if (start..end).contains(&o) {
                    out[(o - start) as usize] = b;
                }
            }
        }
        self.pos = end;
        Ok(n)
    }
}

impl<R: Seek> Seek for Patched<R> {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(to)?;
        Ok(self.pos)
    }
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn le_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Checks the public header block against the file length.
fn precheck(path: &Path, file: &mut File, len: u64) -> Result<Pre> {
    let mut h = vec![0u8; 375.min(len as usize)];
    file.read_exact(&mut h).map_err(|e| Error::io(path, e))?;
    if h.len() < 227 || &h[..4] != b"LASF" {
        let msg = if h.len() >= 4 && &h[..4] == b"LASF" {
            format!("file of {len} bytes is shorter than a LAS header (227 bytes)")
        } else {
            "no `LASF` signature: not a LAS/LAZ file".into()
        };
        return Err(perr(path, "byte 0", msg));
    }
    let (major, minor) = (h[24], h[25]);
    if major != 1 || minor > 4 {
        return Err(perr(path, "byte 24", format!("LAS version {major}.{minor} is not 1.0–1.4")));
    }
    let header_size = le_u16(&h, 94) as u64;
    let offset = le_u32(&h, 96) as u64;
    let format = h[104];
    let record = le_u16(&h, 105) as u64;
    let mut points = le_u32(&h, 107) as u64;
    if minor >= 4 && h.len() >= 375 && header_size >= 375 {
        let n14 = le_u64(&h, 247);
        if n14 != 0 {
            points = n14;
        }
        let (evlr_start, evlr_n) = (le_u64(&h, 235), le_u32(&h, 243));
        if evlr_n > 0 {
            if evlr_start.saturating_add(60) > len {
                return Err(perr(
                    path,
                    "byte 235",
                    format!("first extended VLR at byte {evlr_start} lies past the end ({len} bytes)"),
                ));
            }
            file.seek(SeekFrom::Start(evlr_start + 20)).map_err(|e| Error::io(path, e))?;
            let mut l = [0u8; 8];
            file.read_exact(&mut l).map_err(|e| Error::io(path, e))?;
            let evlr_len = u64::from_le_bytes(l);
            if evlr_start.saturating_add(60).saturating_add(evlr_len) > len {
                return Err(perr(
                    path,
                    format!("byte {}", evlr_start + 20),
                    format!("extended VLR of {evlr_len} bytes does not fit in the file ({len} bytes)"),
                ));
            }
        }
    }
    if offset > len || offset < header_size {
        return Err(perr(path, "byte 96", format!("offset to point data {offset} outside the file ({len} bytes)")));
    }
    // x = offset + scale · X: a scale of 0 puts every point on the offset, silently.
    for (axis, at) in [("x", 131usize), ("y", 139), ("z", 147)] {
        let scale = f64::from_le_bytes(h[at..at + 8].try_into().unwrap_or([0; 8]));
        if scale == 0.0 || !scale.is_finite() {
            return Err(perr(
                path,
                format!("byte {at}"),
                format!("{axis} scale factor is {scale}: every point would have the same {axis} (the offset)"),
            ));
        }
    }
    let mut warnings = Vec::new();
    let mut patches = Vec::new();
    let declared_vlrs = le_u32(&h, 100);
    let (kept, laszip) = vlrs_before_points(file, header_size, offset, declared_vlrs)?;
    if kept < declared_vlrs {
        // As laspy and PDAL: the points start at the offset, whatever the VLR count says.
        let s = if declared_vlrs == 1 { "" } else { "s" };
        warnings.push(format!(
            "the header declares {declared_vlrs} VLR{s}, but only {kept} end before the point data (byte {offset}): \
             the rest ignored, points read from byte {offset}"
        ));
        patches.push((100, kept.to_le_bytes().to_vec()));
    }
    let compressed = format & 0xC0 != 0;
    if compressed {
        if points > len.saturating_mul(MAX_LAZ_POINTS_PER_BYTE) {
            return Err(perr(path, "byte 107", format!("{points} points claimed in a LAZ file of {len} bytes")));
        }
        // LASzip's VLR data: compressor u16, coder u16, version u8 u8 u16, options u32, chunk size u32.
        let mut vlr = [0u8; 16];
        let pointwise = laszip.is_some_and(|at| {
            file.seek(SeekFrom::Start(at)).is_ok() && file.read_exact(&mut vlr).is_ok() && le_u16(&vlr, 0) == 1
        });
        if pointwise {
            // The old pointwise compressor (LASzip 1.x) has no chunks and no chunk table, and
            // writes chunk size 0, which `laz` takes for "variable-size chunks" and then panics
            // on the missing table. Any fixed size reads it right: `laz` treats a pointwise
            // stream as one chunk whatever the size says.
            if le_u32(&vlr, 12) == 0 {
                patches.push((laszip.unwrap_or(0) + 12, 50_000u32.to_le_bytes().to_vec()));
            }
        } else {
            check_chunk_table(path, file, offset, len)?;
        }
    } else {
        let need = offset.saturating_add(points.saturating_mul(record));
        if need > len {
            return Err(perr(
                path,
                "byte 107",
                format!("{points} points × {record} bytes from byte {offset} need {need} bytes; the file has {len}"),
            ));
        }
        // Whole records after the declared ones, before the EVLRs (1.4) or waveform data (1.3):
        // read the declared count, as laspy and PDAL do, and say so.
        let mut end = len;
        if minor >= 3 && h.len() >= 235 {
            let waveform = le_u64(&h, 227);
            if waveform >= need {
                end = end.min(waveform);
            }
        }
        if minor >= 4 && h.len() >= 375 && le_u32(&h, 243) > 0 {
            end = end.min(le_u64(&h, 235).max(need));
        }
        let extra = (end - need) / record.max(1);
        if extra > 0 {
            warnings.push(format!(
                "the header declares {points} points, but {extra} more records ({} bytes) follow them: \
                 read the {points} declared points",
                end - need
            ));
        }
    }
    Ok(Pre { points, compressed, patches, warnings })
}

/// How many of the `declared` VLRs, from byte `header_size`, end by the point data at `offset`,
/// and where the data of the LASzip VLR among them starts.
fn vlrs_before_points(file: &mut File, header_size: u64, offset: u64, declared: u32) -> Result<(u32, Option<u64>)> {
    let mut at = header_size;
    let mut kept = 0;
    let mut laszip = None;
    let mut head = [0u8; 54];
    while kept < declared && at + 54 <= offset {
        if file.seek(SeekFrom::Start(at)).is_err() || file.read_exact(&mut head).is_err() {
            break;
        }
        let end = at + 54 + le_u16(&head, 20) as u64;
        if end > offset {
            break;
        }
        if head[2..18].starts_with(b"laszip encoded") && le_u16(&head, 18) == 22204 {
            laszip = Some(at + 54);
        }
        at = end;
        kept += 1;
    }
    Ok((kept, laszip))
}

/// The LAZ chunk table's entry count must fit in the file: `laz` allocates it up front
/// (found by fuzzing: a count of 2^32 − 1 asked for 37 GB).
fn check_chunk_table(path: &Path, file: &mut File, offset: u64, len: u64) -> Result<()> {
    let mut read_at = |at: u64, buf: &mut [u8]| -> bool {
        at.saturating_add(buf.len() as u64) <= len
            && file.seek(SeekFrom::Start(at)).is_ok()
            && file.read_exact(buf).is_ok()
    };
    let mut b8 = [0u8; 8];
    if !read_at(offset, &mut b8) {
        return Ok(());
    }
    let mut table = i64::from_le_bytes(b8);
    if table == -1 && len >= 8 && read_at(len - 8, &mut b8) {
        table = i64::from_le_bytes(b8);
    }
    if table <= 0 {
        return Ok(());
    }
    if read_at(table as u64, &mut b8) {
        let chunks = u32::from_le_bytes([b8[4], b8[5], b8[6], b8[7]]) as u64;
        if chunks > len {
            return Err(perr(
                path,
                format!("byte {}", table as u64 + 4),
                format!("LAZ chunk table claims {chunks} chunks in a file of {len} bytes"),
            ));
        }
    }
    Ok(())
}

/// Reads a LAS/LAZ file into a raw cloud in its stated (or assumed) unit.
pub(crate) fn read_las(path: &Path, units: SourceUnits) -> Result<Raw> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a directory, not a point-cloud file"),
        ));
    }
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let pre = precheck(path, &mut file, meta.len())?;
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let read = Patched { inner: BufReader::new(file), pos: 0, patches: pre.patches.clone() };
    // NOTE: the decoders are third-party; a panic on hostile input must not reach the caller.
    match catch_unwind(AssertUnwindSafe(|| decode(read, &pre, path, units))) {
        Ok(r) => r,
        Err(_) => Err(perr(path, "point data", "LAS/LAZ decoder failed on malformed data")),
    }
}

fn decode(read: Patched<BufReader<File>>, pre: &Pre, path: &Path, units: SourceUnits) -> Result<Raw> {
    let mut reader = las::Reader::new(read).map_err(|e| perr(path, "header", e))?;
    let header = reader.header().clone();
    let mut warnings = pre.warnings.clone();
    let n = header.number_of_points();
    if n != pre.points {
        warnings.push(format!("header point counts disagree ({} vs {n}); using {n}", pre.points));
    }
    let cap = if pre.compressed { n.min(1 << 22) } else { n } as usize;
    let fmt = *header.point_format();
    let mut points = Vec::with_capacity(cap);
    let mut intensity = Vec::with_capacity(cap);
    let mut class = Vec::with_capacity(cap);
    let mut ret = Vec::with_capacity(cap);
    let mut nret = Vec::with_capacity(cap);
    let mut gps = Vec::with_capacity(if fmt.has_gps_time { cap } else { 0 });
    let mut rgb: Vec<[u16; 3]> = Vec::with_capacity(if fmt.has_color { cap } else { 0 });
    let mut pd = las::PointDataBuilder::new().for_header(&header).build();
    let mut read = 0u64;
    while read < n {
        let want = (n - read).min(BATCH);
        // A decoder panic on corrupt point data (the `laz` arithmetic decoder asserts its
        // symbol range in debug builds: found by fuzzing) is caught here so the error names
        // the point; corrupt compressed data cannot be detected before decoding it.
        let got = match catch_unwind(AssertUnwindSafe(|| reader.fill_points(want, &mut pd))) {
            Ok(r) => r.map_err(|e| perr(path, format!("point {read}"), e))?,
            Err(_) => {
                let at = match failing_point(path, pre, read, read + want) {
                    Some(p) => format!("point {p}"),
                    None => format!("points {read}–{}", read + want - 1),
                };
                let what = if pre.compressed {
                    "LAZ decoder failed on corrupt compressed point data (the corruption may start at an earlier point)"
                } else {
                    "LAS decoder failed on malformed point data"
                };
                return Err(perr(path, at, what));
            }
        };
        if got == 0 {
            return Err(perr(path, format!("point {read}"), format!("file ends after {read} of {n} points")));
        }
        for ((x, y), z) in pd.x().zip(pd.y()).zip(pd.z()) {
            points.push(Point3::new(x, y, z));
        }
        intensity.extend(pd.intensity().map(|v| v as f32));
        class.extend(pd.classification().map(|v| v as f64));
        ret.extend(pd.return_number().map(|v| v as f64));
        nret.extend(pd.number_of_returns().map(|v| v as f64));
        if let Some(g) = pd.gps_time() {
            gps.extend(g);
        }
        if let Some(c) = pd.rgb() {
            rgb.extend(c.map(|(r, g, b)| [r, g, b]));
        }
        read += got;
    }
    let mut cloud = PointCloud::new(points);
    cloud.intensity = Some(intensity);
    cloud.scalars.push(("classification".into(), class));
    cloud.scalars.push(("return_number".into(), ret));
    cloud.scalars.push(("number_of_returns".into(), nret));
    if fmt.has_gps_time {
        cloud.scalars.push(("gps_time".into(), gps));
    }
    if fmt.has_color {
        let eight_bit = rgb.iter().all(|c| c.iter().all(|&v| v <= 255));
        let k = if eight_bit { 0 } else { 8 };
        cloud.colors = Some(rgb.iter().map(|c| c.map(|v| (v >> k) as u8)).collect());
    }
    let stated = match crs_units(&header, &mut warnings) {
        Some(u) => Some(u),
        None if units == SourceUnits::Unknown => {
            warnings.push("the LAS file states no coordinate system unit: metres assumed".into());
            Some(SourceUnits::Metre)
        }
        None => None,
    };
    Ok(Raw { cloud, warnings, units: stated, keep_stations: false, records: None, dropped_invalid: 0, float32: false })
}

/// After a decoder panic somewhere in points `first..end`, decodes the file again, one point
/// at a time from `first`, to find the point it fails on (error path only).
fn failing_point(path: &Path, pre: &Pre, first: u64, end: u64) -> Option<u64> {
    let file = File::open(path).ok()?;
    let read = Patched { inner: BufReader::new(file), pos: 0, patches: pre.patches.clone() };
    let mut reader = catch_unwind(AssertUnwindSafe(|| las::Reader::new(read))).ok()?.ok()?;
    let header = reader.header().clone();
    let mut pd = las::PointDataBuilder::new().for_header(&header).build();
    let mut at = 0u64;
    while at < end {
        let want = if at < first { (first - at).min(BATCH) } else { 1 };
        match catch_unwind(AssertUnwindSafe(|| reader.fill_points(want, &mut pd))) {
            Ok(Ok(got)) if got > 0 => at += got,
            Err(_) if want == 1 => return Some(at),
            _ => return None,
        }
    }
    None
}

/// Linear unit of the file's CRS (GeoTIFF key 3076, else the WKT), if it states one.
fn crs_units(header: &las::Header, warnings: &mut Vec<String>) -> Option<SourceUnits> {
    match header.get_geotiff_crs() {
        Ok(Some(crs)) => {
            for e in &crs.entries {
                if e.id == 3076 {
                    if let las::crs::GeoTiffData::U16(code) = e.data {
                        match code {
                            9001 => return Some(SourceUnits::Metre),
                            9002 => return Some(SourceUnits::Foot),
                            9003 => return Some(SourceUnits::UsSurveyFoot),
                            other => warnings.push(format!("GeoTIFF linear unit code {other} not known")),
                        }
                    }
                }
            }
        }
        Ok(None) => {}
        Err(e) => warnings.push(format!("GeoTIFF CRS records unreadable: {e}")),
    }
    let wkt = header.get_wkt_crs_bytes()?;
    wkt_units(&String::from_utf8_lossy(wkt))
}

/// First linear unit of a WKT (1 or 2) string: `UNIT["name", metres_per_unit]`.
pub(crate) fn wkt_units(wkt: &str) -> Option<SourceUnits> {
    let mut rest = wkt;
    while let Some(k) = rest.find("UNIT[") {
        let after = &rest[k + 5..];
        let end = after.find(']').unwrap_or(after.len());
        let body = &after[..end];
        rest = &after[end.min(after.len())..];
        let mut parts = body.splitn(3, ',');
        let name = parts.next().unwrap_or("").trim().trim_matches('"').to_ascii_lowercase();
        let factor: Option<f64> = parts.next().and_then(|f| f.trim().parse().ok());
        if name.contains("degree") || name.contains("radian") || name.contains("grad") {
            continue;
        }
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        match factor {
            Some(f) if close(f, 1.0) => return Some(SourceUnits::Metre),
            Some(f) if close(f, 1200.0 / 3937.0) => return Some(SourceUnits::UsSurveyFoot),
            Some(f) if close(f, 0.3048) => return Some(SourceUnits::Foot),
            _ if name.contains("us survey") => return Some(SourceUnits::UsSurveyFoot),
            _ if name.starts_with("met") => return Some(SourceUnits::Metre),
            _ if name.contains("foot") || name.contains("feet") => return Some(SourceUnits::Foot),
            _ => continue,
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn wkt_linear_unit_skips_angular() {
        let w = r#"PROJCS["x",GEOGCS["NAD83",UNIT["degree",0.0174532925199433]],UNIT["US survey foot",0.3048006096012192]]"#;
        assert_eq!(wkt_units(w), Some(SourceUnits::UsSurveyFoot));
        assert_eq!(wkt_units(r#"PROJCRS["y",LENGTHUNIT["metre",1]]"#), Some(SourceUnits::Metre));
        assert_eq!(wkt_units(r#"GEOGCS["g",UNIT["degree",0.01745]]"#), None);
    }
}
