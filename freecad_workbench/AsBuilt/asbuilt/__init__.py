"""AsBuilt: scan-to-CAD deviation and as-built NURBS models, Python API.

A thin, documented layer over the Rust module ``asbuilt._native``. Conventions:

* lengths are millimetres, coordinates float64; point arrays are ``(N, 3)`` numpy arrays;
* shapes cross as BREP strings (``Part.Shape.exportBrepToString()`` /
  ``Part.Shape.importBrepFromString()``), exact and independent of FreeCAD's OCCT handles;
* faces are identified by their ``TopExp::MapShapes`` index (FreeCAD's ``Face{index+1}``);
* errors: :class:`AsBuiltError` and its subclasses :class:`InvalidInputError` (bad file,
  parameter or array; the message names the file and line or byte), :class:`OcctError`
  (OpenCASCADE failed), :class:`CancelledError`; operating-system errors raise ``OSError``
  (``FileNotFoundError``, ``IsADirectoryError``, ...). Nothing here crashes the interpreter:
  Rust panics become ``AsBuiltError("internal: ...")``;
* long calls release the GIL and take an optional :class:`Progress` (``fraction()``,
  ``cancel()``), so a GUI can run them on a worker thread and poll from a timer.

Example::

    import asbuilt
    cloud = asbuilt.read_cloud("scan.ply", units="mm")
    cloud["points"].shape            # (N, 3) float64
    brep, report = asbuilt.roundtrip_brep(shape.exportBrepToString())
    report["faithful"]
"""
import json as _json
import os
import re as _re

try:
    from . import _native
except ImportError as _e:  # pragma: no cover - depends on the install
    raise ImportError(
        "asbuilt: the native module asbuilt/_native.abi3.so is missing or does not load "
        f"({_e}); build it with freecad_workbench/install.sh"
    ) from _e

from ._native import AsBuiltError, CancelledError, InvalidInputError, OcctError, Progress

__all__ = [
    "AsBuiltError",
    "synth",
    "InvalidInputError",
    "OcctError",
    "CancelledError",
    "Progress",
    "read_cloud",
    "write_cloud",
    "clean_cloud",
    "clean_params",
    "estimate_normals",
    "mean_shift",
    "read_shape_info",
    "read_shape_brep",
    "check_brep",
    "roundtrip_brep",
    "design_summary",
    "inspect",
    "modeling_error",
    "refine_pose",
    "register",
    "segment",
    "rebuild",
    "pose_from_pairs",
    "detect_spheres",
    "join_stations",
    "sections",
    "CLOUD_EXTENSIONS",
]

__version__ = _native.__version__

#: File extensions :func:`read_cloud` understands.
CLOUD_EXTENSIONS = (".e57", ".ply", ".pcd", ".las", ".laz", ".ptx", ".pts", ".xyz", ".asc", ".txt", ".csv")


def read_cloud(path, units=None, global_shift="auto", format=None, xyz=None):
    """Read a point cloud file into numpy arrays.

    :param path: a PLY (ascii or binary) or text (XYZ, ASC, TXT, CSV) file.
    :param units: unit of the file's coordinates: ``"mm"``, ``"m"``, ``"in"``, ``"ft"``; ``None``
        (default) means unknown, taken as millimetres with a warning.
    :param global_shift: ``"auto"`` (default: coordinates beyond 1e5 mm are shifted by the
        rounded bounding-box centre), ``"off"``, or ``(x, y, z)`` mm to subtract.
    :param format: ``"ply"`` or ``"xyz"``; ``None`` decides by extension, then content.
    :param xyz: text options as a dict: ``delimiter`` (``"whitespace"``, ``"tab"``,
        ``"comma"``, ``"semicolon"``), ``columns`` (e.g. ``["x", "y", "z", "intensity"]``),
        ``skip_lines``, ``header``.
    :returns: dict with ``points`` (N, 3) float64 mm in the shifted frame, ``normals`` (N, 3)
        float64 or None, ``colors`` (N, 3) uint8 or None, ``intensity`` (N,) float32 or None,
        ``scalars`` {name: (N,) float64}, ``units`` (source unit), ``shift`` (x, y, z) mm
        (source coordinate = point + shift), ``stations``, ``warnings``,
        ``dropped_non_finite``, ``path``.
    :raises OSError: file missing, unreadable or a directory.
    :raises InvalidInputError: malformed content (message names the line or byte) or a bad
        parameter.
    """
    if isinstance(global_shift, (tuple, list)):
        global_shift = [float(c) for c in global_shift]
    xyz_json = _json.dumps(xyz) if xyz is not None else None
    return _native.read_cloud(str(path), units, global_shift, format, xyz_json)


def write_cloud(path, points, normals=None, colors=None, intensity=None, scalars=None,
                shift=None, units="mm", apply_shift=True, overwrite=False, stations=None, inputs=()):
    """Write a point cloud atomically: binary PLY (float64 coordinates, stations kept), E57 (a
    scan per station with its pose; always metres) or text (XYZ/ASC/TXT/CSV), by extension.

    ``points`` is (N, 3) float64 mm in the shifted frame; ``shift`` (x, y, z) mm is added back
    when ``apply_shift``. ``colors`` (N, 3) uint8, ``intensity`` (N,) float32, ``scalars``
    {name: (N,) float64}, ``stations`` a list of {``name``, ``start``, ``stop``, ``pose``
    (4x4, scanner to cloud frame, mm)} tiling the points (default: one station). An existing
    file is replaced only with ``overwrite=True``, and never an input: the file a cloud dict from
    :func:`read_cloud` was read from, nor any of ``inputs`` (paths), by any name (symlinks,
    ``..``, hard links). A cloud dict from :func:`read_cloud` can be passed as ``points`` (its
    arrays, shift and stations are used).

    :raises OSError: the target exists (without ``overwrite``) or cannot be written; the
        target is then untouched.
    :raises InvalidInputError: arrays of the wrong shape.
    """
    import numpy as np

    inputs = [str(p) for p in inputs]
    if isinstance(points, dict):
        c = points
        if c.get("path"):
            inputs.append(str(c["path"]))
        points = c["points"]
        normals = c.get("normals") if normals is None else normals
        colors = c.get("colors") if colors is None else colors
        intensity = c.get("intensity") if intensity is None else intensity
        scalars = c.get("scalars") if scalars is None else scalars
        shift = c.get("shift") if shift is None else shift
        stations = c.get("stations") if stations is None else stations
    pts = np.ascontiguousarray(points, dtype=np.float64)
    nrm = None if normals is None else np.ascontiguousarray(normals, dtype=np.float64)
    col = None if colors is None else np.ascontiguousarray(colors, dtype=np.uint8)
    inten = None if intensity is None else np.ascontiguousarray(intensity, dtype=np.float32)
    sc = None
    if scalars:
        sc = [(str(k), np.ascontiguousarray(v, dtype=np.float64)) for k, v in dict(scalars).items()]
    sh = None if shift is None else [float(c) for c in shift]
    st = None
    if stations is not None:
        st = [(str(s["name"]), int(s["start"]), int(s["stop"]),
               [float(v) for v in np.asarray(s.get("pose", np.eye(4)), dtype=np.float64).reshape(-1)])
              for s in stations]
    _native.write_cloud(str(path), pts, nrm, col, inten, sc, sh, units, apply_shift, overwrite, st, inputs)


def clean_params(params=None, k=None, std_ratio=None, radius=None, min_neighbours=None,
                 voxel=None, steps=None, radius_factor=None, floating=None):
    """The filter stack (a ``CleanParams`` dict) that :func:`clean_cloud` and ``asbuilt clean``
    run for these options.

    ``params`` (dict or JSON string, ``CleanParams`` of the core: ``radius``, ``radius_factor``,
    ``steps``) is the base; without it the default stack (floating clusters, small clusters,
    then the surface residual, at 3 x the measured spacing). The step options replace its
    steps, in this order, exactly as the CLI flags do:

    * ``k`` / ``std_ratio``: statistical filter (a point goes when its mean distance to its
      ``k`` neighbours exceeds mean + ``std_ratio`` sigma; defaults 20 and 2);
    * ``radius`` (mm) / ``min_neighbours`` (default 4): radius filter;
    * ``voxel`` (mm): voxel downsampling keeping the point nearest each voxel's centroid.

    ``floating`` (as ``--floating`` / ``--no-floating``): ``False`` takes the floating-cluster
    step out (volumetric structure such as vegetation stays); ``True``, an int (its
    ``min_points``, default 40) or a dict of its parameters (``k`` 20, ``margin`` 0.2, ``band``
    0.1, ``noise_ratio`` 2, ``min_points`` 40) sets it, put first when the stack lacks it.

    ``steps`` (a list of step dicts such as ``{"filter": "statistical", "k": 20, "std_ratio":
    3}``) and ``radius_factor`` set those fields directly.
    """
    import math

    for name, v in (("std_ratio", std_ratio), ("radius", radius), ("voxel", voxel),
                    ("radius_factor", radius_factor)):
        if v is not None and not math.isfinite(float(v)):
            raise InvalidInputError(f"{name} = {v}: expected a finite number")
    if params is None:
        base = {}
    elif isinstance(params, str):
        base = _json.loads(params)
    else:
        base = dict(params)
    if steps is not None:
        base["steps"] = list(steps)
    if radius_factor is not None:
        base["radius_factor"] = float(radius_factor)
    new = []
    if k is not None or std_ratio is not None:
        st = {"filter": "statistical"}
        if k is not None:
            st["k"] = int(k)
        if std_ratio is not None:
            st["std_ratio"] = float(std_ratio)
        new.append(st)
    if radius is not None:
        base["radius"] = float(radius)
        st = {"filter": "radius"}
        if min_neighbours is not None:
            st["min_neighbours"] = int(min_neighbours)
        new.append(st)
    elif min_neighbours is not None:
        raise InvalidInputError("min_neighbours needs radius (the radius filter's radius, mm)")
    if voxel is not None:
        new.append({"filter": "voxel", "size": float(voxel), "mode": "nearest_to_centroid"})
    if new:
        base["steps"] = new
    if floating is not None:
        if not isinstance(floating, (bool, int, dict)):
            raise InvalidInputError(f"floating = {floating!r}: expected True, False, a min_points int or a dict")
        st = [dict(s) for s in base.get("steps", default_clean_steps())]
        at = next((i for i, s in enumerate(st) if s.get("filter") == "floating"), None)
        if floating is False:
            st = [s for s in st if s.get("filter") != "floating"]
        else:
            opts = ({} if floating is True else dict(floating) if isinstance(floating, dict)
                    else {"min_points": int(floating)})
            if at is None:
                st.insert(0, dict({"filter": "floating"}, **opts))
            else:
                st[at].update(opts)
        base["steps"] = st
    return base


def default_clean_steps():
    """The default filter stack's steps (``CleanParams`` of the core): floating clusters, small
    clusters, surface residual, with their default parameters."""
    return _json.loads(_native.default_clean_params())["steps"]


def clean_cloud(points, params=None, *, k=None, std_ratio=None, radius=None, min_neighbours=None,
                voxel=None, steps=None, radius_factor=None, floating=None, units=None, progress=None):
    """Run the outlier filter stack on a cloud: which points stay, and why each other one goes.

    Filters never move points; apply the mask yourself (``points[result["keep"]]``).

    :param points: ``(N, 3)`` float64 array (mm), a cloud dict from :func:`read_cloud`, or a
        path of any readable cloud file (read with ``units``).
    :param params, k, std_ratio, radius, min_neighbours, voxel, steps, radius_factor, floating:
        the stack, see :func:`clean_params` (default: floating clusters, small clusters, then
        surface residual).
    :param progress: optional :class:`Progress` (poll / cancel from another thread); the GIL is
        released while the filters run.
    :returns: dict with ``keep`` (N,) bool, ``reasons`` (N,) uint8 (0 = kept, i =
        ``reason_names[i]``), ``reason_names`` (``["kept", "non_finite", "cropped",
        "statistical", "radius", "duplicate", "small_cluster", "surface_residual", "voxel",
        "floating_cluster"]``),
        ``summary`` (``points``, ``kept``, ``removed_total``, ``removed`` {reason: count},
        ``spacing_mm`` 90th percentile of the nearest-neighbour distances of the input, ``radius_mm`` used by
        the radius-based steps or None, ``params`` the stack run, ``seconds``), and for file or
        dict input ``cloud`` (the read cloud dict).
    :raises InvalidInputError: bad array shape or parameter (the message names it).
    :raises CancelledError: cancelled through ``progress``.
    :raises OSError: unreadable file.
    """
    cloud = None
    if isinstance(points, dict):
        cloud = points
    elif isinstance(points, (str, bytes)) or hasattr(points, "__fspath__"):
        cloud = read_cloud(points, units=units)
    pts = _points_array(cloud["points"] if cloud is not None else points, "points")
    stack = clean_params(params, k=k, std_ratio=std_ratio, radius=radius,
                         min_neighbours=min_neighbours, voxel=voxel, steps=steps,
                         radius_factor=radius_factor, floating=floating)
    reasons, names, summary = _native.clean_cloud(pts, _json.dumps(stack), progress)
    out = {
        "keep": reasons == 0,
        "reasons": reasons,
        "reason_names": list(names),
        "summary": _json.loads(summary),
    }
    if cloud is not None:
        out["cloud"] = cloud
    return out


def estimate_normals(points, k=20, orientation="consistent", smoothing_passes=1, full=False,
                     progress=None):
    """PCA normals over ``k`` neighbours (seed 001 section 3.2.2), with one bilateral smoothing
    pass by default.

    :param points: ``(N, 3)`` float64 array, mm (all finite, N >= 3).
    :param orientation: ``"consistent"`` (default: propagated over the neighbour graph, one
        sign over each connected surface), ``"mean_neighbour"`` (seed 001 eq. 2), ``"none"``
        (canonical sign), a viewpoint ``(x, y, z)`` mm that every normal faces (scanner
        origin), or the ``stations`` of a :func:`read_cloud` dict (each with a ``pose``): each
        station's normals face its scanner, and are then refitted from the neighbours facing
        the same way, so the two sides of a thin wall seen from two stations stay apart.
    :param full: also return the surface variation and the degenerate flags.
    :returns: ``(N, 3)`` float64 unit normals; with ``full=True`` a dict ``normals``,
        ``curvature`` (N,) (surface variation in [0, 1/3]), ``degenerate`` (N,) bool.
    :raises InvalidInputError: bad shape, non-finite point (named), ``k`` < 2, too few points.
    :raises CancelledError: cancelled through ``progress``.
    """
    if isinstance(orientation, (tuple, list)) and orientation and isinstance(orientation[0], dict):
        orientation = _station_viewpoints(orientation)
    elif isinstance(orientation, (tuple, list)):
        orientation = [float(c) for c in orientation]
    elif orientation is not None and not isinstance(orientation, str):
        orientation = [float(c) for c in orientation]
    normals, curvature, degenerate = _native.estimate_normals(
        _points_array(points, "points"), int(k), orientation if orientation is not None else "none",
        int(smoothing_passes), progress)
    if full:
        return {"normals": normals, "curvature": curvature, "degenerate": degenerate}
    return normals


def _station_viewpoints(stations):
    """``(start, stop, scanner origin)`` per station of a :func:`read_cloud` dict."""
    import numpy as np

    out = []
    for i, s in enumerate(stations):
        pose = s.get("pose")
        if pose is None:
            raise InvalidInputError(f"orientation: station {i} ({s.get('name', '?')}) has no pose, so no scanner origin")
        t = np.asarray(pose, dtype=np.float64).reshape(4, 4)[:3, 3]
        out.append((int(s["start"]), int(s["stop"]), [float(c) for c in t]))
    return out


def mean_shift(points, normals, k=20, normal_bandwidth=0.3, spatial_bandwidth=None, mode="normal",
               epsilon=1e-4, max_iterations=20, oriented=False, feature_shift_factor=1.0, full=False,
               progress=None):
    """Mean-shift denoising with a normal-weighted Gaussian kernel (seed 000 eq. 1-2).

    :param points, normals: ``(N, 3)`` float64 arrays (mm; normals e.g. from
        :func:`estimate_normals`).
    :param mode: ``"normal"`` (default: each point moves only along its normal, so the spacing
        along the surface is kept) or ``"literal"`` (the paper's full shift, which clumps).
    :param normal_bandwidth: Gaussian bandwidth on the normal difference (unitless, default
        0.3); ``spatial_bandwidth`` mm, None = per point the median distance to its neighbours.
    :param oriented: the normals are oriented towards the scanner (``estimate_normals`` with
        ``orientation=stations``): a neighbour facing away is the other side of a thin wall
        and gets no weight.
    :param feature_shift_factor: at a sharp feature (the neighbours' normals mostly disagree
        with the point's and the neighbours lie far off its plane) a point moves at most this
        many noise σ, so that edges are not rounded off (default 1; None: no such cap).
    :param epsilon: stop when the shift is below this (mm); ``max_iterations`` per point.
    :returns: the moved points ``(N, 3)`` float64 (input order); with ``full=True``
        ``(points, {"iterations", "unconverged", "max_shift_mm", "capped", "shift_cap_mm",
        "feature_points", "feature_cap_mm"})``.
    :raises InvalidInputError: bad shapes or parameters (named).
    :raises CancelledError: cancelled through ``progress``.
    """
    moved, info = _native.mean_shift(
        _points_array(points, "points"), _points_array(normals, "normals"), int(k),
        float(normal_bandwidth), None if spatial_bandwidth is None else float(spatial_bandwidth),
        str(mode), float(epsilon), int(max_iterations), bool(oriented),
        None if feature_shift_factor is None else float(feature_shift_factor), progress)
    return (moved, info) if full else moved


def _points_array(a, name):
    import numpy as np

    try:
        arr = np.ascontiguousarray(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"{name}: expected an (N, 3) float64 array ({e})") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidInputError(f"{name}: expected an array of shape (N, 3), got {arr.shape}")
    return arr


def read_shape_info(path):
    """Topology counts of a STEP/IGES/BREP file: dict with ``shape_type``, ``solids``,
    ``shells``, ``faces``, ``edges``, ``vertices``.

    :raises OSError: missing file or a directory.
    :raises InvalidInputError: the file reads as a null shape.
    :raises OcctError: OCCT could not read it.
    """
    return _native.read_shape_info(str(path))


def read_shape_brep(path):
    """Read a STEP/IGES/BREP file and return the shape as a BREP string."""
    return _native.read_shape_brep(str(path))


def check_brep(brep):
    """Validity of a BREP string (``BRepCheck_Analyzer``).

    :returns: dict with ``valid``, ``invalid_faces`` (MapShapes indices), ``messages``,
        ``free_edges``, ``closed_solids``, ``solids`` and ``info`` (topology counts).
    :raises InvalidInputError: empty string; :raises OcctError: unreadable BREP.
    """
    return _native.check_brep(_brep_text(brep))


def roundtrip_brep(brep, sew_tolerance=None, progress=None):
    """Rebuild a shape from the exact NURBS data of its faces, following its topology.

    Each face is exported as NURBS with its trim loops, rebuilt as a B-spline face, sewn with
    ``sew_tolerance`` (mm, default the core's) and checked. The GIL is released; pass a
    :class:`Progress` to poll or cancel from another thread.

    :returns: ``(brep_out, report)``: the rebuilt shape as a BREP string and the report dict
        (faces in/out, failures with reasons, max deviation in mm, ``valid``, ``closed``,
        ``faithful``).
    :raises InvalidInputError: empty or bad parameter; :raises OcctError: OCCT failed;
        :raises CancelledError: cancelled through ``progress``.
    """
    out, report = _native.roundtrip_brep(_brep_text(brep), sew_tolerance, progress)
    return out, _json.loads(report)


def design_summary(brep):
    """Per-face summary of the design data of a BREP string: ``faces`` (``id``, ``name`` =
    FreeCAD ``FaceN``, ``kind``, ``reversed``, ``solid``, ``wires``, NURBS ``degree``/``poles``,
    ``rational``, ``nurbs_tolerance``, ``uv_bounds``) and ``edges``/``vertices``/``solids``."""
    return _native.design_summary(_brep_text(brep))


def synth(case, seed, out_dir, params=None):
    """Write the synthetic test case ``case`` (``"machined"``, ``"nozzle"`` or ``"inlet"``)
    made from ``seed`` into ``out_dir``: design.step/.brep, deformed.step, scan.ply,
    station_NN.ply, truth.csv and truth.json (same files as ``asbuilt synth``).

    :param params: optional dict, a full case parameter set overriding the preset.
    :returns: the truth summary (dict): poses, station origins, targets, statistics.
    :raises InvalidInputError: unknown case or bad parameters.
    """
    text = _native.synth(case, int(seed), str(out_dir), None if params is None else _json.dumps(params))
    return _json.loads(text)


def _tolerance(t):
    """``0.1`` → symmetric; ``(upper, lower)`` → +upper/−lower (mm)."""
    if isinstance(t, (tuple, list)):
        if len(t) != 2:
            raise InvalidInputError(f"tolerance {t!r}: expected a number or (upper, lower)")
        return {"upper": float(t[0]), "lower": abs(float(t[1]))}
    if not float(t) >= 0:
        raise InvalidInputError(f"tolerance {t!r}: a symmetric tolerance is >= 0 mm; limits are (upper, lower)")
    return {"upper": float(t), "lower": float(t)}


def inspect(design, scan, tol=0.1, *, face_tolerances=None, min_within=1.0, min_measured=None,
            min_face_points=None, pose=None, units=None,
            max_distance=10.0, mode="shortest", axis=None, scale="banded", range=None, bands=5,
            mesh_deflection=0.1, sections=None, section_slab=1.0, section_bin=1.0, report=None,
            overwrite=False, csv=True, title=None, inputs=None, progress=None):
    """Deviation of a scan from its design: exact signed distance of every point to the
    trimmed design faces, statistics per face and overall, verdict, colours, and optionally
    the report folder (HTML, JSON, CSV, PLY; as ``asbuilt inspect --report``).

    :param design: a STEP/IGES/BREP path, a ``Part.Shape`` or a BREP string.
    :param scan: a point-cloud path, a cloud dict from :func:`read_cloud`, or an (N, 3) array
        (mm, scan frame).
    :param tol: ``0.1`` for ±0.1 mm, or ``(upper, lower)`` for +upper/−lower.
    :param face_tolerances: {face: tol} with FreeCAD face numbers (``3`` or ``"Face3"``).
    :param min_within: share of points within tolerance for a face (and the part) to pass.
    :param min_measured: share of the scan's points that must be measured (found a face within
        ``max_distance``) for the part to pass; below it ``summary["verdict"]`` is ``"no
        data"`` (None: the core's default, 0.5).
    :param min_face_points: a face with fewer measured points is ``"no data"`` (None: the
        core's default, 10).
    :param pose: 4x4 (row-major, mm) scan → design transform; identity if None.
    :param units: unit of a scan file that states none.
    :param max_distance: points farther than this from the design are "no data" (mm); None or
        ``"auto"``: the band the scan's surface spans, measured from the data (as the rebuild's
        segmentation measures it; for a part deformed past a fixed number), returned as
        ``band``.
    :param mode: ``"shortest"``, ``"normal"`` (component along the face normal) or ``"axis"``
        (component along ``axis``).
    :param scale: ``"banded"`` or ``"continuous"``; ``range`` (lo, hi) mm, ``bands`` per side.
    :param sections: planes to cut design and scan by, for sections: a list of
        ``(origin, normal)`` (mm, design frame), or a dict ``{"axis": (x, y, z), "origin":
        (x, y, z), "step": mm, "count": n}``; ``section_slab`` (mm) is the half thickness of
        the scan slab, ``section_bin`` (mm) the arc-length bin of the fitted profile.
    :param report: folder for the report (``overwrite`` an existing one; ``csv`` for
        points.csv); ``title`` and ``inputs`` ([(role, path)] of files to hash, besides the
        design and scan paths given) go into its provenance.
    :returns: dict: ``distance`` (N,), ``face`` (N,) (MapShapes index, −1 no data),
        ``foot`` (N, 3), ``uv`` (N, 2), ``location`` (N,) (0 none, 1 face, 2 edge, 3 vertex),
        ``within`` (N,) bool, ``colors`` (N, 3) uint8, ``summary`` (statistics: ``overall``,
        ``faces``, ``histogram``, ``worst``, ``measured_share``, ``verdict``: ``"pass"``,
        ``"fail"`` or ``"no_data"``, ``pass``: the verdict is pass), ``scale``, ``legend``, ``report``
        (files written, or None), ``warnings``.
    :raises InvalidInputError, OSError, OcctError, CancelledError: as the readers and stages.
    """
    import numpy as np

    extra_inputs, inputs = inputs, []
    if isinstance(design, os.PathLike) or (isinstance(design, str) and "CASCADE Topology" not in design[:200]):
        inputs.append(("design", str(design)))
        brep = read_shape_brep(str(design))
    else:
        brep = _brep_text(design)
    warnings = []
    if isinstance(scan, (str, os.PathLike)):
        inputs.append(("scan", str(scan)))
        c = read_cloud(str(scan), units=units)
        pts, shift, warnings = c["points"], c["shift"], list(c["warnings"])
    elif isinstance(scan, dict):
        pts, shift = scan["points"], scan.get("shift", (0.0, 0.0, 0.0))
        if scan.get("path"):
            inputs.append(("scan", str(scan["path"])))
    else:
        pts, shift = scan, (0.0, 0.0, 0.0)
    pts = _points_array(pts, "scan")
    faces = []
    for f, t in (face_tolerances or {}).items():
        n = int(str(f).replace("Face", ""))
        if n < 1:
            raise InvalidInputError(f"face_tolerances: face number {f!r} must be 1 or more (Face1 ...)")
        faces.append({"face": n - 1, "tolerance": _tolerance(t)})
    if mode == "axis":
        if axis is None:
            raise InvalidInputError("mode 'axis' needs axis=(x, y, z)")
        dev_mode = {"mode": "axis", "axis": [float(a) for a in axis]}
    elif mode in ("shortest", "normal"):
        dev_mode = {"mode": mode}
    else:
        raise InvalidInputError(f"mode {mode!r}: expected 'shortest', 'normal' or 'axis'")
    tolerance = _tolerance(tol)
    band = _max_distance_param(max_distance)
    params = {
        "deviation": {"mode": dev_mode} if band is None else {"max_distance": band, "mode": dev_mode},
        "max_distance_from_data": band is None,
        "stats": {"tolerance": tolerance, "face_tolerances": faces, "min_within_share": float(min_within)},
        "mesh_deflection": float(mesh_deflection),
    }
    if min_measured is not None:
        params["stats"]["min_measured_share"] = float(min_measured)
    if min_face_points is not None:
        params["stats"]["min_face_points"] = int(min_face_points)
    if pose is not None:
        m = np.asarray(pose, dtype=np.float64).reshape(-1)
        if m.size != 16:
            raise InvalidInputError(f"pose: {m.size} numbers, expected a 4x4 matrix")
        params["pose"] = [float(v) for v in m]
    if scale not in ("banded", "continuous"):
        raise InvalidInputError(f"scale {scale!r}: expected 'banded' or 'continuous'")
    params["scale"] = {"kind": scale, "bands": int(bands),
                       "range": None if range is None else [float(v) for v in range]}
    params["sections"] = _section_planes(sections)
    params["section"] = {"slab": float(section_slab), "bin": float(section_bin), "max_offset": 5.0}
    report_json = None
    if report is not None:
        files = list(inputs) + [(str(role), str(path)) for role, path in (extra_inputs or [])]
        report_json = _json.dumps({
            "title": title or (os.path.basename(str(design)) if inputs and inputs[0][0] == "design" else "design"),
            "inputs": files,
            "params": {"overwrite": bool(overwrite), "csv": bool(csv)},
        })
    r = _native.inspect(brep, pts, [float(v) for v in shift], _json.dumps(params),
                        None if report is None else str(report), report_json, progress)
    stats = _json.loads(r["stats_json"])
    tol_by_face = [f["tolerance"] for f in stats["faces"]]
    d, face = r["distance"], r["face"]
    up = np.array([t["upper"] for t in tol_by_face] + [0.0])[face]
    lo = np.array([t["lower"] for t in tol_by_face] + [0.0])[face]
    with np.errstate(invalid="ignore"):
        within = (face >= 0) & (d <= up) & (d >= -lo)
    return {
        "distance": d, "face": face, "foot": r["foot"], "uv": r["uv"], "location": r["location"],
        "within": within, "colors": r["colors"], "summary": stats,
        "scale": _json.loads(r["scale_json"]), "legend": _json.loads(r["legend_json"]),
        "report": None if r["report_json"] is None else _json.loads(r["report_json"]),
        "sections": _json.loads(r["sections_json"]),
        "band": _json.loads(r["band_json"]),
        "warnings": warnings + list(r["warnings"]),
    }


def sections(design, scan, planes, *, pose=None, units=None, slab=1.0, bin=1.0, max_offset=5.0):
    """Sections of a design and a scan by ``planes`` (as ``sections=`` of :func:`inspect`):
    per plane the design profile (exact B-rep), the as-built profile fitted through the scan
    points within ``slab`` mm (offsets binned by ``bin`` mm along the design profile; points
    farther than ``max_offset`` from it ignored), the deviation along it, and both areas and
    centroids. ``design``/``scan`` as for :func:`inspect`. Returns a list of dicts."""
    import numpy as np

    brep, pts, shift = _design_and_scan(design, scan, units)
    params = {"sections": _section_planes(planes),
              "section": {"slab": float(slab), "bin": float(bin), "max_offset": float(max_offset)}}
    if pose is not None:
        m = np.asarray(pose, dtype=np.float64).reshape(-1)
        if m.size != 16:
            raise InvalidInputError(f"pose: {m.size} numbers, expected a 4x4 matrix")
        params["pose"] = [float(v) for v in m]
    return _json.loads(_native.sections(brep, _points_array(pts, "scan"), [float(v) for v in shift],
                                        _json.dumps(params)))


def _section_planes(sections):
    """Planes as the core takes them, from a list of (origin, normal) or an axis dict."""
    if not sections:
        return []
    if isinstance(sections, dict):
        axis = [float(v) for v in sections["axis"]]
        origin = [float(v) for v in sections.get("origin", (0.0, 0.0, 0.0))]
        step, count = float(sections.get("step", 10.0)), int(sections.get("count", 1))
        if not 1 <= count <= _native.MAX_SECTIONS:
            raise InvalidInputError(f"sections: count {count}: expected 1 to {_native.MAX_SECTIONS}")
        n = sum(a * a for a in axis) ** 0.5
        if not n > 0:
            raise InvalidInputError("sections: axis must be non-zero")
        return [{"origin": [o + a / n * step * i for o, a in zip(origin, axis)], "normal": axis}
                for i in range(count)]
    out = []
    for item in sections:
        o, nrm = item
        out.append({"origin": [float(v) for v in o], "normal": [float(v) for v in nrm]})
    return out


def modeling_error(design, scan, *, pose=None, units=None, max_distance=10.0, sample_spacing=0.1,
                   progress=None):
    """Modeling error both ways between a shape and a cloud (seed 001): samples of the
    shape's exact faces, by area at the scan's median point spacing (no more samples than
    points), matched with their nearest scan point (``model_to_scan``; its ``max`` is the
    paper's modeling error), and the scan points' exact distance to the shape
    (``scan_to_model``). Samples or points farther than ``max_distance`` count as not covered
    (``coverage``: the share of samples matched). ``sample_spacing`` is the deflection (mm) of
    the tessellation the closest-point engine starts from. Meant for a fitted as-built model
    against its scan.

    ``design`` and ``scan`` as for :func:`inspect`. Returns a dict with ``model_to_scan``,
    ``scan_to_model`` (``count``, ``max``, ``mean``, ``rms``, ``p95``), ``faces``,
    ``samples``, ``sample_spacing``, ``coverage``, ``bytes`` and ``seconds``.
    """
    import numpy as np

    brep, pts, shift = _design_and_scan(design, scan, units)
    params = {"deviation": {"max_distance": float(max_distance)}, "mesh_deflection": float(sample_spacing)}
    if pose is not None:
        m = np.asarray(pose, dtype=np.float64).reshape(-1)
        if m.size != 16:
            raise InvalidInputError(f"pose: {m.size} numbers, expected a 4x4 matrix")
        params["pose"] = [float(v) for v in m]
    return _json.loads(_native.modeling_error(brep, _points_array(pts, "scan"), [float(v) for v in shift],
                                              _json.dumps(params), progress))


def pose_from_pairs(scan_points, design_points):
    """The rigid pose (Kabsch) mapping three or more picked ``scan_points`` onto their
    ``design_points`` ((N, 3) mm each): ``(pose, residuals)``, a (4, 4) array and the distance
    left at each pair (mm). A start for :func:`refine_pose`. Raises :class:`InvalidInputError`
    for fewer than 3 pairs, different counts or collinear points."""
    import numpy as np

    m, res = _native.pose_from_pairs(_points_array(scan_points, "scan_points"), _points_array(design_points, "design_points"))
    return np.asarray(m, dtype=np.float64).reshape(4, 4), np.asarray(res, dtype=np.float64)


_DOF_NAMES = ("rx", "ry", "rz", "tx", "ty", "tz")


def refine_pose(design, scan, *, pose=None, units=None, max_distance=5.0, max_iterations=60, lock=(),
                faces=(), face_weights=None, progress=None):
    """Fine registration of a scan on its design: point-to-plane ICP against the exact trimmed
    faces, robust (Tukey) weights, so outliers, uncovered parts and the real deformation weigh
    little.

    ``design`` and ``scan`` as for :func:`inspect`; ``pose`` the initial scan → design 4x4
    (identity when None); ``lock`` degrees of freedom to keep (names from ``rx ry rz tx ty tz``,
    design frame); ``faces`` datum faces (0-based ids; FreeCAD's ``FaceN`` is ``N - 1``) whose
    points alone are used; ``face_weights`` ``{face: weight}``. Returns a dict: ``pose`` (4, 4)
    array, ``rms``, ``overlap``, ``converged``, ``iterations`` (per-iteration log) and
    ``face_residuals``, and ``weak``: the motions the data does not fix (a plane alone leaves
    two translations free; those stay at ``pose``). Raises :class:`InvalidInputError` when the
    scan does not reach the design within ``max_distance`` from ``pose``.
    """
    import numpy as np

    brep, pts, shift = _design_and_scan(design, scan, units)
    params = {"icp": _icp_params(max_distance, max_iterations, lock, faces, face_weights)}
    if pose is not None:
        params["pose"] = _pose16(pose)
    r = _json.loads(_native.refine_pose(brep, _points_array(pts, "scan"), [float(v) for v in shift],
                                        _json.dumps(params), progress))
    r["pose"] = np.asarray(r["pose"], dtype=np.float64).reshape(4, 4)
    return r


def _sphere_params(radius, options):
    if radius is None or not float(radius) > 0:
        raise InvalidInputError(f"target radius: {radius!r}, expected the known sphere radius in mm (> 0)")
    p = {"radius": float(radius)}
    p.update(options or {})
    return p


def detect_spheres(points, radius, *, options=None, progress=None):
    """Sphere targets of the known ``radius`` (mm) in one station's ``points`` ((N, 3) mm):
    a list of dicts ``centre`` (3,) array, ``rms`` (radial residuals, mm), ``points`` (inliers),
    ``band`` (mm), ``cap_deg`` (half-angle of the covered cap), most inliers first. ``options``
    overrides the detection settings (``min_points``, ``vote_tolerance``, ``max_band``,
    ``min_cap_deg``, ``max_inside_fraction``, ``max_shell_fraction``, ``max_rms``, ``k``).
    Raises :class:`InvalidInputError` for a bad radius or option."""
    import numpy as np

    out = _json.loads(_native.detect_spheres(_points_array(points, "points"),
                                             _json.dumps(_sphere_params(radius, options)), progress))
    for s in out:
        s["centre"] = np.asarray(s["centre"], dtype=np.float64)
    return out


def _cloud_stations(cloud):
    """Per-station point arrays of a :func:`read_cloud` dict, and the starting poses: the
    identity for each (the points are already moved by their scanner poses) when the file had
    any pose, else None."""
    import numpy as np

    pts = np.asarray(cloud["points"], dtype=np.float64)
    stations = cloud.get("stations") or [{"start": 0, "stop": len(pts)}]
    parts = [pts[int(s["start"]):int(s["stop"])] for s in stations]
    posed = any(s.get("pose") is not None and not np.array_equal(np.asarray(s["pose"], float).reshape(4, 4), np.eye(4))
                for s in stations)
    return parts, ([np.eye(4)] * len(parts) if posed else None)


def join_stations(stations, *, poses=None, target_radius=None, coarse=False, params=None, progress=None):
    """Joins the stations of one scan into the frame of station 0: sphere targets (when
    ``target_radius`` mm is given) matched by their mutual distances, pairwise point-to-plane ICP
    on the overlaps, and a pose-graph adjustment so that loops close.

    ``stations`` is a list of (N, 3) mm arrays (each in its own frame), or a :func:`read_cloud`
    dict with several stations (its scanner poses, if any, are the start). ``poses`` is an
    optional list of starting (4, 4) station → joined-frame poses. ``coarse`` places the
    stations that neither targets nor poses place from their geometry alone (multi-start ICP;
    for distinctive shapes only, a symmetric one is reported ambiguous). ``params`` overrides the
    join settings (``JoinParams``: ``target_tolerance``, ``min_overlap``, ``max_edge_residual``,
    ``icp`` {...}, ``targets`` {...}, ...).

    Returns a dict: ``success`` (bool), ``verdict`` ({``status``: ``success``|``failed``,
    ``reason``}), ``poses`` (list of (4, 4) arrays, station → joined frame), ``stations``
    (spheres found, start), ``edges`` (per pair: target residuals, ICP rms/overlap, residual after
    adjustment), ``targets`` (per target view: residual in mm). A join that cannot be done (no
    targets and no poses, too few shared targets, an inconsistent loop) is not an exception: it
    has ``success`` False and the reason. Raises :class:`InvalidInputError` for bad input."""
    import numpy as np

    if isinstance(stations, dict):
        stations, start = _cloud_stations(stations)
        poses = start if poses is None else poses
    arrays = [_points_array(s, f"stations[{k}]") for k, s in enumerate(stations)]
    p = dict(params or {})
    if target_radius is not None:
        p["targets"] = _sphere_params(target_radius, p.get("targets"))
    if coarse and p.get("coarse") is None:
        p["coarse"] = {}
    init = None
    if poses is not None:
        init = []
        for k, m in enumerate(poses):
            m = np.asarray(m, dtype=np.float64).reshape(-1)
            if m.size != 16:
                raise InvalidInputError(f"poses[{k}]: {m.size} numbers, expected a 4x4 matrix")
            init.append([float(v) for v in m])
    r = _json.loads(_native.join_stations(arrays, init, _json.dumps(p), progress))
    r["poses"] = [np.asarray(m, dtype=np.float64).reshape(4, 4) for m in r["poses"]]
    r["success"] = r["verdict"]["status"] == "success"
    for st in r["stations"]:
        for s in st["spheres"]:
            s["centre"] = np.asarray(s["centre"], dtype=np.float64)
    return r


def register(design, scan, *, pose=None, units=None, voxel=None, max_distance=5.0, max_iterations=60,
             lock=(), faces=(), face_weights=None, progress=None):
    """Registration of a scan on its design with no initial guess: coarse (FPFH descriptors of
    scan and design samples, RANSAC), then ICP against the exact faces; or ICP alone from
    ``pose``. The verdict says how far to trust the result.

    Arguments as for :func:`refine_pose`; ``voxel`` the coarse stage's sample spacing (mm;
    default the design's bounding-box diagonal / 50). Returns a dict: ``verdict``
    (``"success"``, ``"ambiguous"`` or ``"failed"``), ``reason``, ``pose`` (4, 4) array,
    ``score`` (share of the scan within ``score_distance`` mm of the design), ``rms``,
    ``overlap``, ``face_residuals``, ``weak`` (motions the scan does not fix: ``direction``,
    ``axis_point`` for a rotation, ``pitch``), ``alternatives`` (other poses that fit, each
    with ``pose`` and ``score``), ``iterations`` (the final ICP's log). A scan that matches
    nothing is no error: the verdict is ``"failed"``.
    """
    import numpy as np

    brep, pts, shift = _design_and_scan(design, scan, units)
    params = {"align": {"icp": _icp_params(max_distance, max_iterations, lock, faces, face_weights)}}
    if voxel is not None:
        params["align"]["coarse"] = {"voxel": float(voxel)}
    if pose is not None:
        params["pose"] = _pose16(pose)
    r = _json.loads(_native.register_scan(brep, _points_array(pts, "scan"), [float(v) for v in shift],
                                          _json.dumps(params), progress))
    icp = r.pop("icp")
    r["pose"] = np.asarray(r["pose"], dtype=np.float64).reshape(4, 4)
    for a in r["alternatives"]:
        a["pose"] = np.asarray(a["pose"], dtype=np.float64).reshape(4, 4)
    for k in ("rms", "overlap", "converged", "face_residuals", "weak", "iterations"):
        r[k] = icp[k]
    return r


def _max_distance_param(v):
    """``max_distance=`` of :func:`segment` and :func:`rebuild` as the core's: None (or
    ``"auto"``) for the band measured from the data, else a distance > 0 (mm)."""
    if v is None or (isinstance(v, str) and v.strip().lower() == "auto"):
        return None
    if not _is_positive(v):
        raise InvalidInputError(f"max_distance = {v!r}: expected None ('auto': from the data) or a number > 0 (mm)")
    return float(v)


def _is_positive(v):
    """True for a finite number > 0 (or its text)."""
    import math

    try:
        return math.isfinite(float(v)) and float(v) > 0
    except (TypeError, ValueError):
        return False


def segment(design, scan, *, pose=None, units=None, max_distance=None, max_angle=30.0, edge_band=0.0,
            min_region=20, min_points=50, progress=None):
    """Segments a registered scan by the design's faces: each point goes to the exact face it
    lies on (within the distance band, foot inside the face); points within ``edge_band`` mm
    of a design edge (0: two point spacings) are left out as ambiguous, as are regions of a
    face smaller than ``min_region`` points.

    ``max_distance``: None (default, or ``"auto"``) takes the band of signed distances the
    scan's surface spans, measured from the data (outliers told apart by disagreeing with their
    neighbours); a number (mm) takes ``±max_distance`` instead.

    ``design`` and ``scan`` as for :func:`inspect`, ``pose`` the scan → design 4x4. Returns a
    dict: ``face`` (N,) int32 array (0-based face ids, -1 unassigned), ``unassigned`` (N,)
    list of reasons (``"no"``, ``"off_design"``, ``"edge_band"``, ``"normal"``,
    ``"small_region"``, ``"beyond_band"``), ``faces`` (per face: ``face``, ``points``,
    ``covered`` share of its area, ``flagged`` when under ``min_points``), ``spacing`` and
    ``edge_band`` (mm), ``band`` (``lo``, ``hi`` signed distances taken, mm; ``from_data``;
    ``noise`` σ measured; ``coherent_outside`` and ``left_out``: the patches of coherent
    surface outside the band, each ``points``, ``distance`` range, ``centre``, ``extent``,
    ``face``).
    """
    import numpy as np

    brep, pts, shift = _design_and_scan(design, scan, units)
    params = {"segment": {"max_distance": _max_distance_param(max_distance), "max_angle_deg": float(max_angle),
                          "edge_band": float(edge_band), "min_region": int(min_region),
                          "min_points": int(min_points)}}
    if pose is not None:
        params["pose"] = _pose16(pose)
    r = _json.loads(_native.segment(brep, _points_array(pts, "scan"), [float(v) for v in shift],
                                    _json.dumps(params), progress))
    r["face"] = np.asarray(r["face"], dtype=np.int32)
    return r


#: A FreeCAD face name, ``Face7`` (1-based).
_FACE_NAME = _re.compile(r"Face(\d+)")


def _mesh_params(mesh):
    """``mesh=`` of :func:`rebuild` as the core's ``(mesh, mesh_spacings)``: ``"2x"`` is 2 point
    spacings, a number (or ``"0.8"``) a size in mm."""
    import math

    bad = InvalidInputError(f"mesh = {mesh!r}: expected a multiple of the point spacing ('2x') "
                            "or a size in mm (0.8)")
    if isinstance(mesh, bool):
        raise bad
    if isinstance(mesh, str):
        text = mesh.strip()
        spacings = text[-1:] in ("x", "X")
        try:
            value = float(text[:-1] if spacings else text)
        except ValueError:
            raise bad from None
    else:
        spacings = False
        try:
            value = float(mesh)
        except (TypeError, ValueError):
            raise bad from None
    if not (math.isfinite(value) and value > 0):
        raise bad
    return (0.0, value) if spacings else (value, None)


def _degree_param(degree):
    """``degree=`` of :func:`rebuild` as the core's ``[u, v]``: an int for both directions or a
    (u, v) pair, each 2 to 9."""
    import operator

    bad = InvalidInputError(f"degree = {degree!r}: expected a B-spline degree 2..9, or a (u, v) pair of them")
    if isinstance(degree, (str, bytes)):
        raise bad
    try:
        pair = list(degree)
    except TypeError:
        pair = [degree, degree]
    if len(pair) != 2:
        raise bad
    out = []
    for d in pair:
        if isinstance(d, bool):
            raise bad
        try:
            d = operator.index(d)
        except TypeError:
            raise bad from None
        if not 2 <= d <= 9:
            raise bad
        out.append(d)
    return out


def _overrides_param(overrides):
    """``overrides=`` of :func:`rebuild` as the core's list of ``FaceOverride``."""
    if overrides is None:
        return []
    if not isinstance(overrides, dict):
        raise InvalidInputError(f"overrides: expected a dict {{face: {{'mesh': ..., 'degree': ...}}}}, "
                                f"got {type(overrides).__name__}")
    out = []
    for face, settings in overrides.items():
        (fid,) = _face_ids([face], "overrides")
        if not isinstance(settings, dict):
            raise InvalidInputError(f"overrides[{face!r}]: expected a dict with 'mesh' and/or 'degree'")
        unknown = sorted(set(settings) - {"mesh", "degree"})
        if unknown:
            raise InvalidInputError(f"overrides[{face!r}]: unknown setting(s) {unknown}: expected 'mesh', 'degree'")
        o = {"face": fid}
        try:
            if settings.get("mesh") is not None:
                mm, spacings = _mesh_params(settings["mesh"])
                o["mesh_spacings" if spacings is not None else "mesh"] = spacings if spacings is not None else mm
            if settings.get("degree") is not None:
                o["degree"] = _degree_param(settings["degree"])
        except InvalidInputError as e:
            raise InvalidInputError(f"overrides[{face!r}]: {e}") from None
        out.append(o)
    return out


def _face_ids(faces, name="faces"):
    """0-based face ids (sorted, each once) of ``faces``: an iterable of ids (``6``) or FreeCAD
    names (``"Face7"``), or one string of names (``"Face1, Face7"``); None or empty = []. Raises
    :class:`InvalidInputError` naming ``name`` for anything else."""
    import operator

    if faces is None:
        return []
    if isinstance(faces, str):
        faces = [t for t in faces.replace(",", " ").split()]
    elif not hasattr(faces, "__iter__"):
        faces = [faces]
    ids = set()
    for f in faces:
        if isinstance(f, str):
            m = _FACE_NAME.fullmatch(f.strip())
            if m is None or int(m.group(1)) < 1:
                raise InvalidInputError(f"{name}: {f!r} is not a face: expected a FreeCAD name Face1, Face2, ... "
                                        "or a 0-based face id")
            ids.add(int(m.group(1)) - 1)
            continue
        try:
            if isinstance(f, bool):
                raise TypeError
            i = operator.index(f)
        except TypeError:
            raise InvalidInputError(f"{name}: {f!r} is not a face: expected a 0-based face id or a FreeCAD "
                                    "name (Face1 is id 0)") from None
        if i < 0:
            raise InvalidInputError(f"{name}: {i} is not a face id: ids are 0-based, 0 or more (Face1 is id 0)")
        ids.add(i)
    return sorted(ids)


def rebuild(design, scan, *, pose=None, units=None, mesh="2x", max_distance=None, points_per_control=25.0,
            fairing=None, surface_tolerance=1e-4, degree=3, faces=None, overrides=None, modeling_error=True,
            progress=None):
    """The exact as-built model of a registered scan (seed 001, reverse modeling with the design
    as prior): the scan segmented by the design's faces, a grid on each face moved onto the
    scan, one B-spline surface per face fitted on the design's parameters, joined on the
    design's own edges and sewn into a shell or solid with the design's topology, checked with
    ``BRepCheck_Analyzer``; as ``asbuilt rebuild``.

    :param design: a STEP/IGES/BREP path, a ``Part.Shape`` or a BREP string.
    :param scan: a point-cloud path (read with ``units``), a cloud dict from :func:`read_cloud`,
        or an (N, 3) array (mm); registered already, or mapped onto the design by ``pose``.
    :param pose: 4x4 (row-major, mm) scan → design transform; identity if None.
    :param mesh: grid mesh size: ``"2x"`` (default) = 2 point spacings, or a size in mm
        (``0.8`` or ``"0.8"``).
    :param max_distance: points farther than this from the design are left out (mm); None
        (default, or ``"auto"``): the band of distances the scan's surface spans, measured from
        the data; ``report["band"]`` says what was taken and the coherent surface left out
        (as :func:`segment`).
    :param points_per_control: fewest scan points per control value of a face's offset field.
    :param fairing: fairing weight of the offset fields (relative; None: the core's 1e-3).
    :param surface_tolerance: largest distance between a face's B-spline and its as-built
        offset surface (mm).
    :param degree: degree of the faces' B-spline surfaces, 2 to 9: an int for both directions
        (default 3, bicubic) or a ``(u, v)`` pair; each ``report["faces"][i]["degree"]`` says it.
    :param faces: the design faces to rebuild, 0-based ids (``[0, 6]``) or FreeCAD names
        (``["Face1", "Face7"]`` or ``"Face1, Face7"``); None (default) = every face. The scan is
        still segmented by every face (points of the others stay out of these fits), but the
        model then has **only these faces**, on the edges they use: an open shell unless they
        close a solid, its faces in ascending design order. ``report["faces"]`` and
        ``report["edges"]`` then list only them, still named by their ids in the whole design;
        ``report["design"]`` stays the whole design's counts, and ``report["faithful"]``
        compares the model with the selected faces and their edges.
    :param overrides: settings of single faces that differ from the run's: a dict from a face
        (0-based id or ``"Face7"``) to a dict with ``mesh`` (as ``mesh=``) and/or ``degree`` (as
        ``degree=``), e.g. ``{"Face3": {"mesh": "1x", "degree": 5}}`` for a finer grid and a
        higher degree on Face3; each ``report["faces"][i]`` says its ``mesh`` (mm) and ``degree``.
    :param modeling_error: also measure model → scan and scan → model distances.
    :param progress: optional :class:`Progress` (the GIL is released during the work).
    :returns: dict with ``brep`` (the model as a BREP string: faces in the design's face
        order), ``report`` (``faithful``, ``check``, ``design``/``output`` sub-shape counts,
        ``faces`` per face: ``face``, ``points``, ``covered``, ``mesh``, ``spans``, ``controls``, ``degree``,
        ``residual_rms``, ``residual_max``, ``surface_error``, ``flag``; ``edges`` (gap,
        tangent normal jump), ``max_gap``, ``max_tangent_jump_deg``, ``modeling_error``
        (``model_to_scan``, ``scan_to_model``, ``faces``), ``spacing``, ``mesh``, ``points``,
        ``assigned``, ``seconds``) and ``face`` ((N,) int64: each point's design face, -1 none).
    :raises InvalidInputError: a bad parameter (named) or array, or a scan with no point within
        ``max_distance`` of the design (not registered); :raises OcctError: the model could not
        be built; :raises CancelledError: cancelled through ``progress``.

    Example::

        import asbuilt
        r = asbuilt.rebuild("design.step", "scan.ply", pose=pose, mesh="2x")
        r["report"]["faithful"], r["report"]["max_gap"]
        shape = Part.Shape(); shape.importBrepFromString(r["brep"])
        shape.exportStep("asbuilt.step")
        # Only Face1 and Face3, of degree 5 in v: an open shell of those two faces.
        r = asbuilt.rebuild("design.step", "scan.ply", pose=pose, faces=["Face1", "Face3"], degree=(3, 5))
    """
    import math

    import numpy as np

    mm, spacings = _mesh_params(mesh)
    band = _max_distance_param(max_distance)
    for name, v in (("points_per_control", points_per_control), ("surface_tolerance", surface_tolerance)):
        if not _is_positive(v):
            raise InvalidInputError(f"{name} = {v!r}: expected a number > 0")
    params = {"segment": {"max_distance": band}, "mesh": mm,
              "points_per_control": float(points_per_control), "surface_tolerance": float(surface_tolerance),
              "degree": _degree_param(degree), "faces": _face_ids(faces), "overrides": _overrides_param(overrides)}
    if spacings is not None:
        params["mesh_spacings"] = spacings
    if fairing is not None:
        try:
            ok = math.isfinite(float(fairing)) and float(fairing) >= 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InvalidInputError(f"fairing = {fairing!r}: expected a weight >= 0")
        params["fairing"] = float(fairing)
    request = {"rebuild": params, "modeling_error": bool(modeling_error)}
    if pose is not None:
        request["pose"] = _pose16(pose)
    if not (isinstance(design, (str, os.PathLike)) or hasattr(design, "exportBrepToString")):
        raise InvalidInputError(f"design: expected a STEP/IGES/BREP path, a BREP string or a Part.Shape, "
                                f"got {type(design).__name__}")
    brep, pts, shift = _design_and_scan(design, scan, units)
    pts = _points_array(pts, "scan")
    model, report, face = _native.rebuild_scan(brep, pts, [float(v) for v in shift], _json.dumps(request), progress)
    report = _json.loads(report)
    if report["assigned"] == 0:
        # The core still returns the design (offset by nothing): no model of the scan at all.
        reach = report["band"]["searched"] if band is None else band
        raise InvalidInputError(f"scan: none of its {len(pts)} points lies within {reach:g} mm of the design; "
                                "is it registered (pose)?")
    return {"brep": model, "report": report, "face": np.asarray(face, dtype=np.int64)}


def _icp_params(max_distance, max_iterations, lock, faces, face_weights):
    bad = [d for d in lock if d not in _DOF_NAMES]
    if bad:
        raise InvalidInputError(f"lock: {bad} not among {list(_DOF_NAMES)}")
    return {
        "max_distance": float(max_distance),
        "max_iterations": int(max_iterations),
        "dof": {"rotate": [n not in lock for n in _DOF_NAMES[:3]], "translate": [n not in lock for n in _DOF_NAMES[3:]]},
        "faces": [int(f) for f in faces],
        "face_weights": [[int(f), float(w)] for f, w in (face_weights or {}).items()],
    }


def _pose16(pose):
    import numpy as np

    m = np.asarray(pose, dtype=np.float64).reshape(-1)
    if m.size != 16:
        raise InvalidInputError(f"pose: {m.size} numbers, expected a 4x4 matrix")
    return [float(v) for v in m]


def _design_and_scan(design, scan, units):
    """``(brep, points, shift)`` of a design (file path, BREP text or Part.Shape) and a scan
    (file path, cloud dict or (N, 3) array), as :func:`inspect` and its siblings take them."""
    if isinstance(design, os.PathLike) or (isinstance(design, str) and "CASCADE Topology" not in design[:200]):
        brep = read_shape_brep(str(design))
    else:
        brep = _brep_text(design)
    if isinstance(scan, (str, os.PathLike)):
        c = read_cloud(str(scan), units=units)
        return brep, c["points"], c["shift"]
    if isinstance(scan, dict):
        return brep, scan["points"], scan.get("shift", (0.0, 0.0, 0.0))
    return brep, scan, (0.0, 0.0, 0.0)


def _brep_text(brep):
    if hasattr(brep, "exportBrepToString"):  # a Part.Shape
        return brep.exportBrepToString()
    if not isinstance(brep, str):
        raise InvalidInputError(f"expected a BREP string or a Part.Shape, got {type(brep).__name__}")
    return brep
