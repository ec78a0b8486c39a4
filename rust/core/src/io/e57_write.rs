//! ASTM E57 (write), through the `e57` crate: one `data3D` scan per [`Station`](crate::cloud::Station).
//!
//! Each scan holds its points in the station's own frame (`pose⁻¹ · p`) as double-precision
//! Cartesian metres, with the station pose as the scan's E57 pose (its translation in the source
//! frame: the global shift added back). A station whose pose is the identity in the source frame
//! gets no pose, so its coordinates are written as they are and read back bit for bit.
//!
//! Fields: intensity (`float`, limits from the data), colour (`0–255` integers), the scalars
//! `row`/`column` as `rowIndex`/`columnIndex` when they are non-negative integers, normals in the
//! E57 surface-normals extension (`nor:normalX/Y/Z`), and every other scalar as a double in the
//! `asbuilt` extension namespace, named after the scalar (characters other than letters, digits
//! and `_` become `_`). The [`e57`](super::e57) reader reads all of them back.
use std::fs::File;
use std::hash::{BuildHasher, Hasher};

use e57::{
    E57Writer, Extension, IntensityLimits, Quaternion, Record, RecordDataType, RecordName, RecordValue, Transform,
    Translation,
};
use nalgebra::Vector3;

use super::source_coords::output_point;
use crate::cloud::PointCloud;

/// Namespace and URL of the E57 surface-normals extension.
pub const NORMALS_NAMESPACE: (&str, &str) = ("nor", "http://www.libe57.org/E57_NOR_surface_normals.txt");
/// Namespace and URL under which AsBuilt stores its other scalar fields.
pub const ASBUILT_NAMESPACE: (&str, &str) = ("asbuilt", "https://asbuilt.invalid/e57/scalars");

fn io_err(e: e57::Error) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// How one scalar of the cloud is stored.
enum ScalarSlot {
    Row,
    Column,
    Extra(String),
}

/// A name usable as an XML element name.
pub(crate) fn xml_name(name: &str) -> String {
    let mut s: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        s.insert(0, '_');
    }
    s
}

/// The smallest `2^(8n) − 1 ≥ max`: an index range packed in whole bytes.
///
/// NOTE: the `e57` crate (0.11) fails to read back the last record of some files whose integer
/// fields pack to widths that are not whole bytes (libE57 reads them); whole bytes avoid it.
fn whole_bytes(max: i64) -> i64 {
    let mut m: i64 = 0xff;
    while m < max && m < i64::MAX >> 8 {
        m = (m << 8) | 0xff;
    }
    m
}

fn is_index(v: &[f64]) -> bool {
    v.iter().all(|&x| x >= 0.0 && x.fract() == 0.0 && x < 9.0e15)
}

/// Writes `cloud` (source coordinates = points + `shift`, in metres) to `file`.
pub(crate) fn write_e57(file: &mut File, cloud: &PointCloud, shift: Vector3<f64>) -> std::io::Result<()> {
    let k = 1000.0;
    let mut w = E57Writer::new(file, &guid(0)).map_err(io_err)?;
    let has_extra = cloud.scalars.iter().any(|(n, v)| !(matches!(n.as_str(), "row" | "column") && is_index(v)));
    if cloud.normals.is_some() {
        w.register_extension(Extension::new(NORMALS_NAMESPACE.0, NORMALS_NAMESPACE.1)).map_err(io_err)?;
    }
    if has_extra {
        w.register_extension(Extension::new(ASBUILT_NAMESPACE.0, ASBUILT_NAMESPACE.1)).map_err(io_err)?;
    }

    let double = || RecordDataType::Double { min: None, max: None };
    let mut proto = vec![
        Record { name: RecordName::CartesianX, data_type: double() },
        Record { name: RecordName::CartesianY, data_type: double() },
        Record { name: RecordName::CartesianZ, data_type: double() },
    ];
    if cloud.intensity.is_some() {
        proto.push(Record { name: RecordName::Intensity, data_type: RecordDataType::Single { min: None, max: None } });
    }
    if cloud.colors.is_some() {
        for name in [RecordName::ColorRed, RecordName::ColorGreen, RecordName::ColorBlue] {
            proto.push(Record { name, data_type: RecordDataType::Integer { min: 0, max: 255 } });
        }
    }
    if cloud.normals.is_some() {
        for n in ["normalX", "normalY", "normalZ"] {
            let name = RecordName::Unknown { namespace: NORMALS_NAMESPACE.0.into(), name: n.into() };
            proto.push(Record { name, data_type: double() });
        }
    }
    let mut slots = Vec::with_capacity(cloud.scalars.len());
    for (name, v) in &cloud.scalars {
        let max = v.iter().fold(0.0f64, |m, &x| m.max(x)) as i64;
        let slot = match name.as_str() {
            "row" if is_index(v) => ScalarSlot::Row,
            "column" if is_index(v) => ScalarSlot::Column,
            _ => ScalarSlot::Extra(xml_name(name)),
        };
        let (rec_name, data_type) = match &slot {
            ScalarSlot::Row => (RecordName::RowIndex, RecordDataType::Integer { min: 0, max: whole_bytes(max) }),
            ScalarSlot::Column => (RecordName::ColumnIndex, RecordDataType::Integer { min: 0, max: whole_bytes(max) }),
            ScalarSlot::Extra(n) => {
                (RecordName::Unknown { namespace: ASBUILT_NAMESPACE.0.into(), name: n.clone() }, double())
            }
        };
        proto.push(Record { name: rec_name, data_type });
        slots.push(slot);
    }

    for (si, st) in cloud.stations.iter().enumerate() {
        let posed = !is_source_identity(st.pose, shift);
        let mut pw = w.add_pointcloud(&guid(si as u64 + 1), proto.clone()).map_err(io_err)?;
        pw.set_name(Some(st.name.clone()));
        if posed {
            let q = st.pose.rotation.quaternion();
            let t = output_point(&st.pose.translation.vector.into(), &shift, k);
            pw.set_transform(Some(Transform {
                rotation: Quaternion { w: q.w, x: q.i, y: q.j, z: q.k },
                translation: Translation { x: t[0], y: t[1], z: t[2] },
            }));
        }
        if let Some(v) = &cloud.intensity {
            let (lo, hi) = v[st.range.clone()]
                .iter()
                .filter(|x| x.is_finite())
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
            if lo <= hi {
                pw.set_intensity_limits(Some(IntensityLimits {
                    intensity_min: Some(RecordValue::Single(lo)),
                    intensity_max: Some(RecordValue::Single(hi)),
                }));
            }
        }
        let inverse = st.pose.inverse();
        let mut values = Vec::with_capacity(proto.len());
        for i in st.range.clone() {
            values.clear();
            let p = if posed {
                let local = inverse * cloud.points[i];
                output_point(&local, &Vector3::zeros(), k)
            } else {
                output_point(&cloud.points[i], &shift, k)
            };
            values.extend(p.map(RecordValue::Double));
            if let Some(v) = &cloud.intensity {
                values.push(RecordValue::Single(v[i]));
            }
            if let Some(c) = &cloud.colors {
                values.extend(c[i].map(|x| RecordValue::Integer(x as i64)));
            }
            if let Some(n) = &cloud.normals {
                let n = if posed { inverse.rotation * n[i] } else { n[i] };
                values.extend([n.x, n.y, n.z].map(RecordValue::Double));
            }
            for ((_, v), slot) in cloud.scalars.iter().zip(&slots) {
                values.push(match slot {
                    ScalarSlot::Row | ScalarSlot::Column => RecordValue::Integer(v[i] as i64),
                    ScalarSlot::Extra(_) => RecordValue::Double(v[i]),
                });
            }
            pw.add_point(values.clone()).map_err(io_err)?;
        }
        pw.finalize().map_err(io_err)?;
    }
    w.finalize().map_err(io_err)
}

/// True when `pose` (cloud frame) is the identity of the source frame: no rotation and a
/// translation that undoes the shift.
fn is_source_identity(pose: nalgebra::Isometry3<f64>, shift: Vector3<f64>) -> bool {
    pose.rotation == nalgebra::UnitQuaternion::identity() && pose.translation.vector + shift == Vector3::zeros()
}

/// A GUID in the usual 8-4-4-4-12 form, random per file (E57 asks for unique ones).
fn guid(n: u64) -> String {
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(n);
    h.write_u128(std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos()));
    let a = h.finish();
    h.write_u64(a);
    let b = h.finish();
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}
