"""Outlier removal of `asbuilt clean` (the defaults) against the truth of a validation case
(../shared/data/validation).

    /usr/bin/python3 tests/bench/validation_clean.py [--case nozzle] [--asbuilt target/release/asbuilt]
        [-- EXTRA CLEAN ARGS...]

Runs the CLI's clean as a user would (the defaults, plus any extra arguments) on each scan of
the case, finds which input points it kept (filters do not move points, so the kept points are
the input's by their coordinates) and prints one JSON object per scan: per outlier type of the
truth (`outlier_type`: nozzle 1 far, 2 near-surface, 3 floating clusters; channel 4 mixed pixels
behind targets and the pipe, 5 range errors on the walls) the share removed, the share
of the inliers lost (and, for the channel, of the walls, targets and clutter apart), the
removals per reason and the time. A check of generality, not a loop to tune in: the case comes
from a generator that is not ours.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
VALIDATION = os.path.join(os.path.dirname(REPO), "shared", "data", "validation")
TYPES = {1: "far", 2: "near_surface", 3: "floating_clusters", 4: "mixed_pixels", 5: "range_errors"}
PLY_TYPES = {"float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8", "uchar": "u1", "uint8": "u1",
             "char": "i1", "int8": "i1", "ushort": "<u2", "uint16": "<u2", "short": "<i2", "int16": "<i2",
             "uint": "<u4", "uint32": "<u4", "int": "<i4", "int32": "<i4"}


def read_ply_xyz(path):
    """The x, y, z of a binary little-endian PLY's vertices (any other properties skipped)."""
    with open(path, "rb") as f:
        header = []
        while True:
            line = f.readline().decode("ascii", "replace").strip()
            header.append(line)
            if line == "end_header":
                break
        body = f.read()
    if "format binary_little_endian 1.0" not in header:
        sys.exit(f"{path}: not a binary little-endian PLY")
    count, fields, in_vertex = 0, [], False
    for line in header:
        parts = line.split()
        if parts[:1] == ["element"]:
            in_vertex = parts[1] == "vertex"
            if in_vertex:
                count = int(parts[2])
        elif parts[:1] == ["property"] and in_vertex:
            fields.append((parts[2], PLY_TYPES[parts[1]]))
    vertices = np.frombuffer(body, dtype=np.dtype(fields), count=count)
    return np.stack([vertices["x"], vertices["y"], vertices["z"]], axis=1).astype(np.float64)


def kept_mask(points, kept):
    """Which rows of `points` are among `kept` (the same coordinates, bit for bit)."""
    view = lambda a: np.ascontiguousarray(a).view(np.dtype((np.void, 24))).ravel()
    return np.isin(view(points), view(kept))


def check(exe, scan, truth_points, extra):
    z = np.load(truth_points)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "clean.ply")
        cmd = [exe, "clean", scan, out, "--overwrite"] + extra
        t = time.perf_counter()
        run = subprocess.run(cmd, capture_output=True, text=True)
        seconds = time.perf_counter() - t
        if run.returncode != 0:
            sys.exit(f"clean failed ({run.returncode}): {run.stderr}")
        summary = json.loads(run.stdout)
        kept = kept_mask(read_ply_xyz(scan), read_ply_xyz(out))
    removed = ~kept
    kind = z["outlier_type"]
    report = {
        "scan": os.path.basename(scan),
        "points": int(len(kind)),
        "seconds": round(seconds, 2),
        "removed_by_reason": {k: v for k, v in summary.get("removed", {}).items() if v},
        "inliers_lost": round(float(removed[~z["is_outlier"]].mean()), 6),
        "inliers_lost_count": int(removed[~z["is_outlier"]].sum()),
    }
    for code, name in TYPES.items():
        sel = kind == code
        if sel.any():
            report[f"removed_{name}"] = round(float(removed[sel].mean()), 4)
            report[f"count_{name}"] = int(sel.sum())
    if "kind" in z.files:  # channel: walls, targets, clutter
        for code, name in {0: "wall", 1: "target", 2: "clutter"}.items():
            sel = (z["kind"] == code) & ~z["is_outlier"]
            if sel.any():
                report[f"lost_{name}"] = round(float(removed[sel].mean()), 6)
    return report


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="nozzle")
    ap.add_argument("--asbuilt", default=os.path.join(REPO, "target", "release", "asbuilt"))
    ap.add_argument("extra", nargs="*", help="extra `asbuilt clean` arguments (after --)")
    a = ap.parse_args()
    case_dir = os.path.join(VALIDATION, a.case)
    truth = json.load(open(os.path.join(case_dir, "truth.json")))
    if a.case == "channel":
        scans = [(os.path.join(case_dir, f"scan_s{i}.ply"), os.path.join(case_dir, f"truth_points_s{i}.npz"))
                 for i in (1, 2, 3)]
    else:
        scans = [(os.path.join(case_dir, truth["scan_file"]), os.path.join(case_dir, truth["truth_points_file"]))]
    for scan, points in scans:
        print(json.dumps(check(a.asbuilt, scan, points, a.extra)))


if __name__ == "__main__":
    main()
