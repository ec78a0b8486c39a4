"""FreeCAD Inspection peer for asbuilt-bench (run with Debian's /usr/bin/python3, FreeCAD as a
library): one job per process, JSON on the last stdout line.

  freecad_inspection.py inspect DESIGN_BREP POINTS_PLY COUNT OUT_F64

Takes the first COUNT points of POINTS_PLY (a subset: FreeCAD does one OCCT extrema query per
point), builds an ``Inspection::Feature`` with the points as Actual and the design as Nominal,
times its recompute and writes the distances (float64, NaN where FreeCAD gives none).
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
if "/usr/lib/freecad-python3/lib" not in sys.path:
    sys.path.append("/usr/lib/freecad-python3/lib")
from _measure import emit, timed  # noqa: E402

import numpy as np  # noqa: E402


def read_ply_xyz(path, count):
    """x, y, z of the first ``count`` vertices of a binary little-endian PLY written by
    asbuilt (double coordinates first)."""
    with open(path, "rb") as f:
        header = b""
        while not header.endswith(b"end_header\n"):
            header += f.readline()
        props = [l.split()[-1] for l in header.decode().splitlines() if l.startswith("property")]
        sizes = {"double": 8, "float": 4, "uchar": 1}
        types = [l.split()[1] for l in header.decode().splitlines() if l.startswith("property")]
        if props[:3] != ["x", "y", "z"] or any(t not in sizes for t in types):
            raise SystemExit(f"{path}: unexpected PLY layout {types}")
        dt = np.dtype([(n, {"double": "<f8", "float": "<f4", "uchar": "u1"}[t]) for n, t in zip(props, types)])
        rec = np.fromfile(f, dtype=dt, count=count)
    return np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(np.float64)


def main(argv):
    job, args = argv[0], argv[1:]
    if job != "inspect":
        raise SystemExit(f"unknown job {job}")
    import FreeCAD
    import Inspection  # noqa: F401 - registers Inspection::Feature
    import Part
    import Points

    brep, ply, count, out_path = args[0], args[1], int(args[2]), args[3]
    pts = read_ply_xyz(ply, count)
    doc = FreeCAD.newDocument("Bench")
    shape = Part.Shape()
    shape.importBrep(brep)
    part = doc.addObject("Part::Feature", "Design")
    part.Shape = shape
    cloud = doc.addObject("Points::Feature", "Scan")
    cloud.Points = Points.Points([FreeCAD.Vector(*p) for p in pts])
    feat = doc.addObject("Inspection::Feature", "Inspection")
    feat.Actual = cloud
    feat.Nominals = [part]
    feat.SearchRadius = 10.0
    doc.recompute()  # the inputs, untimed
    feat.touch()
    _, m = timed(doc.recompute)
    d = np.array(feat.Distances, dtype=np.float64)
    # FreeCAD reports "no distance" as FLT_MAX.
    d[np.abs(d) > 1e30] = np.nan
    d.tofile(out_path)
    m.update({"peer": "freecad_inspection", "version": ".".join(FreeCAD.Version()[:3]), "job": job,
              "points": int(len(pts)), "distances": int(np.isfinite(d).sum())})
    emit(m)


if __name__ == "__main__":
    main(sys.argv[1:])
