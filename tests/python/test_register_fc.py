"""Refine pose in a headless document: the scan of a box, placed 1.2° and 0.7 mm off, is moved
onto the box (its display's Placement) in one undo step; the run is recorded on the scan; a
scan out of reach is an error that leaves the document unchanged."""
import json

import numpy as np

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
