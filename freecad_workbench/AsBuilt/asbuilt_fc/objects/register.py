"""Refine pose: ICP of an AsBuilt scan on the exact faces of a design, applied as the scan's
pose (its display's Placement, which every AsBuilt measurement takes as scan → design).

The scan's data stays as it is; the result of the last run is kept on the scan as
``Registration`` (JSON: rms, overlap, converged, iterations, per-face residuals, the design).
"""
import json

import FreeCAD

import asbuilt
from . import deviation as dev_obj
from .base import transaction


def inputs_of(design, scan):
    """``(brep, cloud source, current pose)`` for :func:`compute`, read on the GUI thread."""
    return dev_obj.inputs_of(design, scan)


def compute(inputs, max_distance=5.0, lock=(), faces=(), progress=None):
    """Runs ICP from the scan's current pose; no document access (safe on a worker thread).
    Returns the dict of :func:`asbuilt.refine_pose` (``pose`` maps source coordinates to the
    design frame)."""
    from .clean import read_source

    brep, source, pose = inputs
    cloud = read_source(source)
    return asbuilt.refine_pose(brep, cloud, pose=pose, max_distance=max_distance, lock=lock, faces=faces,
                               progress=progress)


def _placement(pose, shift):
    """The display Placement that puts the display points (source coordinates less ``shift``)
    where ``pose`` puts the source coordinates."""
    import numpy as np

    m = np.asarray(pose, dtype=np.float64) @ np.array(
        [[1, 0, 0, shift.x], [0, 1, 0, shift.y], [0, 0, 1, shift.z], [0, 0, 0, 1.0]])
    return FreeCAD.Placement(FreeCAD.Matrix(*[float(v) for v in m.reshape(-1)]))


def apply_pose(design, scan, result, doc=None):
    """Sets the scan's pose to ``result["pose"]`` and records the run, in one transaction
    ``"AsBuilt: refine pose"``."""
    doc = doc or scan.Document
    with transaction(doc, "AsBuilt: refine pose"):
        if "Registration" not in scan.PropertiesList:
            scan.addProperty("App::PropertyString", "Registration", "Registration",
                             "Last Refine pose run (JSON): rms, overlap, converged, iterations, faces")
        scan.Display.Placement = _placement(result["pose"], scan.GlobalShift)
        summary = {k: result[k] for k in ("rms", "overlap", "converged", "iterations", "face_residuals")}
        summary["design"] = design.Name
        summary["pose"] = [float(v) for v in result["pose"].reshape(-1)]
        scan.Registration = json.dumps(summary)
    doc.recompute()
    return scan


def refine_pose(design, scan, max_distance=5.0, lock=(), faces=(), progress=None):
    """Computes and applies (see :func:`compute` and :func:`apply_pose`); returns the result."""
    r = compute(inputs_of(design, scan), max_distance, lock, faces, progress)
    apply_pose(design, scan, r)
    return r
