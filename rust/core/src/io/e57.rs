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
//! colour become 0, missing row/column −1, with a warning. Extension fields are read too: the
//! surface-normals extension (`nor:normalX/Y/Z`) as normals, AsBuilt's own `asbuilt:` fields
//! (see [`e57_write`](super::e57_write)) under their names, others as `namespace_name`
//! scalars (NaN in scans without them). E57 is metres by definition.
//!
//! A page failing its CRC-32C is an error naming the page. A scan with 0 records is not decoded
//! (as libE57Format). A scan whose binary section holds more records than its `recordCount`
//! is read as declared, with a warning (the records are counted from the data packets).
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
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
///
/// A page whose CRC-32C does not match is reported as such: the `e57` crate wraps that error in
/// "File appears to be truncated", but the page is there and its bytes are corrupt.
fn describe(e: &e57::Error) -> String {
    let mut chain = vec![e.to_string()];
    let mut src = std::error::Error::source(e);
    while let Some(s) = src {
        chain.push(s.to_string());
        src = s.source();
    }
    if let Some(crc) = chain.iter().find(|m| m.starts_with("Detected invalid checksum")) {
        return checksum_message(crc);
    }
    let mut msg = String::new();
    for m in &chain {
        // The crate repeats its source's text in its own message.
        if !msg.is_empty() && msg.ends_with(m.as_str()) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(m);
    }
    msg
}

/// "page N (bytes a–b) fails its CRC-32C checksum" from the crate's
/// "Detected invalid checksum (expected: [..], actual: [..]) for page N".
fn checksum_message(crc: &str) -> String {
    let page = crc.rsplit("for page ").next().and_then(|p| p.trim().parse::<u64>().ok());
    let sums = crc.find('(').and_then(|a| crc[a..].find(')').map(|b| &crc[a + 1..a + b]));
    let sums = sums.map(|s| format!(" ({s})")).unwrap_or_default();
    match page {
        // The `e57` crate reads only 1024-byte pages (the page size every writer uses).
        Some(p) => format!(
            "page {p} (bytes {}–{}) fails its CRC-32C checksum{sums}: the file is corrupt",
            p * 1024,
            p * 1024 + 1023
        ),
        None => format!("a page fails its CRC-32C checksum{sums}: the file is corrupt"),
    }
}

/// A buffered reader whose seeks within its buffer cost nothing. The `e57` crate seeks before
/// every 1 KiB page, and `BufReader::seek` drops its buffer each time: one `lseek` and one
/// 8 KiB `read` per page. Here a page inside the 256 KiB window is a copy.
struct PageReader<R> {
    inner: R,
    buf: Vec<u8>,
    /// File offset of `buf[0]`, and of the inner reader.
    start: u64,
    inner_pos: u64,
    /// Valid bytes in `buf`.
    len: usize,
    /// Logical position.
    pos: u64,
}

impl<R: Read + Seek> PageReader<R> {
    fn new(inner: R) -> Self {
        PageReader { inner, buf: vec![0; 256 * 1024], start: 0, inner_pos: 0, len: 0, pos: 0 }
    }
}

impl<R: Read + Seek> Read for PageReader<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.pos < self.start || self.pos >= self.start + self.len as u64 {
            if self.inner_pos != self.pos {
                self.inner_pos = self.inner.seek(SeekFrom::Start(self.pos))?;
            }
            self.start = self.pos;
            self.len = 0;
            let n = self.inner.read(&mut self.buf)?;
            self.len = n;
            self.inner_pos += n as u64;
            if n == 0 {
                return Ok(0);
            }
        }
        let off = (self.pos - self.start) as usize;
        let n = out.len().min(self.len - off);
        out[..n].copy_from_slice(&self.buf[off..off + n]);
        self.pos += n as u64;
        Ok(n)
    }
}

impl<R: Read + Seek> Seek for PageReader<R> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.pos = match to {
            SeekFrom::Start(p) => p,
            SeekFrom::Current(d) => self.pos.checked_add_signed(d).ok_or_else(|| {
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "seek before the start of the file")
            })?,
            SeekFrom::End(d) => {
                self.inner_pos = self.inner.seek(SeekFrom::End(d))?;
                self.inner_pos
            }
        };
        Ok(self.pos)
    }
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
    match catch_unwind(AssertUnwindSafe(|| read_from(PageReader::new(file), meta.len(), path))) {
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
/// Records decoded per batch handed from the decoding thread to the converting one.
const DECODE_BATCH: usize = 16 * 1024;

pub(crate) fn read_from<R: std::io::Read + std::io::Seek + Send>(src: R, file_len: u64, path: &Path) -> Result<Raw> {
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
    let (mut rows, mut cols): (Vec<f64>, Vec<f64>) =
        if fields.grid { (Vec::with_capacity(cap), Vec::with_capacity(cap)) } else { (Vec::new(), Vec::new()) };
    let mut stations = Vec::with_capacity(scans.len());
    let mut invalid = 0usize;
    let mut non_finite_intensity = 0usize;
    // float32 Cartesian coordinates of an unposed scan: the file frame's values are quantised.
    let float32 = scans.iter().any(|pc| {
        pose_of(pc) == Isometry3::identity()
            && pc.prototype.iter().any(|r| {
                matches!(r.name, e57::RecordName::CartesianX | e57::RecordName::CartesianY | e57::RecordName::CartesianZ)
                    && matches!(r.data_type, e57::RecordDataType::Single { .. })
            })
    });
    // Extension fields by key (`nor:normalX`, or the scalar name), NaN where a scan lacks them.
    let mut extras: Vec<(String, Vec<f64>)> = Vec::new();

    for (i, pc) in scans.iter().enumerate() {
        let pose = pose_of(pc);
        let name = pc.name.clone().filter(|n| !n.trim().is_empty()).unwrap_or_else(|| format!("scan{i}"));
        let start = points.len();
        let (has_color, has_int, has_grid) = (pc.has_color(), pc.has_intensity(), pc.has_row_column());
        let identity = pose == Isometry3::identity();
        if pc.records == 0 {
            // Nothing to decode: as libE57Format, the binary section of an empty scan is not read
            // (its header may be invalid, as in libE57Format's InvalidCVHeader.e57), but its
            // offset must lie past the 48-byte file header (ZeroPointsInvalid.e57 has 0).
            if pc.file_offset < 48 || pc.file_offset >= file_len {
                let msg = format!(
                    "the points' fileOffset {} lies outside the data (bytes 48–{file_len})",
                    pc.file_offset
                );
                return Err(parse_err(path, format!("scan {i}"), msg));
            }
            stations.push(Station { name, pose, range: start..start });
            continue;
        }
        let ext = extension_fields(pc);
        // Records kept (valid coordinates), needed to line up the extension fields read below.
        let mut valid: Option<Vec<u64>> = (!ext.is_empty()).then(Vec::new);
        let mut it = reader.pointcloud_simple(pc).map_err(|e| parse_err(path, format!("scan {i}"), describe(&e)))?;
        it.apply_pose(false);
        it.spherical_to_cartesian(true);
        it.intensity_to_color(false);
        it.normalize_intensity(false);
        it.normalize_color(true);
        // The crate decodes (unpacking, checksums) on a second thread, in batches, while this
        // one converts and stores: the two halves of a read overlap.
        let decoded = std::thread::scope(|scope| -> Result<()> {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<e57::Result<e57::Point>>>(4);
            scope.spawn(move || {
                let mut batch = Vec::with_capacity(DECODE_BATCH);
                for p in it {
                    let stop = p.is_err();
                    batch.push(p);
                    if batch.len() == DECODE_BATCH || stop {
                        if tx.send(std::mem::replace(&mut batch, Vec::with_capacity(DECODE_BATCH))).is_err() || stop {
                            return;
                        }
                    }
                }
                let _ = tx.send(batch);
            });
            let mut k = 0usize;
            for batch in rx {
                for p in batch {
                    let p = p.map_err(|e| parse_err(path, format!("scan {i} record {k}"), describe(&e)))?;
                    let rec = k;
                    k += 1;
                    let CartesianCoordinate::Valid { x, y, z } = p.cartesian else {
                        invalid += 1;
                        continue;
                    };
                    let p_local = Point3::new(x, y, z);
                    points.push(if identity { p_local } else { pose * p_local });
                    if let Some(v) = valid.as_mut() {
                        v.push(rec as u64);
                    }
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
            }
            Ok(())
        });
        decoded?;
        if let Some(valid) = valid {
            let mut values = read_extension_fields(&mut reader, pc, &ext, &valid, path, i)?;
            let at = NORMAL_KEYS.map(|key| ext.iter().position(|f| f.key == key));
            if let ([Some(x), Some(y), Some(z)], false) = (at, identity) {
                // Normals turn with the scan into the file frame.
                let n: Vec<_> = (0..valid.len())
                    .map(|r| pose.rotation * nalgebra::Vector3::new(values[x][r], values[y][r], values[z][r]))
                    .collect();
                for (axis, slot) in [x, y, z].into_iter().enumerate() {
                    values[slot] = n.iter().map(|v| v[axis]).collect();
                }
            }
            for (f, v) in ext.iter().zip(values) {
                let slot = extras.iter().position(|(n, _)| *n == f.key).unwrap_or_else(|| {
                    extras.push((f.key.clone(), vec![f64::NAN; start]));
                    extras.len() - 1
                });
                extras[slot].1.extend(v);
            }
        }
        for (_, v) in &mut extras {
            v.resize(points.len(), f64::NAN);
        }
        stations.push(Station { name, pose, range: start..points.len() });
        if let Some(w) = more_records_than_declared(path, pc, i) {
            warnings.push(w);
        }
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
    let normal_keys = NORMAL_KEYS.map(|k| extras.iter().position(|(n, _)| n == k));
    if let [Some(x), Some(y), Some(z)] = normal_keys {
        let (nx, ny, nz) = (&extras[x].1, &extras[y].1, &extras[z].1);
        if nx.iter().any(|v| v.is_nan()) {
            warnings.push("some scans have no normals: theirs are NaN".into());
        }
        cloud.normals = Some((0..cloud.len()).map(|i| nalgebra::Vector3::new(nx[i], ny[i], nz[i])).collect());
    }
    for (key, v) in extras {
        if !NORMAL_KEYS.contains(&key.as_str()) {
            cloud.scalars.push((key, v));
        }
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
        float32,
    })
}

/// A warning when scan `i`'s binary section holds more records than its `recordCount`: the
/// declared count is what is read (as libE57Format does), the rest is named.
fn more_records_than_declared(path: &Path, pc: &e57::PointCloud, i: usize) -> Option<String> {
    use e57::RecordName as N;
    let field = pc.prototype.iter().position(|r| matches!(r.name, N::CartesianX | N::SphericalRange))?;
    let mut file = File::open(path).ok()?;
    let (stored, slack) =
        super::e57_section::stored_records(&mut file, pc.file_offset, field, &pc.prototype[field].data_type)?;
    (stored > pc.records + slack).then(|| {
        format!(
            "scan {i}: the XML declares {} records (recordCount), but its binary section holds {stored}: \
             read the {} declared",
            pc.records, pc.records
        )
    })
}

/// Keys of the surface-normal extension fields.
const NORMAL_KEYS: [&str; 3] = ["nor:normalX", "nor:normalY", "nor:normalZ"];

/// A non-standard field of a scan's prototype.
struct ExtField {
    /// Position in the prototype.
    index: usize,
    /// `nor:normalX` etc. for normals, the plain name for AsBuilt's own scalars,
    /// `namespace_name` for other extensions.
    key: String,
    data_type: e57::RecordDataType,
}

fn extension_fields(pc: &e57::PointCloud) -> Vec<ExtField> {
    let mut out = Vec::new();
    for (index, r) in pc.prototype.iter().enumerate() {
        let e57::RecordName::Unknown { namespace, name } = &r.name else {
            continue;
        };
        let key = match namespace.as_str() {
            ns if ns == super::e57_write::NORMALS_NAMESPACE.0 && name.starts_with("normal") => {
                format!("{ns}:{name}")
            }
            ns if ns == super::e57_write::ASBUILT_NAMESPACE.0 => name.clone(),
            "" => name.clone(),
            ns => format!("{ns}_{name}"),
        };
        out.push(ExtField { index, key, data_type: r.data_type.clone() });
    }
    out
}

/// Values of `fields` for the records numbered in `valid` (ascending), one `Vec` per field.
fn read_extension_fields<R: std::io::Read + std::io::Seek>(
    reader: &mut E57Reader<R>,
    pc: &e57::PointCloud,
    fields: &[ExtField],
    valid: &[u64],
    path: &Path,
    scan: usize,
) -> Result<Vec<Vec<f64>>> {
    let mut out = vec![Vec::with_capacity(valid.len()); fields.len()];
    let raw = reader.pointcloud_raw(pc).map_err(|e| parse_err(path, format!("scan {scan}"), describe(&e)))?;
    let mut want = valid.iter().peekable();
    for (k, rec) in raw.enumerate() {
        let Some(&&next) = want.peek() else { break };
        let rec = rec.map_err(|e| parse_err(path, format!("scan {scan} record {k}"), describe(&e)))?;
        if k as u64 != next {
            continue;
        }
        want.next();
        for (f, o) in fields.iter().zip(out.iter_mut()) {
            let v = rec.get(f.index).and_then(|v| v.to_f64(&f.data_type).ok()).unwrap_or(f64::NAN);
            o.push(v);
        }
    }
    if want.peek().is_some() {
        return Err(parse_err(path, format!("scan {scan}"), "fewer raw records than valid points"));
    }
    Ok(out)
}

/// Colour normalised to 0–1 by the reader → 0–255 (values outside the limits are clamped).
fn to_u8(v: f32) -> u8 {
    (v * 255.0).round().clamp(0.0, 255.0) as u8
}

/// The scan's E57 pose (station → file frame, metres); the quaternion is normalised.
fn pose_of(pc: &e57::PointCloud) -> Isometry3<f64> {
    let Some(t) = &pc.transform else {
        return Isometry3::identity();
    };
    let q = Quaternion::new(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z);
    let rot = crate::transform::unit_quaternion(q).unwrap_or_else(UnitQuaternion::identity);
    let tr = Translation3::new(t.translation.x, t.translation.y, t.translation.z);
    Isometry3::from_parts(tr, rot)
}
