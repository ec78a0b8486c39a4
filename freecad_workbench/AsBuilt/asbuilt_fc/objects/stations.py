"""Join stations: several AsBuilt scans of one object (one scanner station each) joined into
one frame by sphere targets, pairwise ICP and a pose-graph adjustment
(:func:`asbuilt.join_stations`), applied as each scan's pose (its display's Placement, which
every AsBuilt measurement takes as scan → document frame). The first scan stays where it is.

The scans' data stay as they are; the result is kept on each scan as ``StationJoin`` (JSON:
verdict, its pose, the scans joined, the per-pair figures and target residuals).
"""
import json

import FreeCAD

import asbuilt
from . import deviation as dev_obj
from . import register as reg_obj
from . import scan as scan_obj
from .base import transaction


def inputs_of(scans):
    """``[(cloud source, current pose)]`` per scan for :func:`compute`, read on the GUI thread."""
    if len(scans) < 2:
        raise asbuilt.InvalidInputError(f"join stations: {len(scans)} scan(s) selected, at least 2 are needed")
    from .clean import source_of

    out = []
    for s in scans:
        if not scan_obj.is_scan(s):
            raise asbuilt.InvalidInputError(f"{getattr(s, 'Label', s)} is not an AsBuilt scan")
        out.append((source_of(s), dev_obj.scan_pose(s)))
    return out


def stations_of_one_file(scans):
    """True when ``scans`` are distinct single stations of one imported file (a multi-station
    import: same source file, one station each, different names). Read on the GUI thread; with
    the file's scanner poses (checked by :func:`compute`) their placements are the scanner's
    registration, the start a join refines."""
    import os

    files = {os.path.abspath(str(getattr(s, "SourceFile", "") or "")) for s in scans}
    stations = [list(getattr(s, "Stations", []) or []) for s in scans]
    if len(files) != 1 or not all(files) or any(len(st) != 1 for st in stations):
        return False
    names = [st[0].split(":")[0] for st in stations]
    return len(set(names)) == len(names)


def _posed(cloud):
    """The cloud's one station has a scanner pose from its file (not the identity)."""
    import numpy as np

    st = cloud.get("stations") or []
    return len(st) == 1 and st[0].get("pose") is not None and \
        not np.allclose(np.asarray(st[0]["pose"], dtype=np.float64).reshape(4, 4), np.eye(4), rtol=0, atol=1e-12)


def _translation(v):
    import numpy as np

    m = np.eye(4)
    m[:3, 3] = v
    return m


def compute(inputs, target_radius=None, use_placements=None, params=None, progress=None, one_file=False):
    """Joins the scans; no document access (safe on a worker thread).

    ``use_placements``: start from the scans' current poses (True), from the targets alone
    (False), or (None) from the poses when they are not all the same, or when the scans are
    the stations of one file (``one_file``, :func:`stations_of_one_file`) that gave each its
    scanner pose: the file's registration is the start. Returns the dict of
    :func:`asbuilt.join_stations` with ``scan_poses``: per scan, the new 4x4 source → document
    pose (the first scan's is unchanged)."""
    import numpy as np

    from .clean import read_source

    clouds = [read_source(src) for src, _ in inputs]
    poses = [np.asarray(p, dtype=np.float64) for _, p in inputs]
    # One local frame near the data (survey coordinates stay small): the first scan's shift.
    ref = np.asarray(clouds[0]["shift"], dtype=np.float64)
    pts = [c["points"] + (np.asarray(c["shift"]) - ref) for c in clouds]
    if use_placements is None:
        use_placements = any(not np.allclose(p, poses[0], rtol=0, atol=1e-12) for p in poses[1:]) or \
            (bool(one_file) and all(_posed(c) for c in clouds))
    to_local, from_local = _translation(-ref), _translation(ref)
    start = [to_local @ p @ from_local for p in poses] if use_placements else None
    r = asbuilt.join_stations(pts, poses=start, target_radius=target_radius, params=params, progress=progress)
    if r["success"]:
        base = to_local @ poses[0] @ from_local if not use_placements else np.eye(4)
        # Joined-local frame → document: station 0's pose; each scan: source → local → joined.
        r0 = np.linalg.inv(r["poses"][0])
        r["scan_poses"] = [from_local @ base @ r0 @ rk @ to_local if not use_placements else from_local @ rk @ to_local
                           for rk in r["poses"]]
        r["scan_poses"][0] = poses[0]
    r["started_from"] = "placements" if use_placements else "targets"
    # Every sphere found or candidate rejected also in document coordinates (where the scan is
    # after the join, or where it stays after a failed one), for the panel and the record.
    for k, st in enumerate(r["stations"]):
        pose = r["scan_poses"][k] if r["success"] else poses[k]
        for s in list(st["spheres"]) + list(st.get("rejected_spheres") or []):
            c = np.asarray(s["centre"], dtype=np.float64) + ref
            s["centre_doc"] = (pose[:3, :3] @ c + pose[:3, 3]).tolist()
    return r


def rejected_rows(result, labels):
    """The sphere candidates each station did not take for targets, and why: ``(scan label,
    centre in the document (x, y, z) mm, inlier points, reason)`` per candidate, station by
    station (the core keeps the 10 with the most points per station)."""
    rows = []
    for label, st in zip(labels, result["stations"]):
        for x in st.get("rejected_spheres") or []:
            rows.append((label, tuple(x.get("centre_doc", x["centre"])), int(x["points"]), str(x["reason"])))
    return rows


def apply_poses(scans, result, doc=None):
    """Sets every scan's pose from ``result["scan_poses"]`` and records the run, in one
    transaction ``"AsBuilt: join stations"``. A failed join raises :class:`asbuilt.AsBuiltError`
    with its reason and changes nothing."""
    if not result["success"]:
        raise asbuilt.AsBuiltError(f"join stations failed: {result['verdict'].get('reason', '')}")
    doc = doc or scans[0].Document
    names = [s.Name for s in scans]
    with transaction(doc, "AsBuilt: join stations"):
        for k, (s, pose) in enumerate(zip(scans, result["scan_poses"])):
            if "StationJoin" not in s.PropertiesList:
                s.addProperty("App::PropertyString", "StationJoin", "Registration",
                              "Last Join stations run (JSON): verdict, pose, scans, pairs, target residuals")
            s.Display.Placement = reg_obj._placement(pose, s.GlobalShift)
            summary = {
                "verdict": result["verdict"], "station": k, "scans": names,
                "started_from": result["started_from"],
                "pose": [float(v) for v in pose.reshape(-1)],
                "edges": result["edges"],
                "targets": [t for t in result["targets"] if t["station"] == k],
                "spheres": len(result["stations"][k]["spheres"]),
                "rejected_spheres": [{"centre": x.get("centre_doc"), "points": x["points"], "reason": x["reason"]}
                                     for x in result["stations"][k].get("rejected_spheres") or []],
            }
            s.StationJoin = json.dumps(summary, default=float)
    doc.recompute()
    return scans


def join_stations(scans, target_radius=None, use_placements=None, params=None, progress=None):
    """Computes and applies (see :func:`compute` and :func:`apply_poses`); returns the result."""
    r = compute(inputs_of(scans), target_radius, use_placements, params, progress, stations_of_one_file(scans))
    apply_poses(scans, r)
    return r
