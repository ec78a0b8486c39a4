//! The owned OCCT shape and its file formats.
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::ffi::ffi;
use crate::precheck::{check_brep_counts, check_iges_complete};
use crate::{OcctError, Result};

/// CAD exchange formats the bridge reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum CadFormat {
    /// ISO 10303-21 (AP203/AP214/AP242 B-rep).
    Step,
    /// IGES 5.3.
    Iges,
    /// OCCT's native BREP text format.
    Brep,
}

impl CadFormat {
    /// The format a file name implies (`.step/.stp`, `.iges/.igs`, `.brep/.brp`), case-blind.
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        match ext.as_str() {
            "step" | "stp" => Ok(CadFormat::Step),
            "iges" | "igs" => Ok(CadFormat::Iges),
            "brep" | "brp" => Ok(CadFormat::Brep),
            _ => Err(OcctError::new(
                "CAD format",
                format!("{}: unknown extension `.{ext}` (expected .step/.stp, .iges/.igs or .brep)", path.display()),
            )),
        }
    }
}

/// Counts of the sub-shapes of a shape.
#[derive(Clone, Debug, Serialize)]
pub struct ShapeInfo {
    /// compound, solid, shell, face, ...
    pub shape_type: String,
    /// Number of solids.
    pub solids: u32,
    /// Number of shells.
    pub shells: u32,
    /// Number of faces (MapShapes).
    pub faces: u32,
    /// Number of edges.
    pub edges: u32,
    /// Number of vertices.
    pub vertices: u32,
}

/// What `BRepCheck_Analyzer` says of a shape, plus free edges and closed solids.
#[derive(Clone, Debug, Serialize)]
pub struct CheckReport {
    /// `BRepCheck_Analyzer::IsValid()`.
    pub valid: bool,
    /// Faces (MapShapes index) with a problem on the face, its wires or its edges.
    pub invalid_faces: Vec<u32>,
    /// One line per invalid face: `Face12: <BRepCheck statuses>`.
    pub messages: Vec<String>,
    /// Edges bounding only one face (not seams, not degenerate).
    pub free_edges: u32,
    /// Solids whose shells are all closed.
    pub closed_solids: u32,
    /// Number of solids.
    pub solids: u32,
}

/// An OCCT shape owned on the C++ side. Not `Send`: OCCT data is copied into Rust before any
/// parallel work.
pub struct Shape {
    inner: cxx::UniquePtr<ffi::Shape>,
}

/// Runs the Rust pre-check of `format` on the file, if it has one. A file that cannot be read
/// here is left to the C++ reader, which names what is wrong (missing, a directory, empty).
fn precheck_file(path: &Path, format: CadFormat) -> Result<()> {
    if format == CadFormat::Step {
        return Ok(());
    }
    let Ok(data) = std::fs::read(path) else { return Ok(()) };
    let (op, checked) = match format {
        CadFormat::Iges => ("read IGES", check_iges_complete(&data).map_err(|e| e.to_string())),
        _ => ("read BREP", check_brep_counts(&data).map_err(|e| e.to_string())),
    };
    checked.map_err(|e| OcctError::new(op, format!("{}: {e}", path.display())))
}

fn path_str(path: &Path, op: &'static str) -> Result<String> {
    path.to_str()
        .map(str::to_owned)
        .ok_or_else(|| OcctError::new(op, format!("{}: path is not valid UTF-8", path.display())))
}

impl Shape {
    pub(crate) fn from_ptr(inner: cxx::UniquePtr<ffi::Shape>) -> Self {
        Shape { inner }
    }

    pub(crate) fn raw(&self) -> &ffi::Shape {
        // from_ptr only ever receives pointers made by std::make_unique on the C++ side.
        self.inner.as_ref().expect("bridge shapes are never null pointers")
    }

    /// Reads a STEP, IGES or BREP file, by its extension.
    ///
    /// # Errors
    /// Unknown extension, missing/empty file, a directory, a file OCCT cannot parse, or one
    /// that yields a null shape (e.g. some AP242 files), each named with the path.
    pub fn read(path: impl AsRef<Path>) -> Result<Shape> {
        let path = path.as_ref();
        Self::read_as(path, CadFormat::from_path(path)?)
    }

    /// Reads a file in the given format, whatever its extension.
    ///
    /// BREP and IGES files are first checked in Rust ([`crate::precheck`]): a BREP table count
    /// larger than the file (on which OCCT loops for hours) and an IGES file without its end
    /// (which OCCT reads as a smaller valid model) are errors naming the file.
    pub fn read_as(path: impl AsRef<Path>, format: CadFormat) -> Result<Shape> {
        let p = path_str(path.as_ref(), "read")?;
        precheck_file(path.as_ref(), format)?;
        let r = match format {
            CadFormat::Step => ffi::read_step(&p).map_err(|e| OcctError::from_cxx("read STEP", e)),
            CadFormat::Iges => ffi::read_iges(&p).map_err(|e| OcctError::from_cxx("read IGES", e)),
            CadFormat::Brep => ffi::read_brep(&p).map_err(|e| OcctError::from_cxx("read BREP", e)),
        };
        r.map(Shape::from_ptr)
    }

    /// Parses OCCT BREP text (what FreeCAD's `Shape.exportBrepToString()` gives).
    ///
    /// # Errors
    /// Empty or unparsable text, a null shape, and a table count larger than the text
    /// ([`crate::precheck::check_brep_counts`], checked before OCCT reads it).
    pub fn from_brep_string(data: &str) -> Result<Shape> {
        check_brep_counts(data.as_bytes()).map_err(|e| OcctError::new("read BREP string", e.to_string()))?;
        ffi::read_brep_string(data).map(Shape::from_ptr).map_err(|e| OcctError::from_cxx("read BREP string", e))
    }

    /// The shape as OCCT BREP text (for FreeCAD's `Shape.importBrepFromString()`).
    pub fn to_brep_string(&self) -> Result<String> {
        ffi::write_brep_string(self.raw()).map(|s| s.to_string()).map_err(|e| OcctError::from_cxx("write BREP string", e))
    }

    /// Writes the shape as STEP, IGES or BREP (by extension), atomically: into a temporary
    /// file next to `path`, renamed over it only once complete.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let format = CadFormat::from_path(path)?;
        let tmp = temp_sibling(path);
        let t = path_str(&tmp, "write")?;
        let r = match format {
            CadFormat::Step => ffi::write_step(self.raw(), &t).map_err(|e| OcctError::from_cxx("write STEP", e)),
            CadFormat::Iges => ffi::write_iges(self.raw(), &t).map_err(|e| OcctError::from_cxx("write IGES", e)),
            CadFormat::Brep => ffi::write_brep(self.raw(), &t).map_err(|e| OcctError::from_cxx("write BREP", e)),
        };
        if let Err(e) = r {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            OcctError::new("write", format!("{}: {e}", path.display()))
        })
    }

    /// Sub-shape counts.
    pub fn info(&self) -> Result<ShapeInfo> {
        let i = ffi::shape_info(self.raw()).map_err(|e| OcctError::from_cxx("shape info", e))?;
        Ok(ShapeInfo {
            shape_type: i.shape_type,
            solids: i.solids,
            shells: i.shells,
            faces: i.faces,
            edges: i.edges,
            vertices: i.vertices,
        })
    }

    /// Validity (`BRepCheck_Analyzer`), per-face problems, free edges, closed solids.
    pub fn check(&self) -> Result<CheckReport> {
        let c = ffi::check_shape(self.raw()).map_err(|e| OcctError::from_cxx("check", e))?;
        Ok(CheckReport {
            valid: c.valid,
            invalid_faces: c.invalid_faces,
            messages: c.messages.into_iter().collect(),
            free_edges: c.free_edges,
            closed_solids: c.closed_solids,
            solids: c.solids,
        })
    }

    /// OCCT's own conversion of the whole shape to NURBS (`BRepBuilderAPI_NurbsConvert`), the
    /// baseline [`crate::roundtrip`] is measured against.
    pub fn occt_nurbs_convert(&self) -> Result<Shape> {
        ffi::occt_nurbs_convert(self.raw()).map(Shape::from_ptr).map_err(|e| OcctError::from_cxx("NurbsConvert", e))
    }

    /// OCCT's own `D2` evaluation of the NURBS that [`crate::export_design`] gives for face
    /// `face`, at each (u, v): 18 numbers per pair (point, Su, Sv, Suu, Svv, Suv).
    pub fn eval_exported_surface(&self, face: u32, uv: &[f64]) -> Result<Vec<f64>> {
        ffi::eval_exported_surface(self.raw(), face, uv)
            .map(|v| v.into_iter().collect())
            .map_err(|e| OcctError::from_cxx("eval exported surface", e))
    }

    /// OCCT's own distance (`BRepExtrema_DistShapeShape`) from each xyz point to the shape's
    /// faces, with the tolerance of the sub-shape it lands on: `(distance, tolerance)` per
    /// point, `None` where OCCT finds no solution. One OCCT query per point: a reference, slow.
    pub fn extrema_distances(&self, points: &[f64]) -> Result<Vec<Option<(f64, f64)>>> {
        let v = ffi::distance_to_shape(self.raw(), points).map_err(|e| OcctError::from_cxx("BRepExtrema distance", e))?;
        Ok(v.chunks(2).map(|c| (c[0] >= 0.0).then_some((c[0], c[1]))).collect())
    }

    /// The section of the shape by a plane (`origin`, `normal`): its curves joined into
    /// polylines within `deflection` (mm), open or closed.
    pub fn section(
        &self,
        origin: [f64; 3],
        normal: [f64; 3],
        deflection: f64,
    ) -> Result<Vec<asbuilt_core::section::Polyline>> {
        if !(deflection > 0.0 && deflection.is_finite()) {
            return Err(OcctError::new("section", format!("deflection {deflection}: expected > 0 (mm)")));
        }
        let plane = [origin[0], origin[1], origin[2], normal[0], normal[1], normal[2]];
        let v = ffi::section_polylines(self.raw(), &plane, deflection).map_err(|e| OcctError::from_cxx("section", e))?;
        let bad = || OcctError::new("section", "malformed polyline data from the bridge");
        let mut out = Vec::new();
        let mut k = 1;
        for _ in 0..(*v.first().ok_or_else(bad)? as usize) {
            let closed = *v.get(k).ok_or_else(bad)? != 0.0;
            let n = *v.get(k + 1).ok_or_else(bad)? as usize;
            let xyz = v.get(k + 2..k + 2 + 3 * n).ok_or_else(bad)?;
            let points = xyz.chunks(3).map(|c| nalgebra::Point3::new(c[0], c[1], c[2])).collect();
            out.push(asbuilt_core::section::Polyline { points, closed });
            k += 2 + 3 * n;
        }
        Ok(out)
    }

    /// Whether each xyz point (projected on the surface) lies in the trimmed face `face`, by
    /// OCCT's `BRepClass_FaceClassifier`: `Some(true)` in or on (within `tolerance`, mm),
    /// `Some(false)` out, `None` unknown. A reference for tests.
    pub fn face_contains_points(&self, face: u32, points: &[f64], tolerance: f64) -> Result<Vec<Option<bool>>> {
        let v = ffi::classify_on_face(self.raw(), face, points, tolerance)
            .map_err(|e| OcctError::from_cxx("classify on face", e))?;
        Ok(v.into_iter().map(|s| match s {
            0 | 1 => Some(true),
            2 => Some(false),
            _ => None,
        }).collect())
    }

    /// Distance of each xyz point to the original (unconverted) surface of face `face`.
    pub fn distance_to_original_surface(&self, face: u32, points: &[f64]) -> Result<Vec<f64>> {
        ffi::distance_to_original_surface(self.raw(), face, points)
            .map(|v| v.into_iter().collect())
            .map_err(|e| OcctError::from_cxx("distance to original surface", e))
    }
}

fn temp_sibling(path: &Path) -> PathBuf {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("tmp");
    // Keep the extension last: OCCT writers don't care, but a crash leaves a recognisable file.
    path.with_file_name(format!(".{name}.{}.partial.{ext}", std::process::id()))
}
