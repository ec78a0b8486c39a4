//! The `#[cxx::bridge]` declarations: plain shared structs and coarse calls into `cpp/`.
//!
//! Every C++ function returns `Result`: the `rust::behavior::trycatch` hook in
//! `cpp/trycatch.h` turns OCCT's `Standard_Failure` (and any `std::exception`) into an `Err`,
//! so no C++ exception crosses into Rust, Python or FreeCAD.

#[cxx::bridge(namespace = "asbuilt")]
pub(crate) mod ffi {
    /// NURBS surface arrays exactly as `Geom_BSplineSurface` holds them (clamped form).
    #[derive(Clone, Debug, Default)]
    struct NurbsSurfaceData {
        degree_u: u32,
        degree_v: u32,
        knots_u: Vec<f64>,
        mults_u: Vec<u32>,
        knots_v: Vec<f64>,
        mults_v: Vec<u32>,
        /// xyz triples, u-major.
        poles: Vec<f64>,
        /// Empty for a polynomial surface.
        weights: Vec<f64>,
        periodic_u: bool,
        periodic_v: bool,
    }

    /// NURBS curve arrays (2-D or 3-D: `dim` coordinates per pole).
    #[derive(Clone, Debug, Default)]
    struct NurbsCurveData {
        dim: u32,
        degree: u32,
        knots: Vec<f64>,
        mults: Vec<u32>,
        poles: Vec<f64>,
        weights: Vec<f64>,
        periodic: bool,
    }

    #[derive(Clone, Debug, Default)]
    struct EdgeUseData {
        edge: u32,
        reversed: bool,
        seam: bool,
        pcurve: NurbsCurveData,
        /// Largest 3-D gap measured between S(pcurve(t)) and the edge curve (mm).
        pcurve_error: f64,
        /// True when the pcurve had to be recomputed (interpolated) rather than converted.
        recomputed: bool,
        /// The same gap for the source's own pcurve on its own surface (mm).
        source_gap: f64,
        /// Largest 3-D distance between S(pcurve) and the source's surface along its own
        /// pcurve (mm): what the export added.
        pcurve_deviation: f64,
    }

    #[derive(Clone, Debug, Default)]
    struct WireData {
        edges: Vec<EdgeUseData>,
    }

    #[derive(Clone, Debug, Default)]
    struct FaceData {
        id: u32,
        /// plane, cylinder, cone, sphere, torus, bspline, other.
        kind: String,
        /// OCCT type name of the underlying surface (after unwrapping trims/offset basis).
        occt_type: String,
        /// origin, x, y, z of the gp_Ax3 (12 numbers) for analytic kinds.
        frame: Vec<f64>,
        /// radius | ref_radius, semi_angle | major, minor.
        params: Vec<f64>,
        reversed: bool,
        surface: NurbsSurfaceData,
        nurbs_tolerance: f64,
        /// umin, umax, vmin, vmax on `surface`.
        uv_bounds: Vec<f64>,
        wires: Vec<WireData>,
        solid: i32,
        tolerance: f64,
        /// Tessellation: xyz triples, uv pairs, index triples (empty when not requested).
        mesh_vertices: Vec<f64>,
        mesh_uv: Vec<f64>,
        mesh_triangles: Vec<u32>,
    }

    #[derive(Clone, Debug, Default)]
    struct EdgeData {
        id: u32,
        has_curve: bool,
        curve: NurbsCurveData,
        first: f64,
        last: f64,
        tolerance: f64,
        degenerate: bool,
        v0: u32,
        v1: u32,
        faces: Vec<u32>,
        /// 0 sharp, 1 tangent, 2 boundary/seam.
        continuity: u32,
    }

    #[derive(Clone, Debug, Default)]
    struct VertexData {
        x: f64,
        y: f64,
        z: f64,
        tolerance: f64,
    }

    #[derive(Clone, Debug, Default)]
    struct DesignData {
        faces: Vec<FaceData>,
        edges: Vec<EdgeData>,
        vertices: Vec<VertexData>,
        solid_count: u32,
    }

    #[derive(Clone, Debug)]
    struct ExportOptions {
        /// Linear deflection of the tessellation (mm); <= 0: no tessellation.
        mesh_deflection: f64,
        /// Angular deflection (rad).
        mesh_angle: f64,
        /// Target 3-D accuracy of recomputed pcurves (mm).
        pcurve_tolerance: f64,
    }

    #[derive(Clone, Debug, Default)]
    struct ShapeInfo {
        is_null: bool,
        shape_type: String,
        solids: u32,
        shells: u32,
        faces: u32,
        edges: u32,
        vertices: u32,
    }

    #[derive(Clone, Debug, Default)]
    struct CheckReport {
        valid: bool,
        /// MapShapes indices of faces BRepCheck flags (the face or one of its sub-shapes).
        invalid_faces: Vec<u32>,
        /// One line per problem: "Face12: BRepCheck_InvalidCurveOnSurface", ...
        messages: Vec<String>,
        free_edges: u32,
        /// Solids whose shells are closed (no free edges).
        closed_solids: u32,
        solids: u32,
    }

    /// Result of rebuilding a shape from design data.
    #[derive(Clone, Debug, Default)]
    struct BuildReport {
        /// For each input face: index of its face in the result (MapShapes), or -1.
        face_map: Vec<i32>,
        /// One line per face that could not be built, "Face12: reason".
        failures: Vec<String>,
        /// MapShapes index of the face of each line of `failures`.
        failed_faces: Vec<u32>,
    }

    /// Deviation of one rebuilt face from its original.
    #[derive(Clone, Debug, Default)]
    struct FaceDeviation {
        face: u32,
        /// Max distance of interior samples of the rebuilt face to the original surface (mm).
        interior: f64,
        /// Max distance of boundary samples of the rebuilt face to the original edges (mm).
        boundary: f64,
        /// Largest edge tolerance of the original face (mm).
        edge_tolerance: f64,
    }

    unsafe extern "C++" {
        include!("asbuilt_occt.h");

        /// An OCCT `TopoDS_Shape` owned by C++.
        type Shape;

        /// Routes OCCT's console messages (STEP/IGES statistics, warnings) to stderr, or
        /// mutes everything below failures. Process-wide: only the CLI calls it, never FreeCAD.
        fn set_occt_console(verbose: bool) -> Result<()>;
        /// Installs OCCT's signal handlers (`OSD::SetSignal`), once per process, so that a
        /// crash inside OCCT on a malformed file becomes an error instead of killing the process.
        fn catch_occt_signals() -> Result<()>;

        fn read_step(path: &str) -> Result<UniquePtr<Shape>>;
        fn read_iges(path: &str) -> Result<UniquePtr<Shape>>;
        fn read_brep(path: &str) -> Result<UniquePtr<Shape>>;
        fn read_brep_string(data: &str) -> Result<UniquePtr<Shape>>;
        fn write_step(shape: &Shape, path: &str) -> Result<()>;
        fn write_iges(shape: &Shape, path: &str) -> Result<()>;
        fn write_brep(shape: &Shape, path: &str) -> Result<()>;
        fn write_brep_string(shape: &Shape) -> Result<String>;

        fn shape_info(shape: &Shape) -> Result<ShapeInfo>;
        fn check_shape(shape: &Shape) -> Result<CheckReport>;
        /// OCCT's own whole-shape conversion, `BRepBuilderAPI_NurbsConvert`: the baseline the
        /// round trip is compared with.
        fn occt_nurbs_convert(shape: &Shape) -> Result<UniquePtr<Shape>>;
        fn export_design(shape: &Shape, options: &ExportOptions) -> Result<DesignData>;
        fn build_shape(
            design: &DesignData,
            sew_tolerance: f64,
            share_edges: bool,
            report: &mut BuildReport,
        ) -> Result<UniquePtr<Shape>>;
        fn compare_faces(
            original: &Shape,
            rebuilt: &Shape,
            face_map: &[i32],
            samples: u32,
        ) -> Result<Vec<FaceDeviation>>;

        /// OCCT's own evaluation (`Geom_BSplineSurface::D2`) of the NURBS that
        /// `export_design` gives for face `face`, at each (u, v) pair of `uv`: point, D1u, D1v,
        /// D2u, D2v, D2uv (18 numbers per pair). For agreement tests.
        fn eval_exported_surface(shape: &Shape, face: u32, uv: &[f64]) -> Result<Vec<f64>>;
        /// Distance from each xyz triple of `points` to the original (unconverted) surface of
        /// face `face` (one number per point).
        fn distance_to_original_surface(shape: &Shape, face: u32, points: &[f64]) -> Result<Vec<f64>>;
        /// `BRepExtrema_DistShapeShape` from each xyz triple of `points` to the shape's faces:
        /// `(distance, tolerance of the supporting vertex/edge/face)` per point, distance −1
        /// when OCCT finds no solution.
        fn distance_to_shape(shape: &Shape, points: &[f64]) -> Result<Vec<f64>>;
        /// Section of the shape by the plane `[ox, oy, oz, nx, ny, nz]`: the intersection
        /// curves joined into wires and discretised within `deflection` (mm). Flat layout:
        /// wire count, then per wire its closed flag (0/1), point count and xyz triples.
        fn section_polylines(shape: &Shape, plane: &[f64], deflection: f64) -> Result<Vec<f64>>;
        /// `BRepClass_FaceClassifier` of each xyz point (projected on the face's surface)
        /// against the trimmed face `face`: 0 in, 1 on (within `tolerance`), 2 out, 3 unknown.
        fn classify_on_face(shape: &Shape, face: u32, points: &[f64], tolerance: f64) -> Result<Vec<i8>>;
    }
}
