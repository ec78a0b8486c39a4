"""Compute normals: PCA normals of a scan stored with its points.

The normals go into the scan's full-precision cloud file (the ``Cloud`` included file, binary
PLY with float64 normals), so they survive save and reload and follow the points through
Clean scan. Orientation: towards the scanner origin of each station when the scan has scanner
poses (terrestrial scans: E57/PTX, or any station with a non-identity pose), else globally
consistent by propagation over the neighbour graph. Two properties record the run:
``NormalsK`` and ``NormalsOrientation``.
"""
import os
import tempfile

import FreeCAD

import asbuilt
from . import scan as scan_obj
from .base import transaction

#: Properties added to a scan with normals, ``(type, name, group, doc)``.
NORMAL_PROPERTIES = [
    ("App::PropertyInteger", "NormalsK", "Normals", "Neighbours in the PCA of the stored normals (0: none)"),
    ("App::PropertyString", "NormalsOrientation", "Normals",
     "How the stored normals were oriented: stations (towards each scanner origin) or consistent"),
]

#: Source formats whose stations carry real scanner poses.
POSED_FORMATS = (".e57", ".ptx")


def stations_with_poses(cloud, source_file=""):
    """The stations of a cloud dict that give scanner origins, or [] when the cloud has none
    (a plain file's single default station, identity in the source frame, is no scanner
    position). Poses are in the shifted cloud frame: source pose = pose + shift."""
    import numpy as np

    stations = cloud.get("stations") or []
    posed = os.path.splitext(str(source_file or ""))[1].lower() in POSED_FORMATS
    if not posed:
        shift = np.asarray(cloud.get("shift") or (0.0, 0.0, 0.0), dtype=np.float64)
        for s in stations:
            m = np.array(s.get("pose", np.eye(4)), dtype=np.float64).reshape(4, 4)
            m[:3, 3] += shift
            posed = posed or not np.allclose(m, np.eye(4), rtol=0.0, atol=1e-9)
    return list(stations) if posed else []


def compute_normals(cloud, k=20, orientation="auto", source_file="", progress=None):
    """Normals of a cloud dict; no document access (safe on a worker thread).

    :param orientation: ``"auto"`` (stations when the cloud has scanner poses, else
        consistent), ``"stations"``, ``"consistent"``, ``"mean_neighbour"``, ``"none"`` or a
        viewpoint ``(x, y, z)`` mm (shifted cloud frame).
    :returns: dict ``normals`` (N, 3) unit float64, ``orientation`` (the rule applied),
        ``flipped`` (normals the station rule turned), ``degenerate`` (count).
    :raises asbuilt.InvalidInputError: bad ``k``/orientation, too few points, or
        ``"stations"`` on a cloud without scanner poses.
    """
    import numpy as np

    pts = cloud["points"]
    stations = []
    if isinstance(orientation, str) and orientation in ("auto", "stations"):
        stations = stations_with_poses(cloud, source_file)
        if orientation == "stations" and not stations:
            raise asbuilt.InvalidInputError("orientation 'stations': the scan has no scanner poses")
        orientation = "stations" if stations else "consistent"
    # Towards the stations, the core also keeps the two sides of a thin wall apart (each normal
    # refitted from the neighbours facing the same way).
    native = stations if orientation == "stations" else orientation
    full = asbuilt.estimate_normals(pts, k=int(k), orientation=native, full=True, progress=progress)
    normals = full["normals"]
    # Turned by the station rule: the largest component negative (the canonical sign has it positive).
    flipped = int((normals[np.arange(len(normals)), np.abs(normals).argmax(axis=1)] < 0).sum()) if stations else 0
    return {"normals": normals, "orientation": orientation if isinstance(orientation, str) else "viewpoint",
            "flipped": flipped, "degenerate": int(full["degenerate"].sum())}


def store_normals(scan, result, k=20, doc=None, cloud=None):
    """Writes ``result["normals"]`` (from :func:`compute_normals`) into the scan's cloud file,
    in one transaction ``"AsBuilt: compute normals"`` (joined when the caller has one open);
    the previous file comes back on undo. Points and every other attribute stay bit for bit.
    ``cloud`` may be the scan's cloud dict already read (e.g. on a worker thread)."""
    if not scan_obj.is_scan(scan):
        raise asbuilt.InvalidInputError(f"{getattr(scan, 'Label', scan)} is not an AsBuilt scan")
    doc = doc or scan.Document
    cloud = dict(cloud) if cloud is not None else scan_obj.load_cloud(scan)
    normals = result["normals"]
    if normals.shape != cloud["points"].shape:
        raise asbuilt.InvalidInputError(
            f"{scan.Label}: {len(normals)} normals for {len(cloud['points'])} points (the cloud changed?)")
    cloud["normals"] = normals
    with tempfile.TemporaryDirectory(prefix="asbuilt_") as tmp:
        path = os.path.join(tmp, os.path.basename(scan.Cloud) or "cloud.ply")
        asbuilt.write_cloud(path, cloud, apply_shift=False)
        with transaction(doc, "AsBuilt: compute normals"):
            for typ, name, group, tip in NORMAL_PROPERTIES:
                if name not in scan.PropertiesList:
                    scan.addProperty(typ, name, group, tip)
                    scan.setEditorMode(name, 1)
            scan.Cloud = path
            scan.NormalsK = int(k)
            scan.NormalsOrientation = result["orientation"]
            scan.recompute()
    FreeCAD.Console.PrintMessage(
        f"AsBuilt: {scan.Label}: {len(normals)} normals (k = {k}, {result['orientation']}"
        + (f", {result['flipped']} turned to face their scanner" if result.get("flipped") else "")
        + (f", {result['degenerate']} degenerate" if result.get("degenerate") else "") + ")\n")
    return scan


def make_normals(scan, k=20, orientation="auto", doc=None, progress=None):
    """Estimates the normals of ``scan`` and stores them with its points (one undo step).

    :returns: the scan.
    :raises asbuilt.InvalidInputError: not an AsBuilt scan, or as :func:`compute_normals`.
    """
    if not scan_obj.is_scan(scan):
        raise asbuilt.InvalidInputError(f"{getattr(scan, 'Label', scan)} is not an AsBuilt scan")
    result = compute_normals(scan_obj.load_cloud(scan), k, orientation, scan.SourceFile, progress)
    return store_normals(scan, result, k, doc)


def has_normals(scan):
    """True when :func:`make_normals` stored normals in the scan's cloud file."""
    return scan_obj.is_scan(scan) and getattr(scan, "NormalsK", 0) > 0
