"""``AsBuilt::Rebuild``: a Part object rebuilt from the exact NURBS data of its source.

Every face of the source shape is exported as NURBS (poles, knots, weights) with its trim
loops, rebuilt as a B-spline face, sewn following the source topology and checked
(``asbuilt.roundtrip_brep``). The report (faces in/out, failures, max deviation, valid, closed,
faithful) is kept in typed properties, so it survives save and reload; a recompute redoes the
round trip from the source and gives the same shape.
"""
import hashlib
import json
import threading

import FreeCAD

import asbuilt
from .base import BaseProxy, report_error, transaction

_CACHE_SIZE = 4
_cache = {}
_cache_lock = threading.Lock()


def _key(brep, sew_tolerance):
    return (hashlib.sha256(brep.encode("utf-8")).hexdigest(), sew_tolerance)


def compute_roundtrip(brep, sew_tolerance=None, progress=None):
    """``asbuilt.roundtrip_brep`` with a small cache, so that a command can run the long part on
    a worker thread and the object's ``execute()`` then finds the result.

    Thread-safe; the GIL is released during the OCCT work.
    :returns: ``(brep_out, report_dict)``.
    """
    key = _key(brep, sew_tolerance)
    with _cache_lock:
        hit = _cache.get(key)
    if hit is not None:
        return hit
    out = asbuilt.roundtrip_brep(brep, sew_tolerance=sew_tolerance, progress=progress)
    with _cache_lock:
        _cache[key] = out
        while len(_cache) > _CACHE_SIZE:
            _cache.pop(next(iter(_cache)))
    return out


def source_brep(source):
    """BREP string of a source object's shape; raises InvalidInputError for a null shape."""
    shape = getattr(source, "Shape", None)
    if shape is None or shape.isNull():
        raise asbuilt.InvalidInputError(f"{getattr(source, 'Label', source)} has no shape")
    if not shape.Faces:
        raise asbuilt.InvalidInputError(f"{source.Label} has no faces")
    return shape.exportBrepToString()


class RebuildProxy(BaseProxy):
    """Proxy of ``AsBuilt::Rebuild`` (a ``Part::FeaturePython``)."""

    Type = "AsBuilt::Rebuild"

    def properties(self):
        return [
            ("App::PropertyLink", "Source", "Rebuild", "Part object whose faces are rebuilt", None),
            ("App::PropertyLength", "SewTolerance", "Rebuild", "Sewing tolerance (mm); 0 = AsBuilt default", 0.0),
            ("App::PropertyInteger", "FacesIn", "Report", "Faces of the source", 0),
            ("App::PropertyInteger", "FacesOut", "Report", "Faces of the result", 0),
            ("App::PropertyDistance", "MaxDeviation", "Report", "Largest distance of the result from the source (mm)", 0.0),
            ("App::PropertyBool", "Valid", "Report", "Result passes BRepCheck_Analyzer", False),
            ("App::PropertyBool", "Closed", "Report", "Every solid of the result is closed", False),
            ("App::PropertyBool", "Faithful", "Report", "Same topology and within tolerance of the source", False),
            ("App::PropertyStringList", "Failures", "Report", "Faces that could not be rebuilt, with reasons", None),
            ("App::PropertyString", "Report", "Report", "Full report (JSON)", ""),
        ]

    def ensure_properties(self, obj):
        super().ensure_properties(obj)
        for prop in ("FacesIn", "FacesOut", "MaxDeviation", "Valid", "Closed", "Faithful", "Failures", "Report"):
            obj.setEditorMode(prop, 1)

    def execute(self, obj):
        import Part

        try:
            if obj.Source is None:
                raise asbuilt.InvalidInputError("no Source object")
            brep = source_brep(obj.Source)
            tol = float(obj.SewTolerance.Value) or None
            out, report = compute_roundtrip(brep, tol)
            shape = Part.Shape()
            shape.importBrepFromString(out)
            if shape.isNull():
                raise asbuilt.OcctError("the rebuilt shape is null")
            obj.Shape = shape
            apply_report(obj, report)
        except Exception as e:
            report_error(obj, e)
            raise


def _get(report, *names, default=None):
    for n in names:
        if n in report:
            return report[n]
    return default


def apply_report(obj, report):
    """Copies the round-trip report into the object's properties (only when changed, so a
    recompute of an up-to-date object does not touch it)."""
    failures = _get(report, "failures", default=[]) or []
    values = {
        "FacesIn": int(_get(report, "faces_in", default=0) or 0),
        "FacesOut": int(_get(report, "faces_out", default=0) or 0),
        "MaxDeviation": float(_get(report, "max_deviation", default=0.0) or 0.0),
        "Valid": bool(_get(report, "valid", default=False)),
        "Closed": bool(_get(report, "closed", default=False)),
        "Faithful": bool(_get(report, "faithful", default=False)),
        "Failures": [f if isinstance(f, str) else json.dumps(f) for f in failures],
        "Report": json.dumps(report, sort_keys=True),
    }
    for name, v in values.items():
        cur = getattr(obj, name)
        if name == "MaxDeviation":
            cur = cur.Value
        if cur != v:
            setattr(obj, name, v)


def is_rebuild(obj):
    """True for an ``AsBuilt::Rebuild`` object."""
    return getattr(getattr(obj, "Proxy", None), "Type", None) == RebuildProxy.Type


def make_rebuild(source, sew_tolerance=None, doc=None, label=None, progress=None):
    """Rebuilds ``source`` (any object with a ``Shape``) from NURBS as an ``AsBuilt::Rebuild``.

    One transaction ``"AsBuilt: rebuild"``; on error it is aborted and the document is left as
    it was, and the error is raised (``asbuilt.AsBuiltError`` subclasses). ``progress`` (an
    ``asbuilt.Progress``) can cancel the round trip, which then raises ``CancelledError``
    before the document is touched.
    :returns: the new object.
    """
    doc = doc or source.Document
    brep = source_brep(source)
    compute_roundtrip(brep, sew_tolerance, progress)  # fail before touching the document
    created = []
    try:
        with transaction(doc, "AsBuilt: rebuild"):
            obj = doc.addObject("Part::FeaturePython", "Rebuild")
            created.append(obj)
            RebuildProxy(obj)
            obj.Label = label or f"{source.Label} (rebuilt)"
            obj.Source = source
            if sew_tolerance:
                obj.SewTolerance = float(sew_tolerance)
            if FreeCAD.GuiUp:
                from asbuilt_fc.viewproviders.rebuild import ViewProviderRebuild

                ViewProviderRebuild(obj.ViewObject)
                source.ViewObject.Visibility = False
            obj.recompute()
            if not obj.isValid():
                raise asbuilt.AsBuiltError(obj.getStatusString())
    except BaseException:
        names = set(o.Name for o in doc.Objects)
        for o in created:
            try:
                if o.Name in names:
                    doc.removeObject(o.Name)
            except Exception:
                pass
        raise
    if not obj.Faithful:
        FreeCAD.Console.PrintWarning(f"AsBuilt: {obj.Label}: result is not faithful to the source: "
                                     f"{'; '.join(obj.Failures) or 'see Report'}\n")
    return obj
