// Geometric comparison of a rebuilt shape with its original (round-trip fidelity).
#include "common.h"

#include <BRepAdaptor_Curve.hxx>
#include <BRepTopAdaptor_FClass2d.hxx>
#include <BRepTools.hxx>
#include <BRep_Tool.hxx>
#include <GeomAPI_ProjectPointOnCurve.hxx>
#include <ShapeAnalysis_Surface.hxx>
#include <Extrema_ExtPS.hxx>
#include <BRepBuilderAPI_MakeVertex.hxx>
#include <BRepExtrema_DistShapeShape.hxx>
#include <BRepClass_FaceClassifier.hxx>
#include <BRep_Builder.hxx>
#include <TopoDS_Compound.hxx>
#include <GeomAdaptor_Surface.hxx>
#include <cmath>
#include <memory>
#include <TopExp.hxx>
#include <TopExp_Explorer.hxx>
#include <TopoDS.hxx>
#include <TopoDS_Vertex.hxx>
#include <TopoDS_Edge.hxx>

#include <vector>

namespace asbuilt {
namespace {

struct EdgeCurve {
  std::unique_ptr<GeomAPI_ProjectPointOnCurve> projector;  // set up once, reused per point
  gp_Pnt p0, p1;
};

double distance_to_edges(const gp_Pnt &p, std::vector<EdgeCurve> &edges) {
  double best = Precision::Infinite();
  for (EdgeCurve &e : edges) {
    best = std::min({best, p.Distance(e.p0), p.Distance(e.p1)});
    if (!e.projector) continue;
    e.projector->Perform(p);
    if (e.projector->NbPoints() > 0) best = std::min(best, e.projector->LowerDistance());
  }
  return best;
}

// Distance to a face's untrimmed surface; the extrema grid is built once per face.
class SurfaceDistance {
 public:
  explicit SurfaceDistance(const TopoDS_Face &f)
      : adaptor_(BRep_Tool::Surface(f)), fallback_(BRep_Tool::Surface(f)) {
    double u0, u1, v0, v1;
    BRepTools::UVBounds(f, u0, u1, v0, v1);
    // A margin, so that points on the boundary find their foot inside the box.
    double du = 0.05 * (u1 - u0) + 1e-9, dv = 0.05 * (v1 - v0) + 1e-9;
    double bu0, bu1, bv0, bv1;
    adaptor_.Surface()->Bounds(bu0, bu1, bv0, bv1);
    if (!adaptor_.IsUPeriodic()) { u0 = std::max(u0 - du, bu0); u1 = std::min(u1 + du, bu1); }
    if (!adaptor_.IsVPeriodic()) { v0 = std::max(v0 - dv, bv0); v1 = std::min(v1 + dv, bv1); }
    adaptor_.Load(adaptor_.Surface(), u0, u1, v0, v1);
    ext_.Initialize(adaptor_, u0, u1, v0, v1, 1e-12, 1e-12);
  }
  double operator()(const gp_Pnt &p) {
    ext_.Perform(p);
    if (!ext_.IsDone() || ext_.NbExt() == 0) return Precision::Infinite();
    double best = Precision::Infinite();
    for (int i = 1; i <= ext_.NbExt(); ++i) best = std::min(best, ext_.SquareDistance(i));
    best = std::sqrt(best);
    if (best > 1e-9) {
      // The grid search of Extrema can miss the nearest foot on free-form surfaces: confirm
      // with ShapeAnalysis' slower, more thorough projection.
      fallback_.ValueOfUV(p, 1e-12);
      best = std::min(best, fallback_.Gap());
    }
    return best;
  }

 private:
  GeomAdaptor_Surface adaptor_;
  Extrema_ExtPS ext_;
  ShapeAnalysis_Surface fallback_;
};

}  // namespace

rust::Vec<FaceDeviation> compare_faces(const Shape &original, const Shape &rebuilt,
                                       rust::Slice<const int32_t> face_map, uint32_t samples) {
  TopTools_IndexedMapOfShape ofaces, rfaces;
  TopExp::MapShapes(original.shape, TopAbs_FACE, ofaces);
  TopExp::MapShapes(rebuilt.shape, TopAbs_FACE, rfaces);
  if (face_map.size() != static_cast<size_t>(ofaces.Extent()))
    fail("compare: face map has " + std::to_string(face_map.size()) + " entries for " +
         std::to_string(ofaces.Extent()) + " faces");
  const int n = std::max<uint32_t>(samples, 2);
  rust::Vec<FaceDeviation> out;
  for (int i = 1; i <= ofaces.Extent(); ++i) {
    int r = face_map[i - 1];
    if (r < 0 || r >= rfaces.Extent()) continue;
    const TopoDS_Face &FO = TopoDS::Face(ofaces(i));
    const TopoDS_Face &FR = TopoDS::Face(rfaces(r + 1));
    FaceDeviation dev;
    dev.face = i - 1;
    SurfaceDistance original_surface(FO);
    // Interior: a grid over the rebuilt face's parameter box, points inside its trim loops.
    Handle(Geom_Surface) rs = BRep_Tool::Surface(FR);
    double u0, u1, v0, v1;
    BRepTools::UVBounds(FR, u0, u1, v0, v1);
    BRepTopAdaptor_FClass2d classify(FR, 1e-9);  // built once per face
    for (int a = 0; a <= n; ++a)
      for (int b = 0; b <= n; ++b) {
        gp_Pnt2d uv(u0 + (u1 - u0) * (a + 0.5) / (n + 1), v0 + (v1 - v0) * (b + 0.5) / (n + 1));
        if (classify.Perform(uv) != TopAbs_IN) continue;
        gp_Pnt p = rs->Value(uv.X(), uv.Y());
        dev.interior = std::max(dev.interior, original_surface(p));
      }
    // Boundary: samples of every rebuilt edge against the original face's edges.
    std::vector<EdgeCurve> oedges;
    for (TopExp_Explorer ex(FO, TopAbs_EDGE); ex.More(); ex.Next()) {
      const TopoDS_Edge &e = TopoDS::Edge(ex.Current());
      dev.edge_tolerance = std::max(dev.edge_tolerance, BRep_Tool::Tolerance(e));
      EdgeCurve ec;
      double first, last;
      Handle(Geom_Curve) curve = BRep_Tool::Curve(e, first, last);
      if (!curve.IsNull()) ec.projector = std::make_unique<GeomAPI_ProjectPointOnCurve>(gp_Pnt(), curve, first, last);
      TopoDS_Vertex a, b;
      TopExp::Vertices(e, a, b);
      ec.p0 = a.IsNull() ? gp_Pnt() : BRep_Tool::Pnt(a);
      ec.p1 = b.IsNull() ? ec.p0 : BRep_Tool::Pnt(b);
      oedges.push_back(std::move(ec));
    }
    for (TopExp_Explorer ex(FR, TopAbs_EDGE); ex.More(); ex.Next()) {
      const TopoDS_Edge &e = TopoDS::Edge(ex.Current());
      if (BRep_Tool::Degenerated(e)) continue;
      BRepAdaptor_Curve c(e);
      for (int k = 0; k <= n; ++k) {
        gp_Pnt p = c.Value(c.FirstParameter() + (c.LastParameter() - c.FirstParameter()) * k / n);
        dev.boundary = std::max(dev.boundary, distance_to_edges(p, oedges));
      }
    }
    out.push_back(dev);
  }
  return out;
}

rust::Vec<double> distance_to_original_surface(const Shape &shape, uint32_t face,
                                               rust::Slice<const double> points) {
  TopTools_IndexedMapOfShape faces;
  TopoDS_Face F = face_at(shape.shape, face, faces);
  ShapeAnalysis_Surface sas(BRep_Tool::Surface(F));
  rust::Vec<double> out;
  for (size_t k = 0; k + 2 < points.size(); k += 3) {
    sas.ValueOfUV(gp_Pnt(points[k], points[k + 1], points[k + 2]), 1e-12);
    out.push_back(sas.Gap());
  }
  return out;
}

rust::Vec<double> distance_to_shape(const Shape &shape, rust::Slice<const double> points) {
  // The faces only (a compound, not the solid): the distance to the boundary, also for points
  // inside the material.
  TopoDS_Compound faces;
  BRep_Builder builder;
  builder.MakeCompound(faces);
  for (TopExp_Explorer ex(shape.shape, TopAbs_FACE); ex.More(); ex.Next()) builder.Add(faces, ex.Current());
  rust::Vec<double> out;
  for (size_t k = 0; k + 2 < points.size(); k += 3) {
    TopoDS_Vertex v = BRepBuilderAPI_MakeVertex(gp_Pnt(points[k], points[k + 1], points[k + 2]));
    BRepExtrema_DistShapeShape dss(v, faces, Extrema_ExtFlag_MIN);
    double d = -1.0, tol = 0.0;
    if (dss.IsDone() && dss.NbSolution() > 0) {
      d = dss.Value();
      const TopoDS_Shape &support = dss.SupportOnShape2(1);
      switch (support.ShapeType()) {
        case TopAbs_VERTEX: tol = BRep_Tool::Tolerance(TopoDS::Vertex(support)); break;
        case TopAbs_EDGE: tol = BRep_Tool::Tolerance(TopoDS::Edge(support)); break;
        case TopAbs_FACE: tol = BRep_Tool::Tolerance(TopoDS::Face(support)); break;
        default: break;
      }
    }
    out.push_back(d);
    out.push_back(tol);
  }
  return out;
}

rust::Vec<int8_t> classify_on_face(const Shape &shape, uint32_t face, rust::Slice<const double> points,
                                   double tolerance) {
  TopTools_IndexedMapOfShape faces;
  TopoDS_Face F = face_at(shape.shape, face, faces);
  rust::Vec<int8_t> out;
  for (size_t k = 0; k + 2 < points.size(); k += 3) {
    BRepClass_FaceClassifier c(F, gp_Pnt(points[k], points[k + 1], points[k + 2]), tolerance);
    TopAbs_State st = c.State();
    out.push_back(st == TopAbs_IN ? 0 : st == TopAbs_ON ? 1 : st == TopAbs_OUT ? 2 : 3);
  }
  return out;
}

}  // namespace asbuilt
