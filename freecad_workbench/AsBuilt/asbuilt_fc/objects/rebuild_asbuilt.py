"""``AsBuilt::AsBuiltModel``: the exact as-built model of a registered scan (Rebuild as-built).

The design (a Part object) is the prior: the scan is segmented by its faces, one B-spline face
is fitted per design face on the design's parameters, and the faces are joined on the design's
own edges and sewn (:func:`asbuilt.rebuild`). The result is a ``Part::FeaturePython`` holding
the sewn shape, its faces in the design's face order (``FaceN`` of the model is ``FaceN`` of
the design), coloured by fit error: each face's RMS residual (``FaceRms``) on a blue → red
scale from ``ColorMin`` to ``ColorMax`` (default: the best and the worst face), grey for a face
without scan points (``FaceColors``; the view's ``DiffuseColor`` follows it).

With ``faces`` (design faces such as ``["Face1", "Face7"]``, kept in ``Faces``) the model holds
only those faces on the edges they use (an open shell unless they close a solid), in ascending
design order: its ``Face{k+1}`` is then ``Faces[k]`` of the design, and the per-face lists
(``FaceRms``, ``FaceColors``) follow the model's faces. ``Degree`` is the (u, v) degree of the
faces' B-spline surfaces; ``Overrides`` the faces run with a mesh size or degree of their own
(``Face3 mesh=1x degree=5``).

The scan is taken where the document shows it: its display's Placement (as Register to design
sets it) maps it into the design frame. What was run and measured stays on the object:
``Report`` (the core's report, JSON), ``ModelVsDesign`` (JSON: distance of the model's
tessellation nodes to the design, per face: the as-built departure the model shows), and typed
copies of the verdict (``Faithful``, ``Valid``, face/edge counts, ``MaxGap``,
``MaxTangentJump``, ``ModelingError``). A recompute keeps the shape: run the command again for
other settings. :func:`deviation_map` adds the Deviation map of the scan against the model.
"""
import colorsys
import json

import FreeCAD

import asbuilt
from . import deviation as dev_obj
from . import scan as scan_obj
from .base import BaseProxy, report_error, transaction

#: Colour of a face without scan points (RGB, 0-1).
NO_DATA_COLOR = (0.6, 0.6, 0.6)


class AsBuiltModelProxy(BaseProxy):
    """Proxy of ``AsBuilt::AsBuiltModel`` (a ``Part::FeaturePython``)."""

    Type = "AsBuilt::AsBuiltModel"

    def properties(self):
        return [
            ("App::PropertyLink", "Design", "Rebuild", "Design (Part object): the prior whose topology the model keeps", None),
            ("App::PropertyLink", "Scan", "Rebuild", "Registered AsBuilt scan the model was fitted to", None),
            ("App::PropertyString", "Mesh", "Rebuild", "Grid mesh size run: '2x' (point spacings) or mm", ""),
            ("App::PropertyFloat", "MaxDistance", "Rebuild",
             "Points farther from the design were left out (mm): the band used, measured from the data unless set", 0.0),
            ("App::PropertyString", "Band", "Rebuild",
             "Signed distances to the design the points were taken from, and the coherent surface left outside", ""),
            ("App::PropertyFloat", "PointsPerControl", "Rebuild", "Fewest scan points per control value", 0.0),
            ("App::PropertyFloat", "SurfaceTolerance", "Rebuild", "B-spline to offset-surface tolerance (mm)", 0.0),
            # Models made before these existed were bicubic, of every face: the defaults say so.
            ("App::PropertyIntegerList", "Degree", "Rebuild", "Degrees (u, v) of the faces' B-spline surfaces", [3, 3]),
            ("App::PropertyStringList", "Faces", "Rebuild",
             "Design faces rebuilt (Face1 ...), in the model's face order; empty = every face", None),
            ("App::PropertyStringList", "Overrides", "Rebuild",
             "Faces with settings of their own, as 'Face3 mesh=1x degree=5'; empty = none", None),
            ("App::PropertyString", "Params", "Rebuild", "Everything run (JSON): settings and the scan pose", ""),
            ("App::PropertyBool", "Faithful", "Report",
             "Valid, and the design's face, edge and solid counts (of the faces rebuilt, when Faces says some)", False),
            ("App::PropertyBool", "Valid", "Report", "The model passes BRepCheck_Analyzer", False),
            ("App::PropertyInteger", "FacesOut", "Report", "Faces of the model", 0),
            ("App::PropertyInteger", "FacesDesign", "Report", "Faces of the design", 0),
            ("App::PropertyInteger", "EdgesOut", "Report", "Edges of the model", 0),
            ("App::PropertyInteger", "EdgesDesign", "Report", "Edges of the design", 0),
            ("App::PropertyFloat", "MaxGap", "Report", "Largest gap between adjacent faces (mm)", 0.0),
            ("App::PropertyFloat", "MaxTangentJump", "Report", "Largest normal jump across a tangent edge (degrees)", 0.0),
            ("App::PropertyFloat", "ModelingError", "Report",
             "Model samples to their nearest scan point, max (mm; seed 001's modeling error)", 0.0),
            ("App::PropertyFloat", "ScanToModelRms", "Report", "Scan points to the model, RMS (mm)", 0.0),
            ("App::PropertyStringList", "Flagged", "Report", "Faces that are not a plain fit of their own data, and why", None),
            ("App::PropertyString", "Report", "Report", "Full rebuild report (JSON)", ""),
            ("App::PropertyString", "ModelVsDesign", "Report",
             "Distance of the model's tessellation nodes to the design, per face (JSON)", ""),
            ("App::PropertyFloatList", "FaceRms", "Colour map", "Per model face (design order): RMS fit residual (mm)", None),
            ("App::PropertyFloat", "ColorMin", "Colour map", "Fit RMS shown blue (mm)", 0.0),
            ("App::PropertyFloat", "ColorMax", "Colour map", "Fit RMS shown red (mm)", 0.0),
            ("App::PropertyColorList", "FaceColors", "Colour map", "Per face colour by fit RMS (the view's DiffuseColor)", None),
        ]

    def ensure_properties(self, obj):
        super().ensure_properties(obj)
        for prop in ("Mesh", "MaxDistance", "Band", "PointsPerControl", "SurfaceTolerance", "Degree", "Faces", "Overrides",
                     "Params",
                     "Faithful", "Valid",
                     "FacesOut", "FacesDesign", "EdgesOut", "EdgesDesign", "MaxGap", "MaxTangentJump",
                     "ModelingError", "ScanToModelRms", "Flagged", "Report", "ModelVsDesign", "FaceRms",
                     "FaceColors"):
            obj.setEditorMode(prop, 1)

    def execute(self, obj):
        # The shape is the result of a run (kept in the document): nothing to redo here.
        try:
            if obj.Shape.isNull():
                raise asbuilt.AsBuiltError("the as-built shape is missing: run Rebuild as-built again")
        except Exception as e:
            report_error(obj, e)
            raise

    def onChanged(self, obj, prop):
        if "Restore" in obj.State:  # loading a file: the colours are saved as they were
            return
        if prop in ("ColorMin", "ColorMax") and "FaceColors" in obj.PropertiesList and obj.FaceRms:
            apply_colors(obj)


def is_asbuilt_model(obj):
    """True for an ``AsBuilt::AsBuiltModel`` object."""
    return getattr(getattr(obj, "Proxy", None), "Type", None) == AsBuiltModelProxy.Type


def rms_color(value, lo, hi):
    """Blue (``lo``) → cyan → green → yellow → red (``hi``) as an (r, g, b) in [0, 1]."""
    t = 0.0 if not hi > lo else min(1.0, max(0.0, (value - lo) / (hi - lo)))
    return colorsys.hsv_to_rgb((1.0 - t) * 2.0 / 3.0, 1.0, 1.0)


def color_range(report):
    """``(lo, hi)``: the smallest and largest per-face RMS residual over faces with points."""
    vals = [f["residual_rms"] for f in report["faces"] if f["points"] > 0]
    return (min(vals), max(vals)) if vals else (0.0, 0.0)


def face_colors(rms, points, lo, hi):
    """Per face (design order) the colour of its RMS fit residual, grey without points."""
    return [NO_DATA_COLOR if n == 0 else rms_color(r, lo, hi) for r, n in zip(rms, points)]


def model_face_ids(faces, n):
    """The design face id of each of the model's ``n`` faces: ``faces`` (the 0-based ids
    rebuilt, in ascending order, as the core builds them) or, when empty, every face."""
    ids = sorted(set(int(f) for f in faces or ()))
    return ids if ids else list(range(n))


def _face_points(obj):
    report = json.loads(obj.Report or "{}")
    by_face = {f["face"]: f["points"] for f in report.get("faces", [])}
    ids = model_face_ids(asbuilt._face_ids(list(getattr(obj, "Faces", []) or [])), len(obj.FaceRms))
    return [by_face.get(i, 0) for i in ids[:len(obj.FaceRms)]]


def apply_colors(obj):
    """Sets ``FaceColors`` from ``FaceRms`` and the range, and the view's ``DiffuseColor``."""
    colors = face_colors(obj.FaceRms, _face_points(obj), obj.ColorMin, obj.ColorMax)
    obj.FaceColors = [tuple(float(c) for c in col) for col in colors]
    show_colors(obj)


def show_colors(obj):
    """Copies ``FaceColors`` to the view's per-face ``DiffuseColor`` (GUI only), when the shape
    has one face per colour."""
    if not FreeCAD.GuiUp or getattr(obj, "ViewObject", None) is None:
        return
    colors = list(obj.FaceColors)
    if colors and len(colors) == len(obj.Shape.Faces):
        obj.ViewObject.DiffuseColor = [(c[0], c[1], c[2], 0.0) for c in colors]


def inputs_of(design, scan):
    """``(design brep, cloud source, scan pose)`` for :func:`compute`, read on the GUI thread."""
    return dev_obj.inputs_of(design, scan)


def model_vs_design(design_brep, model_brep, deflection=0.2, max_distance=10.0, faces=None):
    """How far the model is from the design: the nodes of each model face's tessellation
    (``deflection`` mm) measured against the exact design faces. Returns a dict ``overall``
    and ``faces`` (per model face: ``face`` its design face id, ``samples``, ``max`` |d|,
    ``rms``, ``mean`` signed, mm; samples beyond ``max_distance`` left out), ``deflection``.
    ``faces``: the design face ids the model was rebuilt from (None: every face)."""
    import numpy as np
    import Part

    shape = Part.Shape()
    shape.importBrepFromString(model_brep)
    pts, ids = [], []
    for i, f in enumerate(shape.Faces):
        nodes = f.tessellate(deflection)[0]
        pts.extend((p.x, p.y, p.z) for p in nodes)
        ids.extend([i] * len(nodes))
    ids = np.asarray(ids, dtype=np.int64)
    if not pts:
        return {"overall": None, "faces": [], "deflection": deflection}
    d = asbuilt.inspect(design_brep, np.asarray(pts, dtype=np.float64), tol=max_distance,
                        max_distance=max_distance)["distance"]
    ok = np.isfinite(d)

    def stats(sel):
        v = d[sel & ok]
        if not len(v):
            return {"samples": int(sel.sum()), "max": None, "rms": None, "mean": None}
        return {"samples": int(sel.sum()), "max": float(np.abs(v).max()), "rms": float(np.sqrt(np.mean(v * v))),
                "mean": float(v.mean())}

    design_ids = model_face_ids(faces, len(shape.Faces))
    out = [dict(face=design_ids[i] if i < len(design_ids) else i, **stats(ids == i)) for i in range(len(shape.Faces))]
    return {"overall": stats(np.ones(len(d), dtype=bool)), "faces": out, "deflection": deflection}


def overrides_from_text(text):
    """``{"Face3": {"mesh": "1x", "degree": (3, 5)}, ...}`` (as :func:`asbuilt.rebuild` takes
    ``overrides``) from ``"Face3 mesh=1x degree=3,5; Face7 mesh=0.5"``: per face (``;`` or a new
    line between faces) its ``mesh`` (``1x`` point spacings or mm) and/or ``degree`` (``5`` or
    ``3,5``), as ``asbuilt rebuild --override`` takes them. Empty text: None."""
    out = {}
    for item in (text or "").replace("\n", ";").split(";"):
        words = item.split()
        if not words:
            continue
        face, settings = words[0], {}
        for w in words[1:]:
            key, eq, value = w.partition("=")
            if not eq or key not in ("mesh", "degree") or not value:
                raise asbuilt.InvalidInputError(f"overrides: {item.strip()!r}: {w!r}: expected mesh=M or degree=D "
                                                "(e.g. 'Face3 mesh=1x degree=5')")
            settings[key] = degree_from_text(value) if key == "degree" else value
        if not settings:
            raise asbuilt.InvalidInputError(f"overrides: {item.strip()!r}: expected a face and mesh=M and/or degree=D "
                                            "(e.g. 'Face3 mesh=1x degree=5')")
        if face in out:
            raise asbuilt.InvalidInputError(f"overrides: {face} given twice")
        out[face] = settings
    return out or None


def degree_from_text(text):
    """``5`` from ``"5"``, ``(3, 5)`` from ``"3,5"`` (what is not a number is kept, for
    :func:`asbuilt.rebuild` to name)."""
    parts = [int(d) if d.strip().isdigit() else d for d in str(text).split(",")]
    return parts[0] if len(parts) == 1 else tuple(parts)


def override_settings_text(o):
    """One face's override of the core's list as ``"mesh=1x degree=5"``."""
    words = []
    if o.get("mesh") is not None:
        words.append(f"mesh={o['mesh']:g}")
    elif o.get("mesh_spacings") is not None:
        words.append(f"mesh={o['mesh_spacings']:g}x")
    if o.get("degree") is not None:
        u, v = o["degree"]
        words.append(f"degree={u}" if u == v else f"degree={u},{v}")
    return " ".join(words)


def overrides_text(overrides):
    """The core's override list (``params["overrides"]`` of :func:`compute`) as lines
    ``"Face3 mesh=1x degree=5"``, in face order."""
    return [f"Face{o['face'] + 1} {override_settings_text(o)}" for o in sorted(overrides or (), key=lambda o: o["face"])]


def compute(inputs, mesh="2x", max_distance=None, points_per_control=25.0, surface_tolerance=1e-4,
            fairing=None, degree=3, faces=None, design_deviation=True, progress=None, overrides=None):
    """Runs the rebuild; no document access (safe on a worker thread). Returns the dict of
    :func:`asbuilt.rebuild` plus ``model_vs_design`` (see :func:`model_vs_design`; None when
    ``design_deviation`` is False) and ``params`` (what was run: ``degree`` as ``[u, v]``,
    ``faces`` as sorted 0-based ids, empty = every face, ``overrides`` as the core's list).
    ``overrides``: per-face settings, as :func:`asbuilt.rebuild` takes them (or the text of
    :func:`overrides_from_text`)."""
    from .clean import read_source

    brep, source, pose = inputs
    # Bad settings fail before the cloud is read.
    asbuilt._mesh_params(mesh)
    degree, faces = asbuilt._degree_param(degree), asbuilt._face_ids(faces)
    if isinstance(overrides, str):
        overrides = overrides_from_text(overrides)
    core_overrides = asbuilt._overrides_param(overrides)
    cloud = read_source(source)
    r = asbuilt.rebuild(brep, cloud, pose=pose, mesh=mesh, max_distance=max_distance,
                        points_per_control=points_per_control, surface_tolerance=surface_tolerance,
                        fairing=fairing, degree=degree, faces=faces, overrides=overrides, progress=progress)
    r["model_vs_design"] = model_vs_design(brep, r["brep"], faces=faces) if design_deviation else None
    r["left_out"] = left_out(r, faces)
    r["params"] = {"mesh": str(mesh), "max_distance": asbuilt._max_distance_param(max_distance),
                   "points_per_control": float(points_per_control), "surface_tolerance": float(surface_tolerance),
                   "fairing": None if fairing is None else float(fairing), "degree": degree, "faces": faces,
                   "overrides": core_overrides, "pose": [float(v) for v in pose.reshape(-1)]}
    return r


def left_out(result, faces):
    """The design faces a run of some faces (``faces``: 0-based ids, empty = every face) did
    not rebuild: ``[{"face": id, "points": scan points the segmentation gave it}, ...]``; the
    model leaves them to the design (shown as it is, under the model)."""
    import numpy as np

    if not faces:
        return []
    n = int(result["report"]["design"]["faces"])
    seg = np.asarray(result.get("face", ()), dtype=np.int64)
    counts = np.bincount(seg[seg >= 0], minlength=n) if len(seg) else np.zeros(n, dtype=np.int64)
    rebuilt = set(int(f) for f in faces)
    return [{"face": i, "points": int(counts[i])} for i in range(n) if i not in rebuilt]


def left_out_text(item):
    """``"Face3: kept from the design: 12 scan points, too little data"`` for one item of
    :func:`left_out`."""
    n = item["points"]
    why = "no scan point" if n == 0 else f"{n} scan point{'s' if n != 1 else ''}, too little data"
    return f"Face{item['face'] + 1}: kept from the design ({why})"


def flagged(report, left=()):
    """``["Face2: too little data ...", ...]``: the faces the model does not fit from their own
    data, then the design faces left out of the run (``left``: :func:`left_out`)."""
    return ([f"Face{f['face'] + 1}: {f['flag']}" for f in report["faces"] if f.get("flag")]
            + [left_out_text(f) for f in left or ()])


def rebuild_as_built(doc, design, scan, mesh="2x", max_distance=None, points_per_control=25.0,
                     surface_tolerance=1e-4, fairing=None, result=None, label=None, progress=None,
                     degree=3, faces=None, overrides=None):
    """Adds the as-built model of ``scan`` (an AsBuilt scan, registered: its display's Placement
    is its pose) with ``design`` (a Part object) as prior, as an ``AsBuilt::AsBuiltModel``.

    One transaction ``"AsBuilt: rebuild as-built"``; on any error (bad input, a scan not on the
    design, a failed build, cancel through ``progress``) nothing in the document changes and
    the error is raised. ``result`` may be a :func:`compute` result made already (on a worker
    thread); ``doc`` None means the design's document.

    :param mesh: grid mesh size: ``"2x"`` = 2 point spacings, or mm (``0.8``).
    :param degree: degree of the faces' B-splines, 2 to 9: an int for both directions or (u, v).
    :param faces: the design faces to rebuild (0-based ids or ``"Face7"`` names; None = every
        face): the model then has only those faces, on the edges they use.
    :param overrides: per-face mesh size and degree, as :func:`asbuilt.rebuild` takes them (or
        the text of :func:`overrides_from_text`); kept in ``Overrides``.
    :returns: the new object (not faithful models are kept too, with a warning: see
        ``Faithful`` and ``Report``).
    """
    import Part

    doc = doc or design.Document
    if result is None:
        result = compute(inputs_of(design, scan), mesh, max_distance, points_per_control, surface_tolerance,
                         fairing, degree, faces, progress=progress, overrides=overrides)
    report = result["report"]
    p = result.get("params", {})
    used = asbuilt._face_ids(p.get("faces", faces))
    shape = Part.Shape()
    shape.importBrepFromString(result["brep"])
    if shape.isNull() or not shape.Faces:
        raise asbuilt.OcctError("the as-built shape is null")
    n = len(shape.Faces)
    by_face = {f["face"]: f for f in report["faces"]}
    rms = [float(by_face[i]["residual_rms"]) if i in by_face else 0.0 for i in model_face_ids(used, n)[:n]]
    lo, hi = color_range(report)
    me = report.get("modeling_error") or {}
    created = []
    try:
        with transaction(doc, "AsBuilt: rebuild as-built"):
            obj = doc.addObject("Part::FeaturePython", "AsBuiltModel")
            created.append(obj)
            AsBuiltModelProxy(obj)
            obj.Label = label or f"{design.Label} as built"
            obj.Design = design
            obj.Scan = scan
            obj.Mesh = str(p.get("mesh", mesh))
            band = report.get("band") or {}
            set_md = p.get("max_distance", asbuilt._max_distance_param(max_distance))
            obj.MaxDistance = float(max(band["hi"], -band["lo"])) if band else float(set_md or 0.0)
            obj.Band = dev_obj.band_text(band)
            obj.PointsPerControl = float(p.get("points_per_control", points_per_control))
            obj.SurfaceTolerance = float(p.get("surface_tolerance", surface_tolerance))
            obj.Degree = [int(d) for d in p.get("degree", asbuilt._degree_param(degree))]
            obj.Faces = [f"Face{i + 1}" for i in used]
            obj.Overrides = overrides_text(p.get("overrides"))
            obj.Params = json.dumps(p)
            obj.Shape = shape
            obj.Faithful = bool(report["faithful"])
            obj.Valid = bool(report["check"]["valid"])
            obj.FacesOut, obj.EdgesOut = int(report["output"]["faces"]), int(report["output"]["edges"])
            obj.FacesDesign, obj.EdgesDesign = int(report["design"]["faces"]), int(report["design"]["edges"])
            obj.MaxGap = float(report["max_gap"])
            obj.MaxTangentJump = float(report["max_tangent_jump_deg"])
            if me.get("model_to_scan", {}).get("max") is not None:
                obj.ModelingError = float(me["model_to_scan"]["max"])
            if me.get("scan_to_model", {}).get("rms") is not None:
                obj.ScanToModelRms = float(me["scan_to_model"]["rms"])
            obj.Flagged = flagged(report, result.get("left_out"))
            obj.Report = json.dumps(report)
            obj.ModelVsDesign = json.dumps(result.get("model_vs_design"))
            obj.FaceRms = rms
            obj.ColorMin, obj.ColorMax = float(lo), float(hi)
            if FreeCAD.GuiUp:
                from asbuilt_fc.viewproviders.rebuild_asbuilt import ViewProviderAsBuiltModel

                ViewProviderAsBuiltModel(obj.ViewObject)
                # The model stands in for the design only when it has all its faces; a model
                # of some of them is shown over it.
                if design.ViewObject is not None and obj.FacesOut == obj.FacesDesign:
                    design.ViewObject.Visibility = False
                # One colour scale on screen: the model's fit-error colours do not show under a
                # deviation map's legend (its blue would read as -0.9 mm). The maps shown are
                # hidden, in this undo step, so Undo shows them again.
                for o in doc.Objects:
                    if dev_obj.is_deviation(o) and o.ViewObject is not None and o.ViewObject.Visibility:
                        o.ViewObject.Visibility = False
            obj.recompute()
            apply_colors(obj)
            if not obj.isValid():
                raise asbuilt.AsBuiltError(obj.getStatusString())
    except BaseException:
        scan_obj._remove_leftovers(doc, created)
        raise
    if not obj.Faithful:
        why = "; ".join(report["failures"] + report["check"]["messages"]) or "see Report"
        FreeCAD.Console.PrintWarning(f"AsBuilt: {obj.Label}: the model is not faithful to the design: {why}\n")
    FreeCAD.Console.PrintMessage(
        f"AsBuilt: {obj.Label}: {'faithful' if obj.Faithful else 'NOT faithful'}, {obj.FacesOut}/{obj.FacesDesign} "
        f"faces{' (' + ', '.join(obj.Faces) + ')' if obj.Faces else ''}, {obj.EdgesOut}/{obj.EdgesDesign} edges, "
        f"degree {tuple(obj.Degree)}, max gap {obj.MaxGap:.4f} mm, tangent jump "
        f"{obj.MaxTangentJump:.3f} deg, {len(obj.Flagged)} face(s) flagged\n")
    return obj


def deviation_settings(model):
    """The settings of the map of the model's scan against the model: the tolerance and pass
    criteria the user set for the scan against the design (that map's, else the preferences':
    :func:`asbuilt_fc.objects.deviation.map_settings_for`), and the model's ``MaxDistance`` (the
    band the fit used)."""
    if not is_asbuilt_model(model):
        raise asbuilt.InvalidInputError(f"{getattr(model, 'Label', model)} is not an as-built model")
    if model.Scan is None:
        raise asbuilt.InvalidInputError(f"{model.Label} has no scan")
    s = dev_obj.map_settings_for(model.Scan, model.Design, model.Document)
    s["max_distance"] = float(model.MaxDistance)
    return s


def deviation_map(model, tol=None, max_distance=None, result=None, min_within=None, min_measured=None,
                  scale=None):
    """The Deviation map of the model's scan against the model (``AsBuilt::Deviation``, one
    undo step ``"AsBuilt: deviation map"``): how far every scan point is from the as-built
    surfaces. What is not given comes from :func:`deviation_settings`: the tolerance and pass
    criteria of the user's map of the scan against the design (else the preferences'), and
    ``max_distance`` (mm) the model's ``MaxDistance``, so the map measures the points the fit
    could use (the others show as no data). ``result`` may be a
    :func:`asbuilt_fc.objects.deviation.compute` result made on a worker thread (with the same
    settings)."""
    s = deviation_settings(model)
    given = {"tol": tol, "max_distance": max_distance, "min_within": min_within, "min_measured": min_measured,
             "scale": scale}
    s.update({k: v for k, v in given.items() if v is not None})
    return dev_obj.make_deviation(model, model.Scan, tol=s["tol"], max_distance=s["max_distance"], result=result,
                                  min_within=s["min_within"], min_measured=s["min_measured"], scale=s["scale"])
