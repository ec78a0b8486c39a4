// Exact NURBS form of faces and edges, and the parameter maps to it.
//
// GeomConvert gives exact rational B-splines for analytic surfaces and conics, but with a
// different parameterisation (a circle's angle becomes a rational parameter). Points keep
// their position, so we map parameters by local Newton inversion; the maps are monotone and
// close to linear, so the linear guess converges in a few steps.
#include "common.h"

#include <BRepTools.hxx>
#include <BRep_Tool.hxx>
#include <Geom2dConvert.hxx>
#include <Geom2d_TrimmedCurve.hxx>
#include <GeomConvert.hxx>
#include <GeomConvert_ApproxSurface.hxx>
#include <Geom_BezierSurface.hxx>
#include <Geom_ConicalSurface.hxx>
#include <Geom_CylindricalSurface.hxx>
#include <Geom_OffsetSurface.hxx>
#include <Geom_Plane.hxx>
#include <Geom_RectangularTrimmedSurface.hxx>
#include <Geom_SphericalSurface.hxx>
#include <Geom_SurfaceOfRevolution.hxx>
#include <Geom_ElementarySurface.hxx>
#include <Geom_ToroidalSurface.hxx>
#include <Precision.hxx>
#include <TColStd_Array1OfInteger.hxx>
#include <TColStd_Array1OfReal.hxx>
#include <TColStd_Array2OfReal.hxx>
#include <TColgp_Array1OfPnt.hxx>
#include <TColgp_Array1OfPnt2d.hxx>
#include <TColgp_Array2OfPnt.hxx>
#include <TopExp_Explorer.hxx>
#include <TopoDS.hxx>

#include <algorithm>
#include <cmath>

namespace asbuilt {

// ---------------------------------------------------------------- arrays in and out

NurbsSurfaceData surface_data(const Handle(Geom_BSplineSurface) &s) {
  NurbsSurfaceData d;
  d.degree_u = s->UDegree();
  d.degree_v = s->VDegree();
  for (int i = 1; i <= s->NbUKnots(); ++i) {
    d.knots_u.push_back(s->UKnot(i));
    d.mults_u.push_back(s->UMultiplicity(i));
  }
  for (int i = 1; i <= s->NbVKnots(); ++i) {
    d.knots_v.push_back(s->VKnot(i));
    d.mults_v.push_back(s->VMultiplicity(i));
  }
  const bool rational = s->IsURational() || s->IsVRational();
  for (int i = 1; i <= s->NbUPoles(); ++i)
    for (int j = 1; j <= s->NbVPoles(); ++j) {
      gp_Pnt p = s->Pole(i, j);
      d.poles.push_back(p.X());
      d.poles.push_back(p.Y());
      d.poles.push_back(p.Z());
      if (rational) d.weights.push_back(s->Weight(i, j));
    }
  return d;
}

namespace {
template <class C>
void knots_of(const C &c, NurbsCurveData &d) {
  d.degree = c->Degree();
  for (int i = 1; i <= c->NbKnots(); ++i) {
    d.knots.push_back(c->Knot(i));
    d.mults.push_back(c->Multiplicity(i));
  }
}

void check_knots(const rust::Vec<double> &knots, const rust::Vec<uint32_t> &mults,
                 const std::string &what) {
  if (knots.size() < 2 || knots.size() != mults.size())
    fail(what + ": need >= 2 knots and one multiplicity per knot (got " +
         std::to_string(knots.size()) + " knots, " + std::to_string(mults.size()) + " mults)");
}
}  // namespace

NurbsCurveData curve3_data(const Handle(Geom_BSplineCurve) &c) {
  NurbsCurveData d;
  d.dim = 3;
  knots_of(c, d);
  for (int i = 1; i <= c->NbPoles(); ++i) {
    gp_Pnt p = c->Pole(i);
    d.poles.push_back(p.X());
    d.poles.push_back(p.Y());
    d.poles.push_back(p.Z());
    if (c->IsRational()) d.weights.push_back(c->Weight(i));
  }
  return d;
}

NurbsCurveData curve2_data(const Handle(Geom2d_BSplineCurve) &c) {
  NurbsCurveData d;
  d.dim = 2;
  knots_of(c, d);
  for (int i = 1; i <= c->NbPoles(); ++i) {
    gp_Pnt2d p = c->Pole(i);
    d.poles.push_back(p.X());
    d.poles.push_back(p.Y());
    if (c->IsRational()) d.weights.push_back(c->Weight(i));
  }
  return d;
}

Handle(Geom_BSplineSurface) surface_from(const NurbsSurfaceData &d, const std::string &what) {
  check_knots(d.knots_u, d.mults_u, what + " (u)");
  check_knots(d.knots_v, d.mults_v, what + " (v)");
  size_t nu = 0, nv = 0;
  for (auto m : d.mults_u) nu += m;
  for (auto m : d.mults_v) nv += m;
  if (nu < d.degree_u + 2 || nv < d.degree_v + 2) fail(what + ": too few knots for the degree");
  nu -= d.degree_u + 1;
  nv -= d.degree_v + 1;
  if (d.poles.size() != 3 * nu * nv)
    fail(what + ": expected " + std::to_string(nu * nv) + " poles from the knots, got " +
         std::to_string(d.poles.size() / 3));
  if (!d.weights.empty() && d.weights.size() != nu * nv)
    fail(what + ": expected " + std::to_string(nu * nv) + " weights, got " +
         std::to_string(d.weights.size()));
  TColgp_Array2OfPnt poles(1, nu, 1, nv);
  TColStd_Array2OfReal weights(1, nu, 1, nv);
  for (size_t i = 0; i < nu; ++i)
    for (size_t j = 0; j < nv; ++j) {
      size_t k = i * nv + j;
      poles(i + 1, j + 1) = gp_Pnt(d.poles[3 * k], d.poles[3 * k + 1], d.poles[3 * k + 2]);
      weights(i + 1, j + 1) = d.weights.empty() ? 1.0 : d.weights[k];
    }
  TColStd_Array1OfReal ku(1, d.knots_u.size()), kv(1, d.knots_v.size());
  TColStd_Array1OfInteger mu(1, d.mults_u.size()), mv(1, d.mults_v.size());
  for (size_t i = 0; i < d.knots_u.size(); ++i) {
    ku(i + 1) = d.knots_u[i];
    mu(i + 1) = d.mults_u[i];
  }
  for (size_t i = 0; i < d.knots_v.size(); ++i) {
    kv(i + 1) = d.knots_v[i];
    mv(i + 1) = d.mults_v[i];
  }
  // Geom_BSplineSurface throws Standard_ConstructionError on inconsistent data; the hook in
  // trycatch.h turns it into an Err naming the OCCT type.
  if (d.weights.empty())
    return new Geom_BSplineSurface(poles, ku, kv, mu, mv, d.degree_u, d.degree_v);
  return new Geom_BSplineSurface(poles, weights, ku, kv, mu, mv, d.degree_u, d.degree_v);
}

namespace {
template <class Curve, class Pnt, class PArr>
Handle(Curve) curve_from(const NurbsCurveData &d, const std::string &what, unsigned dim) {
  check_knots(d.knots, d.mults, what);
  if (d.dim != dim) fail(what + ": expected a " + std::to_string(dim) + "-D curve");
  size_t n = d.poles.size() / dim;
  if (d.poles.size() % dim != 0 || n < 2) fail(what + ": bad pole array");
  if (!d.weights.empty() && d.weights.size() != n) fail(what + ": one weight per pole needed");
  PArr poles(1, n);
  TColStd_Array1OfReal w(1, n);
  for (size_t i = 0; i < n; ++i) {
    if constexpr (std::is_same_v<Pnt, gp_Pnt>)
      poles(i + 1) = gp_Pnt(d.poles[3 * i], d.poles[3 * i + 1], d.poles[3 * i + 2]);
    else
      poles(i + 1) = gp_Pnt2d(d.poles[2 * i], d.poles[2 * i + 1]);
    w(i + 1) = d.weights.empty() ? 1.0 : d.weights[i];
  }
  TColStd_Array1OfReal k(1, d.knots.size());
  TColStd_Array1OfInteger m(1, d.mults.size());
  for (size_t i = 0; i < d.knots.size(); ++i) {
    k(i + 1) = d.knots[i];
    m(i + 1) = d.mults[i];
  }
  if (d.weights.empty()) return new Curve(poles, k, m, d.degree);
  return new Curve(poles, w, k, m, d.degree);
}
}  // namespace

Handle(Geom_BSplineCurve) curve3_from(const NurbsCurveData &d, const std::string &what) {
  return curve_from<Geom_BSplineCurve, gp_Pnt, TColgp_Array1OfPnt>(d, what, 3);
}
Handle(Geom2d_BSplineCurve) curve2_from(const NurbsCurveData &d, const std::string &what) {
  return curve_from<Geom2d_BSplineCurve, gp_Pnt2d, TColgp_Array1OfPnt2d>(d, what, 2);
}

// ---------------------------------------------------------------- clamped form

// OCCT's SetUNotPeriodic keeps an unclamped knot vector (end multiplicities below degree + 1,
// knots outside the domain); the core type, like most NURBS code, wants clamped ends.
// Segment() to the domain re-knots the ends with full multiplicity and changes no geometry.
// The domain is read before SetNotPeriodic: one full period from the first knot.
void clamp(Handle(Geom_BSplineSurface) &s) {
  double u0, u1, v0, v1;
  s->Bounds(u0, u1, v0, v1);
  // A periodic surface spans one period from its first knot, whatever Bounds() says.
  if (s->IsUPeriodic()) u1 = u0 + s->UPeriod();
  if (s->IsVPeriodic()) v1 = v0 + s->VPeriod();
  if (s->IsUPeriodic()) s->SetUNotPeriodic();
  if (s->IsVPeriodic()) s->SetVNotPeriodic();
  const int du = s->UDegree(), dv = s->VDegree();
  bool clamped = s->UMultiplicity(1) == du + 1 && s->UMultiplicity(s->NbUKnots()) == du + 1 &&
                 s->VMultiplicity(1) == dv + 1 && s->VMultiplicity(s->NbVKnots()) == dv + 1;
  if (!clamped) s->Segment(u0, u1, v0, v1);
}

template <class C>
void clamp_curve(C &c) {
  double t0 = c->FirstParameter(), t1 = c->LastParameter();
  if (c->IsPeriodic()) t1 = t0 + c->Period();
  if (c->IsPeriodic()) c->SetNotPeriodic();
  const int d = c->Degree();
  if (c->Multiplicity(1) != d + 1 || c->Multiplicity(c->NbKnots()) != d + 1) c->Segment(t0, t1);
}
void clamp(Handle(Geom_BSplineCurve) &c) { clamp_curve(c); }
void clamp(Handle(Geom2d_BSplineCurve) &c) { clamp_curve(c); }

// ---------------------------------------------------------------- local inversion

void invert_on_surface(const Handle(Geom_Surface) &s, const gp_Pnt &p, double &u, double &v,
                       double u0, double u1, double v0, double v1) {
  const double eps_u = 1e-15 * std::max(1.0, std::abs(u1 - u0));
  const double eps_v = 1e-15 * std::max(1.0, std::abs(v1 - v0));
  for (int it = 0; it < 50; ++it) {
    gp_Pnt q;
    gp_Vec su, sv;
    s->D1(u, v, q, su, sv);
    gp_Vec r(p, q);
    // Gauss-Newton on |S(u,v) - p|^2 with a tiny Levenberg term: at a pole one of su, sv
    // vanishes and that parameter must simply stay where the guess put it.
    double a = su.Dot(su), b = su.Dot(sv), c = sv.Dot(sv);
    double lam = 1e-14 * (a + c) + 1e-300;
    a += lam;
    c += lam;
    double g1 = -r.Dot(su), g2 = -r.Dot(sv);
    double det = a * c - b * b;
    if (!(std::abs(det) > 0)) break;
    double du = (c * g1 - b * g2) / det, dv = (a * g2 - b * g1) / det;
    double nu = std::clamp(u + du, u0, u1), nv = std::clamp(v + dv, v0, v1);
    bool done = std::abs(nu - u) <= eps_u && std::abs(nv - v) <= eps_v;
    u = nu;
    v = nv;
    if (done) break;
  }
}

double invert_on_curve(const Handle(Geom_Curve) &c, const gp_Pnt &p, double t, double t0,
                       double t1) {
  const double eps = 1e-15 * std::max(1.0, std::abs(t1 - t0));
  for (int it = 0; it < 50; ++it) {
    gp_Pnt q;
    gp_Vec d1, d2;
    c->D2(t, q, d1, d2);
    gp_Vec r(p, q);
    double f = r.Dot(d1), df = d1.Dot(d1) + r.Dot(d2);
    if (!(df > 0)) df = d1.Dot(d1);
    if (!(df > 0)) break;
    double nt = std::clamp(t - f / df, t0, t1);
    bool done = std::abs(nt - t) <= eps;
    t = nt;
    if (done) break;
  }
  return t;
}

// ---------------------------------------------------------------- surfaces

void ConvertedSurface::map_uv(double u, double v, double &s, double &t) const {
  if (identity_map) {
    s = u;
    t = v;
    return;
  }
  auto lin = [](double x, double a0, double a1, double b0, double b1) {
    return a1 == a0 ? b0 : b0 + (x - a0) / (a1 - a0) * (b1 - b0);
  };
  s = std::clamp(lin(u, ou0, ou1, su0, su1), su0, su1);
  t = std::clamp(lin(v, ov0, ov1, sv0, sv1), sv0, sv1);
  invert_on_surface(nurbs, original->Value(u, v), s, t, su0, su1, sv0, sv1);
}

void ConvertedSurface::wrap_offset(double u, double v, double &du, double &dv) const {
  auto off = [](double x, double lo, double hi, double per) {
    if (per <= 0) return 0.0;
    const double slack = 1e-9 * per;
    double d = 0;
    while (x + d < lo - slack) d += per;
    while (x + d > hi + slack) d -= per;
    return d;
  };
  du = off(u, ou0, ou1, uperiod);
  dv = off(v, ov0, ov1, vperiod);
}

namespace {

Handle(Geom_Surface) unwrap(Handle(Geom_Surface) s) {
  for (;;) {
    if (auto t = Handle(Geom_RectangularTrimmedSurface)::DownCast(s)) {
      s = t->BasisSurface();
      continue;
    }
    return s;
  }
}

// The face's parameter box from its pcurves: the control polygons of their B-spline forms
// bound the curves (convex hull), so the box is never too small. On a periodic surface the
// pcurves may sit in different periods; a seam, where there is one, fixes the period start.
void pcurve_box(const TopoDS_Face &face, double &u0, double &u1, double &v0, double &v1,
                double &seam_u, double &seam_v) {
  u0 = v0 = Precision::Infinite();
  u1 = v1 = -Precision::Infinite();
  seam_u = seam_v = Precision::Infinite();
  for (TopExp_Explorer ex(face, TopAbs_EDGE); ex.More(); ex.Next()) {
    const TopoDS_Edge &e = TopoDS::Edge(ex.Current());
    double f, l;
    Handle(Geom2d_Curve) pc = BRep_Tool::CurveOnSurface(e, face, f, l);
    if (pc.IsNull()) fail("edge without a pcurve on its face");
    Handle(Geom2d_BSplineCurve) b =
        Geom2dConvert::CurveToBSplineCurve(new Geom2d_TrimmedCurve(pc, f, l));
    double eu0 = Precision::Infinite(), eu1 = -eu0, ev0 = eu0, ev1 = -eu0;
    for (int i = 1; i <= b->NbPoles(); ++i) {
      gp_Pnt2d p = b->Pole(i);
      eu0 = std::min(eu0, p.X());
      eu1 = std::max(eu1, p.X());
      ev0 = std::min(ev0, p.Y());
      ev1 = std::max(ev1, p.Y());
    }
    u0 = std::min(u0, eu0);
    u1 = std::max(u1, eu1);
    v0 = std::min(v0, ev0);
    v1 = std::max(v1, ev1);
    if (BRep_Tool::IsClosed(e, face)) {
      // A seam is an iso-line: constant u (or v) on both of its pcurves.
      if (eu1 - eu0 < 1e-9) seam_u = std::min(seam_u, eu0);
      if (ev1 - ev0 < 1e-9) seam_v = std::min(seam_v, ev0);
    }
  }
  if (u0 > u1) BRepTools::UVBounds(face, u0, u1, v0, v1);  // no edges: natural bounds
}

}  // namespace

ConvertedSurface convert_face_surface(const TopoDS_Face &face) {
  ConvertedSurface cs;
  cs.original = BRep_Tool::Surface(face);  // location applied (a copy when located)
  if (cs.original.IsNull()) fail("face without a surface");
  Handle(Geom_Surface) basis = unwrap(cs.original);
  cs.occt_type = basis->DynamicType()->Name();

  if (auto b = Handle(Geom_BSplineSurface)::DownCast(basis)) {
    cs.kind = "bspline";
    cs.nurbs = Handle(Geom_BSplineSurface)::DownCast(b->Copy());
    cs.identity_map = true;
  } else if (Handle(Geom_BezierSurface)::DownCast(basis)) {
    cs.kind = "bspline";
    cs.nurbs = GeomConvert::SurfaceToBSplineSurface(basis);
    cs.identity_map = true;
  } else {
    if (basis->IsKind(STANDARD_TYPE(Geom_Plane))) cs.kind = "plane";
    else if (basis->IsKind(STANDARD_TYPE(Geom_CylindricalSurface))) cs.kind = "cylinder";
    else if (basis->IsKind(STANDARD_TYPE(Geom_ConicalSurface))) cs.kind = "cone";
    else if (basis->IsKind(STANDARD_TYPE(Geom_SphericalSurface))) cs.kind = "sphere";
    else if (basis->IsKind(STANDARD_TYPE(Geom_ToroidalSurface))) cs.kind = "torus";
    else cs.kind = "other";
    double u0, u1, v0, v1, seam_u, seam_v;
    pcurve_box(face, u0, u1, v0, v1, seam_u, seam_v);
    // Never past the surface's own limits (a sphere ends at its poles), and at most one
    // period, starting at the seam where there is one.
    double bu0, bu1, bv0, bv1;
    basis->Bounds(bu0, bu1, bv0, bv1);
    // Snap a period start within rounding of a whole period: GeomConvert mis-converts a
    // full period that starts at 4e-13 instead of 0.
    auto snap = [](double x, double per) {
      double r = std::round(x / per) * per;
      return std::abs(x - r) < 1e-9 * per ? r : x;
    };
    if (basis->IsUPeriodic()) {
      cs.uperiod = basis->UPeriod();
      if (seam_u < Precision::Infinite()) u0 = seam_u;
      u0 = snap(u0, cs.uperiod);
      if (u1 - u0 >= cs.uperiod * (1 - 1e-9) || seam_u < Precision::Infinite()) u1 = u0 + cs.uperiod;
    } else {
      u0 = std::max(u0, bu0);
      u1 = std::min(u1, bu1);
    }
    if (basis->IsVPeriodic()) {
      cs.vperiod = basis->VPeriod();
      if (seam_v < Precision::Infinite()) v0 = seam_v;
      v0 = snap(v0, cs.vperiod);
      if (v1 - v0 >= cs.vperiod * (1 - 1e-9) || seam_v < Precision::Infinite()) v1 = v0 + cs.vperiod;
    } else {
      v0 = std::max(v0, bv0);
      v1 = std::min(v1, bv1);
    }
    cs.ou0 = u0; cs.ou1 = u1; cs.ov0 = v0; cs.ov1 = v1;
    // GeomConvert mis-converts a full period that does not start at 0 (0.2 mm off on a
    // cylinder starting at 5.75 rad in bug27453). A surface of revolution about an axis is
    // rotated instead, so that its period starts at 0: S_rot(u, v) = S(u + u0, v).
    Handle(Geom_Surface) to_convert = cs.original;
    double cu0 = u0, cu1 = u1;
    if (basis->IsUPeriodic() && std::abs((u1 - u0) - cs.uperiod) < 1e-12 * cs.uperiod && u0 != 0) {
      Handle(Geom_Surface) rot = Handle(Geom_Surface)::DownCast(basis->Copy());
      if (auto el = Handle(Geom_ElementarySurface)::DownCast(rot)) {
        const gp_Ax3 &ax = el->Position();
        el->Rotate(gp_Ax1(ax.Location(), ax.Direction()), ax.Direct() ? u0 : -u0);
        to_convert = el;
      } else if (auto rev = Handle(Geom_SurfaceOfRevolution)::DownCast(rot)) {
        rev->Rotate(rev->Axis(), u0);
        to_convert = rev;
      }
      if (to_convert != cs.original) {
        cu0 = 0;
        cu1 = cs.uperiod;
      }
    }
    Handle(Geom_RectangularTrimmedSurface) trimmed =
        new Geom_RectangularTrimmedSurface(to_convert, cu0, cu1, v0, v1);
    try {
      cs.nurbs = GeomConvert::SurfaceToBSplineSurface(trimmed);
    } catch (const Standard_Failure &) {
      cs.nurbs.Nullify();
    }
    if (cs.nurbs.IsNull()) {
      // Offset and other non-convertible surfaces: approximate, and record how well.
      GeomConvert_ApproxSurface approx(trimmed, 1e-7, GeomAbs_C2, GeomAbs_C2, 9, 9, 200, 1);
      if (!approx.HasResult()) fail("surface " + cs.occt_type + " cannot be converted to NURBS");
      cs.nurbs = approx.Surface();
    }
  }
  clamp(cs.nurbs);
  cs.nurbs->Bounds(cs.su0, cs.su1, cs.sv0, cs.sv1);
  if (cs.identity_map) {
    cs.ou0 = cs.su0; cs.ou1 = cs.su1; cs.ov0 = cs.sv0; cs.ov1 = cs.sv1;
  }
  // Measure the conversion: positions of a grid of original points against the NURBS.
  double worst = 0;
  const int n = 9;
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) {
      double u = cs.ou0 + (cs.ou1 - cs.ou0) * i / n, v = cs.ov0 + (cs.ov1 - cs.ov0) * j / n;
      double s, t;
      cs.map_uv(u, v, s, t);
      worst = std::max(worst, cs.original->Value(u, v).Distance(cs.nurbs->Value(s, t)));
    }
  cs.nurbs_tolerance = worst;
  const double size = cs.original->Value(cs.ou0, cs.ov0).Distance(gp_Pnt()) + 1.0;
  if (worst > 1e-7 * std::max(1.0, size / 1000))
    fail("the NURBS form of this " + cs.kind + " is " + std::to_string(worst) +
         " mm off the surface (OCCT conversion failed)");
  return cs;
}

}  // namespace asbuilt
