"""Accuracy of `asbuilt rebuild` against the truth of a validation case (../shared/data/validation).

    /usr/bin/python3 tests/bench/validation_rebuild.py [--case nozzle] [--asbuilt target/release/asbuilt]
        [--out DIR] [-- EXTRA REBUILD ARGS...]

Runs the CLI's rebuild as a user would (the defaults, plus any extra arguments) with the true
pose, then measures the model against the true as-built surface (`asbuilt.step`) where the scan
covers it: at every inlier scan point p (design frame), e = d(p, model) - d(p, truth), the
signed distances to both surfaces along nearly the same normal, i.e. how far the model lies from
the true surface there. Prints one JSON object: per face and overall RMS / max of |e| (mm and
in σ of the case's noise), the band the rebuild took, its time. A check of generality, not a
loop to tune in: the case comes from a generator that is not ours.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "freecad_workbench", "AsBuilt"))
import asbuilt  # noqa: E402

VALIDATION = os.path.join(os.path.dirname(REPO), "shared", "data", "validation")


def rebuild(exe, case_dir, truth, out, extra):
    pose = os.path.join(out, "pose.json")
    with open(pose, "w") as f:
        json.dump({"matrix": truth["T_design_from_scan"]}, f)
    model = os.path.join(out, "model.step")
    cmd = [exe, "rebuild", "--design", os.path.join(case_dir, "design.step"),
           "--scan", os.path.join(case_dir, truth["scan_file"]), "--pose", pose, "--out", model, "--overwrite"] + extra
    t = time.perf_counter()
    run = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - t
    # The largest child so far, the rebuild being the first (kB on Linux).
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    if run.returncode not in (0, 1):
        sys.exit(f"rebuild failed ({run.returncode}): {run.stderr}")
    return model, json.loads(run.stdout), seconds, peak_mb, run.stderr.strip()


def truth_error(case_dir, truth, model):
    z = np.load(os.path.join(case_dir, truth["truth_points_file"]))
    keep = ~z["is_outlier"]
    p = np.ascontiguousarray(z["points_design"][keep], dtype=np.float64)
    face = z["face_id"][keep]
    reach = 10.0
    dm = asbuilt.inspect(model, p, max_distance=reach)["distance"]
    dt = asbuilt.inspect(os.path.join(case_dir, truth["asbuilt"]["file"]), p, max_distance=reach)["distance"]
    ok = np.isfinite(dm) & np.isfinite(dt)
    # The truth's faces may be oriented the other way than the design's (the model's): per
    # face, the sign that makes both distances agree (they differ by far less than the noise).
    for f in np.unique(face):
        sel = (face == f) & ok
        if sel.any() and np.dot(dm[sel], dt[sel]) < 0:
            dt[face == f] *= -1
    e = np.abs(dm - dt)
    sigma = float(truth["noise"]["sigma"])

    def stats(sel):
        v = e[sel & ok]
        if not len(v):
            return None
        rms, mx = float(np.sqrt(np.mean(v ** 2))), float(v.max())
        return {"points": int(len(v)), "rms": rms, "max": mx, "rms_sigma": rms / sigma, "max_sigma": mx / sigma,
                "p99": float(np.percentile(v, 99))}

    faces = {f"Face{int(f) + 1}": stats(face == f) for f in np.unique(face) if f >= 0}
    return {"overall": stats(np.ones_like(ok)), "faces": faces, "not_measured": int((~ok).sum()), "sigma": sigma}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="nozzle")
    ap.add_argument("--asbuilt", default=os.path.join(REPO, "target", "release", "asbuilt"))
    ap.add_argument("--out", default=None)
    ap.add_argument("extra", nargs="*", help="extra arguments of asbuilt rebuild (after --)")
    a = ap.parse_args()
    case_dir = os.path.join(VALIDATION, a.case)
    with open(os.path.join(case_dir, "truth.json")) as f:
        truth = json.load(f)
    out = a.out or tempfile.mkdtemp(prefix=f"asbuilt-validation-{a.case}-")
    os.makedirs(out, exist_ok=True)
    model, report, seconds, peak_mb, note = rebuild(a.asbuilt, case_dir, truth, out, a.extra)
    me = report.get("modeling_error")
    if me is not None:
        me = {k: me[k] for k in ("model_to_scan", "scan_to_model", "samples", "sample_spacing", "coverage", "bytes",
                                 "seconds")}
        me["share_of_rebuild"] = report["seconds"]["modeling error"] / seconds
    result = {
        "case": a.case, "args": a.extra, "valid": report["valid"], "faithful": report["faithful"],
        "seconds": seconds, "peak_mb": peak_mb, "stage_seconds": report["seconds"], "modeling_error": me,
        "band": {k: v for k, v in report["band"].items()
                                                                        if k != "left_out"},
        "left_out": report["band"]["left_out"][:3], "note": note,
        "faces_fit": [{k: f.get(k) for k in ("face", "points", "controls", "spans", "residual_rms")}
                      for f in report["faces"]],
        "truth": truth_error(case_dir, truth, model),
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
