"""Clean scan: the points a scan keeps after the outlier filters, as a new ``AsBuilt::Scan``.

The source scan stays as it is. The result is an ordinary scan object (full float64 cloud in
an included file plus its ``Points::Feature`` display) with four more properties recording how
it was made: ``CleanSource`` (link to the source scan), ``CleanParams`` (the filter stack run,
JSON), ``CleanSummary`` (counts per reason, spacing, radius, times, JSON) and ``RemovedCount``.
The filters keep coordinates and attributes unchanged; only ``mean_shift=True`` moves points.
"""
import json

import FreeCAD

import asbuilt
from . import scan as scan_obj
from .base import transaction

#: Properties added to the result scan, ``(type, name, group, doc)``.
CLEAN_PROPERTIES = [
    ("App::PropertyLink", "CleanSource", "Clean", "Scan these points were filtered from"),
    ("App::PropertyString", "CleanParams", "Clean", "Filter stack that was run (CleanParams JSON)"),
    ("App::PropertyString", "CleanSummary", "Clean", "Removed points per reason, spacing, radius, times (JSON)"),
    ("App::PropertyInteger", "RemovedCount", "Clean", "Points of the source that the filters removed"),
]


def source_of(scan):
    """What a worker thread needs to read a scan's cloud: ``(cloud_path, shift, units)``.

    Read the properties on the GUI thread, then call :func:`read_source` anywhere.
    """
    s = scan.GlobalShift
    return scan.Cloud, (s.x, s.y, s.z), scan.SourceUnits


def read_source(source):
    """The full-precision cloud dict of ``source`` from :func:`source_of` (as
    :func:`asbuilt_fc.objects.scan.load_cloud` gives it); thread-safe, no document access."""
    path, shift, units = source
    c = asbuilt.read_cloud(path, units="mm", global_shift=(0.0, 0.0, 0.0))
    c["shift"] = tuple(shift)
    c["units"] = units
    c["warnings"] = []
    return c


def subset(cloud, keep):
    """The cloud dict restricted to ``keep`` (bool mask): every per-point array, same shift."""
    out = dict(cloud)
    for key in ("points", "normals", "colors", "intensity"):
        if cloud.get(key) is not None:
            out[key] = cloud[key][keep]
    out["scalars"] = {k: v[keep] for k, v in (cloud.get("scalars") or {}).items()}
    out["stations"] = _kept_stations(cloud.get("stations") or [], keep)
    return out


def _kept_stations(stations, keep):
    """The stations (name, pose) renumbered over the kept points; stations left without a
    point are dropped (the rest still tile the kept points); None for none at all."""
    import numpy as np

    before = np.concatenate([[0], np.cumsum(np.asarray(keep, dtype=np.int64))])
    out = []
    for st in stations:
        a, b = int(before[int(st["start"])]), int(before[int(st["stop"])])
        if b > a:
            out.append(dict(st, start=a, stop=b))
    return out or None


def compute_clean(cloud, params=None, normals=False, mean_shift=False, progress=None):
    """Runs the filter stack on a cloud dict; no document access (safe on a worker thread).

    :param params: filter stack, as :func:`asbuilt.clean_params` takes it (dict, JSON string
        or None for the default stack).
    :param normals: estimate normals (k = 20, consistent orientation) on the kept points.
    :param mean_shift: also smooth the kept points along their normals (implies ``normals``);
        a dict gives :func:`asbuilt.mean_shift` keyword arguments (e.g. ``{"k": 20,
        "normal_bandwidth": 0.3}``).
    :returns: dict ``cloud`` (the kept points and attributes), ``keep``, ``reasons``,
        ``reason_names`` (as :func:`asbuilt.clean_cloud`) and ``summary`` (with
        ``mean_shift`` when run).
    """
    res = asbuilt.clean_cloud(cloud["points"], params, progress=progress)
    result = {"cloud": subset(cloud, res["keep"]), "keep": res["keep"], "reasons": res["reasons"],
              "reason_names": res["reason_names"], "summary": res["summary"]}
    return smooth_clean(result, normals, mean_shift, progress)


def smooth_clean(result, normals=False, mean_shift=False, progress=None):
    """The normals / mean-shift part of :func:`compute_clean`, on a filter result of it (e.g.
    one made for a preview): a new result, ``result`` itself untouched; no document access."""
    if not (normals or mean_shift):
        return result
    kept = dict(result["cloud"])
    summary = dict(result["summary"])
    # Scanner origins known: each normal faces its scanner, and the two sides of a thin wall
    # seen from two stations stay apart in the normals and in the shift.
    from .normals import stations_with_poses

    stations = stations_with_poses(kept)
    n = asbuilt.estimate_normals(kept["points"], orientation=stations or "consistent", progress=progress)
    if mean_shift:
        opts = dict(mean_shift) if isinstance(mean_shift, dict) else {}
        opts.setdefault("oriented", bool(stations))
        kept["points"], info = asbuilt.mean_shift(kept["points"], n, full=True, progress=progress, **opts)
        summary["mean_shift"] = dict(info)
    kept["normals"] = n
    return dict(result, cloud=kept, summary=summary)


def make_clean(scan, params=None, normals=False, mean_shift=False, doc=None, result=None,
               label=None):
    """Adds the cleaned copy of ``scan`` to its document as a new ``AsBuilt::Scan``.

    One transaction ``"AsBuilt: clean"`` (joined when the caller has one open); on any error
    the document is left as it was. ``result`` may be a :func:`compute_clean` result already
    made (e.g. on a worker thread); otherwise the filters run here.

    :returns: the new scan object.
    :raises asbuilt.InvalidInputError: ``scan`` is not an AsBuilt scan, or a bad parameter.
    """
    if not scan_obj.is_scan(scan):
        raise asbuilt.InvalidInputError(f"{getattr(scan, 'Label', scan)} is not an AsBuilt scan")
    doc = doc or scan.Document
    if result is None:
        result = compute_clean(read_source(source_of(scan)), params, normals, mean_shift)
    summary = result["summary"]
    label = label or f"{scan.Label} (clean)"
    before = set(o.Name for o in doc.Objects)
    try:
        with transaction(doc, "AsBuilt: clean"):
            obj = scan_obj.make_scan(scan.SourceFile or scan.Cloud, doc, cloud=result["cloud"],
                                     label=label, display_limit=scan.DisplayLimit)
            # The copy stays where its source is (registered, joined or placed by hand): its
            # display gets the source's pose, not just its global shift.
            if scan.Display is not None and obj.Display is not None:
                from .deviation import scan_pose
                from .register import _placement

                obj.Display.Placement = _placement(scan_pose(scan), obj.GlobalShift)
            for typ, name, group, tip in CLEAN_PROPERTIES:
                if name not in obj.PropertiesList:
                    obj.addProperty(typ, name, group, tip)
            obj.CleanSource = scan
            obj.CleanParams = json.dumps(summary.get("params"), sort_keys=True)
            obj.CleanSummary = json.dumps(summary, sort_keys=True)
            obj.RemovedCount = int(summary["removed_total"])
            for name in ("CleanParams", "CleanSummary", "RemovedCount"):
                obj.setEditorMode(name, 1)
            if FreeCAD.GuiUp and scan.Display is not None:
                scan.Display.ViewObject.Visibility = False
    except BaseException:
        scan_obj._remove_leftovers(doc, [o for o in doc.Objects if o.Name not in before])
        raise
    removed = ", ".join(f"{k} {v}" for k, v in summary["removed"].items() if v)
    FreeCAD.Console.PrintMessage(
        f"AsBuilt: {label}: kept {summary['kept']} of {summary['points']} points"
        f" ({removed or 'none removed'})\n")
    return obj


def is_clean(obj):
    """True for a scan made by :func:`make_clean`."""
    return scan_obj.is_scan(obj) and "CleanSource" in obj.PropertiesList
