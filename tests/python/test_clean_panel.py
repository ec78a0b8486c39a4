"""The Clean scan task panel's logic (``asbuilt_fc.taskpanels.clean.CleanStack``), headless:
defaults from the spacing, preview counts equal to what applying gives, Cancel leaves the
document unchanged, OK adds one scan in one undo step; and the numpy preview colours."""
import hashlib
import json
import time

import numpy as np
import pytest

import FreeCAD

import asbuilt
from asbuilt_fc.objects import clean, scan
from asbuilt_fc.taskpanels import clean as panel
from test_clean import NAMES, planted

SHIFT = np.array([4.0e6, 2.0e6, 100.0])


def _names(doc):
    return sorted(o.Name for o in doc.Objects)


def _sha(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def _state(doc):
    """Everything Cancel must leave as it was: objects, undo stack, every scan's data."""
    out = {"names": _names(doc), "undo": doc.UndoCount, "undo_names": list(doc.UndoNames)}
    for o in doc.Objects:
        if scan.is_scan(o):
            out[o.Name] = (o.PointCount, _sha(o.Cloud), o.DisplayedPoints, o.Display.Points.CountPoints,
                           tuple(o.Display.Placement.Base), len(getattr(o.Display, "Color", []) or []))
    return out


@pytest.fixture
def planted_scan(doc, tmp_path):
    pts, lab = planted()
    colors = np.zeros((len(pts), 3), dtype=np.uint8)
    colors[:, 0] = lab * 60
    path = tmp_path / "planted.ply"
    asbuilt.write_cloud(path, pts + SHIFT, colors=colors)
    obj = scan.make_scan(str(path), doc, units="mm")
    return obj, pts + SHIFT, lab


def test_defaults_come_from_the_spacing_and_equal_the_cli_stack(doc, planted_scan):
    src, pts, lab = planted_scan
    st = panel.CleanStack([src]).load()
    assert abs(st.spacing - 1.0) < 0.01  # the 1 mm grid
    assert abs(st.auto_radius() - 3.0 * st.spacing) < 1e-12
    assert st.rows["voxel"]["params"]["size"] == pytest.approx(2.0 * st.spacing)
    # The crop box defaults to the scan's bounding box in global coordinates.
    assert np.allclose(st.rows["crop"]["params"]["min"], pts.min(axis=0))
    assert np.allclose(st.rows["crop"]["params"]["max"], pts.max(axis=0))
    assert [f for f in st.rows if st.rows[f]["enabled"]] == ["floating", "clusters", "surface_residual"]
    assert st.mean_shift["enabled"] is False and st.mean_shift_option() is False
    # The enabled rows are the CLI/Python default stack: same reasons point for point.
    p = st.params()
    assert [s["filter"] for s in p["steps"]] == ["floating", "clusters", "surface_residual"]
    st.run()
    ref = asbuilt.clean_cloud(scan.load_cloud(src)["points"])
    assert np.array_equal(st.results[0]["reasons"], ref["reasons"])
    c = st.counts()
    assert c["points"] == 3652
    assert c["removed"]["clusters"] == ref["summary"]["removed"]["small_cluster"] == 32
    assert c["removed"]["surface_residual"] == ref["summary"]["removed"]["surface_residual"]
    assert c["kept"] == ref["summary"]["kept"]
    assert all(c["removed"][f] == 0 for f in ("crop", "duplicates", "statistical", "radius", "voxel"))


def test_preview_counts_equal_what_ok_applies(doc, planted_scan):
    src, pts, lab = planted_scan
    st = panel.CleanStack([src]).load()
    rows = st.rows
    # Every filter on: a crop box that cuts the grid's last 10 columns (global x >= 4e6 + 50),
    # statistical, radius, small clusters, residual, voxel.
    rows["crop"]["enabled"] = True
    rows["crop"]["params"]["max"][0] = SHIFT[0] + 49.5
    for f in ("duplicates", "statistical", "radius", "voxel"):
        rows[f]["enabled"] = True
    rows["statistical"]["params"].update(k=10, std_ratio=2.5)
    rows["voxel"]["params"]["size"] = 1.5
    st.run()
    c = st.counts()
    # Crop: exactly the points whose global x is past the box (f64 arithmetic in the shifted frame).
    assert c["removed"]["crop"] == int((pts[:, 0] > SHIFT[0] + 49.5).sum()) > 600
    assert c["removed"]["statistical"] > 0 and c["removed"]["voxel"] > 0
    assert c["points"] - c["kept"] == sum(c["removed"].values()) + c["non_finite"]
    assert st.fresh()
    undo = doc.UndoCount
    made = st.apply()
    assert len(made) == 1 and doc.UndoCount == undo + 1 and doc.UndoNames[0] == "AsBuilt: clean"
    obj = made[0]
    summary = json.loads(obj.CleanSummary)
    assert obj.PointCount == c["kept"] and obj.RemovedCount == c["points"] - c["kept"]
    for f, _label, reason, _tip in panel.FILTERS:
        assert summary["removed"][reason] == c["removed"][f], f
    # The same numbers again when the stack runs from scratch on the source (no reuse).
    again = clean.make_clean(src, st.params())
    assert again.PointCount == obj.PointCount
    assert np.array_equal(scan.load_cloud(again)["points"], scan.load_cloud(obj)["points"])
    assert json.loads(again.CleanSummary)["removed"] == summary["removed"]


def test_changed_rows_after_preview_are_applied_not_the_stale_preview(doc, planted_scan):
    src, _, _ = planted_scan
    st = panel.CleanStack([src]).load()
    st.run()
    stale = st.counts()["kept"]
    st.rows["voxel"]["enabled"] = True
    st.rows["voxel"]["params"]["size"] = 3.0
    assert not st.fresh()
    obj = st.apply()[0]
    assert obj.PointCount < stale
    assert obj.PointCount == st.counts()["kept"]  # apply ran the current rows and kept them
    assert json.loads(obj.CleanParams)["steps"][-1] == {"filter": "voxel", "size": 3.0,
                                                         "mode": "nearest_to_centroid"}


def test_cancel_leaves_the_document_unchanged(doc, planted_scan):
    src, _, _ = planted_scan
    before = _state(doc)
    st = panel.CleanStack([src]).load()
    st.rows["statistical"]["enabled"] = True
    st.run()
    st.display_reasons(0)
    assert st.counts()["kept"] < 3652
    # Cancel is "do not call apply": loading and previewing changed nothing.
    assert _state(doc) == before
    del st
    assert _state(doc) == before


def test_ok_is_one_undo_step_and_mean_shift_moves_points(doc, planted_scan):
    src, pts, _ = planted_scan
    st = panel.CleanStack([src]).load()
    st.run()
    kept = st.counts()["kept"]
    st.mean_shift["enabled"] = True
    assert st.fresh()  # mean shift removes nothing: the preview still holds
    before, undo = _names(doc), doc.UndoCount
    obj = st.apply()[0]
    assert len(doc.Objects) == len(before) + 2  # the scan and its display
    assert doc.UndoCount == undo + 1 and doc.UndoNames[0] == "AsBuilt: clean"
    full = scan.load_cloud(obj)
    assert obj.PointCount == kept and full["normals"].shape == (kept, 3)
    keep = st.results[0]["keep"]
    moved = full["points"] + np.array(full["shift"]) - pts[keep]
    assert 0 < np.abs(moved).max() < 0.2
    assert src.PointCount == 3652
    # The edge cap (default 1 σ) went to the shift; 0 in the panel is no cap.
    ms = json.loads(obj.CleanSummary)["mean_shift"]
    assert ms["feature_cap_mm"] > 0
    st.mean_shift["params"]["feature_shift_factor"] = 0.0
    assert st.mean_shift_option()["feature_shift_factor"] is None
    doc.undo()
    assert _names(doc) == before
    doc.redo()
    assert len(doc.Objects) == len(before) + 2


def test_preview_colours_by_reason_for_a_decimated_display(doc, tmp_path):
    pts, lab = planted()
    path = tmp_path / "p.ply"
    colors = np.full((len(pts), 3), 90, dtype=np.uint8)
    asbuilt.write_cloud(path, pts, colors=colors)
    s = scan.make_scan(str(path), doc, units="mm", display_limit=1000)
    st = panel.CleanStack([s]).load()
    st.run()
    shown = st.display_reasons(0)
    assert len(shown) == s.DisplayedPoints == s.Display.Points.CountPoints == 1000
    idx = scan.display_indices(len(pts), 1000)
    assert np.array_equal(shown, st.results[0]["reasons"][idx])
    base = panel.display_base_colors(st.clouds[0], idx, "Color", (0.8, 0.8, 0.8))
    assert base.dtype == np.float32 and np.allclose(base, 90 / 255.0)
    col = panel.preview_colors(base, shown, st.results[0]["reason_names"])
    assert col.shape == (1000, 3) and col.dtype == np.float32
    assert np.array_equal(col[shown == 0], base[shown == 0])
    for code in set(shown[shown > 0].tolist()):
        want = np.array(panel.REASON_COLORS[NAMES[code]]) / 255.0
        assert np.allclose(col[shown == code], want), NAMES[code]
    plain = panel.display_base_colors(st.clouds[0], idx, "Points", (0.1, 0.2, 0.3))
    assert np.allclose(plain, [0.1, 0.2, 0.3])


def test_preview_colours_of_millions_of_points_are_numpy_fast():
    n = 3_000_000
    rng = np.random.default_rng(0)
    reasons = rng.integers(0, len(NAMES), n).astype(np.uint8)
    base = rng.integers(0, 255, (n, 3)).astype(np.uint8)
    t = time.perf_counter()
    col = panel.preview_colors(base, reasons, NAMES)
    dt = time.perf_counter() - t
    assert col.shape == (n, 3)
    assert np.allclose(col[reasons == 0][:100], base[reasons == 0][:100] / 255.0)
    assert dt < 2.0, f"{dt:.2f} s for {n} points"


def test_bad_panel_input(doc, planted_scan):
    src, _, _ = planted_scan
    with pytest.raises(asbuilt.InvalidInputError, match="not an AsBuilt scan"):
        panel.CleanStack([src.Display])
    with pytest.raises(asbuilt.InvalidInputError, match="select"):
        panel.CleanStack([])
    st = panel.CleanStack([src]).load()
    st.rows["statistical"]["enabled"] = True
    st.rows["statistical"]["params"]["k"] = 0
    before = _state(doc)
    with pytest.raises(asbuilt.InvalidInputError, match=r"\bk\b"):
        st.apply()
    assert _state(doc) == before


def test_packed_colours_for_the_3d_view():
    cols = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 1.0], [90 / 255, 90 / 255, 90 / 255]], dtype=np.float32)
    p = panel.packed_rgba(cols)
    assert p.dtype == np.uint32
    assert p.tolist() == [0xFF0000FF, 0x0080FFFF, 0x5A5A5AFF]
