// Geometric comparison of a rebuilt shape with its original (round-trip fidelity).
#include "common.h"

#include <BRepAdaptor_Curve.hxx>
#include <BRepClass_FaceClassifier.hxx>
#include <BRepTools.hxx>
#include <BRep_Tool.hxx>
#include <GeomAPI_ProjectPointOnCurve.hxx>
#include <ShapeAnalysis_Surface.hxx>
#include <TopExp.hxx>
#include <TopExp_Explorer.hxx>
#include <TopoDS.hxx>
#include <TopoDS_Vertex.hxx>
#include <TopoDS_Edge.hxx>

#include <vector>

namespace asbuilt {
namespace {

struct EdgeCurve {
  Handle(Geom_Curve) curve;
  double first, last;
  gp_Pnt p0, p1;
};

double distance_to_edges(const gp_Pnt &p, const std::vector<EdgeCurve> &edges) {
  double best = Precision::Infinite();
  for (const EdgeCurve &e : edges) {
    best = std::min({best, p.Distance(e.p0), p.Distance(e.p1)});
    if (e.curve.IsNull()) continue;
    GeomAPI_ProjectPointOnCurve proj(p, e.curve, e.first, e.last);
    if (proj.NbPoints() > 0) best = std::min(best, proj.LowerDistance());
  }
  return best;
}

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
    ShapeAnalysis_Surface original_surface(BRep_Tool::Surface(FO));
    // Interior: a grid over the rebuilt face's parameter box, points inside its trim loops.
    Handle(Geom_Surface) rs = BRep_Tool::Surface(FR);
    double u0, u1, v0, v1;
    BRepTools::UVBounds(FR, u0, u1, v0, v1);
    BRepClass_FaceClassifier classify;
    for (int a = 0; a <= n; ++a)
      for (int b = 0; b <= n; ++b) {
        gp_Pnt2d uv(u0 + (u1 - u0) * (a + 0.5) / (n + 1), v0 + (v1 - v0) * (b + 0.5) / (n + 1));
        classify.Perform(FR, uv, 1e-9);
        if (classify.State() != TopAbs_IN) continue;
        gp_Pnt p = rs->Value(uv.X(), uv.Y());
        original_surface.ValueOfUV(p, 1e-12);
        dev.interior = std::max(dev.interior, original_surface.Gap());
      }
    // Boundary: samples of every rebuilt edge against the original face's edges.
    std::vector<EdgeCurve> oedges;
    for (TopExp_Explorer ex(FO, TopAbs_EDGE); ex.More(); ex.Next()) {
      const TopoDS_Edge &e = TopoDS::Edge(ex.Current());
      dev.edge_tolerance = std::max(dev.edge_tolerance, BRep_Tool::Tolerance(e));
      EdgeCurve ec;
      ec.curve = BRep_Tool::Curve(e, ec.first, ec.last);
      TopoDS_Vertex a, b;
      TopExp::Vertices(e, a, b);
      ec.p0 = a.IsNull() ? gp_Pnt() : BRep_Tool::Pnt(a);
      ec.p1 = b.IsNull() ? ec.p0 : BRep_Tool::Pnt(b);
      oedges.push_back(ec);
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

}  // namespace asbuilt
