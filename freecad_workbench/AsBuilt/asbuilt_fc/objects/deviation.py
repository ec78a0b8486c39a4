"""``AsBuilt::Deviation``: the deviation map of a scan against a design (Part) object.

The object links the design and the scan and keeps what the inspection measured: the
per-point results in full precision in an included binary PLY (``Results``: design-frame
points with the scalars ``deviation`` and ``face``, and the map colours), the statistics as
JSON (``Summary``), the verdict (``Passed``; pass, fail or no data in ``Summary``) and the colour scale (``Scale``, ``Legend``). A
``Points::Feature`` (``Display``) shows the coloured points, decimated to ``DisplayLimit``.

The scan is taken where the document shows it: its display's Placement (the global shift,
plus any registration applied to it) maps the scan into the design frame.
"""
import json
import os
import tempfile

import FreeCAD

import asbuilt
from . import scan as scan_obj
from .base import BaseProxy, report_error, run_long, transaction
from asbuilt_fc import QT_TRANSLATE_NOOP, translate  # noqa: F401


class DeviationProxy(BaseProxy):
    """Proxy of ``AsBuilt::Deviation`` (an ``App::FeaturePython``)."""

    Type = "AsBuilt::Deviation"

    def properties(self):
        return [
            ("App::PropertyLink", "Design", "Deviation", "Design shape (Part object)", None),
            ("App::PropertyLink", "Scan", "Deviation", "AsBuilt scan measured against the design", None),
            ("App::PropertyFloat", "TolUpper", "Tolerance", "Largest allowed deviation outside the material (mm)", 0.1),
            ("App::PropertyFloat", "TolLower", "Tolerance", "Largest allowed deviation into the material (mm)", 0.1),
            ("App::PropertyStringList", "FaceTolerances", "Tolerance",
             "Per-face overrides: Face3=0.05 or Face3=+0.1/-0.02", None),
            ("App::PropertyFloat", "MinWithin", "Tolerance",
             "Pass criterion: a face (and the part) passes when at least this % of its points are within "
             "tolerance", 100.0),
            ("App::PropertyFloat", "MinMeasured", "Tolerance",
             "Pass criterion on the scan: with less than this % of its points measured (a face within MaxDistance) "
             "the verdict is NO DATA, never a pass", 100.0 * DEFAULT_MIN_MEASURED),
            ("App::PropertyFloat", "MaxDistance", "Deviation",
             "Points farther than this are 'no data' (mm); 0 = auto: the band the scan's surface spans, measured "
             "from the data (see Band)", 10.0),
            ("App::PropertyString", "Band", "Results",
             "With MaxDistance auto: the band of distances measured from the data, and the coherent surface outside it",
             ""),
            ("App::PropertyEnumeration", "Mode", "Deviation", "Deviation reported per point", None),
            ("App::PropertyEnumeration", "ScaleKind", "Colour map", "Banded (green inside tolerance) or continuous", None),
            ("App::PropertyFloat", "ColorRange", "Colour map",
             "Colours span ±this (mm); 0 = from the tolerance (the core's automatic range)", 0.0),
            ("App::PropertyInteger", "ColorBands", "Colour map", "Colour bands on each side of the tolerance (banded)", 5),
            ("App::PropertyFileIncluded", "Results", "Results",
             "Per-point results, full precision (binary PLY: deviation, face, colours)", None),
            ("App::PropertyString", "Summary", "Results", "Statistics per face and overall (JSON)", ""),
            ("App::PropertyString", "Scale", "Results", "Colour scale used (JSON)", ""),
            ("App::PropertyString", "Legend", "Results", "Legend entries (JSON)", ""),
            ("App::PropertyBool", "Passed", "Results",
             "The verdict is pass: every measured face within its tolerance, and enough of the scan measured", False),
            ("App::PropertyInteger", "PointCount", "Results", "Points measured against the design", 0),
            ("App::PropertyLink", "Display", "Display", "Points::Feature showing the coloured points", None),
            ("App::PropertyInteger", "DisplayLimit", "Display", "Maximum number of displayed points",
             scan_obj.DISPLAY_LIMIT),
            ("App::PropertyIntegerList", "LabelledPoints", "Results",
             "Scan points labelled in the 3D view with their deviation (P1, P2 ...): indices into Results", None),
            ("App::PropertyString", "ComputedWith", "Results",
             "Settings the results were measured with (JSON): a change of a setting recomputes", ""),
        ]

    def ensure_properties(self, obj):
        super().ensure_properties(obj)
        if not obj.Mode:
            obj.Mode = ["shortest", "normal"]
        if not obj.ScaleKind:
            obj.ScaleKind = ["banded", "continuous"]
        for prop in ("Summary", "Scale", "Legend", "Passed", "PointCount", "Band"):
            obj.setEditorMode(prop, 1)
        obj.setEditorMode("ComputedWith", 2)
        obj.setEditorMode("LabelledPoints", 1)
        try:  # a label is no setting: adding one does not make the map stale
            obj.setPropertyStatus("LabelledPoints", "Output")
        except Exception:
            pass

    def onBeforeChange(self, obj, prop):
        # The value a setting had before an edit (for its undo step, see _edit_step).
        if prop in SETTINGS and not getattr(self, "_reapplying", False):
            try:
                self._before = (prop, getattr(obj, prop))
            except Exception:
                self._before = None

    def _edit_step(self, obj, prop):
        """A setting changed with no transaction open (FreeCAD 0.20's property editor opens none,
        so Ctrl+Z used to take back the whole map): the change becomes an undo step of its own,
        ``AsBuilt: edit <prop>``. Only with the GUI up, undo on, the object made (ComputedWith),
        and not while restoring, recomputing, undoing or redoing, or inside anyone's transaction
        (the panel's Update map, a script's). The change arrives after FreeCAD would have recorded
        it, so the value is put back unrecorded and set again inside the step."""
        before, self._before = getattr(self, "_before", None), None
        if not FreeCAD.GuiUp or getattr(self, "_reapplying", False) or before is None or before[0] != prop:
            return
        doc = obj.Document
        if (not doc.UndoMode or doc.Restoring or doc.Transacting or getattr(doc, "Recomputing", False)
                or doc.HasPendingTransaction or not getattr(obj, "ComputedWith", "")):
            return
        get = getattr(FreeCAD, "getActiveTransaction", None)
        if get is None or get() is not None:
            return
        new = getattr(obj, prop)
        if new == before[1]:
            return
        self._reapplying = True
        try:
            setattr(obj, prop, before[1])
            doc.openTransaction(f"AsBuilt: edit {prop}")
            try:
                setattr(obj, prop, new)
            except BaseException:
                doc.abortTransaction()
                raise
            doc.commitTransaction()
        finally:
            self._reapplying = False

    def onChanged(self, obj, prop):
        # A changed setting makes the results stale: the object is touched (FreeCAD does that
        # for any property) and execute measures again.
        if getattr(obj.Document, "Restoring", False):
            return
        if prop in SETTINGS:
            try:
                self._edit_step(obj, prop)
            except Exception as e:  # the edit stands, without its own undo step
                report_error(obj, f"no undo step for the edit of {prop}: {e}")
        if prop in SETTINGS and "ComputedWith" in obj.PropertiesList and obj.ComputedWith:
            if signature(settings_of(obj)) != obj.ComputedWith:
                obj.touch()

    def onDocumentRestored(self, obj):
        super().onDocumentRestored(obj)
        from .placements import restore_display_of

        restore_display_of(obj)

    def execute(self, obj):
        try:
            if not obj.Results or not os.path.isfile(obj.Results):
                raise asbuilt.AsBuiltError("the included results file is missing")
            settings = settings_of(obj)
            if not obj.ComputedWith:  # a file from before ComputedWith: its results stand
                obj.ComputedWith = signature(settings)
            elif obj.ComputedWith != signature(settings):
                # A property edit (tolerance, criteria, max distance): measured again off the GUI
                # thread when the GUI is up (run_long), the document read here and written below;
                # settings measured before on the same inputs (an undone edit) take their results.
                inputs = inputs_of(obj.Design, obj.Scan)
                cached = _cache_get(obj, inputs, settings)
                if cached is not None:
                    apply_result(obj, cached, settings, inputs)
                    return
                progress = asbuilt.Progress()
                result = run_long(translate("AsBuilt", "Measuring {0} again with its new settings").format(obj.Label),
                                  lambda: compute(inputs, settings["tol"], settings["face_tolerances"],
                                                  settings["max_distance"], settings["mode"], settings["scale"],
                                                  progress, min_within=settings["min_within"],
                                                  min_measured=settings["min_measured"],
                                                  color_range=settings["color_range"], bands=settings["bands"]),
                                  progress)
                if progress.is_cancelled():
                    raise asbuilt.CancelledError("measuring again was cancelled: the map still shows the results of "
                                                 "its previous settings; recompute to measure with the new ones")
                apply_result(obj, result, settings, inputs)
        except Exception as e:
            report_error(obj, e)
            raise


#: Properties whose change recomputes the map.
SETTINGS = ("TolUpper", "TolLower", "FaceTolerances", "MinWithin", "MinMeasured", "MaxDistance", "Mode", "ScaleKind",
            "ColorRange", "ColorBands")


def settings_of(obj):
    """The measuring settings of a deviation object, as :func:`compute` takes them."""
    return {"tol": (float(obj.TolUpper), abs(float(obj.TolLower))),
            "face_tolerances": parse_face_tolerances(obj.FaceTolerances),
            "min_within": min_within_of(obj), "min_measured": min_measured_of(obj),
            "max_distance": float(obj.MaxDistance),
            "mode": str(obj.Mode), "scale": str(obj.ScaleKind),
            "color_range": float(getattr(obj, "ColorRange", 0.0)), "bands": int(getattr(obj, "ColorBands", 5))}


def signature(settings):
    """A settings dict as a string (what ``ComputedWith`` keeps)."""
    s = dict(settings)
    s["tol"] = [round(v, 12) for v in s["tol"]]
    s["face_tolerances"] = sorted((int(k), v if not isinstance(v, tuple) else list(v))
                                  for k, v in s["face_tolerances"].items())
    s["min_within"] = round(s["min_within"], 12)
    # The core's default is left out, so a map saved before MinMeasured existed (measured with
    # that default) still matches its ComputedWith and is not measured again on reopening.
    mm = s.pop("min_measured", None)
    if mm is not None and abs(mm - DEFAULT_MIN_MEASURED) > 1e-12:
        s["min_measured"] = round(mm, 12)
    # The same for the colour range and bands (maps made before them used the defaults).
    if not s.get("color_range"):
        s.pop("color_range", None)
    if s.get("bands", 5) == 5:
        s.pop("bands", None)
    return json.dumps(s, sort_keys=True)


#: Results measured per map, for settings an undo or redo brings back: {(document, map):
#: [(inputs and settings key, result), ...]}, the last CACHE_PER_MAP, in memory only.
_results_cache = {}
CACHE_PER_MAP = 4


def _cache_key(inputs, settings):
    import hashlib

    brep, source, pose = inputs
    h = hashlib.sha1(brep.encode("utf-8", "replace"))
    h.update(repr(source).encode("utf-8", "replace"))
    h.update(repr([round(float(v), 12) for v in pose.ravel()]).encode())
    return h.hexdigest() + "|" + signature(settings)


def _cache_put(obj, inputs, settings, result):
    if inputs is None:
        return
    key = (obj.Document.Name, obj.Name)
    entries = [e for e in _results_cache.get(key, []) if e[0] != _cache_key(inputs, settings)]
    entries.append((_cache_key(inputs, settings), result))
    _results_cache[key] = entries[-CACHE_PER_MAP:]


def _cache_get(obj, inputs, settings):
    k = _cache_key(inputs, settings)
    for key, result in _results_cache.get((obj.Document.Name, obj.Name), []):
        if key == k:
            return result
    return None


def restore_cached(obj):
    """After an undo or redo of a settings edit: when ``obj``'s settings no longer match what it
    was measured with and these settings were measured before on the same design and scan, their
    results go back on the map at once (nothing measured, no undo step) and it is up to date
    again. Returns True when it did; False leaves it Touched (a recompute measures)."""
    if not is_deviation(obj) or not getattr(obj, "ComputedWith", ""):
        return False
    settings = settings_of(obj)
    if obj.ComputedWith == signature(settings):
        return False
    if (obj.Document.Name, obj.Name) not in _results_cache:
        return False
    cached = _cache_get(obj, inputs_of(obj.Design, obj.Scan), settings)
    if cached is None:
        return False
    apply_result(obj, cached, settings)
    obj.purgeTouched()
    return True


def apply_result(obj, result, settings, inputs=None):
    """Stores a :func:`compute` result on an existing deviation object: per-point results,
    statistics, verdict, scale, legend and the display's colours. With ``inputs`` (of
    :func:`inputs_of`) it is kept for an undo that brings these settings back."""
    import numpy as np

    if inputs is not None:
        _cache_put(obj, inputs, settings, result)

    pts, colors = result["points"], result["colors"]
    with tempfile.TemporaryDirectory(prefix="asbuilt_") as tmp:
        full = os.path.join(tmp, "deviation.ply")
        asbuilt.write_cloud(full, pts, colors=colors,
                            scalars={"deviation": result["distance"], "face": result["face"].astype(np.float64)})
        obj.Results = full
    summary = result["summary"]
    obj.Summary = json.dumps(summary)
    obj.Scale = json.dumps(result["scale"])
    obj.Legend = json.dumps(result["legend"])
    obj.Passed = bool(summary["pass"])
    obj.PointCount = int(len(pts))
    if "Band" in obj.PropertiesList:  # a map made before the band existed gets it on its next run
        obj.Band = band_text(result.get("band")) if result.get("band") else ""
    obj.ComputedWith = signature(settings)
    disp = obj.Display
    if disp is not None and "Color" in disp.PropertiesList:
        idx = scan_obj.display_indices(len(pts), obj.DisplayLimit)
        c = colors if idx is None else colors[idx]
        if len(c) == len(disp.Color):
            disp.Color = [tuple(v) for v in (np.asarray(c, dtype=np.float64) / 255.0).tolist()]


#: The core's pass criterion on the measured share of the scan (``StatsParams::min_measured_share``).
DEFAULT_MIN_MEASURED = 0.5


def min_measured_of(obj):
    """The measured-share criterion of a deviation object as a share (0..1): ``MinMeasured`` is
    in % (an object from before it: the core's default)."""
    v = getattr(obj, "MinMeasured", 100.0 * DEFAULT_MIN_MEASURED)
    return max(0.0, min(1.0, float(v) / 100.0))


def min_within_of(obj):
    """The pass criterion of a deviation object as a share (0..1): ``MinWithin`` is in %."""
    v = getattr(obj, "MinWithin", 100.0)
    return max(0.0, min(1.0, float(v) / 100.0))


def map_settings_for(scan, design, doc=None):
    """The tolerance a new map of ``scan`` starts from when nobody asks the user (the map of the
    scan against its as-built model): that of the user's map of ``scan`` against ``design``
    (the last one made, a visible one first), else of any map against ``design``, else the
    preferences' defaults. Returns ``{"tol": (upper, lower), "min_within", "min_measured",
    "scale", "source"}``; ``source`` says where it came from (the map's Label, or
    ``"preferences"``)."""
    doc = doc or getattr(scan, "Document", None) or getattr(design, "Document", None)
    maps = [o for o in (doc.Objects if doc is not None else []) if is_deviation(o) and o.Design == design]
    mine = [m for m in maps if m.Scan == scan] or maps
    if mine:
        shown = [m for m in mine if getattr(getattr(m, "ViewObject", None), "Visibility", False)]
        m = (shown or mine)[-1]
        return {"tol": (float(m.TolUpper), abs(float(m.TolLower))), "min_within": min_within_of(m),
                "min_measured": min_measured_of(m), "scale": str(m.ScaleKind), "source": m.Label}
    from asbuilt_fc import preferences as prefs

    return {"tol": (prefs.get("ToleranceUpper"), prefs.get("ToleranceLower")),
            "min_within": prefs.get("MinWithin") / 100.0, "min_measured": prefs.get("MinMeasured") / 100.0,
            "scale": prefs.get("ScaleKind"), "source": "preferences"}


def is_deviation(obj):
    """True for an ``AsBuilt::Deviation`` object."""
    return getattr(getattr(obj, "Proxy", None), "Type", None) == DeviationProxy.Type


def scan_pose(scan):
    """4x4 (row-major, mm) mapping the scan's source coordinates into the document frame: its
    display's Placement (shift + any registration) after removing the shift from the points."""
    import numpy as np

    m = scan.Display.Placement.toMatrix() if scan.Display is not None else FreeCAD.Matrix()
    a = np.array([[m.A11, m.A12, m.A13, m.A14], [m.A21, m.A22, m.A23, m.A24],
                  [m.A31, m.A32, m.A33, m.A34], [0.0, 0.0, 0.0, 1.0]])
    s = scan.GlobalShift
    unshift = np.eye(4)
    unshift[:3, 3] = [-s.x, -s.y, -s.z]
    return a @ unshift


def parse_face_tolerances(items):
    """``["Face3=0.05", "Face4=+0.1/-0.02"]`` → {3: 0.05, 4: (0.1, 0.02)} for :func:`asbuilt.inspect`."""
    out = {}
    for item in items or []:
        face, sep, tol = str(item).partition("=")
        if not sep:
            raise asbuilt.InvalidInputError(f"face tolerance {item!r}: expected Face3=0.05 or Face3=+0.1/-0.02")
        up, slash, lo = tol.partition("/")
        try:
            value = (float(up), abs(float(lo))) if slash else abs(float(up))
            n = int(face.strip().replace("Face", ""))
        except ValueError:
            raise asbuilt.InvalidInputError(f"face tolerance {item!r}: expected Face3=0.05 or Face3=+0.1/-0.02")
        out[n] = value
    return out


def inputs_of(design, scan):
    """What a worker thread needs: ``(brep, cloud source, pose)``, read on the GUI thread."""
    if not hasattr(design, "Shape") or design.Shape.isNull():
        raise asbuilt.InvalidInputError(f"{getattr(design, 'Label', design)} has no shape")
    if not scan_obj.is_scan(scan):
        raise asbuilt.InvalidInputError(f"{getattr(scan, 'Label', scan)} is not an AsBuilt scan")
    from .clean import source_of

    return design.Shape.exportBrepToString(), source_of(scan), scan_pose(scan)


def band_text(band):
    """What a measured distance band (``report["band"]`` of a rebuild, ``band`` of an
    inspection) took, in words: ``"-0.912 to +2.204 mm from the data (noise σ 0.100 mm)"``,
    with the coherent surface it left outside; ``"±1.000 mm, as set"`` for a fixed one."""
    if not band:
        return "not known"
    if not band.get("from_data"):
        return f"±{max(band['hi'], -band['lo']):.3f} mm, as set"
    text = f"{band['lo']:+.3f} to {band['hi']:+.3f} mm from the data (noise σ {band['noise']:.3f} mm)"
    patches = band.get("left_out") or []
    if patches:
        p = patches[0]
        text += (f"; {band['coherent_outside']} coherent points outside it in {len(patches)}"
                 f"{'+' if len(patches) >= 10 else ''} patch{'es' if len(patches) != 1 else ''}, the largest "
                 f"{p['points']} points {p['extent']:.0f} mm across at {p['distance'][0]:+.1f} to "
                 f"{p['distance'][1]:+.1f} mm over Face{p['face'] + 1} (real surface, or a target or clutter)")
    return text


def inspect_max_distance(max_distance):
    """``max_distance=`` of :func:`asbuilt.inspect` for a map's MaxDistance: 0 (or None) is
    auto (None: measured from the data), else the distance (mm)."""
    return float(max_distance) if max_distance else None


def compute(inputs, tol=(0.1, 0.1), face_tolerances=None, max_distance=10.0, mode="shortest",
            scale="banded", progress=None, min_within=1.0, min_measured=DEFAULT_MIN_MEASURED, color_range=0.0,
            bands=5):
    """Runs the inspection; no document access (safe on a worker thread). Returns the dict of
    :func:`asbuilt.inspect` plus ``points`` (design frame). ``max_distance`` 0 or None: auto;
    ``color_range`` (mm) the colours' ±span, 0: from the tolerance; ``bands`` per side."""
    import numpy as np

    from .clean import read_source

    brep, source, pose = inputs
    cloud = read_source(source)
    r = asbuilt.inspect(brep, cloud, tol=tol, face_tolerances=face_tolerances, pose=pose,
                        max_distance=inspect_max_distance(max_distance), mode=mode, scale=scale, progress=progress,
                        min_within=min_within, min_measured=min_measured,
                        range=(-float(color_range), float(color_range)) if color_range else None, bands=int(bands))
    p = cloud["points"] + np.asarray(cloud["shift"])
    r["points"] = p @ pose[:3, :3].T + pose[:3, 3]
    return r


def _write_display(path, pts, colors):
    scan_obj._write_display_ply(path, pts, colors)


def make_deviation(design, scan, tol=0.1, face_tolerances=None, max_distance=10.0, mode="shortest",
                   scale="banded", doc=None, result=None, display_limit=scan_obj.DISPLAY_LIMIT, min_within=1.0,
                   min_measured=DEFAULT_MIN_MEASURED, color_range=0.0, bands=5):
    """Adds the deviation map of ``scan`` against ``design`` to the document.

    One transaction ``"AsBuilt: deviation map"``; on any error the document is left as it
    was. ``result`` may be a :func:`compute` result already made (on a worker thread).

    :param tol: ``0.1`` or ``(upper, lower)`` (mm).
    :param face_tolerances: {face number: tol}, FreeCAD numbering, or strings ``Face3=0.05``.
    :param min_within: pass criterion, the share (0..1) of a face's points within tolerance.
    :param min_measured: pass criterion on the scan, the share (0..1) of its points measured;
        below it the verdict is no data.
    :returns: the ``AsBuilt::Deviation`` object.
    """
    import numpy as np
    import Points

    doc = doc or scan.Document
    up, lo = (tol, tol) if not isinstance(tol, (tuple, list)) else (tol[0], abs(tol[1]))
    ft_list = face_tolerances if isinstance(face_tolerances, list) else [
        f"Face{k}={v if not isinstance(v, (tuple, list)) else f'+{v[0]}/-{abs(v[1])}'}"
        for k, v in (face_tolerances or {}).items()]
    ft = parse_face_tolerances(ft_list)
    if result is None:
        result = compute(inputs_of(design, scan), (up, lo), ft, max_distance, mode, scale, min_within=min_within,
                         min_measured=min_measured, color_range=color_range, bands=bands)
    pts = result["points"]
    colors = result["colors"]
    idx = scan_obj.display_indices(len(pts), display_limit)
    pts_d, colors_d = (pts, colors) if idx is None else (pts[idx], colors[idx])
    summary = result["summary"]
    created = []
    with tempfile.TemporaryDirectory(prefix="asbuilt_") as tmp:
        full = os.path.join(tmp, "deviation.ply")
        face = result["face"].astype(np.float64)
        asbuilt.write_cloud(full, pts, colors=colors,
                            scalars={"deviation": result["distance"], "face": face})
        disp_path = os.path.join(tmp, "deviation_display.ply")
        _write_display(disp_path, pts_d, colors_d)
        try:
            with transaction(doc, "AsBuilt: deviation map"):
                before = set(o.Name for o in doc.Objects)
                Points.insert(disp_path, doc.Name)
                new = [o for o in doc.Objects if o.Name not in before]
                created += new
                if len(new) != 1:
                    raise asbuilt.AsBuiltError(f"Points.insert created {len(new)} objects, expected 1")
                disp = new[0]
                disp.Label = f"{scan.Label} deviation (display)"
                obj = doc.addObject("App::FeaturePython", "Deviation")
                created.append(obj)
                DeviationProxy(obj)
                obj.Label = f"{scan.Label} vs {design.Label}"
                obj.Design = design
                obj.Scan = scan
                obj.TolUpper, obj.TolLower = float(up), float(lo)
                obj.FaceTolerances = ft_list
                obj.MaxDistance = float(max_distance or 0.0)
                obj.Band = band_text(result.get("band")) if result.get("band") else ""
                obj.MinWithin = 100.0 * float(min_within)
                obj.MinMeasured = 100.0 * float(min_measured)
                obj.Mode = mode
                obj.ScaleKind = scale
                obj.ColorRange, obj.ColorBands = float(color_range or 0.0), int(bands)
                obj.Results = full
                obj.Summary = json.dumps(summary)
                obj.Scale = json.dumps(result["scale"])
                obj.Legend = json.dumps(result["legend"])
                obj.Passed = bool(summary["pass"])
                obj.PointCount = int(len(pts))
                obj.Display = disp
                obj.DisplayLimit = int(display_limit)
                obj.ComputedWith = signature(settings_of(obj))
                made_with = settings_of(obj)
                if FreeCAD.GuiUp:
                    from asbuilt_fc.viewproviders.deviation import ViewProviderDeviation

                    ViewProviderDeviation(obj.ViewObject)
                    if "Color" in disp.ViewObject.listDisplayModes():
                        disp.ViewObject.DisplayMode = "Color"
                    if scan.Display is not None:
                        scan.Display.ViewObject.Visibility = False
                    # One map shown at a time: the new one hides the others (and their legends).
                    for o in doc.Objects:
                        if o is not obj and is_deviation(o) and o.ViewObject is not None and o.ViewObject.Visibility:
                            o.ViewObject.Visibility = False
                obj.recompute()
                if not obj.isValid():
                    raise asbuilt.AsBuiltError(obj.getStatusString())
                obj.purgeTouched()
        except BaseException:
            scan_obj._remove_leftovers(doc, created)
            raise
    try:  # kept for an undone settings edit that brings these settings back
        _cache_put(obj, inputs_of(design, scan), made_with, result)
    except Exception:
        pass
    o = summary["overall"]
    FreeCAD.Console.PrintMessage(
        f"AsBuilt: {obj.Label}: {VERDICT_TEXT[verdict_of(obj)]}; {o['count']} points, "
        f"median {number(o, 'p50'):+.4f} mm, RMS {number(o, 'rms'):.4f} mm, "
        f"{100 * number(o, 'within_share', 0.0):.2f} % within\n")
    return obj



#: How each verdict of ``asbuilt.inspect`` reads and is coloured in the panel and legend.
VERDICT_TEXT = {"pass": "PASS", "fail": "FAIL", "no_data": "NO DATA"}
VERDICT_COLOUR = {"pass": "#2a9d3a", "fail": "#c62828", "no_data": "#757575"}


def number(summary, key, missing=float("nan")):
    """A figure of a summary: JSON writes a NaN (nothing measured) as null."""
    v = summary.get(key)
    return missing if v is None else v


def verdict_of(obj):
    """``"pass"``, ``"fail"`` or ``"no_data"`` (too little measured to judge: never a pass) of a
    deviation object, from its summary."""
    try:
        v = json.loads(obj.Summary or "{}").get("verdict")
    except ValueError:
        v = None
    return v if v in VERDICT_TEXT else ("pass" if obj.Passed else "fail")

def load_results(obj):
    """The per-point results of a deviation object: dict ``points`` (design frame),
    ``distance``, ``face`` (int, −1 no data), ``colors``."""
    import numpy as np

    c = asbuilt.read_cloud(obj.Results, units="mm", global_shift=(0.0, 0.0, 0.0))
    return {"points": c["points"], "distance": c["scalars"]["deviation"],
            "face": np.asarray(c["scalars"]["face"]).astype(np.int64), "colors": c["colors"]}


def nearest_point(obj, xyz):
    """Index of the map's result point nearest to ``xyz`` (design frame), or None without points."""
    import numpy as np

    pts = np.asarray(load_results(obj)["points"], dtype=np.float64)
    if not len(pts):
        return None
    d2 = ((pts - np.asarray(xyz, dtype=np.float64)) ** 2).sum(axis=1)
    return int(np.argmin(d2))


def labelled_points(obj, results=None):
    """The labelled points of a map, in order: dicts ``name`` (P1, P2 ...), ``index``,
    ``point`` (design frame), ``deviation`` (None: no data) and ``face`` (FreeCAD number, None:
    no data). Indices outside the results (a damaged file) are left out."""
    import math

    idx = list(getattr(obj, "LabelledPoints", []) or [])
    if not idx:
        return []
    r = results or load_results(obj)
    n = len(r["points"])
    out = []
    for k, i in enumerate(idx):
        if not 0 <= i < n:
            continue
        f = int(r["face"][i])
        d = float(r["distance"][i])
        ok = f >= 0 and math.isfinite(d)
        out.append({"name": f"P{k + 1}", "index": int(i), "point": [float(v) for v in r["points"][i]],
                    "deviation": d if ok else None, "face": f + 1 if ok else None})
    return out


def label_text(entry):
    """``"P1: +0.123 mm (Face3)"`` (``"P1: no data"``) of a :func:`labelled_points` entry."""
    if entry["deviation"] is None:
        return f"{entry['name']}: no data"
    return f"{entry['name']}: {entry['deviation']:+.3f} mm (Face{entry['face']})"


def add_label(obj, index):
    """Labels result point ``index`` of map ``obj`` (one undo step); returns its entry."""
    n = int(obj.PointCount)
    if not 0 <= int(index) < n:
        raise asbuilt.InvalidInputError(f"point {index} is not one of the map's {n} points")
    with transaction(obj.Document, "AsBuilt: label point"):
        obj.LabelledPoints = list(obj.LabelledPoints) + [int(index)]
    return labelled_points(obj)[-1]


def clear_labels(obj):
    """Removes the map's point labels (one undo step); False when there were none."""
    if not list(getattr(obj, "LabelledPoints", []) or []):
        return False
    with transaction(obj.Document, "AsBuilt: clear point labels"):
        obj.LabelledPoints = []
    return True


def report_inputs(obj):
    """What :func:`write_report` needs of a deviation object, read on the GUI thread."""
    src = obj.Scan.SourceFile
    return {
        "inputs": inputs_of(obj.Design, obj.Scan),
        "tol": (obj.TolUpper, obj.TolLower),
        "face_tolerances": parse_face_tolerances(obj.FaceTolerances),
        "min_within": min_within_of(obj),
        "min_measured": min_measured_of(obj),
        "max_distance": obj.MaxDistance,
        "mode": obj.Mode,
        "scale": obj.ScaleKind,
        "color_range": float(getattr(obj, "ColorRange", 0.0)), "bands": int(getattr(obj, "ColorBands", 5)),
        "title": obj.Label,
        "files": [("scan", src)] if src and os.path.isfile(src) else [],
        "labels": labelled_points(obj),
    }


def write_report(inputs, folder, overwrite=False, progress=None):
    """Writes the report folder from :func:`report_inputs`; no document access (safe on a
    worker thread). Returns the files."""
    from .clean import read_source

    brep, source, pose = inputs["inputs"]
    cloud = read_source(source)
    r = asbuilt.inspect(brep, cloud, tol=inputs["tol"], face_tolerances=inputs["face_tolerances"],
                        min_within=inputs["min_within"], min_measured=inputs.get("min_measured"), pose=pose,
                        max_distance=inspect_max_distance(inputs["max_distance"]),
                        mode=inputs["mode"], scale=inputs["scale"], report=os.fspath(folder),
                        range=(-inputs["color_range"], inputs["color_range"]) if inputs.get("color_range") else None,
                        bands=int(inputs.get("bands", 5)),
                        overwrite=overwrite, title=inputs["title"], inputs=inputs["files"],
                        progress=progress)
    if inputs.get("labels"):
        add_labels_to_report(os.path.join(os.fspath(folder), "report.html"), inputs["labels"])
    return r["report"]


def add_labels_to_report(path, labels):
    """Adds the table of the user's labelled points to the report's HTML (before its end)."""

    if not os.path.isfile(path):
        return
    with open(path, encoding="utf-8") as f:
        text = f.read()
    rows = "".join(
        f"<tr><td>{e['name']}</td><td>{'%+.4f' % e['deviation'] if e['deviation'] is not None else 'no data'}</td>"
        f"<td>{'Face%d' % e['face'] if e['face'] else ''}</td>"
        f"<td>{', '.join('%.3f' % v for v in e['point'])}</td></tr>" for e in labels)
    section = ("<section id='labelled-points'><h2>Labelled points</h2>"
               "<p>Points labelled by the user on the deviation map in FreeCAD.</p>"
               "<table><thead><tr><th>Label</th><th>Deviation (mm)</th><th>Face</th><th>Point x, y, z (mm)</th>"
               f"</tr></thead><tbody>{rows}</tbody></table></section>\n")
    at = text.rfind("</body>")
    text = text[:at] + section + text[at:] if at >= 0 else text + section
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)


def export_report(obj, folder, overwrite=False, progress=None):
    """Writes the report folder (HTML, JSON, CSV, PLY, pictures) for a deviation object by
    measuring again with its settings (the numbers are deterministic). Returns the files."""
    if not isinstance(folder, (str, os.PathLike)):
        raise asbuilt.InvalidInputError(f"report folder: expected a path, got {folder!r}")
    return write_report(report_inputs(obj), folder, overwrite, progress)


def section_inputs(obj):
    """What :func:`compute_sections` needs of a deviation object, read on the GUI thread."""
    return inputs_of(obj.Design, obj.Scan)


def compute_sections(inputs, axis=(0.0, 0.0, 1.0), origin=(0.0, 0.0, 0.0), step=10.0, count=5, slab=1.0,
                     bin=1.0):
    """The section profiles (:func:`asbuilt.sections`); no document access (worker thread)."""
    from .clean import read_source

    brep, source, pose = inputs
    cloud = read_source(source)
    planes = {"axis": axis, "origin": origin, "step": step, "count": count}
    return asbuilt.sections(brep, cloud, planes, pose=pose, slab=slab, bin=bin)


def make_sections(obj, axis=(0.0, 0.0, 1.0), origin=(0.0, 0.0, 0.0), step=10.0, count=5, slab=1.0,
                  bin=1.0, magnify=None, doc=None, profiles=None):
    """Cuts the design and the scan of deviation object ``obj`` by ``count`` planes normal to
    ``axis`` (from ``origin``, ``step`` mm apart) and adds, in a group, per section: the design
    profile and the as-built profile as wires, and the deviation whiskers (design → as-built,
    magnified ``magnify`` times; default so the largest is 8 % of the profile size). Each
    section's areas and centroids are in its ``SectionData`` (JSON). One undo step.
    ``profiles`` may be a :func:`compute_sections` result already made (on a worker thread).

    :returns: the group.
    """
    import Part

    doc = doc or obj.Document
    if profiles is None:
        profiles = compute_sections(section_inputs(obj), axis, origin, step, count, slab, bin)
    created = []
    try:
        with transaction(doc, "AsBuilt: sections"):
            group = doc.addObject("App::DocumentObjectGroup", "Sections")
            created.append(group)
            group.Label = f"{obj.Label} sections"
            for k, p in enumerate(profiles):
                def wires(polys):
                    out = []
                    for pl in polys:
                        pts = [FreeCAD.Vector(*q) for q in pl["points"]]
                        if pl["closed"] and len(pts) > 2:
                            pts.append(pts[0])
                        if len(pts) >= 2:
                            out.append(Part.makePolygon(pts))
                    return out

                offs = [s["offset"] for s in p["samples"] if s["offset"] is not None]
                worst = max((abs(e) for e in offs), default=0.0)
                size = max((FreeCAD.Vector(*q).distanceToPoint(FreeCAD.Vector(*p["plane"]["origin"]))
                            for pl in p["design"] for q in pl["points"]), default=1.0)
                mag = magnify or (max(1.0, round(0.16 * size / worst)) if worst > 0 else 1.0)
                # A whisker shorter than 1e-5 mm is no line (Part refuses or cannot draw it).
                whiskers = [Part.makeLine(FreeCAD.Vector(*s["design"]),
                                          FreeCAD.Vector(*s["design"]) + FreeCAD.Vector(*s["normal"]) * (s["offset"] * mag))
                            for s in p["samples"]
                            if s["offset"] is not None and abs(s["offset"] * mag) * FreeCAD.Vector(*s["normal"]).Length > 1e-5]
                for name, shapes in (("Design", wires(p["design"])), ("AsBuilt", wires(p["as_built"])),
                                     ("Deviation", whiskers)):
                    f = doc.addObject("Part::Feature", f"Section{k + 1}{name}")
                    created.append(f)
                    f.Label = f"Section {k + 1} {name.lower() if name != 'AsBuilt' else 'as-built'}"
                    f.Shape = Part.makeCompound(shapes) if shapes else Part.Shape()
                    if name == "Design":
                        f.addProperty("App::PropertyString", "SectionData", "Section", "Plane, areas, centroids (JSON)")
                        f.SectionData = json.dumps({"plane": p["plane"], "design_area": p["design_area"],
                                                    "as_built_area": p["as_built_area"],
                                                    "points_used": p["points_used"], "magnify": mag})
                    if FreeCAD.GuiUp:
                        color = {"Design": (0.0, 0.0, 0.0), "AsBuilt": (0.08, 0.4, 0.75),
                                 "Deviation": (0.78, 0.16, 0.16)}[name]
                        f.ViewObject.LineColor = color
                        f.ViewObject.LineWidth = 2.0 if name != "Deviation" else 1.0
                    group.addObject(f)
    except BaseException:
        scan_obj._remove_leftovers(doc, created)
        raise
    return group
