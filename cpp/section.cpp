// Plane sections of a shape: the intersection curves as polylines, in wire order.
#include "common.h"

#include <BRepAdaptor_Curve.hxx>
#include <BRepAlgoAPI_Section.hxx>
#include <BRepTools_WireExplorer.hxx>
#include <BRep_Tool.hxx>
#include <GCPnts_QuasiUniformDeflection.hxx>
#include <ShapeAnalysis_FreeBounds.hxx>
#include <TopExp_Explorer.hxx>
#include <TopTools_HSequenceOfShape.hxx>
#include <gp_Pln.hxx>

namespace asbuilt {

rust::Vec<double> section_polylines(const Shape &shape, rust::Slice<const double> plane, double deflection) {
  if (plane.size() != 6) throw std::invalid_argument("plane needs origin and normal (6 numbers)");
  gp_Dir n(plane[3], plane[4], plane[5]);
  gp_Pln pln(gp_Pnt(plane[0], plane[1], plane[2]), n);
  BRepAlgoAPI_Section sec(shape.shape, pln, Standard_False);
  sec.Approximation(Standard_True);
  sec.ComputePCurveOn1(Standard_False);
  sec.Build();
  if (!sec.IsDone()) throw std::runtime_error("BRepAlgoAPI_Section failed");
  Handle(TopTools_HSequenceOfShape) edges = new TopTools_HSequenceOfShape;
  for (TopExp_Explorer ex(sec.Shape(), TopAbs_EDGE); ex.More(); ex.Next()) edges->Append(ex.Current());
  // Layout: wire count, then per wire: closed flag, point count, xyz...
  rust::Vec<double> out;
  // A plane that misses the shape gives no edges, and ConnectEdgesToWires then leaves `wires`
  // a null handle (dereferencing it ended the process): an empty section instead.
  if (edges->IsEmpty()) {
    out.push_back(0.0);
    return out;
  }
  Handle(TopTools_HSequenceOfShape) wires;
  ShapeAnalysis_FreeBounds::ConnectEdgesToWires(edges, 1e-6, Standard_False, wires);
  if (wires.IsNull()) throw std::runtime_error("section: the section's edges could not be joined into wires");
  out.push_back(wires->Length());
  for (int w = 1; w <= wires->Length(); ++w) {
    const TopoDS_Wire wire = TopoDS::Wire(wires->Value(w));
    std::vector<gp_Pnt> pts;
    for (BRepTools_WireExplorer we(wire); we.More(); we.Next()) {
      const TopoDS_Edge &e = we.Current();
      if (BRep_Tool::Degenerated(e)) continue;
      BRepAdaptor_Curve c(e);
      GCPnts_QuasiUniformDeflection d(c, deflection);
      if (!d.IsDone() || d.NbPoints() < 2) continue;
      bool forward = we.Orientation() != TopAbs_REVERSED;
      int n = d.NbPoints();
      for (int k = 1; k <= n; ++k) {
        gp_Pnt p = d.Value(forward ? k : n + 1 - k);
        if (!pts.empty() && pts.back().Distance(p) < 1e-9) continue;
        pts.push_back(p);
      }
    }
    bool closed = pts.size() > 2 && pts.front().Distance(pts.back()) < 1e-6;
    if (closed) pts.pop_back();
    out.push_back(closed ? 1.0 : 0.0);
    out.push_back(static_cast<double>(pts.size()));
    for (const gp_Pnt &p : pts) {
      out.push_back(p.X());
      out.push_back(p.Y());
      out.push_back(p.Z());
    }
  }
  return out;
}

}  // namespace asbuilt
