"""Refine pose in a headless document: the scan of a box, placed 1.2° and 0.7 mm off, is moved
onto the box (its display's Placement) in one undo step; the run is recorded on the scan; a
scan out of reach is an error that leaves the document unchanged."""
import json

import numpy as np
import pytest

import FreeCAD
import Part

import asbuilt
from asbuilt_fc.objects import deviation, register, scan


def _same(a, b, tol):
    return np.allclose(np.array(a.toMatrix().A), np.array(b.toMatrix().A), rtol=0, atol=tol)


def _box_and_scan(doc, tmp_path):
    box = doc.addObject("Part::Feature", "Box")
    box.Shape = Part.makeBox(40, 30, 20)
    rng = np.random.default_rng(11)
    size = np.array([40.0, 30.0, 20.0])
    faces = []
    for axis in range(3):
        for side in (0.0, 1.0):
            p = rng.random((300, 3)) * size
            p[:, axis] = side * size[axis] + rng.normal(0, 0.005, 300)
            faces.append(p)
    pts = np.vstack(faces) + [1000.0, 2000.0, 0.0]  # survey-like: the scan gets a global shift
    path = tmp_path / "box.xyz"
    asbuilt.write_cloud(str(path), pts)
    s = scan.make_scan(str(path), doc, units="mm")
    # Put the scan back near the box, 1.2° and (0.7, -0.4, 0.3) mm off.
    rot = FreeCAD.Rotation(FreeCAD.Vector(1, 2, 3), 1.2)
    off = FreeCAD.Placement(FreeCAD.Vector(0.7 - 1000.0, -0.4 - 2000.0, 0.3), FreeCAD.Rotation())
    s.Display.Placement = FreeCAD.Placement(FreeCAD.Vector(), rot).multiply(off).multiply(s.Display.Placement)
    doc.recompute()
    return box, s, pts


def test_refine_pose_moves_the_scan_onto_the_design_in_one_undo_step(doc, tmp_path):
    box, s, pts = _box_and_scan(doc, tmp_path)
    before = s.Display.Placement
    r = register.refine_pose(box, s)
    assert r["converged"]
    # Every source point now lands on the box within the noise.
    pose = deviation.scan_pose(s)
    moved = pts @ pose[:3, :3].T + pose[:3, 3]
    dev = asbuilt.inspect(box.Shape, moved, tol=0.05)
    assert np.abs(dev["distance"]).max() < 0.03
    rec = json.loads(s.Registration)
    assert rec["converged"] and rec["design"] == box.Name and len(rec["iterations"]) >= 2
    assert 0.003 < rec["rms"] < 0.008
    # One undo step restores the old placement.
    doc.undo()
    assert _same(s.Display.Placement, before, 1e-12)
    doc.redo()
    assert not _same(s.Display.Placement, before, 1e-6)


def test_scan_out_of_reach_is_an_error_and_nothing_changes(doc, tmp_path):
    box, s, _ = _box_and_scan(doc, tmp_path)
    s.Display.Placement = FreeCAD.Placement(FreeCAD.Vector(500, 0, 0), FreeCAD.Rotation()).multiply(s.Display.Placement)
    doc.recompute()
    before = s.Display.Placement
    undo = doc.UndoCount
    try:
        register.refine_pose(box, s)
    except asbuilt.InvalidInputError as e:
        assert "initial pose" in str(e)
    else:
        raise AssertionError("expected InvalidInputError")
    assert _same(s.Display.Placement, before, 0.0)
    assert doc.UndoCount == undo and "Registration" not in s.PropertiesList


def _holed_box_scan(doc, tmp_path, rng):
    """A 60 x 40 x 20 box with an off-centre hole (no symmetry), and its scan written far from it
    (turned 120 degrees, 1 km away: survey-like coordinates)."""
    shape = Part.makeBox(60, 40, 20).cut(Part.makeCylinder(5, 20, FreeCAD.Vector(15, 10, 0)))
    box = doc.addObject("Part::Feature", "HoledBox")
    box.Shape = shape
    size = np.array([60.0, 40.0, 20.0])
    out = []
    for axis in range(3):
        for side in (0.0, 1.0):
            p = rng.random((1500, 3)) * size
            p[:, axis] = side * size[axis] + rng.normal(0, 0.005, 1500)
            if axis == 2:
                p = p[np.hypot(p[:, 0] - 15, p[:, 1] - 10) > 5]
            out.append(p)
    a = rng.random(500) * 2 * np.pi
    out.append(np.c_[15 + 5 * np.cos(a), 10 + 5 * np.sin(a), rng.random(500) * 20])
    pts = np.vstack(out)
    rot = FreeCAD.Rotation(FreeCAD.Vector(1, -1, 2), 120).toMatrix().A
    rot = np.array(rot).reshape(4, 4)[:3, :3]
    far = pts @ rot.T + [1000.0, -500.0, 30.0]
    path = tmp_path / "holed.xyz"
    asbuilt.write_cloud(str(path), far)
    s = scan.make_scan(str(path), doc, units="mm")
    doc.recompute()
    return box, s, pts


def test_register_to_design_needs_no_start_and_is_one_undo_step(doc, tmp_path):
    from asbuilt_fc.taskpanels import register as panel

    box, s, pts = _holed_box_scan(doc, tmp_path, np.random.default_rng(3))
    before = s.Display.Placement
    r = register.register_to_design(box, s)
    assert r["verdict"] == "success", r["reason"]
    src = np.asarray(asbuilt.read_cloud(s.SourceFile, units="mm")["points"]) + asbuilt.read_cloud(
        s.SourceFile, units="mm")["shift"]
    pose = deviation.scan_pose(s)
    moved = src @ pose[:3, :3].T + pose[:3, 3]
    assert np.abs(moved - pts).max() < 0.01
    rec = json.loads(s.Registration)
    assert rec["verdict"] == "success" and rec["design"] == box.Name
    view = panel.RegisterResult(box, s, r)
    assert view.headline().startswith("SUCCESS")
    assert view.face_rows() and all(row[0].startswith("Face") for row in view.face_rows())
    assert view.weak_rows() == [] and len(view.summary_rows()) == 4
    doc.undo()
    assert _same(s.Display.Placement, before, 1e-12)


def test_register_to_design_failed_changes_nothing(doc, tmp_path):
    box = doc.addObject("Part::Feature", "Box")
    box.Shape = Part.makeBox(60, 40, 20)
    junk = np.random.default_rng(5).random((3000, 3)) * 400
    path = tmp_path / "junk.xyz"
    asbuilt.write_cloud(str(path), junk)
    s = scan.make_scan(str(path), doc, units="mm")
    doc.recompute()
    before, undo = s.Display.Placement, doc.UndoCount
    r = register.register_to_design(box, s)
    assert r["verdict"] == "failed", r["reason"]
    assert _same(s.Display.Placement, before, 0.0)
    assert doc.UndoCount == undo and "Registration" not in s.PropertiesList


def test_pick_point_pairs_registers_the_scan_in_one_undo_step(doc, tmp_path):
    from asbuilt_fc.taskpanels import pairs as pairs_panel

    box, s, pts = _holed_box_scan(doc, tmp_path, np.random.default_rng(4))
    before = s.Display.Placement
    picker = pairs_panel.PairPicker(box, s)
    # Where the document shows four box corners of the scan, and the same corners on the box;
    # one pick 0.4 mm off.
    pose = deviation.scan_pose(s)
    src = np.asarray(asbuilt.read_cloud(s.SourceFile, units="mm")["points"]) + asbuilt.read_cloud(
        s.SourceFile, units="mm")["shift"]
    corners = np.array([[0, 0, 0], [60, 0, 0], [60, 40, 20], [0, 40, 20.0]])
    for c in corners:
        k = np.argmin(np.linalg.norm(pts - c, axis=1))  # the scan point nearest the corner
        shown = pose[:3, :3] @ src[k] + pose[:3, 3]
        assert picker.pick(box.Name, c) is None  # out of turn: a scan point comes first
        assert picker.pick(s.Name, shown) == "scan"
        assert picker.pick(box.Name, c + np.array([0.4, 0, 0]) * (c[0] == 60 and c[1] == 0)) == "design"
    assert picker.pick("Elsewhere", (0, 0, 0)) is None
    picker.undo_last()
    assert len(picker.pairs()[0]) == 3
    picker.pick(s.Name, pose[:3, :3] @ src[np.argmin(np.linalg.norm(pts - corners[3], axis=1))] + pose[:3, 3])
    picker.pick(box.Name, corners[3])
    r = picker.apply()
    assert len(r["pair_residuals"]) == 4 and max(r["pair_residuals"]) > 0.1
    moved = src @ deviation.scan_pose(s)[:3, :3].T + deviation.scan_pose(s)[:3, 3]
    assert np.abs(moved - pts).max() < 0.01
    assert json.loads(s.Registration)["converged"]
    doc.undo()
    assert _same(s.Display.Placement, before, 1e-12)
    short = pairs_panel.PairPicker(box, s)
    with pytest.raises(asbuilt.InvalidInputError, match="at least 3"):
        short.apply()
