"""The Deviation map in a headless document: object, display, undo, save/reopen, the scan's
placement as its pose, the real pawn, and the report export."""
import json

import numpy as np
import pytest

import FreeCAD
import Part

import asbuilt
from asbuilt_fc.objects import deviation, scan
from conftest import data_file


def _names(doc):
    return sorted(o.Name for o in doc.Objects)


def _box_scan(doc, tmp_path):
    """A 10 x 20 x 30 box and a scan of its top face 0.05 mm proud (plus one point 0.3 mm proud)."""
    box = doc.addObject("Part::Feature", "Box")
    box.Shape = Part.makeBox(10, 20, 30)
    g = np.mgrid[1:9:9j, 1:19:19j].reshape(2, -1).T
    pts = np.column_stack([g, np.full(len(g), 30.05)])
    pts[0, 2] = 30.3
    path = tmp_path / "top.xyz"
    asbuilt.write_cloud(str(path), pts)
    s = scan.make_scan(str(path), doc, units="mm")
    doc.recompute()
    return box, s, pts


def test_deviation_object_undo_and_reopen(doc, tmp_path):
    box, s, pts = _box_scan(doc, tmp_path)
    before = _names(doc)
    obj = deviation.make_deviation(box, s, tol=0.1)
    assert deviation.is_deviation(obj) and obj.isValid()
    assert obj.PointCount == len(pts) and not obj.Passed  # the 0.3 mm point fails ±0.1
    summary = json.loads(obj.Summary)
    assert summary["overall"]["count"] == len(pts)
    assert abs(summary["overall"]["p50"] - 0.05) < 1e-9
    r = deviation.load_results(obj)
    assert np.allclose(r["distance"][1:], 0.05, atol=1e-9) and abs(r["distance"][0] - 0.3) < 1e-9
    top = [i for i, f in enumerate(box.Shape.Faces) if abs(f.CenterOfMass.z - 30) < 1e-9][0]
    assert set(r["face"]) == {top}
    assert obj.Display.Points.CountPoints == len(pts)
    assert len(obj.Display.Color) == len(pts)  # per-point colours from the binary PLY
    # One undo step removes the deviation object and its display.
    doc.undo()
    assert _names(doc) == before
    doc.redo()
    assert len([o for o in doc.Objects if deviation.is_deviation(o)]) == 1
    path = str(tmp_path / "dev.FCStd")
    doc.saveAs(path)
    name = doc.Name
    FreeCAD.closeDocument(name)
    d2 = FreeCAD.openDocument(path)
    try:
        o2 = [o for o in d2.Objects if deviation.is_deviation(o)][0]
        assert o2.Passed is False and o2.PointCount == len(pts)
        assert np.array_equal(deviation.load_results(o2)["distance"], r["distance"])
        assert o2.Design.Name == "Box" and scan.is_scan(o2.Scan)
    finally:
        FreeCAD.closeDocument(d2.Name)


def test_scan_placement_is_its_pose_and_reports_export(doc, tmp_path):
    box, s, pts = _box_scan(doc, tmp_path)
    s.Display.Placement = FreeCAD.Placement(FreeCAD.Vector(0, 0, -0.05), FreeCAD.Rotation())
    obj = deviation.make_deviation(box, s, tol=(0.3, 0.1), face_tolerances={1: 0.05})
    r = deviation.load_results(obj)
    assert np.allclose(r["distance"][1:], 0.0, atol=1e-9) and abs(r["distance"][0] - 0.25) < 1e-9
    assert obj.Passed
    assert obj.FaceTolerances == ["Face1=0.05"]
    files = deviation.export_report(obj, str(tmp_path / "report"))
    html = (tmp_path / "report" / "report.html").read_text()
    assert "PASS" in html and html.count("data:image/png;base64,") == 4
    assert files["csv"].endswith("points.csv")
    with pytest.raises(OSError, match="already there"):
        deviation.export_report(obj, str(tmp_path / "report"))


def test_pawn_deviation_map(doc):
    step = data_file("scanner_sim_pawn", "PawnTargetv6.step")
    ply = data_file("scanner_sim_pawn", "pawn_ring.ply")
    g = json.loads(data_file("scanner_sim_pawn", "pawn_geometry.json").read_text())
    design = doc.addObject("Part::Feature", "Pawn")
    design.Shape = Part.read(str(step))
    s = scan.make_scan(str(ply), doc, units="mm", display_limit=20000)
    u, _, vt = np.linalg.svd(np.array(g["obj_rotation"]))
    rot = u @ vt
    t = -1000.0 * rot @ np.array(g["obj_translation"])
    m = FreeCAD.Matrix(*rot[0], t[0], *rot[1], t[1], *rot[2], t[2], 0, 0, 0, 1)
    s.Display.Placement = FreeCAD.Placement(m)
    obj = deviation.make_deviation(design, s, tol=0.5, display_limit=20000)
    summary = json.loads(obj.Summary)
    assert summary["no_data"] == 0 and obj.PointCount == 204162
    assert abs(summary["overall"]["p50"] - 0.22) < 0.02
    assert obj.Display.Points.CountPoints == 20000 and obj.Passed


def test_bad_selection_is_an_error(doc, tmp_path):
    box, s, _ = _box_scan(doc, tmp_path)
    with pytest.raises(asbuilt.InvalidInputError, match="not an AsBuilt scan"):
        deviation.make_deviation(box, box)
    empty = doc.addObject("Part::Feature", "Empty")
    with pytest.raises(asbuilt.InvalidInputError, match="has no shape"):
        deviation.make_deviation(empty, s)
    with pytest.raises(asbuilt.InvalidInputError, match="face tolerance"):
        deviation.make_deviation(box, s, face_tolerances=["Face1:0.1"])


def test_sections_as_wires(doc, tmp_path):
    cyl = doc.addObject("Part::Feature", "Cylinder")
    cyl.Shape = Part.makeCylinder(10, 30)
    t = np.linspace(0, 2 * np.pi, 1500, endpoint=False)
    pts = np.vstack([np.column_stack([10.1 * np.cos(t), 10.1 * np.sin(t), np.full_like(t, z)])
                     for z in np.arange(0, 30.01, 0.5)])
    path = tmp_path / "ring.xyz"
    asbuilt.write_cloud(str(path), pts)
    s = scan.make_scan(str(path), doc, units="mm")
    obj = deviation.make_deviation(cyl, s, tol=0.2)
    before = _names(doc)
    group = deviation.make_sections(obj, axis=(0, 0, 1), origin=(0, 0, 5), step=10, count=2, slab=0.3, bin=0.5)
    assert len(group.Group) == 6
    design = [o for o in group.Group if o.Name.endswith("Design")]
    data = json.loads(design[1].SectionData)
    assert data["plane"]["origin"] == [0.0, 0.0, 15.0]
    assert abs(data["as_built_area"]["area"] - np.pi * 10.1 ** 2) < 0.01 * np.pi
    asb = [o for o in group.Group if o.Name.endswith("AsBuilt")][0]
    assert asb.Shape.Wires and abs(asb.Shape.Wires[0].Length - 2 * np.pi * 10.1) < 0.01
    whisk = [o for o in group.Group if o.Name.endswith("Deviation")][0]
    assert len(whisk.Shape.Edges) > 50
    doc.undo()
    assert _names(doc) == before
