"""The workbench's document objects headless: import scan, rebuild, undo, save/reopen."""
import json
import os

import numpy as np
import pytest

import FreeCAD
import Part

import asbuilt
from asbuilt_fc import importers
from conftest import mesh_volume
from asbuilt_fc.objects import rebuild, scan


def _names(doc):
    return sorted(o.Name for o in doc.Objects)


def _reopen(doc, tmp_path, name):
    path = str(tmp_path / name)
    doc.saveAs(path)
    FreeCAD.closeDocument(doc.Name)
    return FreeCAD.openDocument(path)


def test_import_ascii_ply(doc, bunny_ply):
    obj = importers.insert(str(bunny_ply), doc.Name)
    assert scan.is_scan(obj)
    assert obj.PointCount == 40256 == obj.Display.Points.CountPoints == obj.DisplayedPoints
    assert obj.Display.TypeId.startswith("Points::Feature")
    assert obj.isValid() and obj.Display.isValid()
    assert os.path.isfile(obj.Cloud)


def test_import_binary_ply_keeps_f64(doc, pawn_ply):
    obj = scan.make_scan(str(pawn_ply), doc, units="mm")
    assert obj.PointCount == 204162 == obj.Display.Points.CountPoints
    full = scan.load_cloud(obj)
    ref = asbuilt.read_cloud(pawn_ply, units="mm")
    assert np.array_equal(full["points"], ref["points"])


def test_import_decimates_display(doc, pawn_ply):
    obj = scan.make_scan(str(pawn_ply), doc, units="mm", display_limit=10000)
    assert obj.PointCount == 204162
    assert obj.DisplayedPoints == obj.Display.Points.CountPoints == 10000
    assert len(scan.load_cloud(obj)["points"]) == 204162


def test_import_csv_with_shift_and_colors(doc, tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1000, size=(500, 3)) + np.array([6.0e8, 5.0e9, 0.0])
    colors = rng.integers(0, 256, size=(500, 3), dtype=np.uint8)
    src = tmp_path / "survey.ply"
    asbuilt.write_cloud(src, pts, colors=colors)
    obj = scan.make_scan(str(src), doc, units="mm")
    shift = obj.GlobalShift
    assert shift.Length > 0
    assert obj.Display.Placement.Base == shift
    full = scan.load_cloud(obj)
    assert np.array_equal(full["points"] + np.array(full["shift"]), pts)
    assert np.array_equal(full["colors"], colors)
    assert len(obj.Display.Color) == 500
    # Display: float32 of small shifted values plus the shift in the Placement; in global
    # coordinates within a micrometre, not the hundreds of mm float32 loses on the raw values.
    disp = np.array([[p.x, p.y, p.z] for p in obj.Display.Points.Points])  # Placement applied
    assert np.abs(disp - pts).max() < 1e-3
    csv = tmp_path / "small.csv"
    csv.write_text("x,y,z\n0,0,0\n1,0,0\n0,1,0\n0,0,1\n")
    obj2 = importers.insert(str(csv), doc.Name)
    assert obj2.PointCount == 4


def test_import_undo_restores(doc, bunny_ply):
    before = _names(doc)
    scan.make_scan(str(bunny_ply), doc, units="m")
    assert len(doc.Objects) == len(before) + 2
    assert doc.UndoNames[0] == "AsBuilt: import scan"
    doc.undo()
    assert _names(doc) == before
    doc.redo()
    assert len(doc.Objects) == len(before) + 2


def test_import_errors_leave_document_unchanged(doc, tmp_path):
    before = _names(doc)
    with pytest.raises(FileNotFoundError):
        scan.make_scan(str(tmp_path / "nope.ply"), doc)
    with pytest.raises(OSError):
        importers.insert(str(tmp_path), doc.Name)
    bad = tmp_path / "bad.xyz"
    bad.write_text("1 2 3\n4 five 6\n")
    with pytest.raises(asbuilt.InvalidInputError):
        importers.insert(str(bad), doc.Name)
    assert _names(doc) == before and doc.UndoCount == 0


def test_scan_save_reopen(doc, tmp_path, bunny_ply):
    obj = scan.make_scan(str(bunny_ply), doc, units="m")
    ref = scan.load_cloud(obj)
    name = obj.Name
    doc2 = _reopen(doc, tmp_path, "scan.FCStd")
    try:
        o = doc2.getObject(name)
        assert scan.is_scan(o) and o.PointCount == 40256
        assert o.Display.Points.CountPoints == 40256
        o.touch()
        doc2.recompute()
        assert o.isValid()
        again = scan.load_cloud(o)
        assert np.array_equal(again["points"], ref["points"])
    finally:
        FreeCAD.closeDocument(doc2.Name)


def _screw(doc, screw_step):
    src = doc.addObject("Part::Feature", "Screw")
    src.Shape = Part.read(str(screw_step))
    doc.recompute()
    return src


def test_rebuild_screw(doc, screw_step):
    src = _screw(doc, screw_step)
    before = len(doc.Objects)
    obj = rebuild.make_rebuild(src)
    assert rebuild.is_rebuild(obj)
    assert obj.isValid() and obj.Shape.isValid()
    assert len(obj.Shape.Faces) == len(src.Shape.Faces) == 10
    assert mesh_volume(obj.Shape) == pytest.approx(mesh_volume(src.Shape), rel=1e-4)
    assert obj.FacesIn == obj.FacesOut == 10
    assert obj.Valid and obj.Closed
    assert '"faces_in": 10' in obj.Report
    assert doc.UndoNames[0] == "AsBuilt: rebuild"
    doc.undo()
    assert len(doc.Objects) == before
    doc.redo()
    assert len(doc.Objects) == before + 1


def test_rebuild_save_reopen_recompute(doc, tmp_path, screw_step):
    src = _screw(doc, screw_step)
    obj = rebuild.make_rebuild(src)
    name, src_name, vol, report = obj.Name, src.Name, obj.Shape.Volume, obj.Report
    doc2 = _reopen(doc, tmp_path, "rebuild.FCStd")
    try:
        o = doc2.getObject(name)
        assert rebuild.is_rebuild(o) and o.Source.Name == src_name
        assert len(o.Shape.Faces) == 10
        o.touch()
        doc2.recompute()
        assert o.isValid() and len(o.Shape.Faces) == 10
        assert o.Shape.Volume == pytest.approx(vol, rel=1e-12)
        # Same report: counts and flags exactly, deviations to 1e-9 mm (the source shape comes
        # back from the file with last-digit differences; wall times in "seconds" differ).
        new, old = json.loads(o.Report), json.loads(report)
        new.pop("seconds"), old.pop("seconds")
        assert new.keys() == old.keys()
        for k in old:
            if isinstance(old[k], float):
                assert new[k] == pytest.approx(old[k], abs=1e-9), k
            else:
                assert new[k] == old[k], k
    finally:
        FreeCAD.closeDocument(doc2.Name)


def test_rebuild_errors_and_cancel_leave_document_unchanged(doc, screw_step):
    empty = doc.addObject("Part::Feature", "Empty")
    doc.recompute()
    src = _screw(doc, screw_step)
    before, undos = _names(doc), doc.UndoCount
    with pytest.raises(asbuilt.InvalidInputError):
        rebuild.make_rebuild(empty)
    p = asbuilt.Progress()
    p.cancel()
    rebuild._cache.clear()
    with pytest.raises(asbuilt.CancelledError):
        rebuild.make_rebuild(src, progress=p)
    assert _names(doc) == before and doc.UndoCount == undos


def test_rebuild_broken_source_reports_error(doc, screw_step):
    """A recompute whose source lost its shape marks the object invalid with a message."""
    src = _screw(doc, screw_step)
    obj = rebuild.make_rebuild(src)
    src.Shape = Part.Shape()
    doc.recompute()
    assert "Invalid" in obj.State
    assert "no shape" in obj.getStatusString()


def test_init_registers_import_types(bunny_ply):
    from conftest import WB

    if "asbuilt_fc.importers" not in FreeCAD.getImportType("ply"):
        exec((WB / "Init.py").read_text(), {"__name__": "Init"})  # workbench not linked in Mod
    for ext in ("e57", "ply", "pcd", "las", "laz", "ptx", "pts", "xyz", "csv", "txt", "asc"):
        assert "asbuilt_fc.importers" in FreeCAD.getImportType(ext), ext
    d = importers.open(str(bunny_ply))
    try:
        assert d.Name == "bun000"
        scans = [o for o in d.Objects if scan.is_scan(o)]
        assert len(scans) == 1 and scans[0].PointCount == 40256
    finally:
        FreeCAD.closeDocument(d.Name)


def test_import_intensity_as_grey_values(doc, tmp_path):
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 100, size=(300, 3))
    inten = rng.uniform(0, 4000, size=300).astype(np.float32)
    src = tmp_path / "lidar.ply"
    asbuilt.write_cloud(src, pts, intensity=inten)
    obj = scan.make_scan(str(src), doc, units="mm")
    grey = np.array(obj.Display.Intensity)
    assert len(grey) == 300 and grey.min() >= 0.0 and grey.max() <= 1.0
    # Grey values follow the intensity order; the full-precision cloud keeps the raw values.
    assert np.corrcoef(grey, inten)[0, 1] > 0.99
    assert np.array_equal(scan.load_cloud(obj)["intensity"], inten)


def test_multi_station_e57_becomes_a_group_of_scans(doc, tmp_path):
    from conftest import data_file

    src = data_file("e57", "PDAL_A_B.e57")
    before = _names(doc)
    group = importers.insert(str(src), doc.Name)
    assert group.TypeId == "App::DocumentObjectGroup" and group.Label == "PDAL_A_B"
    scans = [o for o in group.Group if scan.is_scan(o)]
    assert [s.PointCount for s in scans] == [2, 4]
    assert [s.Stations for s in scans] == [["B2 - Cloud: 2 points"], ["A4 - Cloud: 4 points"]]
    for s in scans:
        assert s.Display.TypeId.startswith("Points::Feature")
        assert s.Display.Points.CountPoints == s.PointCount
        full = scan.load_cloud(s)
        assert full["colors"] is not None and full["intensity"] is not None
        assert [st["name"] for st in full["stations"]] == [s.Stations[0].split(":")[0]]
    # The station clouds together are the file's cloud, value for value.
    whole = asbuilt.read_cloud(str(src))
    got = np.vstack([scan.load_cloud(s)["points"] for s in scans])
    assert np.array_equal(got, whole["points"])
    # One undo step removes the group, both scans and their displays.
    doc.undo()
    assert _names(doc) == before
    doc.redo()
    assert len([o for o in doc.Objects if scan.is_scan(o)]) == 2
    # Saved and reopened, the stations are still there.
    d2 = _reopen(doc, tmp_path, "stations.FCStd")
    try:
        scans = sorted((o for o in d2.Objects if scan.is_scan(o)), key=lambda o: o.PointCount)
        assert [s.PointCount for s in scans] == [2, 4]
        assert scan.load_cloud(scans[1])["stations"][0]["name"] == "A4 - Cloud"
    finally:
        FreeCAD.closeDocument(d2.Name)


@pytest.mark.parametrize("rel,count", [
    (("e57", "pumpAVisualReferenceImage.e57"), 155201),
    (("pcl", "milk_color.pcd"), None),
    (("las", "autzen_trim.laz"), None),
    (("ptx_pts", "1.2-with-color.ptx"), None),
    (("ptx_pts", "bunny_8.pts"), None),
])
def test_every_scanner_format_imports(doc, rel, count):
    from conftest import data_file

    src = data_file(*rel)
    expect = asbuilt.read_cloud(str(src))
    n = len(expect["points"]) if count is None else count
    obj = importers.insert(str(src), doc.Name)
    scans = [o for o in obj.Group if scan.is_scan(o)] if obj.TypeId == "App::DocumentObjectGroup" else [obj]
    assert sum(s.PointCount for s in scans) == n == len(expect["points"])
    assert all(s.isValid() and s.Display.isValid() for s in scans)
