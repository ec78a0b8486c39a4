"""FreeCAD ReverseEngineering.approxSurface peer for asbuilt-bench's rebuild part (run with
Debian's /usr/bin/python3, FreeCAD as a library): one job per process, JSON on the last stdout
line.

  freecad_approx.py approx POINTS_F64 CLEAN_F64

POINTS_F64 are the measured points of one face, CLEAN_F64 the true (noise-free, deformed)
points of the same face, both float64 (N, 3) little-endian. For each setting (FreeCAD's
defaults, 10x10 poles, and a sweep of pole counts and smoothing weights) it times
``approxSurface`` and measures the distance from every true point to the fitted surface
(``Surface.parameter`` then ``value``): RMS and max. The setting with the lowest RMS is
reported as ``best``.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
if "/usr/lib/freecad-python3/lib" not in sys.path:
    sys.path.append("/usr/lib/freecad-python3/lib")
from _measure import emit, timed  # noqa: E402

import numpy as np  # noqa: E402


def distances(surface, clean):
    import FreeCAD

    d = np.empty(len(clean))
    for i, p in enumerate(clean):
        v = FreeCAD.Vector(*p)
        u, w = surface.parameter(v)
        d[i] = (surface.value(u, w) - v).Length
    return d


def main(argv):
    job, args = argv[0], argv[1:]
    if job != "approx":
        raise SystemExit(f"unknown job {job}")
    import FreeCAD
    import ReverseEngineering

    pts = np.fromfile(args[0], dtype="<f8").reshape(-1, 3)
    clean = np.fromfile(args[1], dtype="<f8").reshape(-1, 3)
    vecs = [tuple(map(float, p)) for p in pts]
    settings = [("default", {})]
    settings += [(f"{n}x{n} poles, weight {w}", {"NbUPoles": n, "NbVPoles": n, "Weight": w})
                 for n in (6, 8, 10, 12) for w in (0.1, 0.01)
                 if not (n == 6 and w == 0.1)]
    rows = []
    for name, kw in settings:
        try:
            surface, m = timed(lambda: ReverseEngineering.approxSurface(Points=vecs, **kw))
        except Exception as e:  # noqa: BLE001 - a setting FreeCAD rejects is reported
            rows.append({"setting": name, "params": kw, "error": str(e)})
            continue
        d = distances(surface, clean)
        rows.append({"setting": name, "params": kw, "seconds": m["seconds"],
                     "rms": float(np.sqrt(np.mean(d * d))), "max": float(d.max())})
    ok = [r for r in rows if "rms" in r]
    best = min(ok, key=lambda r: r["rms"]) if ok else None
    emit({"peer": "freecad_approx_surface", "version": ".".join(FreeCAD.Version()[:3]), "job": job,
          "points": int(len(pts)), "settings": rows, "default": rows[0], "best": best,
          "seconds": rows[0].get("seconds")})


if __name__ == "__main__":
    main(sys.argv[1:])
