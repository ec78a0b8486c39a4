// export_design: every face of a shape as exact NURBS + trim loops + tessellation + adjacency.
#include "common.h"

#include <Standard_ErrorHandler.hxx>

#include <BRepAdaptor_Surface.hxx>
#include <BRepBuilderAPI_Copy.hxx>
#include <BRepLProp_SLProps.hxx>
#include <BRepMesh_IncrementalMesh.hxx>
#include <BRepTools.hxx>
#include <BRep_Tool.hxx>
#include <Geom2dAPI_Interpolate.hxx>
#include <Geom2dConvert.hxx>
#include <Geom2d_TrimmedCurve.hxx>
#include <GeomConvert.hxx>
#include <GeomConvert_ApproxCurve.hxx>
#include <Geom_ConicalSurface.hxx>
#include <Geom_CylindricalSurface.hxx>
#include <Geom_Plane.hxx>
#include <Geom_RectangularTrimmedSurface.hxx>
#include <Geom_SphericalSurface.hxx>
#include <Geom_ToroidalSurface.hxx>
#include <Geom_TrimmedCurve.hxx>
#include <Poly_Triangulation.hxx>
#include <TColStd_HArray1OfReal.hxx>
#include <TColgp_HArray1OfPnt2d.hxx>
#include <TColgp_Array1OfPnt2d.hxx>
#include <TColStd_Array1OfInteger.hxx>
#include <TColStd_Array1OfReal.hxx>
#include <TopExp.hxx>
#include <TopExp_Explorer.hxx>
#include <TopTools_IndexedDataMapOfShapeListOfShape.hxx>
#include <TopTools_ListIteratorOfListOfShape.hxx>
#include <TopoDS.hxx>
#include <TopoDS_Vertex.hxx>
#include <TopoDS_Edge.hxx>
#include <TopoDS_Iterator.hxx>

#include <algorithm>
#include <cmath>
#include <vector>

namespace asbuilt {
namespace {

// An edge's 3-D curve in exact NURBS form; `nurbs` parameter t' relates to the original
// parameter t by a monotone map found by inversion.
struct ConvertedEdge {
  Handle(Geom_Curve) original;  // location applied
  double first = 0, last = 0;   // on `original`
  Handle(Geom_BSplineCurve) nurbs;
  double n0 = 0, n1 = 0;        // range on `nurbs`
  bool degenerate = false;
};

ConvertedEdge convert_edge(const TopoDS_Edge &e) {
  ConvertedEdge ce;
  ce.degenerate = BRep_Tool::Degenerated(e);
  Handle(Geom_Curve) c = BRep_Tool::Curve(e, ce.first, ce.last);
  if (ce.degenerate || c.IsNull()) {
    BRep_Tool::Range(e, ce.first, ce.last);
    ce.n0 = ce.first;
    ce.n1 = ce.last;
    ce.degenerate = true;
    return ce;
  }
  ce.original = c;
  Handle(Geom_TrimmedCurve) tc = new Geom_TrimmedCurve(c, ce.first, ce.last);
  try {
    ce.nurbs = GeomConvert::CurveToBSplineCurve(tc);
  } catch (const Standard_Failure &) {
    ce.nurbs.Nullify();
  }
  if (ce.nurbs.IsNull()) {
    GeomConvert_ApproxCurve approx(tc, 1e-9, GeomAbs_C2, 200, 9);
    if (!approx.HasResult()) fail("edge curve cannot be converted to NURBS");
    ce.nurbs = approx.Curve();
  }
  clamp(ce.nurbs);
  ce.n0 = ce.nurbs->FirstParameter();
  ce.n1 = ce.nurbs->LastParameter();
  return ce;
}

// t' on the NURBS edge curve for original parameter t.
double edge_param(const ConvertedEdge &ce, double t) {
  if (ce.degenerate) return t;
  double guess = ce.n0 + (t - ce.first) / (ce.last - ce.first) * (ce.n1 - ce.n0);
  return invert_on_curve(ce.nurbs, ce.original->Value(t), guess, ce.n0, ce.n1);
}

// 3-D gap between the surface along a pcurve and the edge curve, at n+1 samples.
// 0 for a degenerate edge, which has no 3-D curve to compare with.
double pcurve_gap(const Handle(Geom_BSplineSurface) &s, const Handle(Geom2d_Curve) &pc,
                  const ConvertedEdge &ce, int n) {
  double worst = 0;
  for (int k = 0; k <= n && !ce.degenerate; ++k) {
    double t = ce.n0 + (ce.n1 - ce.n0) * k / n;
    gp_Pnt2d uv = pc->Value(t);
    worst = std::max(worst, s->Value(uv.X(), uv.Y()).Distance(ce.nurbs->Value(t)));
  }
  return worst;
}

// Cubic pieces on contiguous parameter ranges, end to end, joined C0 (knot multiplicity =
// degree at each joint) without touching their parameterisation.
Handle(Geom2d_BSplineCurve) join_c0(const std::vector<Handle(Geom2d_BSplineCurve)> &pieces) {
  if (pieces.size() == 1) return pieces[0];
  const int deg = pieces[0]->Degree();
  std::vector<gp_Pnt2d> poles;
  std::vector<double> knots;
  std::vector<int> mults;
  for (size_t p = 0; p < pieces.size(); ++p) {
    const Handle(Geom2d_BSplineCurve) &c = pieces[p];
    if (c->Degree() != deg || c->IsRational()) fail("pcurve pieces differ in degree");
    for (int i = (p == 0 ? 1 : 2); i <= c->NbPoles(); ++i) poles.push_back(c->Pole(i));
    for (int k = 1; k <= c->NbKnots(); ++k) {
      if (p > 0 && k == 1) continue;  // the joint knot is already there
      knots.push_back(c->Knot(k));
      int m = c->Multiplicity(k);
      bool joint = (k == c->NbKnots() && p + 1 < pieces.size());
      mults.push_back(joint ? deg : m);
    }
  }
  TColgp_Array1OfPnt2d P(1, static_cast<int>(poles.size()));
  for (size_t i = 0; i < poles.size(); ++i) P(static_cast<int>(i) + 1) = poles[i];
  TColStd_Array1OfReal K(1, static_cast<int>(knots.size()));
  TColStd_Array1OfInteger M(1, static_cast<int>(mults.size()));
  for (size_t i = 0; i < knots.size(); ++i) {
    K(static_cast<int>(i) + 1) = knots[i];
    M(static_cast<int>(i) + 1) = mults[i];
  }
  return new Geom2d_BSplineCurve(P, K, M, deg);
}

// The pcurve of one edge use on the face's NURBS surface, on the edge's NURBS parameter.
// Exact where the maps allow it (same parameterisation); otherwise interpolated through
// mapped samples until the 3-D gap is below `tol`.
Handle(Geom2d_BSplineCurve) convert_pcurve(const TopoDS_Edge &e, const TopoDS_Face &f,
                                           const ConvertedSurface &cs, const ConvertedEdge &ce,
                                           double tol, double &gap, double &original_gap,
                                           double &deviation, bool &recomputed) {
  recomputed = false;
  double pf, pl;
  Handle(Geom2d_Curve) pc = BRep_Tool::CurveOnSurface(e, f, pf, pl);
  if (pc.IsNull()) fail("edge has no pcurve on the face");
  // How far the original pcurve already is from its edge (within the edge tolerance): a
  // recomputed pcurve is judged against the edge, and need not be closer than the original.
  original_gap = 0;
  if (!ce.degenerate)
    for (int k = 0; k <= 256; ++k) {
      double t = pf + (pl - pf) * k / 256;
      gp_Pnt2d uv = pc->Value(t);
      double te = ce.first + (t - pf) / (pl - pf) * (ce.last - ce.first);
      original_gap = std::max(original_gap, cs.original->Value(uv.X(), uv.Y()).Distance(ce.original->Value(te)));
    }
  const double accept = tol + original_gap;
  // 1. Exact: where the surface keeps its parameters (B-splines, planes) and the pcurve
  // converts with the same parameter map as the edge, its NURBS form is the answer.
  if (cs.identity_map || cs.kind == "plane") {
    Handle(Geom2d_BSplineCurve) b =
        Geom2dConvert::CurveToBSplineCurve(new Geom2d_TrimmedCurve(pc, pf, pl));
    clamp(b);
    const double su = 1e-7 * (cs.su1 - cs.su0), sv = 1e-7 * (cs.sv1 - cs.sv0);
    bool in_domain = std::abs(b->FirstParameter() - ce.n0) < 1e-12 * (1 + std::abs(ce.n0)) &&
                     std::abs(b->LastParameter() - ce.n1) < 1e-12 * (1 + std::abs(ce.n1));
    for (int i = 1; i <= b->NbPoles() && in_domain; ++i) {
      gp_Pnt2d p = b->Pole(i);
      in_domain = p.X() >= cs.su0 - su && p.X() <= cs.su1 + su && p.Y() >= cs.sv0 - sv &&
                  p.Y() <= cs.sv1 + sv;
    }
    if (in_domain) {
      gap = pcurve_gap(cs.nurbs, b, ce, 64);
      if (gap <= accept) {
        // An exact conversion of the same curve on the same surface parameters (a conic
        // pcurve is reparameterised exactly as its edge is): nothing added.
        deviation = 0;
        return b;
      }
    }
  }
  // 2. Interpolate mapped samples (s, t) = map(pcurve(τ)) at t' = edge_param(τ). The maps
  // are smooth between breakpoints (knots of the curves, crossings of the surface's knot
  // lines) but may kink there, so each piece is interpolated on its own and the pieces are
  // joined C0. A pcurve in another period of a periodic surface is moved into the mapped box.
  double shift_u = 0, shift_v = 0;
  {
    gp_Pnt2d mid = pc->Value(0.5 * (pf + pl));
    cs.wrap_offset(mid.X(), mid.Y(), shift_u, shift_v);
  }
  auto sample = [&](double tau, gp_Pnt2d &st, double &tp) {
    gp_Pnt2d uv = pc->Value(tau);
    double s, t;
    cs.map_uv(uv.X() + shift_u, uv.Y() + shift_v, s, t);
    st = gp_Pnt2d(s, t);
    tp = ce.degenerate ? tau : edge_param(ce, tau);
  };
  auto tau_of_edge_param = [&](double t) {  // pcurve and edge share the parameter (SameRange)
    return ce.last == ce.first ? pf : pf + (t - ce.first) / (ce.last - ce.first) * (pl - pf);
  };
  std::vector<double> breaks{pf, pl};
  // Knots of the original pcurve and edge curve: their derivatives may jump there.
  auto add_knots = [&](const TColStd_Array1OfReal &knots, double a, double b, bool is_edge_param) {
    for (int k = knots.Lower(); k <= knots.Upper(); ++k) {
      double x = knots(k);
      if (x <= a || x >= b) continue;
      breaks.push_back(is_edge_param ? tau_of_edge_param(x) : x);
    }
  };
  {
    Handle(Geom2d_Curve) base2 = pc;
    while (auto t = Handle(Geom2d_TrimmedCurve)::DownCast(base2)) base2 = t->BasisCurve();
    if (auto b = Handle(Geom2d_BSplineCurve)::DownCast(base2)) add_knots(b->Knots(), pf, pl, false);
    if (!ce.degenerate) {
      Handle(Geom_Curve) base3 = ce.original;
      while (auto t = Handle(Geom_TrimmedCurve)::DownCast(base3)) base3 = t->BasisCurve();
      if (auto b = Handle(Geom_BSplineCurve)::DownCast(base3)) add_knots(b->Knots(), ce.first, ce.last, true);
    }
  }
  if (!ce.degenerate)
    for (int k = 2; k < ce.nurbs->NbKnots(); ++k) {
      double kp = ce.nurbs->Knot(k);
      double t = invert_on_curve(ce.original, ce.nurbs->Value(kp),
                                 ce.first + (kp - ce.n0) / (ce.n1 - ce.n0) * (ce.last - ce.first),
                                 ce.first, ce.last);
      breaks.push_back(tau_of_edge_param(t));
    }
  {
    // Crossings of interior knot lines of the surface, located by bisection on τ.
    std::vector<double> ku, kv;
    for (int k = 2; k < cs.nurbs->NbUKnots(); ++k) ku.push_back(cs.nurbs->UKnot(k));
    for (int k = 2; k < cs.nurbs->NbVKnots(); ++k) kv.push_back(cs.nurbs->VKnot(k));
    const int m = 64;
    std::vector<gp_Pnt2d> st(m + 1);
    for (int k = 0; k <= m; ++k) {
      double tp;
      sample(pf + (pl - pf) * k / m, st[k], tp);
    }
    auto cross = [&](const std::vector<double> &knots, int coord) {
      for (double kn : knots)
        for (int k = 0; k < m; ++k) {
          double a = st[k].Coord(coord) - kn, b = st[k + 1].Coord(coord) - kn;
          double lo = pf + (pl - pf) * k / m, hi = pf + (pl - pf) * (k + 1) / m;
          if (b == 0) breaks.push_back(hi);  // a sample right on the knot line
          if (a == 0 || b == 0 || (a > 0) == (b > 0)) continue;
          for (int it = 0; it < 60; ++it) {
            double mid = 0.5 * (lo + hi), tp;
            gp_Pnt2d q;
            sample(mid, q, tp);
            if ((q.Coord(coord) - kn > 0) == (a > 0)) lo = mid; else hi = mid;
          }
          breaks.push_back(0.5 * (lo + hi));
        }
    };
    cross(ku, 1);
    cross(kv, 2);
  }
  std::sort(breaks.begin(), breaks.end());
  const double min_gap = 1e-9 * std::max(1.0, std::abs(pl - pf));
  std::vector<double> pieces;
  for (double b : breaks)
    if (pieces.empty() || b - pieces.back() > min_gap) pieces.push_back(b);
  pieces.back() = pl;

  deviation = 0;
  std::vector<Handle(Geom2d_BSplineCurve)> pieces_made;
  recomputed = true;
  for (size_t p = 0; p + 1 < pieces.size(); ++p) {
    const double a = pieces[p], b = pieces[p + 1];
    Handle(Geom2d_BSplineCurve) best;
    double best_gap = Precision::Infinite(), best_source = 0;
    for (int n = 4; n <= 1024; n *= 2) {
      Handle(TColgp_HArray1OfPnt2d) pts = new TColgp_HArray1OfPnt2d(1, n + 1);
      Handle(TColStd_HArray1OfReal) par = new TColStd_HArray1OfReal(1, n + 1);
      bool monotone = true;
      for (int k = 0; k <= n; ++k) {
        double tau = a + (b - a) * k / n, tp;
        gp_Pnt2d st;
        sample(tau, st, tp);
        if (p == 0 && k == 0) tp = ce.n0;
        if (p + 2 == pieces.size() && k == n) tp = ce.n1;
        if (k > 0 && !(tp > par->Value(k))) monotone = false;
        pts->SetValue(k + 1, st);
        par->SetValue(k + 1, tp);
      }
      if (!monotone) fail("pcurve parameter map is not monotone");
      Geom2dAPI_Interpolate interp(pts, par, Standard_False, 1e-15);
      interp.Perform();
      if (!interp.IsDone()) fail("pcurve interpolation failed");
      Handle(Geom2d_BSplineCurve) c = interp.Curve();
      // Check between the samples, where the interpolant is least accurate: against the
      // mapped data to decide when to stop, against the source surface along the source
      // pcurve to report what the export adds (they differ only where the source pcurve
      // strays outside its surface's domain).
      double worst = 0, worst_source = 0;
      for (int k = 0; k < n; ++k) {
        double tau = a + (b - a) * (k + 0.5) / n, tp;
        gp_Pnt2d st;
        sample(tau, st, tp);
        gp_Pnt2d got = c->Value(tp), uv = pc->Value(tau);
        gp_Pnt ours = cs.nurbs->Value(got.X(), got.Y());
        worst = std::max(worst, cs.nurbs->Value(st.X(), st.Y()).Distance(ours));
        worst_source = std::max(worst_source, cs.original->Value(uv.X(), uv.Y()).Distance(ours));
      }
      if (worst < best_gap) {
        best_gap = worst;
        best_source = worst_source;
        best = c;
      }
      if (worst <= tol) break;
    }
    deviation = std::max(deviation, best_source);
    pieces_made.push_back(best);
  }
  Handle(Geom2d_BSplineCurve) joined = join_c0(pieces_made);
  // Reported against the edge curve itself, as BRepCheck will judge it.
  gap = pcurve_gap(cs.nurbs, joined, ce, 64 * static_cast<int>(pieces_made.size()));
  return joined;
}

void frame_of(const gp_Ax3 &ax, rust::Vec<double> &out) {
  const gp_Pnt &o = ax.Location();
  const gp_Dir &x = ax.XDirection(), &y = ax.YDirection(), &z = ax.Direction();
  for (double v : {o.X(), o.Y(), o.Z(), x.X(), x.Y(), x.Z(), y.X(), y.Y(), y.Z(), z.X(), z.Y(), z.Z()})
    out.push_back(v);
}

void analytic_params(const ConvertedSurface &cs, FaceData &fd) {
  Handle(Geom_Surface) s = cs.original;
  while (auto t = Handle(Geom_RectangularTrimmedSurface)::DownCast(s)) s = t->BasisSurface();
  if (auto p = Handle(Geom_Plane)::DownCast(s)) {
    frame_of(p->Position(), fd.frame);
  } else if (auto c = Handle(Geom_CylindricalSurface)::DownCast(s)) {
    frame_of(c->Position(), fd.frame);
    fd.params.push_back(c->Radius());
  } else if (auto k = Handle(Geom_ConicalSurface)::DownCast(s)) {
    frame_of(k->Position(), fd.frame);
    fd.params.push_back(k->RefRadius());
    fd.params.push_back(k->SemiAngle());
  } else if (auto sp = Handle(Geom_SphericalSurface)::DownCast(s)) {
    frame_of(sp->Position(), fd.frame);
    fd.params.push_back(sp->Radius());
  } else if (auto t = Handle(Geom_ToroidalSurface)::DownCast(s)) {
    frame_of(t->Position(), fd.frame);
    fd.params.push_back(t->MajorRadius());
    fd.params.push_back(t->MinorRadius());
  }
}

// Outward normal of face f at the point of its pcurve for edge e at parameter t (original).
bool normal_on_edge(const TopoDS_Edge &e, const TopoDS_Face &f, double frac, gp_Dir &n) {
  double pf, pl;
  Handle(Geom2d_Curve) pc = BRep_Tool::CurveOnSurface(e, f, pf, pl);
  if (pc.IsNull()) return false;
  gp_Pnt2d uv = pc->Value(pf + (pl - pf) * frac);
  BRepAdaptor_Surface ad(f, Standard_False);
  BRepLProp_SLProps props(ad, uv.X(), uv.Y(), 1, 1e-9);
  if (!props.IsNormalDefined()) return false;
  n = props.Normal();
  if (f.Orientation() == TopAbs_REVERSED) n.Reverse();
  return true;
}

uint32_t continuity_of(const TopoDS_Edge &e, const std::vector<TopoDS_Face> &faces) {
  if (faces.size() != 2) return 2;
  // Tangent when the outward normals agree (within 1e-3 rad) along the edge.
  for (double frac : {0.1, 0.5, 0.9}) {
    gp_Dir n0, n1;
    if (!normal_on_edge(e, faces[0], frac, n0) || !normal_on_edge(e, faces[1], frac, n1)) return 0;
    if (n0.Angle(n1) > 1e-3) return 0;
  }
  return 1;
}

}  // namespace

DesignData export_design(const Shape &shape, const ExportOptions &opt) {
  OCC_CATCH_SIGNALS
  const TopoDS_Shape &S = shape.shape;
  if (S.IsNull()) fail("export: null shape");
  DesignData out;
  TopTools_IndexedMapOfShape faces, edges, vertices, solids;
  TopExp::MapShapes(S, TopAbs_FACE, faces);
  TopExp::MapShapes(S, TopAbs_EDGE, edges);
  TopExp::MapShapes(S, TopAbs_VERTEX, vertices);
  TopExp::MapShapes(S, TopAbs_SOLID, solids);
  out.solid_count = solids.Extent();

  std::vector<int> solid_of(faces.Extent() + 1, -1);
  for (int s = 1; s <= solids.Extent(); ++s)
    for (TopExp_Explorer ex(solids(s), TopAbs_FACE); ex.More(); ex.Next()) {
      int i = faces.FindIndex(ex.Current());
      if (i > 0 && solid_of[i] < 0) solid_of[i] = s - 1;
    }

  for (int i = 1; i <= vertices.Extent(); ++i) {
    const TopoDS_Vertex &v = TopoDS::Vertex(vertices(i));
    gp_Pnt p = BRep_Tool::Pnt(v);
    out.vertices.push_back(VertexData{p.X(), p.Y(), p.Z(), BRep_Tool::Tolerance(v)});
  }

  // Edges: exact NURBS curve, vertices, faces, continuity.
  TopTools_IndexedDataMapOfShapeListOfShape edge_faces;
  TopExp::MapShapesAndUniqueAncestors(S, TopAbs_EDGE, TopAbs_FACE, edge_faces);
  std::vector<ConvertedEdge> cedges(edges.Extent() + 1);
  for (int i = 1; i <= edges.Extent(); ++i) {
    TopoDS_Edge e = TopoDS::Edge(edges(i));
    e.Orientation(TopAbs_FORWARD);
    ConvertedEdge &ce = cedges[i];
    try {
      ce = convert_edge(e);
    } catch (const Standard_Failure &x) {
      fail("Edge" + std::to_string(i) + ": " + x.DynamicType()->Name() + ": " +
           (x.GetMessageString() ? x.GetMessageString() : ""));
    }
    EdgeData ed;
    ed.id = i - 1;
    ed.has_curve = !ce.degenerate;
    if (!ce.degenerate) ed.curve = curve3_data(ce.nurbs);
    ed.first = ce.n0;
    ed.last = ce.n1;
    ed.tolerance = BRep_Tool::Tolerance(e);
    ed.degenerate = ce.degenerate;
    TopoDS_Vertex v0, v1;
    TopExp::Vertices(e, v0, v1);
    ed.v0 = v0.IsNull() ? 0 : vertices.FindIndex(v0) - 1;
    ed.v1 = v1.IsNull() ? 0 : vertices.FindIndex(v1) - 1;
    std::vector<TopoDS_Face> fl;
    int k = edge_faces.FindIndex(e);
    if (k > 0)
      for (TopTools_ListIteratorOfListOfShape it(edge_faces(k)); it.More(); it.Next()) {
        fl.push_back(TopoDS::Face(it.Value()));
        ed.faces.push_back(faces.FindIndex(it.Value()) - 1);
      }
    ed.continuity = ce.degenerate ? 2 : continuity_of(e, fl);
    out.edges.push_back(std::move(ed));
  }

  // Tessellation on a copy: BRepMesh writes triangulations into the shape it meshes.
  TopoDS_Shape mesh_copy;
  TopTools_IndexedMapOfShape mesh_faces;
  if (opt.mesh_deflection > 0) {
    mesh_copy = BRepBuilderAPI_Copy(S, Standard_True, Standard_False).Shape();
    BRepMesh_IncrementalMesh mesher(mesh_copy, opt.mesh_deflection, Standard_False,
                                    opt.mesh_angle > 0 ? opt.mesh_angle : 0.5, Standard_True);
    TopExp::MapShapes(mesh_copy, TopAbs_FACE, mesh_faces);
    if (mesh_faces.Extent() != faces.Extent()) fail("export: copy for meshing changed the face count");
  }

  for (int i = 1; i <= faces.Extent(); ++i) {
    const TopoDS_Face &F = TopoDS::Face(faces(i));
    const std::string where = "Face" + std::to_string(i);
    FaceData fd;
    fd.id = i - 1;
    fd.reversed = F.Orientation() == TopAbs_REVERSED;
    fd.solid = solid_of[i];
    fd.tolerance = BRep_Tool::Tolerance(F);
    std::string step = "converting its surface";
    try {
      ConvertedSurface cs = convert_face_surface(F);
      fd.kind = cs.kind;
      fd.occt_type = cs.occt_type;
      analytic_params(cs, fd);
      fd.surface = surface_data(cs.nurbs);
      fd.nurbs_tolerance = cs.nurbs_tolerance;
      for (double b : {cs.su0, cs.su1, cs.sv0, cs.sv1}) fd.uv_bounds.push_back(b);
      Handle(Geom_Surface) basis = cs.original;
      while (auto t = Handle(Geom_RectangularTrimmedSurface)::DownCast(basis)) basis = t->BasisSurface();
      fd.surface.periodic_u = basis->IsUPeriodic() && cs.kind != "bspline"
                                  ? std::abs((cs.ou1 - cs.ou0) - basis->UPeriod()) < 1e-9
                                  : basis->IsUPeriodic();
      fd.surface.periodic_v = basis->IsVPeriodic() && cs.kind != "bspline"
                                  ? std::abs((cs.ov1 - cs.ov0) - basis->VPeriod()) < 1e-9
                                  : basis->IsVPeriodic();

      // Wires of the forward face: edge orientations relative to the face's own surface.
      TopoDS_Face Ff = TopoDS::Face(F.Oriented(TopAbs_FORWARD));
      TopoDS_Wire outer = BRepTools::OuterWire(Ff);
      std::vector<TopoDS_Wire> wires;
      if (!outer.IsNull()) wires.push_back(outer);
      for (TopoDS_Iterator it(Ff); it.More(); it.Next())
        if (it.Value().ShapeType() == TopAbs_WIRE && !it.Value().IsSame(outer))
          wires.push_back(TopoDS::Wire(it.Value()));
      for (const TopoDS_Wire &w : wires) {
        WireData wd;
        for (TopoDS_Iterator it(w); it.More(); it.Next()) {
          const TopoDS_Edge &e = TopoDS::Edge(it.Value());
          int ei = edges.FindIndex(e);
          step = "pcurve of Edge" + std::to_string(ei) + " on the " + cs.kind + " (" +
                 (cedges[ei].degenerate ? std::string("degenerate") : cedges[ei].original->DynamicType()->Name()) + ")";
          EdgeUseData use;
          use.edge = ei - 1;
          use.reversed = e.Orientation() == TopAbs_REVERSED;
          use.seam = BRep_Tool::IsClosed(e, Ff);
          double gap = 0, source_gap = 0, deviation = 0;
          bool recomputed = false;
          Handle(Geom2d_BSplineCurve) pc = convert_pcurve(e, Ff, cs, cedges[ei], opt.pcurve_tolerance,
                                                          gap, source_gap, deviation, recomputed);
          use.pcurve = curve2_data(pc);
          use.pcurve_error = gap;
          use.source_gap = source_gap;
          use.pcurve_deviation = deviation;
          use.recomputed = recomputed;
          wd.edges.push_back(std::move(use));
        }
        fd.wires.push_back(std::move(wd));
      }

      step = "tessellation";
      if (opt.mesh_deflection > 0) {
        const TopoDS_Face &MF = TopoDS::Face(mesh_faces(i));
        TopLoc_Location loc;
        Handle(Poly_Triangulation) tri = BRep_Tool::Triangulation(MF, loc);
        if (!tri.IsNull()) {
          const gp_Trsf tr = loc.Transformation();
          for (int n = 1; n <= tri->NbNodes(); ++n) {
            gp_Pnt p = tri->Node(n).Transformed(tr);
            fd.mesh_vertices.push_back(p.X());
            fd.mesh_vertices.push_back(p.Y());
            fd.mesh_vertices.push_back(p.Z());
            double s = 0, t = 0;
            if (tri->HasUVNodes()) {
              gp_Pnt2d uv = tri->UVNode(n);
              double du, dv;
              cs.wrap_offset(uv.X(), uv.Y(), du, dv);
              cs.map_uv(uv.X() + du, uv.Y() + dv, s, t);
            }
            fd.mesh_uv.push_back(s);
            fd.mesh_uv.push_back(t);
          }
          for (int n = 1; n <= tri->NbTriangles(); ++n) {
            int a, b, c;
            tri->Triangle(n).Get(a, b, c);
            if (fd.reversed) std::swap(b, c);
            fd.mesh_triangles.push_back(a - 1);
            fd.mesh_triangles.push_back(b - 1);
            fd.mesh_triangles.push_back(c - 1);
          }
        }
      }
    } catch (const Standard_Failure &x) {
      fail(where + ", " + step + ": " + x.DynamicType()->Name() + ": " +
           (x.GetMessageString() ? x.GetMessageString() : ""));
    } catch (const std::exception &x) {
      fail(where + ", " + step + ": " + x.what());
    }
    out.faces.push_back(std::move(fd));
  }
  return out;
}

rust::Vec<double> eval_exported_surface(const Shape &shape, uint32_t face,
                                        rust::Slice<const double> uv) {
  TopTools_IndexedMapOfShape faces;
  TopoDS_Face F = face_at(shape.shape, face, faces);
  ConvertedSurface cs = convert_face_surface(F);
  rust::Vec<double> out;
  for (size_t k = 0; k + 1 < uv.size(); k += 2) {
    gp_Pnt p;
    gp_Vec du, dv, duu, dvv, duv;
    cs.nurbs->D2(uv[k], uv[k + 1], p, du, dv, duu, dvv, duv);
    for (double x : {p.X(), p.Y(), p.Z(), du.X(), du.Y(), du.Z(), dv.X(), dv.Y(), dv.Z(),
                     duu.X(), duu.Y(), duu.Z(), dvv.X(), dvv.Y(), dvv.Z(), duv.X(), duv.Y(), duv.Z()})
      out.push_back(x);
  }
  return out;
}

}  // namespace asbuilt
