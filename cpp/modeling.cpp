// Design parts for the synthetic test data; see modeling.h.
#include "modeling.h"

#include <BRepAdaptor_Curve.hxx>
#include <BRepAlgoAPI_Cut.hxx>
#include <BRepBuilderAPI_MakeEdge.hxx>
#include <BRepBuilderAPI_MakeFace.hxx>
#include <BRepBuilderAPI_MakeWire.hxx>
#include <BRepCheck_Analyzer.hxx>
#include <BRepFilletAPI_MakeChamfer.hxx>
#include <BRepFilletAPI_MakeFillet.hxx>
#include <BRepOffsetAPI_ThruSections.hxx>
#include <BRepPrimAPI_MakeBox.hxx>
#include <BRepPrimAPI_MakeCylinder.hxx>
#include <BRepPrimAPI_MakeRevol.hxx>
#include <BRep_Tool.hxx>
#include <GC_MakeArcOfCircle.hxx>
#include <GeomAPI_Interpolate.hxx>
#include <Geom_BSplineCurve.hxx>
#include <Geom_TrimmedCurve.hxx>
#include <TColgp_HArray1OfPnt.hxx>
#include <TopExp_Explorer.hxx>
#include <TopoDS.hxx>
#include <TopoDS_Edge.hxx>
#include <TopoDS_Shell.hxx>
#include <TopoDS_Solid.hxx>
#include <TopoDS_Wire.hxx>
#include <gp_Ax1.hxx>
#include <gp_Ax2.hxx>
#include <gp_Circ.hxx>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "asbuilt-occt/src/modeling.rs.h"

namespace asbuilt {
namespace {

[[noreturn]] void fail_model(const std::string &what) { throw std::runtime_error(what); }

/// The one solid of `s`, checked: BRepCheck_Analyzer valid, every shell closed.
std::unique_ptr<Shape> checked_solid(const TopoDS_Shape &s, const char *what) {
  if (s.IsNull()) fail_model(std::string(what) + ": OCCT returned a null shape");
  TopoDS_Shape solid;
  int solids = 0;
  for (TopExp_Explorer ex(s, TopAbs_SOLID); ex.More(); ex.Next()) {
    solid = ex.Current();
    ++solids;
  }
  if (solids != 1)
    fail_model(std::string(what) + ": expected one solid, got " + std::to_string(solids));
  BRepCheck_Analyzer check(solid);
  if (!check.IsValid()) fail_model(std::string(what) + ": BRepCheck_Analyzer says the solid is invalid");
  for (TopExp_Explorer ex(solid, TopAbs_SHELL); ex.More(); ex.Next()) {
    if (!BRep_Tool::IsClosed(ex.Current()))
      fail_model(std::string(what) + ": a shell of the solid is not closed");
  }
  return std::make_unique<Shape>(solid);
}

TopoDS_Shape cut(const TopoDS_Shape &a, const TopoDS_Shape &b, const char *what) {
  BRepAlgoAPI_Cut op(a, b);
  if (!op.IsDone() || op.HasErrors()) fail_model(std::string(what) + ": boolean cut failed");
  return op.Shape();
}

Handle(Geom_BSplineCurve) interpolate(const std::vector<gp_Pnt> &pts, const char *what) {
  Handle(TColgp_HArray1OfPnt) arr = new TColgp_HArray1OfPnt(1, static_cast<int>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) arr->SetValue(static_cast<int>(i) + 1, pts[i]);
  GeomAPI_Interpolate interp(arr, Standard_False, 1e-9);
  interp.Perform();
  if (!interp.IsDone()) fail_model(std::string(what) + ": B-spline interpolation failed");
  return interp.Curve();
}

TopoDS_Wire wire_of(const std::vector<TopoDS_Edge> &edges, const char *what) {
  BRepBuilderAPI_MakeWire mw;
  for (const auto &e : edges) mw.Add(e);
  if (!mw.IsDone()) fail_model(std::string(what) + ": wire is not connected");
  return mw.Wire();
}

}  // namespace

std::unique_ptr<Shape> make_machined(const MachinedSpec &p) {
  const double L = p.length, W = p.width, H = p.height;
  if (!(L > 0 && W > 0 && H > 0)) fail_model("make_machined: length, width and height must be > 0");
  if (p.holes.size() % 4 != 0) fail_model("make_machined: holes must be (x, y, diameter, depth) quadruples");
  TopoDS_Shape s = BRepPrimAPI_MakeBox(gp_Pnt(-L / 2, -W / 2, 0), L, W, H).Shape();

  if (p.corner_radius > 0) {
    BRepFilletAPI_MakeFillet fillet(s);
    for (TopExp_Explorer ex(s, TopAbs_EDGE); ex.More(); ex.Next()) {
      const TopoDS_Edge &e = TopoDS::Edge(ex.Current());
      BRepAdaptor_Curve c(e);
      if (c.GetType() == GeomAbs_Line && std::abs(c.Line().Direction().Z()) > 0.99)
        fillet.Add(p.corner_radius, e);
    }
    fillet.Build();
    if (!fillet.IsDone()) fail_model("make_machined: corner fillets failed");
    s = fillet.Shape();
  }

  if (p.step_length > 0 && p.step_depth > 0) {
    const double x0 = L / 2 - p.step_length;
    TopoDS_Shape tool =
        BRepPrimAPI_MakeBox(gp_Pnt(x0, -W / 2 - 1, H - p.step_depth), p.step_length + 1, W + 2, p.step_depth + 1)
            .Shape();
    s = cut(s, tool, "make_machined: step");
  }

  const size_t nh = p.holes.size() / 4;
  for (size_t i = 0; i < nh; ++i) {
    const double x = p.holes[4 * i], y = p.holes[4 * i + 1], d = p.holes[4 * i + 2], depth = p.holes[4 * i + 3];
    if (!(d > 0)) fail_model("make_machined: hole " + std::to_string(i) + ": diameter must be > 0");
    const bool through = depth <= 0;
    const double z0 = through ? -1.0 : H - depth;
    const double h = through ? H + 2.0 : depth + 1.0;
    TopoDS_Shape tool = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(x, y, z0), gp::DZ()), d / 2, h).Shape();
    s = cut(s, tool, "make_machined: hole");
  }

  if (p.chamfer > 0) {
    BRepFilletAPI_MakeChamfer chamfer(s);
    int added = 0;
    for (TopExp_Explorer ex(s, TopAbs_EDGE); ex.More(); ex.Next()) {
      const TopoDS_Edge &e = TopoDS::Edge(ex.Current());
      BRepAdaptor_Curve c(e);
      if (c.GetType() != GeomAbs_Circle) continue;
      const gp_Circ circ = c.Circle();
      const gp_Pnt o = circ.Location();
      if (std::abs(o.Z() - H) > 1e-6) continue;
      for (size_t i = 0; i < nh; ++i) {
        if (p.holes[4 * i + 3] > 0) continue;
        if (std::abs(o.X() - p.holes[4 * i]) < 1e-6 && std::abs(o.Y() - p.holes[4 * i + 1]) < 1e-6 &&
            std::abs(circ.Radius() - p.holes[4 * i + 2] / 2) < 1e-6) {
          chamfer.Add(p.chamfer, e);
          ++added;
        }
      }
    }
    if (added > 0) {
      chamfer.Build();
      if (!chamfer.IsDone()) fail_model("make_machined: hole chamfers failed");
      s = chamfer.Shape();
    }
  }
  return checked_solid(s, "make_machined");
}

std::unique_ptr<Shape> make_nozzle(const NozzleSpec &p) {
  const double L = p.length, ri = p.inlet_radius, rt = p.throat_radius, re = p.exit_radius;
  if (!(L > 0 && rt > 0 && ri >= rt && re >= rt && p.wall > 0 && p.throat_position > 0 && p.throat_position < 1))
    fail_model("make_nozzle: need length > 0, inlet, exit >= throat > 0, wall > 0, 0 < throat_position < 1");
  const double zt = p.throat_position * L;
  // Cosine blends meet the throat with zero slope, so r(z) is C1 and the interpolant smooth.
  auto radius = [&](double z) {
    if (z <= zt) return rt + (ri - rt) * 0.5 * (1 + std::cos(M_PI * z / zt));
    return rt + (re - rt) * 0.5 * (1 - std::cos(M_PI * (z - zt) / (L - zt)));
  };
  const int n = 17;
  std::vector<gp_Pnt> inner, outer;
  for (int i = 0; i < n; ++i) {
    const double z = L * i / (n - 1);
    inner.emplace_back(radius(z), 0, z);
  }
  for (int i = n - 1; i >= 0; --i) {
    const double z = L * i / (n - 1);
    outer.emplace_back(radius(z) + p.wall, 0, z);
  }
  std::vector<TopoDS_Edge> edges;
  edges.push_back(BRepBuilderAPI_MakeEdge(interpolate(inner, "make_nozzle: inner profile")).Edge());
  edges.push_back(BRepBuilderAPI_MakeEdge(inner.back(), outer.front()).Edge());
  edges.push_back(BRepBuilderAPI_MakeEdge(interpolate(outer, "make_nozzle: outer profile")).Edge());
  edges.push_back(BRepBuilderAPI_MakeEdge(outer.back(), inner.front()).Edge());
  TopoDS_Wire w = wire_of(edges, "make_nozzle: profile");
  BRepBuilderAPI_MakeFace mf(w, Standard_True);
  if (!mf.IsDone()) fail_model("make_nozzle: profile face failed");
  BRepPrimAPI_MakeRevol revol(mf.Face(), gp_Ax1(gp_Pnt(0, 0, 0), gp::DZ()));
  revol.Build();
  if (!revol.IsDone()) fail_model("make_nozzle: revolution failed");
  return checked_solid(revol.Shape(), "make_nozzle");
}

std::unique_ptr<Shape> make_inlet(const InletSpec &p) {
  const double a = p.rect_width, b = p.rect_height, R = p.circle_radius, L = p.length, oy = p.circle_offset_y;
  const double w = p.middle_blend;
  if (!(a > 0 && b > 0 && R > 0 && L > 0 && w > 0 && w < 1))
    fail_model("make_inlet: need positive sizes and 0 < middle_blend < 1");
  // Corners counter-clockwise from (+a/2, +b/2); the circle is split at the same polar angles
  // so that each rectangle side lofts into one arc.
  const double a0 = std::atan2(b, a);
  const double ang[5] = {a0, M_PI - a0, M_PI + a0, 2 * M_PI - a0, 2 * M_PI + a0};
  const gp_Pnt corner[5] = {gp_Pnt(a / 2, b / 2, 0), gp_Pnt(-a / 2, b / 2, 0), gp_Pnt(-a / 2, -b / 2, 0),
                            gp_Pnt(a / 2, -b / 2, 0), gp_Pnt(a / 2, b / 2, 0)};
  auto rect_at = [&](int k, double s) {
    return gp_Pnt(corner[k].X() + s * (corner[k + 1].X() - corner[k].X()),
                  corner[k].Y() + s * (corner[k + 1].Y() - corner[k].Y()), 0);
  };
  auto circ_at = [&](int k, double s) {
    const double t = ang[k] + s * (ang[k + 1] - ang[k]);
    return gp_Pnt(R * std::cos(t), oy + R * std::sin(t), L);
  };
  std::vector<TopoDS_Edge> rect, mid, circ;
  const gp_Circ circle(gp_Ax2(gp_Pnt(0, oy, L), gp::DZ(), gp::DX()), R);
  // Shared junction points of the middle section, so consecutive edges share vertices exactly.
  std::vector<gp_Pnt> mid_corner;
  for (int k = 0; k < 4; ++k) {
    const gp_Pnt r = rect_at(k, 0), c = circ_at(k, 0);
    mid_corner.emplace_back((1 - w) * r.X() + w * c.X(), (1 - w) * r.Y() + w * c.Y(), L / 2);
  }
  mid_corner.push_back(mid_corner.front());
  for (int k = 0; k < 4; ++k) {
    rect.push_back(BRepBuilderAPI_MakeEdge(corner[k], corner[k + 1]).Edge());
    std::vector<gp_Pnt> pts;
    const int n = 9;
    for (int i = 0; i < n; ++i) {
      const double s = double(i) / (n - 1);
      if (i == 0) { pts.push_back(mid_corner[k]); continue; }
      if (i == n - 1) { pts.push_back(mid_corner[k + 1]); continue; }
      const gp_Pnt r = rect_at(k, s), c = circ_at(k, s);
      pts.emplace_back((1 - w) * r.X() + w * c.X(), (1 - w) * r.Y() + w * c.Y(), L / 2);
    }
    mid.push_back(BRepBuilderAPI_MakeEdge(interpolate(pts, "make_inlet: middle section")).Edge());
    GC_MakeArcOfCircle arc(circle, ang[k], ang[k + 1], Standard_True);
    if (!arc.IsDone()) fail_model("make_inlet: arc failed");
    circ.push_back(BRepBuilderAPI_MakeEdge(arc.Value()).Edge());
  }
  BRepOffsetAPI_ThruSections loft(Standard_True, Standard_False, 1e-6);
  loft.CheckCompatibility(Standard_False);
  loft.AddWire(wire_of(rect, "make_inlet: rectangle"));
  loft.AddWire(wire_of(mid, "make_inlet: middle section"));
  loft.AddWire(wire_of(circ, "make_inlet: circle"));
  loft.Build();
  if (!loft.IsDone()) fail_model("make_inlet: loft failed");
  return checked_solid(loft.Shape(), "make_inlet");
}

}  // namespace asbuilt
