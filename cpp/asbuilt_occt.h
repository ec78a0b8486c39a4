// C++ half of the AsBuilt OCCT bridge. Declarations only; see rust/occt/src/ffi.rs for docs.
// Thin by design: a few coarse calls that copy plain data in and out of OCCT.
#pragma once
#include "trycatch.h"  // must come first: the exception hook cxx picks up

#include <TopoDS_Shape.hxx>
#include <memory>

#include "rust/cxx.h"

namespace asbuilt {

struct NurbsSurfaceData;
struct NurbsCurveData;
struct DesignData;
struct ExportOptions;
struct ShapeInfo;
struct CheckReport;
struct BuildReport;
struct FaceDeviation;

/// An owned OCCT shape.
class Shape {
 public:
  explicit Shape(const TopoDS_Shape &s) : shape(s) {}
  TopoDS_Shape shape;
};

void set_occt_console(bool verbose);
void catch_occt_signals();
std::unique_ptr<Shape> read_step(rust::Str path);
std::unique_ptr<Shape> read_iges(rust::Str path);
std::unique_ptr<Shape> read_brep(rust::Str path);
std::unique_ptr<Shape> read_brep_string(rust::Str data);
void write_step(const Shape &shape, rust::Str path);
void write_iges(const Shape &shape, rust::Str path);
void write_brep(const Shape &shape, rust::Str path);
rust::String write_brep_string(const Shape &shape);

ShapeInfo shape_info(const Shape &shape);
CheckReport check_shape(const Shape &shape);
std::unique_ptr<Shape> occt_nurbs_convert(const Shape &shape);
DesignData export_design(const Shape &shape, const ExportOptions &options);
std::unique_ptr<Shape> build_shape(const DesignData &design, double sew_tolerance,
                                   bool share_edges, BuildReport &report);
rust::Vec<FaceDeviation> compare_faces(const Shape &original, const Shape &rebuilt,
                                       rust::Slice<const int32_t> face_map, uint32_t samples);
rust::Vec<double> eval_exported_surface(const Shape &shape, uint32_t face,
                                        rust::Slice<const double> uv);
rust::Vec<double> distance_to_original_surface(const Shape &shape, uint32_t face,
                                               rust::Slice<const double> points);
rust::Vec<double> distance_to_shape(const Shape &shape, rust::Slice<const double> points);
rust::Vec<double> section_polylines(const Shape &shape, rust::Slice<const double> plane, double deflection);
rust::Vec<int8_t> classify_on_face(const Shape &shape, uint32_t face, rust::Slice<const double> points,
                                   double tolerance);

}  // namespace asbuilt
