"""``AsBuilt::Scan``: a point cloud kept in full precision, shown by a ``Points::Feature``.

FreeCAD's ``Points`` kernel stores float32, which loses millimetres on survey coordinates and
micrometres on a part scan. So the scan object holds the float64 cloud (binary PLY, shifted
coordinates, every attribute) in an ``App::PropertyFileIncluded`` that the document saves, and
links a ``Points::Feature`` that only displays it: float32, decimated to ``DisplayLimit``
points, with the global shift in its Placement.
"""
import os
import tempfile

import FreeCAD

import asbuilt
from .base import BaseProxy, report_error, transaction

#: Default maximum number of displayed points.
DISPLAY_LIMIT = 2_000_000

# Displays keep their exact Placement across save/reopen (FreeCAD 0.20 rounds a Points
# feature's to 6 digits): see placements.
from . import placements as _placements  # noqa: E402

_placements.install()


class ScanProxy(BaseProxy):
    """Proxy of ``AsBuilt::Scan`` (an ``App::FeaturePython``)."""

    Type = "AsBuilt::Scan"

    def properties(self):
        return [
            ("App::PropertyFile", "SourceFile", "Scan", "File the scan was imported from (never modified)", None),
            ("App::PropertyFileIncluded", "Cloud", "Scan",
             "The cloud in full float64 precision (binary PLY, shifted coordinates, mm)", None),
            ("App::PropertyInteger", "PointCount", "Scan", "Number of points in Cloud", 0),
            ("App::PropertyVector", "GlobalShift", "Scan",
             "Offset (mm) subtracted from the source coordinates; Cloud holds source - shift", None),
            ("App::PropertyString", "SourceUnits", "Scan", "Length unit of the source file", "unknown"),
            ("App::PropertyStringList", "Warnings", "Scan", "What the reader reported", None),
            ("App::PropertyStringList", "Stations", "Scan",
             "Scanner stations in Cloud: name, point count (poses are kept in Cloud)", None),
            ("App::PropertyLink", "Display", "Display", "Points::Feature showing the scan (float32)", None),
            ("App::PropertyInteger", "DisplayLimit", "Display", "Maximum number of displayed points", DISPLAY_LIMIT),
            ("App::PropertyInteger", "DisplayedPoints", "Display", "Number of points shown by Display", 0),
        ]

    def ensure_properties(self, obj):
        super().ensure_properties(obj)
        for prop in ("PointCount", "DisplayedPoints", "SourceUnits", "Warnings", "GlobalShift", "Stations"):
            obj.setEditorMode(prop, 1)

    def onDocumentRestored(self, obj):
        super().onDocumentRestored(obj)
        from .placements import restore_display_of

        restore_display_of(obj)

    def execute(self, obj):
        try:
            if not obj.Cloud or not os.path.isfile(obj.Cloud):
                raise asbuilt.AsBuiltError("the included cloud file is missing")
        except Exception as e:
            report_error(obj, e)
            raise


def is_scan(obj):
    """True for an ``AsBuilt::Scan`` object."""
    return getattr(getattr(obj, "Proxy", None), "Type", None) == ScanProxy.Type


def scans_in(objs):
    """The AsBuilt scans among ``objs``, a selected group (the stations of a multi-station
    import) standing for the scans in it; in order, without repeats."""
    out, seen = [], set()

    def add(o, depth=0):
        if is_scan(o):
            if o.Name not in seen:
                seen.add(o.Name)
                out.append(o)
        elif depth < 4 and o.isDerivedFrom("App::DocumentObjectGroup"):
            for c in o.Group:
                add(c, depth + 1)

    for o in objs:
        add(o)
    return out


def load_cloud(obj):
    """The full-precision cloud of a scan object, as :func:`asbuilt.read_cloud` gives it
    (``points`` in the shifted frame, ``shift`` = ``obj.GlobalShift``, its stations)."""
    c = asbuilt.read_cloud(obj.Cloud, units="mm", global_shift=(0.0, 0.0, 0.0))
    s = obj.GlobalShift
    c["shift"] = (s.x, s.y, s.z)
    c["units"] = obj.SourceUnits
    c["warnings"] = []
    return c


def station_cloud(cloud, station):
    """The part of a cloud dict (as :func:`asbuilt.read_cloud` gives it) that one of its
    ``stations`` covers, as a cloud dict of its own with that one station."""
    a, b = int(station["start"]), int(station["stop"])

    def part(v):
        return None if v is None else v[a:b]

    return {
        "points": cloud["points"][a:b],
        "normals": part(cloud.get("normals")),
        "colors": part(cloud.get("colors")),
        "intensity": part(cloud.get("intensity")),
        "scalars": {k: v[a:b] for k, v in (cloud.get("scalars") or {}).items()},
        "shift": cloud["shift"],
        "units": cloud.get("units", "unknown"),
        "stations": [dict(station, start=0, stop=b - a)],
        "warnings": [],
    }


def import_scan(path, doc=None, units=None, global_shift="auto", display_limit=DISPLAY_LIMIT, cloud=None):
    """Imports a cloud file: one ``AsBuilt::Scan`` for a single-station file; for several
    stations (E57, PTX), a group named after the file with one scan per station, each shown by
    its own ``Points::Feature`` and keeping its pose. ``display_limit`` is shared among the
    stations in proportion to their sizes. One undo step; on any error the document is left as
    it was.

    :returns: the scan object, or the group.
    :raises OSError, asbuilt.AsBuiltError: as :func:`asbuilt.read_cloud`.
    """
    doc = doc or FreeCAD.ActiveDocument or FreeCAD.newDocument()
    if cloud is None:
        cloud = asbuilt.read_cloud(path, units=units, global_shift=global_shift)
    stations = cloud.get("stations") or []
    if len(stations) <= 1:
        return make_scan(path, doc, units=units, display_limit=display_limit, cloud=cloud)
    label = os.path.splitext(os.path.basename(path))[0]
    total = max(1, len(cloud["points"]))
    created = []
    try:
        with transaction(doc, "AsBuilt: import scan"):
            group = doc.addObject("App::DocumentObjectGroup", "ScanGroup")
            created.append(group)
            group.Label = label
            for st in stations:
                n = int(st["stop"]) - int(st["start"])
                limit = max(1, display_limit * n // total) if display_limit > 0 else 0
                obj = make_scan(path, doc, display_limit=limit, cloud=station_cloud(cloud, st),
                                label=f"{label} {st['name']}", warnings=False)
                created += [obj, obj.Display]
                group.addObject(obj)
    except BaseException:
        _remove_leftovers(doc, created)
        raise
    for w in cloud.get("warnings", []):
        FreeCAD.Console.PrintWarning(f"AsBuilt: {label}: {w}\n")
    return group


def display_indices(n, limit):
    """Evenly spaced, deterministic indices of at most ``limit`` of ``n`` points."""
    import numpy as np

    if limit <= 0 or n <= limit:
        return None
    return np.unique(np.linspace(0, n - 1, limit).round().astype(np.int64))


def grey_values(intensity):
    """Intensity scaled to [0, 1] between its 1st and 99th percentiles (grey display)."""
    import numpy as np

    v = np.asarray(intensity, dtype=np.float64)
    ok = np.isfinite(v)
    if not ok.any():
        return np.zeros(len(v), dtype=np.float32)
    lo, hi = np.percentile(v[ok], [1.0, 99.0])
    g = (v - lo) / (hi - lo) if hi > lo else np.full(len(v), 0.5)
    return np.clip(np.nan_to_num(g, nan=0.0), 0.0, 1.0).astype(np.float32)


def _write_display_ply(path, points, colors, grey=None):
    """Binary float32 PLY (what ``Points.insert`` reads fastest): colours as uchar (gives the
    feature a ``Color`` list), grey values as float ``intensity`` (an ``Intensity`` list)."""
    import numpy as np

    n = len(points)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = "ply\nformat binary_little_endian 1.0\nelement vertex %d\n" % n
    header += "property float x\nproperty float y\nproperty float z\n"
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    if grey is not None:
        fields += [("intensity", "<f4")]
        header += "property float intensity\n"
    header += "end_header\n"
    rec = np.zeros(n, dtype=fields)
    rec["x"], rec["y"], rec["z"] = points.astype(np.float32).T
    if colors is not None:
        rec["red"], rec["green"], rec["blue"] = colors.T
    if grey is not None:
        rec["intensity"] = grey
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(rec.tobytes())


def make_scan(path, doc=None, units=None, global_shift="auto", display_limit=DISPLAY_LIMIT,
              cloud=None, label=None, warnings=True):
    """Imports the cloud file ``path`` into ``doc`` as an ``AsBuilt::Scan`` plus its display.

    One transaction ``"AsBuilt: import scan"``; on any error the document is left as it was.
    ``cloud`` may be a dict already read by :func:`asbuilt.read_cloud` (e.g. on a worker
    thread); otherwise the file is read here.

    :returns: the scan object.
    :raises OSError, asbuilt.AsBuiltError: as :func:`asbuilt.read_cloud`.
    """
    import Points

    doc = doc or FreeCAD.ActiveDocument or FreeCAD.newDocument()
    if cloud is None:
        cloud = asbuilt.read_cloud(path, units=units, global_shift=global_shift)
    label = label or os.path.splitext(os.path.basename(path))[0]
    pts = cloud["points"]
    colors = cloud.get("colors")
    intensity = cloud.get("intensity")
    grey = None if intensity is None else grey_values(intensity)
    idx = display_indices(len(pts), display_limit)
    if idx is not None:
        pts_d = pts[idx]
        colors_d = None if colors is None else colors[idx]
        grey_d = None if grey is None else grey[idx]
    else:
        pts_d, colors_d, grey_d = pts, colors, grey
    shift = FreeCAD.Vector(*cloud["shift"])

    created = []
    with tempfile.TemporaryDirectory(prefix="asbuilt_") as tmp:
        full = os.path.join(tmp, _safe(label) + ".ply")
        asbuilt.write_cloud(full, cloud, apply_shift=False)
        disp_path = os.path.join(tmp, _safe(label) + "_display.ply")
        _write_display_ply(disp_path, pts_d, colors_d, grey_d)
        try:
            with transaction(doc, "AsBuilt: import scan"):
                before = set(o.Name for o in doc.Objects)
                Points.insert(disp_path, doc.Name)
                new = [o for o in doc.Objects if o.Name not in before]
                created += new
                if len(new) != 1:
                    raise asbuilt.AsBuiltError(f"Points.insert created {len(new)} objects, expected 1")
                disp = new[0]
                disp.Label = label + " (display)"
                disp.Placement = FreeCAD.Placement(shift, FreeCAD.Rotation())
                obj = doc.addObject("App::FeaturePython", "Scan")
                created.append(obj)
                ScanProxy(obj)
                obj.Label = label
                obj.SourceFile = os.path.abspath(str(path))
                obj.Cloud = full
                obj.PointCount = len(pts)
                obj.GlobalShift = shift
                obj.SourceUnits = cloud.get("units", "unknown")
                obj.Warnings = list(cloud.get("warnings", []))
                obj.Stations = [f"{st['name']}: {int(st['stop']) - int(st['start'])} points"
                                for st in cloud.get("stations") or []]
                obj.Display = disp
                obj.DisplayLimit = int(display_limit)
                obj.DisplayedPoints = len(pts_d)
                if FreeCAD.GuiUp:
                    from asbuilt_fc.viewproviders.scan import ViewProviderScan

                    ViewProviderScan(obj.ViewObject)
                    modes = disp.ViewObject.listDisplayModes()
                    if colors_d is not None and "Color" in modes:
                        disp.ViewObject.DisplayMode = "Color"
                    elif grey_d is not None and "Intensity" in modes:
                        disp.ViewObject.DisplayMode = "Intensity"
                obj.recompute()
                if not obj.isValid():
                    raise asbuilt.AsBuiltError(obj.getStatusString())
        except BaseException:
            _remove_leftovers(doc, created)
            raise
    for w in obj.Warnings if warnings else []:
        FreeCAD.Console.PrintWarning(f"AsBuilt: {label}: {w}\n")
    return obj


def _remove_leftovers(doc, objs):
    """Removes objects an aborted transaction left behind (``UndoMode == 0`` keeps them)."""
    names = set(o.Name for o in doc.Objects)
    for o in reversed(objs):
        try:
            if o.Name in names:
                doc.removeObject(o.Name)
        except Exception:  # already gone
            pass


def _safe(name):
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
    return keep or "scan"
