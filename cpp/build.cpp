// build_shape: faces rebuilt from plain NURBS data + trim loops, joined per solid.
#include "common.h"

#include <Standard_ErrorHandler.hxx>

#include <BRepBuilderAPI_MakeSolid.hxx>
#include <BRepBuilderAPI_Sewing.hxx>
#include <BRepLib.hxx>
#include <BRep_Builder.hxx>
#include <BRep_Tool.hxx>
#include <TopExp.hxx>
#include <TopExp_Explorer.hxx>
#include <TopoDS.hxx>
#include <TopoDS_Vertex.hxx>
#include <TopoDS_Edge.hxx>
#include <TopoDS_Compound.hxx>
#include <TopoDS_Shell.hxx>
#include <TopoDS_Solid.hxx>
#include <TopoDS_Wire.hxx>

#include <map>

namespace asbuilt {
namespace {

// Vertices and edges made so far. With `shared`, one TopoDS_Edge per design edge carries the
// pcurves of every face that uses it (the design's own topology, nothing left to sew); without,
// each face gets its own edges and neighbours are joined by sewing, as independently fitted
// faces must be.
struct Made {
  bool shared = true;
  std::map<uint32_t, TopoDS_Vertex> vertices;
  std::map<uint32_t, TopoDS_Edge> edges;
  // Edges whose pcurves stray from the edge curve by more than its tolerance (source data that
  // is not same-parameter): OCCT's BRepLib::SameParameter makes them consistent afterwards.
  std::map<uint32_t, double> not_same_parameter;
};

void same_parameter(Made &made) {
  for (auto &[ei, tol] : made.not_same_parameter) BRepLib::SameParameter(made.edges[ei], tol);
  made.not_same_parameter.clear();
}

TopoDS_Face build_face(const DesignData &d, const FaceData &fd, Made &made_shared) {
  const std::string where = "Face" + std::to_string(fd.id + 1);
  Handle(Geom_BSplineSurface) surf = surface_from(fd.surface, where + " surface");
  BRep_Builder B;
  TopoDS_Face F;
  B.MakeFace(F, surf, std::max(fd.tolerance, Precision::Confusion()));
  Made local;
  Made &made = made_shared.shared ? made_shared : local;

  auto vertex = [&](uint32_t vi) {
    auto it = made.vertices.find(vi);
    if (it != made.vertices.end()) return it->second;
    if (vi >= d.vertices.size()) fail(where + ": vertex index " + std::to_string(vi) + " out of range");
    const VertexData &v = d.vertices[vi];
    TopoDS_Vertex V;
    B.MakeVertex(V, gp_Pnt(v.x, v.y, v.z), std::max(v.tolerance, Precision::Confusion()));
    made.vertices[vi] = V;
    return V;
  };

  // The pcurves of each edge on this face: a seam has two.
  struct Uses {
    Handle(Geom2d_BSplineCurve) forward, reversed;
    double gap = 0;
  };
  std::map<uint32_t, Uses> uses;
  for (const WireData &w : fd.wires)
    for (const EdgeUseData &u : w.edges) {
      if (u.edge >= d.edges.size()) fail(where + ": edge index " + std::to_string(u.edge) + " out of range");
      Handle(Geom2d_BSplineCurve) pc =
          curve2_from(u.pcurve, where + " pcurve of Edge" + std::to_string(u.edge + 1));
      Uses &x = uses[u.edge];
      (u.reversed ? x.reversed : x.forward) = pc;
      x.gap = std::max(x.gap, u.pcurve_error);
    }

  for (auto &[ei, x] : uses) {
    const EdgeData &ed = d.edges[ei];
    // The original tolerance, unless the recomputed pcurve needs more (reported upstream).
    const double tol = std::max({ed.tolerance, x.gap, Precision::Confusion()});
    auto it = made.edges.find(ei);
    TopoDS_Edge E;
    if (it != made.edges.end()) {
      E = it->second;
      if (BRep_Tool::Tolerance(E) < tol) B.UpdateEdge(E, tol);
    } else {
      if (ed.degenerate || !ed.has_curve) {
        B.MakeEdge(E);
        B.Degenerated(E, Standard_True);
      } else {
        B.MakeEdge(E, curve3_from(ed.curve, where + " Edge" + std::to_string(ei + 1)), tol);
      }
      B.Add(E, vertex(ed.v0).Oriented(TopAbs_FORWARD));
      B.Add(E, vertex(ed.v1).Oriented(TopAbs_REVERSED));
      made.edges[ei] = E;
    }
    if (!x.forward.IsNull() && !x.reversed.IsNull())
      B.UpdateEdge(E, x.forward, x.reversed, F, tol);
    else
      B.UpdateEdge(E, x.forward.IsNull() ? x.reversed : x.forward, F, tol);
    B.Range(E, ed.first, ed.last);
    B.SameRange(E, Standard_True);
    if (x.gap > ed.tolerance) {
      B.SameParameter(E, Standard_False);
      made.not_same_parameter[ei] = ed.tolerance;
    } else if (!made.not_same_parameter.count(ei)) {
      B.SameParameter(E, Standard_True);
    }
  }
  for (const WireData &w : fd.wires) {
    TopoDS_Wire W;
    B.MakeWire(W);
    for (const EdgeUseData &u : w.edges)
      B.Add(W, made.edges[u.edge].Oriented(u.reversed ? TopAbs_REVERSED : TopAbs_FORWARD));
    W.Closed(BRep_Tool::IsClosed(W));
    B.Add(F, W);
  }
  if (!made_shared.shared) same_parameter(made);
  F.Orientation(fd.reversed ? TopAbs_REVERSED : TopAbs_FORWARD);
  return F;
}

}  // namespace

std::unique_ptr<Shape> build_shape(const DesignData &d, double sew_tolerance, bool share_edges,
                                   BuildReport &report) {
  OCC_CATCH_SIGNALS
  if (!(sew_tolerance > 0)) fail("build: sew tolerance must be > 0");
  report.face_map.clear();
  report.failures.clear();
  report.failed_faces.clear();
  std::vector<TopoDS_Face> built(d.faces.size());
  std::map<int, std::vector<size_t>> groups;  // solid index (-1: free faces) -> faces
  Made made;
  made.shared = share_edges;
  for (size_t i = 0; i < d.faces.size(); ++i) {
    const FaceData &fd = d.faces[i];
    try {
      built[i] = build_face(d, fd, made);
      groups[fd.solid].push_back(i);
    } catch (const Standard_Failure &x) {
      report.failures.push_back(rust::String("Face" + std::to_string(fd.id + 1) + ": " +
                                             x.DynamicType()->Name() + ": " +
                                             (x.GetMessageString() ? x.GetMessageString() : "")));
      report.failed_faces.push_back(fd.id);
    } catch (const std::exception &x) {
      report.failures.push_back(rust::String("Face" + std::to_string(fd.id + 1) + ": " + x.what()));
      report.failed_faces.push_back(fd.id);
    }
  }

  same_parameter(made);
  BRep_Builder B;
  TopoDS_Compound result;
  B.MakeCompound(result);
  std::vector<TopoDS_Face> final_face(d.faces.size());
  for (auto &[solid, members] : groups) {
    BRepBuilderAPI_Sewing sew(sew_tolerance);
    for (size_t i : members) sew.Add(built[i]);
    sew.Perform();
    TopoDS_Shape sewn = sew.SewedShape();
    if (sewn.IsNull()) fail("build: sewing gave no shape");
    for (size_t i : members) {
      TopoDS_Shape m = sew.IsModified(built[i]) ? sew.Modified(built[i]) : built[i];
      // The sewn face may come back as a sub-shape of a shell: find it there.
      if (m.ShapeType() == TopAbs_FACE) final_face[i] = TopoDS::Face(m);
    }
    bool made_solid = false;
    if (solid >= 0) {
      // A closed shell becomes a solid again, oriented with its material inside.
      for (TopExp_Explorer ex(sewn, TopAbs_SHELL); ex.More() && !made_solid; ex.Next()) {
        TopoDS_Shell shell = TopoDS::Shell(ex.Current());
        if (!BRep_Tool::IsClosed(shell)) break;
        BRepBuilderAPI_MakeSolid ms(shell);
        if (!ms.IsDone()) break;
        TopoDS_Solid so = ms.Solid();
        BRepLib::OrientClosedSolid(so);
        // Only when the whole group is this one shell.
        int shells = 0;
        for (TopExp_Explorer c(sewn, TopAbs_SHELL); c.More(); c.Next()) shells++;
        if (shells == 1) {
          B.Add(result, so);
          made_solid = true;
        }
      }
    }
    if (!made_solid) B.Add(result, sewn);
  }
  // Map each input face to its face in the result (faces may have been reoriented).
  TopTools_IndexedMapOfShape out_faces;
  TopExp::MapShapes(result, TopAbs_FACE, out_faces);
  report.face_map.reserve(d.faces.size());
  for (size_t i = 0; i < d.faces.size(); ++i) {
    int k = final_face[i].IsNull() ? 0 : out_faces.FindIndex(final_face[i]);
    report.face_map.push_back(k - 1);
  }
  return std::make_unique<Shape>(result);
}

}  // namespace asbuilt
