"""Register to design (no initial pose: coarse + ICP, with a verdict) and Refine pose (ICP
from where the scan is), applied as the scan's pose (its display's Placement, which every
AsBuilt measurement takes as scan → design).

The scan's data stays as it is; the result of the last run is kept on the scan as
``Registration`` (JSON: verdict, reason, rms, overlap, converged, iterations, per-face
residuals, alternatives, the design). A failed registration changes nothing.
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


def compute_register(inputs, voxel=None, max_distance=5.0, lock=(), faces=(), progress=None):
    """Registers the scan with no initial pose (its current placement is ignored); no document
    access. Returns the dict of :func:`asbuilt.register`."""
    from .clean import read_source

    brep, source, _pose = inputs
    cloud = read_source(source)
    return asbuilt.register(brep, cloud, voxel=voxel, max_distance=max_distance, lock=lock, faces=faces,
                            progress=progress)


def inputs_of_many(design, scans):
    """``(brep, [(cloud source, current pose)], None)`` for :func:`compute_register_many`: the
    scans of one object (the stations of a scan, joined or imported in one frame) registered as
    one rigid body."""
    from .clean import source_of

    brep = dev_obj.inputs_of(design, scans[0])[0]
    return brep, [(source_of(s), dev_obj.scan_pose(s)) for s in scans], None


def compute_register_many(inputs, voxel=None, max_distance=5.0, progress=None):
    """Registers several scans as one rigid body: their points where the document shows them,
    together; ``pose`` of the result maps that common (document) frame to the design. No
    document access."""
    import numpy as np

    from .clean import read_source

    brep, items, _ = inputs
    parts = []
    for source, pose in items:
        c = read_source(source)
        p = c["points"] + np.asarray(c["shift"])
        parts.append(p @ pose[:3, :3].T + pose[:3, 3])
    pts = np.vstack(parts)
    ref = pts.mean(axis=0)
    cloud = {"points": pts - ref, "shift": tuple(float(v) for v in ref)}
    r = asbuilt.register(brep, cloud, voxel=voxel, max_distance=max_distance, progress=progress)
    r["base_poses"] = [pose for _, pose in items]
    return r


def apply_pose_many(design, scans, result, name="AsBuilt: register to design", pose=None):
    """Moves every scan by the common pose of :func:`compute_register_many` (their relative
    poses unchanged), in one transaction."""
    import numpy as np

    doc = scans[0].Document
    common = np.asarray(result["pose"] if pose is None else pose, dtype=np.float64)
    with transaction(doc, name):
        for s, base in zip(scans, result["base_poses"]):
            apply_pose(design, s, result, doc=doc, name=name, pose=common @ base)
    return scans


def register_to_design(design, scan, voxel=None, max_distance=5.0, lock=(), faces=(), progress=None):
    """Computes (:func:`compute_register`) and, unless the verdict is ``"failed"``, applies the
    pose in one undo step ``"AsBuilt: register to design"``; returns the result."""
    r = compute_register(inputs_of(design, scan), voxel, max_distance, lock, faces, progress)
    if r["verdict"] != "failed":
        apply_pose(design, scan, r, name="AsBuilt: register to design")
    return r


def _placement(pose, shift):
    """The display Placement that puts the display points (source coordinates less ``shift``)
    where ``pose`` puts the source coordinates."""
    import numpy as np

    m = np.asarray(pose, dtype=np.float64) @ np.array(
        [[1, 0, 0, shift.x], [0, 1, 0, shift.y], [0, 0, 1, shift.z], [0, 0, 0, 1.0]])
    return FreeCAD.Placement(FreeCAD.Matrix(*[float(v) for v in m.reshape(-1)]))


#: What :func:`apply_pose` keeps of a result on the scan, when the result has it.
_KEPT = ("verdict", "reason", "score", "rms", "overlap", "converged", "iterations", "face_residuals", "weak")


def apply_pose(design, scan, result, doc=None, name="AsBuilt: refine pose", pose=None):
    """Sets the scan's pose to ``pose`` (default ``result["pose"]``) and records the run, in one
    transaction ``name``."""
    doc = doc or scan.Document
    pose = result["pose"] if pose is None else pose
    with transaction(doc, name):
        if "Registration" not in scan.PropertiesList:
            scan.addProperty("App::PropertyString", "Registration", "Registration",
                             "Last registration (JSON): verdict, rms, overlap, converged, iterations, faces")
        scan.Display.Placement = _placement(pose, scan.GlobalShift)
        summary = {k: result[k] for k in _KEPT if k in result}
        summary["alternatives"] = [
            {"score": a["score"], "fit": a["fit"], "pose": [float(v) for v in a["pose"].reshape(-1)]}
            for a in result.get("alternatives", [])
        ]
        summary["design"] = design.Name
        summary["pose"] = [float(v) for v in pose.reshape(-1)]
        scan.Registration = json.dumps(summary)
    doc.recompute()
    return scan


def refine_pose(design, scan, max_distance=5.0, lock=(), faces=(), progress=None):
    """Computes and applies (see :func:`compute` and :func:`apply_pose`); returns the result."""
    r = compute(inputs_of(design, scan), max_distance, lock, faces, progress)
    apply_pose(design, scan, r)
    return r
