// Helpers shared by the bridge's .cpp files (not part of the bridge interface).
#pragma once
#include "asbuilt_occt.h"

#include <Geom2d_BSplineCurve.hxx>
#include <Geom_BSplineCurve.hxx>
#include <Geom_BSplineSurface.hxx>
#include <Geom_Curve.hxx>
#include <Geom_Surface.hxx>
#include <gp_Pnt.hxx>
#include <TopTools_IndexedMapOfShape.hxx>
#include <TopoDS.hxx>
#include <TopoDS_Edge.hxx>
#include <TopoDS_Face.hxx>
#include <TopoDS_Shell.hxx>
#include <TopoDS_Solid.hxx>
#include <TopoDS_Vertex.hxx>
#include <TopoDS_Wire.hxx>
#include <TopoDS_Compound.hxx>
#include <Standard_Failure.hxx>

#include <stdexcept>
#include <string>

#include "asbuilt-occt/src/ffi.rs.h"

namespace asbuilt {

/// Throws std::runtime_error with `what` (for OCCT calls that fail through IsDone/status).
[[noreturn]] inline void fail(const std::string &what) { throw std::runtime_error(what); }

/// The face with MapShapes index `index` (0-based), or a clear error.
TopoDS_Face face_at(const TopoDS_Shape &shape, uint32_t index, TopTools_IndexedMapOfShape &faces);

/// Copies of OCCT B-spline arrays into bridge data and back.
NurbsSurfaceData surface_data(const Handle(Geom_BSplineSurface) &s);
NurbsCurveData curve3_data(const Handle(Geom_BSplineCurve) &c);
NurbsCurveData curve2_data(const Handle(Geom2d_BSplineCurve) &c);
Handle(Geom_BSplineSurface) surface_from(const NurbsSurfaceData &d, const std::string &what);
Handle(Geom_BSplineCurve) curve3_from(const NurbsCurveData &d, const std::string &what);
Handle(Geom2d_BSplineCurve) curve2_from(const NurbsCurveData &d, const std::string &what);

/// The exact NURBS form of a face's surface (location applied) and the map from the original
/// surface parameters to it.
struct ConvertedSurface {
  Handle(Geom_Surface) original;   // location applied, trims/offset kept
  Handle(Geom_BSplineSurface) nurbs;
  std::string kind;                // plane, cylinder, ..., bspline, other
  std::string occt_type;
  bool identity_map = false;       // nurbs(u, v) == original(u, v)
  double ou0 = 0, ou1 = 1, ov0 = 0, ov1 = 1;  // original parameter box used for the map
  double su0 = 0, su1 = 1, sv0 = 0, sv1 = 1;  // its image on `nurbs`
  double nurbs_tolerance = 0;      // measured gap between nurbs and original
  double uperiod = 0, vperiod = 0; // periods of the original surface (0: not periodic)
  /// Multiples of the periods that bring the original (u, v) into the mapped box.
  void wrap_offset(double u, double v, double &du, double &dv) const;
  /// (s, t) on `nurbs` for the original (u, v): Newton from the linear guess.
  void map_uv(double u, double v, double &s, double &t) const;
};
ConvertedSurface convert_face_surface(const TopoDS_Face &face);

/// Non-periodic form with clamped ends (end multiplicity = degree + 1), same geometry.
void clamp(Handle(Geom_BSplineSurface) &s);
void clamp(Handle(Geom_BSplineCurve) &c);
void clamp(Handle(Geom2d_BSplineCurve) &c);

/// Local inversion of P on a surface / curve by Newton iteration from a start value, clamped
/// to the bounds (the maps we invert are monotone and close to linear).
void invert_on_surface(const Handle(Geom_Surface) &s, const gp_Pnt &p, double &u, double &v,
                       double u0, double u1, double v0, double v1);
double invert_on_curve(const Handle(Geom_Curve) &c, const gp_Pnt &p, double t, double t0,
                       double t1);

}  // namespace asbuilt
