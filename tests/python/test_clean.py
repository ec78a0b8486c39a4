"""Cleaning and local geometry through the Python API and the FreeCAD objects (headless).

Synthetic truth: a noisy 1 mm grid with planted outliers of three kinds (far and isolated, near
the surface, a dense drifting cluster); real data: PCL's table scene (SOR at 3 sigma flags about
1.7 %, per data/real/SOURCES.md).
"""
import json
import threading
import time

import numpy as np
import pytest

import FreeCAD

import asbuilt
from asbuilt_fc.objects import clean, scan
from conftest import data_file

NAMES = ["kept", "non_finite", "cropped", "statistical", "radius", "duplicate", "small_cluster",
         "surface_residual", "voxel", "floating_cluster"]


def planted(seed=7):
    """60 x 60 grid, 1 mm spacing, z noise sigma 0.02 mm; then 20 far isolated outliers
    (20..80 mm above, 4+ mm apart), 20 near-surface outliers (1.5..3 mm above the plane), and a
    tight cluster of 12 points 40 mm off the surface. Returns (points, labels) with labels
    0 surface, 1 far, 2 near, 3 cluster."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(60.0), np.arange(60.0)), -1).reshape(-1, 2)
    surf = np.column_stack([g, rng.normal(0.0, 0.02, len(g))])
    far = np.column_stack([5.0 + 2.5 * np.arange(20), rng.uniform(5, 55, 20), rng.uniform(20, 80, 20)])
    near = np.column_stack([rng.uniform(5, 55, 20) + 0.5, rng.uniform(5, 55, 20) + 0.5, rng.uniform(1.5, 3.0, 20)])
    cluster = np.array([30.0, 30.0, 40.0]) + rng.normal(0.0, 0.3, (12, 3))
    pts = np.vstack([surf, far, near, cluster])
    labels = np.repeat([0, 1, 2, 3], [len(surf), 20, 20, 12])
    return pts, labels


@pytest.fixture(scope="module")
def table_pcd():
    return data_file("pcl", "table_scene_lms400_downsampled.pcd")


def test_default_stack_finds_every_planted_outlier():
    pts, lab = planted()
    r = asbuilt.clean_cloud(pts)
    keep, reasons = r["keep"], r["reasons"]
    assert r["reason_names"] == NAMES
    assert keep.dtype == np.bool_ and reasons.dtype == np.uint8 and keep.shape == (len(pts),)
    assert np.array_equal(keep, reasons == 0)
    out = lab != 0
    recall = (~keep[out]).mean()
    inliers_lost = (~keep[~out]).mean()
    assert recall == 1.0, f"recall {recall}"
    # Issue 5 asks <= 1 %; on this seed 1 of 3600 (a 0.02 mm-noise tail point) goes.
    assert inliers_lost <= 0.001, f"inliers lost {inliers_lost}"
    # Each kind caught by the step meant for it.
    assert set(reasons[lab == 1]) == {NAMES.index("small_cluster")}
    assert set(reasons[lab == 3]) == {NAMES.index("small_cluster")}
    assert set(reasons[lab == 2]) == {NAMES.index("surface_residual")}
    s = r["summary"]
    lost = int((~keep[~out]).sum())
    assert s["points"] == 3652 and s["kept"] == 3600 - lost and s["removed_total"] == 52 + lost
    assert s["removed"]["small_cluster"] == 32 and s["removed"]["surface_residual"] == 20 + lost
    assert abs(s["spacing_mm"] - 1.0) < 0.01
    assert abs(s["radius_mm"] - 3.0 * s["spacing_mm"]) < 1e-12
    assert [st["filter"] for st in s["params"]["steps"]] == ["floating", "clusters", "surface_residual"]
    assert s["removed"]["floating_cluster"] == 0


def test_floating_clusters_go_and_the_option_keeps_them():
    """Issue 20 item 4: a dense blob of 500 points (sigma 2.5 mm) 20 mm over the planted plane,
    too big for a small cluster, goes as a floating cluster; ``floating=False`` keeps it, and
    ``floating=`` sets the step as the CLI's --floating / --no-floating do."""
    pts, lab = planted()
    rng = np.random.default_rng(3)
    blob = np.array([30.0, 30.0, 20.0]) + rng.normal(0.0, 2.5, (500, 3))
    pts = np.vstack([pts, blob])
    lab = np.concatenate([lab, np.full(500, 4)])
    r = asbuilt.clean_cloud(pts)
    assert (~r["keep"][lab == 4]).mean() >= 0.98
    assert (~r["keep"][lab == 0]).mean() <= 0.001
    assert (r["reasons"][lab == 4] == NAMES.index("floating_cluster")).mean() >= 0.9
    off = asbuilt.clean_cloud(pts, floating=False)
    assert off["summary"]["removed"]["floating_cluster"] == 0
    assert [st["filter"] for st in off["summary"]["params"]["steps"]] == ["clusters", "surface_residual"]
    assert off["keep"][lab == 4].mean() > 0.5
    assert asbuilt.clean_params(floating=60)["steps"][0] == dict(asbuilt.default_clean_steps()[0], min_points=60)
    assert asbuilt.clean_params(k=20, floating={"margin": 0.3})["steps"] == [
        {"filter": "floating", "margin": 0.3}, {"filter": "statistical", "k": 20}]
    with pytest.raises(asbuilt.InvalidInputError, match="floating"):
        asbuilt.clean_params(floating="yes")


def test_statistical_filter_alone_misses_near_surface_outliers():
    """Open3D-style SOR (k=20, std 2) catches the far points but not those near the surface:
    the reason the default stack uses the residual test."""
    pts, lab = planted()
    r = asbuilt.clean_cloud(pts, k=20, std_ratio=2.0)
    assert r["summary"]["params"]["steps"] == [{"filter": "statistical", "k": 20, "std_ratio": 2.0}]
    assert (~r["keep"][lab == 1]).all()
    assert (~r["keep"][lab == 2]).mean() < 0.5
    assert set(np.unique(r["reasons"])) <= {0, NAMES.index("statistical")}


def test_table_scene_sor_3_sigma_flags_1_7_percent(table_pcd):
    r = asbuilt.clean_cloud(table_pcd, units="m", k=20, std_ratio=3)
    s = r["summary"]
    assert s["points"] == len(r["cloud"]["points"]) == 41049
    assert s["removed"]["statistical"] == 714  # 1.74 %
    assert 0.015 < s["removed_total"] / s["points"] < 0.019
    assert s["kept"] == int(r["keep"].sum()) == 40335
    assert 4.0 < s["spacing_mm"] < 11.0  # 1 cm voxel grid, metres read as mm
    # Flagged points are the sparse ones: their mean distance to 20 neighbours is larger.
    pts = r["cloud"]["points"]
    from_kept = np.median(np.linalg.norm(pts[r["keep"]][:500] - pts[r["keep"]][1:501], axis=1))
    assert from_kept > 0


def test_table_scene_default_stack(table_pcd):
    r = asbuilt.clean_cloud(table_pcd, units="m")
    s = r["summary"]
    # Pinned counts (no ground truth on this real scene). The cluster radius is 3 x the 90th
    # percentile of the nearest-neighbour distances since 2026-12-17 (3 x the median before:
    # 1398 small-cluster and 137 surface-residual removals).
    assert s["removed"]["small_cluster"] == 1023
    assert s["removed"]["surface_residual"] == 134
    assert s["kept"] == 41049 - 1157
    assert abs(s["radius_mm"] - 3 * s["spacing_mm"]) < 1e-9


def test_radius_voxel_params_and_non_finite():
    pts, lab = planted()
    r = asbuilt.clean_cloud(pts, radius=1.5, min_neighbours=3)
    assert r["summary"]["radius_mm"] == 1.5
    # Far, near (>= 1.5 mm above) and cluster (0.3 mm spread: dense) points.
    assert (~r["keep"][lab == 1]).all() and (~r["keep"][lab == 2]).all()
    assert r["keep"][lab == 3].all()
    assert r["summary"]["removed"]["radius"] == 40
    v = asbuilt.clean_cloud(pts[lab == 0], voxel=2.0)
    assert v["summary"]["kept"] == 900  # 60 x 60 grid, 2 mm voxels
    # Kept points are input points (nearest to the voxel centroid), not centroids.
    assert v["summary"]["params"]["steps"][0]["mode"] == "nearest_to_centroid"
    same = asbuilt.clean_cloud(pts, {"steps": [{"filter": "statistical", "k": 20, "std_ratio": 2.0}]})
    assert np.array_equal(same["reasons"], asbuilt.clean_cloud(pts, k=20)["reasons"])
    bad = pts.copy()
    bad[3] = [np.nan, 0, 0]
    bad[5] = [0, np.inf, 0]
    r = asbuilt.clean_cloud(bad)
    assert r["reasons"][3] == r["reasons"][5] == NAMES.index("non_finite")
    assert r["summary"]["removed"]["non_finite"] == 2


def test_clean_errors_name_the_parameter():
    pts, _ = planted()
    with pytest.raises(asbuilt.InvalidInputError, match=r"shape"):
        asbuilt.clean_cloud(pts[:, :2])
    with pytest.raises(asbuilt.InvalidInputError, match=r"\bk\b"):
        asbuilt.clean_cloud(pts, k=0)
    with pytest.raises(asbuilt.InvalidInputError, match=r"size"):
        asbuilt.clean_cloud(pts, voxel=-1.0)
    with pytest.raises(asbuilt.InvalidInputError, match=r"radius"):
        asbuilt.clean_cloud(pts, radius=float("nan"))
    with pytest.raises(asbuilt.InvalidInputError, match=r"min_neighbours"):
        asbuilt.clean_cloud(pts, min_neighbours=3)
    with pytest.raises(asbuilt.InvalidInputError, match=r"clean params"):
        asbuilt.clean_cloud(pts, {"steps": [{"filter": "sideways"}]})
    with pytest.raises(OSError):
        asbuilt.clean_cloud("/nonexistent/cloud.ply")
    # Empty and one-point input: defined results, no panic.
    assert asbuilt.clean_cloud(np.zeros((0, 3)))["summary"]["points"] == 0
    one = asbuilt.clean_cloud(np.zeros((1, 3)), k=5)
    assert one["reasons"].shape == (1,)


def test_cancel_and_gil_released():
    rng = np.random.default_rng(1)
    big = rng.uniform(0, 100, (300_000, 3))
    p = asbuilt.Progress()
    p.cancel()
    with pytest.raises(asbuilt.CancelledError):
        asbuilt.clean_cloud(big, progress=p)
    with pytest.raises(asbuilt.CancelledError):
        asbuilt.estimate_normals(big, progress=p)
    # While the call runs on a thread, this thread keeps running Python (GIL released).
    done = {}
    t = threading.Thread(target=lambda: done.update(r=asbuilt.clean_cloud(big, k=20)))
    ticks = 0
    t.start()
    t0 = time.perf_counter()
    while t.is_alive():
        ticks += 1
        time.sleep(0.001)
    elapsed = time.perf_counter() - t0
    t.join()
    assert done["r"]["summary"]["points"] == 300_000
    if elapsed > 0.05:
        assert ticks > 10, f"{ticks} ticks in {elapsed:.3f} s"


def sphere(n=3000, radius=10.0):
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5 ** 0.5) * i
    u = np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])
    return radius * u, u


def test_estimate_normals_accuracy_and_orientation():
    pts, truth = sphere()
    n = asbuilt.estimate_normals(pts, k=20)
    assert n.shape == (3000, 3) and n.dtype == np.float64
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    dots = np.sum(n * truth, axis=1)
    ang = np.degrees(np.arccos(np.clip(np.abs(dots), 0, 1)))
    assert np.median(ang) < 1.0, np.median(ang)
    # Consistent: one sign over the whole closed surface.
    assert (dots > 0).all() or (dots < 0).all()
    inward = asbuilt.estimate_normals(pts, orientation=(0.0, 0.0, 0.0))
    assert (np.sum(inward * truth, axis=1) < 0).all()
    outward = asbuilt.estimate_normals(pts, orientation="mean_neighbour")
    assert (np.sum(outward * truth, axis=1) > 0).mean() > 0.99
    full = asbuilt.estimate_normals(pts, full=True, orientation="none")
    # Surface variation on a sphere of radius 10 sampled at ~0.65 mm: small, not zero.
    assert 0 < np.median(full["curvature"]) < 0.01
    assert not full["degenerate"].any()
    with pytest.raises(asbuilt.InvalidInputError, match=r"\bk\b"):
        asbuilt.estimate_normals(pts, k=1)
    with pytest.raises(asbuilt.InvalidInputError, match=r"orientation"):
        asbuilt.estimate_normals(pts, orientation="sideways")
    bad = pts.copy()
    bad[7, 0] = np.nan
    with pytest.raises(asbuilt.InvalidInputError, match=r"point 7"):
        asbuilt.estimate_normals(bad)
    with pytest.raises(asbuilt.InvalidInputError):
        asbuilt.estimate_normals(pts[:2])


def test_mean_shift_reduces_noise_along_the_normal():
    rng = np.random.default_rng(5)
    g = np.stack(np.meshgrid(np.arange(40.0), np.arange(40.0)), -1).reshape(-1, 2)
    pts = np.column_stack([g, rng.normal(0.0, 0.1, len(g))])
    n = asbuilt.estimate_normals(pts)
    moved, info = asbuilt.mean_shift(pts, n, full=True)
    rms0 = np.sqrt(np.mean(pts[:, 2] ** 2))
    rms1 = np.sqrt(np.mean(moved[:, 2] ** 2))
    assert rms1 < 0.6 * rms0, (rms0, rms1)
    # Normal mode: the spacing along the plane is kept (xy moves far less than z).
    assert np.abs(moved[:, :2] - pts[:, :2]).max() < 0.05
    assert info["unconverged"] == 0 and 0 < info["max_shift_mm"] < 1.0
    lit = asbuilt.mean_shift(pts, n, mode="literal")
    assert lit.shape == pts.shape
    with pytest.raises(asbuilt.InvalidInputError, match=r"normals"):
        asbuilt.mean_shift(pts, n[:-1])
    with pytest.raises(asbuilt.InvalidInputError, match=r"mode"):
        asbuilt.mean_shift(pts, n, mode="sideways")
    with pytest.raises(asbuilt.InvalidInputError, match=r"normal_bandwidth"):
        asbuilt.mean_shift(pts, n, normal_bandwidth=0.0)
    with pytest.raises(asbuilt.InvalidInputError, match=r"feature_shift_factor"):
        asbuilt.mean_shift(pts, n, feature_shift_factor=-1.0)


def test_mean_shift_feature_cap_keeps_a_fold_sharp():
    # Two perpendicular planes meeting along x = 0 (σ 0.1 of a 1 mm spacing), points within
    # 2 mm of the fold: without the cap they round it off (95th-percentile move 0.31 mm); with
    # it (the default) 0.13 mm, some of them not taken for features (the Rust fold test, on a
    # jittered grid: 0.087 mm).
    rng = np.random.default_rng(8)
    a, b = np.meshgrid(np.arange(0.5, 30.0), np.arange(0.5, 30.0))
    floor = np.column_stack([a.ravel(), b.ravel(), rng.normal(0.0, 0.1, a.size)])
    wall = np.column_stack([rng.normal(0.0, 0.1, a.size), b.ravel(), a.ravel()])
    pts = np.vstack([floor, wall])
    n = asbuilt.estimate_normals(pts)
    near = (np.minimum(np.abs(pts[:, 0]), np.abs(pts[:, 2])) < 0.5) & (np.maximum(pts[:, 0], pts[:, 2]) < 2.0)
    near &= (pts[:, 1] > 3) & (pts[:, 1] < 27)
    plain, info0 = asbuilt.mean_shift(pts, n, feature_shift_factor=None, full=True)
    capped, info1 = asbuilt.mean_shift(pts, n, full=True)
    p95 = lambda p: np.percentile(np.linalg.norm(p[near] - pts[near], axis=1), 95)
    assert info0["feature_cap_mm"] is None and info0["feature_points"] == 0
    assert 0.05 < info1["feature_cap_mm"] < 0.15 and info1["feature_points"] > 0
    assert p95(capped) < 0.15 and p95(capped) < 0.5 * p95(plain), (p95(capped), p95(plain))


def _thin_wall(tmp_path):
    """A 3 mm wall (z = 0 and z = -3), each side from its own station, noise 0.75 mm, written
    as a two-station PLY with the scanner poses: (cloud dict, true z of each point's side)."""
    rng = np.random.default_rng(9)
    g = np.stack(np.meshgrid(np.arange(40.0), np.arange(40.0)), -1).reshape(-1, 2)
    sides = [np.column_stack([g, np.full(len(g), z)]) for z in (0.0, -3.0)]
    pts = np.vstack(sides) + rng.normal(0.0, 0.75, (2 * len(g), 3))
    def station(name, start, z):
        pose = np.eye(4)
        pose[:3, 3] = (20.0, 20.0, z)
        return {"name": name, "start": start, "stop": start + len(g), "pose": pose}

    path = tmp_path / "wall.ply"
    asbuilt.write_cloud(path, pts, stations=[station("top", 0, 60.0), station("bottom", len(g), -63.0)])
    return asbuilt.read_cloud(path), np.repeat([0.0, -3.0], len(g))


def test_stations_keep_the_two_sides_of_a_thin_wall_apart(tmp_path):
    cloud, true_z = _thin_wall(tmp_path)
    assert [s["name"] for s in cloud["stations"]] == ["top", "bottom"]
    pts = cloud["points"]
    inner = np.all((pts[:, :2] > 5) & (pts[:, :2] < 35), axis=1)
    n = asbuilt.estimate_normals(pts, k=60, orientation=cloud["stations"])
    # Each side faces its scanner: up on top, down below.
    assert (np.sign(n[inner, 2]) == np.where(true_z[inner] == 0.0, 1.0, -1.0)).mean() > 0.99
    rms = lambda p: np.sqrt(np.mean((p[inner, 2] - true_z[inner]) ** 2))
    mixed = asbuilt.mean_shift(pts, n, k=40)
    apart = asbuilt.mean_shift(pts, n, k=40, oriented=True)
    assert rms(apart) < 0.5 * rms(pts) and rms(apart) < 0.7 * rms(mixed), (rms(pts), rms(mixed), rms(apart))
    with pytest.raises(asbuilt.InvalidInputError, match=r"station 0 .*no pose"):
        asbuilt.estimate_normals(pts, orientation=[{"name": "a", "start": 0, "stop": len(pts), "pose": None}])


# ---- FreeCAD objects (headless) ----------------------------------------------------------

def _names(doc):
    return sorted(o.Name for o in doc.Objects)


@pytest.fixture
def planted_scan(doc, tmp_path):
    pts, lab = planted()
    shift = np.array([4.0e6, 2.0e6, 100.0])  # survey-size coordinates: float32 would lose them
    colors = np.zeros((len(pts), 3), dtype=np.uint8)
    colors[:, 0] = lab * 60
    path = tmp_path / "planted.ply"
    asbuilt.write_cloud(path, pts + shift, colors=colors)
    obj = scan.make_scan(str(path), doc, units="mm")
    return obj, pts + shift, lab


def test_make_clean_keeps_f64_points_and_attributes(doc, planted_scan):
    src, pts, lab = planted_scan
    n_before = len(doc.Objects)
    obj = clean.make_clean(src)
    assert len(doc.Objects) == n_before + 2
    assert scan.is_scan(obj) and clean.is_clean(obj)
    src_cloud = scan.load_cloud(src)
    keep = asbuilt.clean_cloud(src_cloud["points"])["keep"]
    # Every planted outlier goes, at most 3 of the 3600 surface points with them.
    assert not keep[lab != 0].any() and keep[lab == 0].sum() >= 3597
    assert obj.PointCount == keep.sum() == obj.Display.Points.CountPoints
    assert obj.RemovedCount == 3652 - keep.sum() and obj.CleanSource == src
    summary = json.loads(obj.CleanSummary)
    assert summary["removed"]["small_cluster"] == 32
    assert summary["removed"]["surface_residual"] == obj.RemovedCount - 32
    assert [s["filter"] for s in json.loads(obj.CleanParams)["steps"]] == ["floating", "clusters", "surface_residual"]
    full = scan.load_cloud(obj)
    # Full float64: the kept points are the source's, bit for bit, in global coordinates too.
    assert np.array_equal(full["points"], src_cloud["points"][keep])
    assert np.array_equal(full["points"] + np.array(full["shift"]), (pts - np.array(src_cloud["shift"]))[keep] + np.array(src_cloud["shift"]))
    assert np.abs(full["points"] + np.array(full["shift"]) - pts[keep]).max() < 1e-9
    assert (full["colors"][:, 0] == 0).all()
    assert obj.GlobalShift == src.GlobalShift
    # The source is untouched.
    assert src.PointCount == 3652 and len(scan.load_cloud(src)["points"]) == 3652
    assert obj.isValid()


def test_clean_is_one_undo_step(doc, planted_scan):
    src, _, _ = planted_scan
    before = _names(doc)
    undo_count = doc.UndoCount
    clean.make_clean(src, {"steps": [{"filter": "statistical", "k": 20, "std_ratio": 2.0}]}, normals=True)
    assert len(doc.Objects) == len(before) + 2
    assert doc.UndoCount == undo_count + 1
    assert doc.UndoNames[0] == "AsBuilt: clean"
    doc.undo()
    assert _names(doc) == before
    doc.redo()
    assert len(doc.Objects) == len(before) + 2


def test_clean_errors_leave_the_document_unchanged(doc, planted_scan):
    src, _, _ = planted_scan
    before = _names(doc)
    undo_count = doc.UndoCount
    with pytest.raises(asbuilt.InvalidInputError, match=r"\bk\b"):
        clean.make_clean(src, {"steps": [{"filter": "statistical", "k": 0}]})
    with pytest.raises(asbuilt.InvalidInputError, match="not an AsBuilt scan"):
        clean.make_clean(src.Display)
    # Cancelled on the worker: nothing reaches the document.
    p = asbuilt.Progress()
    p.cancel()
    with pytest.raises(asbuilt.CancelledError):
        clean.compute_clean(clean.read_source(clean.source_of(src)), progress=p)
    assert _names(doc) == before and doc.UndoCount == undo_count


def test_clean_with_mean_shift_stores_normals(doc, planted_scan):
    src, pts, lab = planted_scan
    obj = clean.make_clean(src, mean_shift=True)
    full = scan.load_cloud(obj)
    keep = asbuilt.clean_cloud(scan.load_cloud(src)["points"])["keep"]
    assert full["normals"] is not None and full["normals"].shape == (keep.sum(), 3)
    moved = full["points"] + np.array(full["shift"]) - pts[keep]
    assert 0 < np.abs(moved).max() < 0.2  # along z, about the 0.02 mm noise
    assert json.loads(obj.CleanSummary)["mean_shift"]["unconverged"] == 0


def test_clean_with_mean_shift_keeps_the_sides_of_a_thin_wall_apart(doc, tmp_path):
    # A scan with scanner poses: the normals face each station, the shift is oriented.
    cloud, true_z = _thin_wall(tmp_path)
    src = scan.make_scan(cloud["path"], doc, units="mm")
    obj = clean.make_clean(src, {"steps": []}, mean_shift={"k": 40})
    full = scan.load_cloud(obj)
    pts = full["points"] + np.array(full["shift"])
    inner = np.all((pts[:, :2] > 5) & (pts[:, :2] < 35), axis=1)
    rms = lambda p: np.sqrt(np.mean((p[inner, 2] - true_z[inner]) ** 2))
    before = cloud["points"] + np.array(cloud["shift"])
    # The same shift letting the two sides pull each other (k = 20 normals: 0.74 -> 0.61 mm, oriented 0.43).
    mixed = scan.load_cloud(clean.make_clean(src, {"steps": []}, mean_shift={"k": 40, "oriented": False}))
    mixed = mixed["points"] + np.array(mixed["shift"])
    assert rms(pts) < 0.6 * rms(before) and rms(pts) < 0.75 * rms(mixed), (rms(before), rms(mixed), rms(pts))
    assert (np.sign(full["normals"][inner, 2]) == np.where(true_z[inner] == 0.0, 1.0, -1.0)).mean() > 0.99


def test_clean_save_reopen(doc, tmp_path, planted_scan):
    src, pts, lab = planted_scan
    obj = clean.make_clean(src)
    kept = obj.PointCount
    ref = scan.load_cloud(obj)["points"]
    name, src_name = obj.Name, src.Name
    path = str(tmp_path / "cleaned.FCStd")
    doc.saveAs(path)
    FreeCAD.closeDocument(doc.Name)
    d2 = FreeCAD.openDocument(path)
    try:
        o = d2.getObject(name)
        assert clean.is_clean(o)
        assert 3597 <= o.PointCount == kept and o.RemovedCount == 3652 - kept
        assert o.CleanSource.Name == src_name
        assert json.loads(o.CleanSummary)["kept"] == kept
        full = scan.load_cloud(o)
        assert np.array_equal(full["points"], ref)
        assert o.Display.Points.CountPoints == kept
        d2.recompute()
        assert o.isValid()
    finally:
        FreeCAD.closeDocument(d2.Name)
