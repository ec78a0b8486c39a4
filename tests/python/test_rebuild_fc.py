"""Rebuild as-built in a headless document: the generator's machined block (design as a Part
object) and its scan (an AsBuilt scan placed on it by the truth pose, as Register to design
places it) give one AsBuilt::AsBuiltModel in one undo step: a valid solid with the design's
faces, coloured by fit RMS, the report kept as JSON; it survives save and reopen; the panel
logic runs, applies and adds the Deviation map of the scan against the model; its degree and
faces settings (the faces pre-filled from a selection of design faces) reach the rebuild and the
model, which then has only those faces, and so do per-face mesh and degree settings; failing input leaves the document as it was; the same
works in freecadcmd."""
import colorsys
import json
import shutil
import subprocess
import textwrap

import numpy as np
import pytest

import FreeCAD
import Part

import asbuilt
from asbuilt_fc.objects import rebuild_asbuilt, register, scan
from conftest import REBUILD_CASE as PARAMS, REBUILD_SIGMA as SIGMA, REPO, WB


@pytest.fixture(scope="module")
def machined(tmp_path_factory):
    d = tmp_path_factory.mktemp("machined_fc")
    truth = asbuilt.synth("machined", 7, d, PARAMS)
    return d, np.asarray(truth["scan_pose"], dtype=np.float64).reshape(4, 4)


def _design_and_scan(doc, machined):
    d, pose = machined
    design = doc.addObject("Part::Feature", "Design")
    design.Shape = Part.read(str(d / "design.step"))
    s = scan.make_scan(str(d / "scan.ply"), doc, units="mm")
    s.Display.Placement = register._placement(pose, s.GlobalShift)  # registered
    doc.recompute()
    return design, s


def _state(doc):
    return sorted(o.Name for o in doc.Objects), doc.UndoCount


def _hue(c):
    return colorsys.rgb_to_hsv(*c[:3])[0]


def test_one_coloured_model_in_one_undo_step(doc, machined, tmp_path):
    design, s = _design_and_scan(doc, machined)
    names, undos = _state(doc)
    obj = rebuild_asbuilt.rebuild_as_built(doc, design, s)
    assert sorted(o.Name for o in doc.Objects) == sorted(names + [obj.Name])
    assert doc.UndoCount == undos + 1 and doc.UndoNames[0] == "AsBuilt: rebuild as-built"
    assert rebuild_asbuilt.is_asbuilt_model(obj) and obj.TypeId == "Part::FeaturePython"
    assert obj.Design == design and obj.Scan == s and obj.Mesh == "2x"
    assert list(obj.Degree) == [3, 3] and list(obj.Faces) == [] and json.loads(obj.Params)["faces"] == []
    shape = obj.Shape
    n = len(design.Shape.Faces)
    assert shape.isValid() and len(shape.Faces) == n == 20 and len(shape.Edges) == len(design.Shape.Edges)
    assert len(shape.Solids) == 1 and shape.Solids[0].isClosed()
    assert obj.Faithful and obj.Valid and obj.FacesOut == obj.FacesDesign == n and obj.EdgesOut == obj.EdgesDesign
    report = json.loads(obj.Report)
    assert report["faithful"] and len(report["faces"]) == n
    assert obj.MaxGap == report["max_gap"] < 0.5 * SIGMA
    assert obj.ModelingError == report["modeling_error"]["model_to_scan"]["max"] > 0
    assert 0.6 * SIGMA < obj.ScanToModelRms < 1.5 * SIGMA
    assert obj.Flagged == [f"Face{f['face'] + 1}: {f['flag']}" for f in report["faces"] if f["flag"]]
    # Colours: one per face, by fit RMS from blue (the best face) to red (the worst); grey
    # where a face has no points.
    faces = sorted(report["faces"], key=lambda f: f["face"])
    colors = obj.FaceColors
    assert len(colors) == n and list(obj.FaceRms) == [f["residual_rms"] for f in faces]
    with_data = [f for f in faces if f["points"] > 0]
    best = min(with_data, key=lambda f: f["residual_rms"])
    worst = max(with_data, key=lambda f: f["residual_rms"])
    assert obj.ColorMin == best["residual_rms"] < obj.ColorMax == worst["residual_rms"]
    assert colors[best["face"]][:3] == pytest.approx((0, 0, 1)) and colors[worst["face"]][:3] == pytest.approx((1, 0, 0))
    for f in faces:
        if f["points"] == 0:
            assert colors[f["face"]][:3] == pytest.approx(rebuild_asbuilt.NO_DATA_COLOR)
    by_rms = sorted(with_data, key=lambda f: f["residual_rms"])
    hues = [_hue(colors[f["face"]]) for f in by_rms]
    assert hues == sorted(hues, reverse=True)  # blue (2/3) → red (0) as the RMS grows
    # Model vs design: the model's departure from the design is the deformation (< 0.5 mm).
    mvd = json.loads(obj.ModelVsDesign)
    assert len(mvd["faces"]) == n and 0.1 < mvd["overall"]["max"] < 0.8
    # Another colour range recolours the faces: the worst face is no longer red.
    obj.ColorMax = 10 * worst["residual_rms"]
    assert _hue(obj.FaceColors[worst["face"]]) > 0.3
    obj.ColorMax = worst["residual_rms"]
    # It survives save and reopen.
    path = str(tmp_path / "asbuilt.FCStd")
    doc.saveAs(path)
    obj_name, design_name = obj.Name, design.Name
    FreeCAD.closeDocument(doc.Name)
    doc2 = FreeCAD.openDocument(path)
    try:
        o2 = doc2.getObject(obj_name)
        assert rebuild_asbuilt.is_asbuilt_model(o2) and o2.Shape.isValid() and len(o2.Shape.Faces) == n
        assert json.loads(o2.Report)["faithful"] and o2.Design.Name == design_name
        assert np.allclose(o2.FaceColors, colors, atol=1 / 255)  # saved as 8 bits a channel
        doc2.recompute()
        assert o2.isValid() and len(o2.Shape.Faces) == n
    finally:
        FreeCAD.closeDocument(doc2.Name)


def test_undo_removes_the_model(doc, machined):
    design, s = _design_and_scan(doc, machined)
    names, undos = _state(doc)
    obj = rebuild_asbuilt.rebuild_as_built(doc, design, s, mesh=1.5)
    assert obj.Mesh == "1.5" and json.loads(obj.Report)["mesh"] == pytest.approx(1.5)
    name = obj.Name
    doc.undo()
    assert _state(doc) == (names, undos) and doc.getObject(name) is None


def test_failing_input_changes_nothing(doc, machined):
    design, s = _design_and_scan(doc, machined)
    good = s.Display.Placement
    names, undos = _state(doc)
    # Not registered: the scan 500 mm off the design.
    s.Display.Placement = FreeCAD.Placement(FreeCAD.Vector(500, 0, 0), FreeCAD.Rotation()).multiply(good)
    with pytest.raises(asbuilt.InvalidInputError, match="registered"):
        rebuild_asbuilt.rebuild_as_built(doc, design, s)
    s.Display.Placement = good
    with pytest.raises(asbuilt.InvalidInputError, match="mesh"):
        rebuild_asbuilt.rebuild_as_built(doc, design, s, mesh="-1x")
    with pytest.raises(asbuilt.InvalidInputError, match="points_per_control"):
        rebuild_asbuilt.rebuild_as_built(doc, design, s, points_per_control=0)
    with pytest.raises(asbuilt.InvalidInputError, match="not an AsBuilt scan"):
        rebuild_asbuilt.rebuild_as_built(doc, design, design)
    progress = asbuilt.Progress()
    progress.cancel()
    with pytest.raises(asbuilt.CancelledError):
        rebuild_asbuilt.rebuild_as_built(doc, design, s, progress=progress)
    assert _state(doc) == (names, undos)
    empty = doc.addObject("Part::Feature", "Empty")
    names, undos = _state(doc)
    with pytest.raises(asbuilt.InvalidInputError, match="no shape"):
        rebuild_asbuilt.rebuild_as_built(doc, empty, s)
    assert _state(doc) == (names, undos)


def test_panel_runs_applies_and_maps_the_scan_against_the_model(doc, machined):
    from asbuilt_fc.taskpanels.rebuild_asbuilt import RebuildAsBuilt

    design, s = _design_and_scan(doc, machined)
    names, undos = _state(doc)
    panel = RebuildAsBuilt(design, s)
    panel.settings.update(mesh=1.5, mesh_unit="mm")
    assert panel.kwargs()["mesh"] == 1.5 and not panel.fresh()
    r = panel.run()
    assert _state(doc) == (names, undos)  # a run changes nothing
    assert panel.fresh() and panel.headline().startswith("FAITHFUL")
    rows = panel.face_rows()
    assert [row[0] for row in rows] == [f"Face{i + 1}" for i in range(20)]
    assert [row[1] for row in rows] == [f["points"] for f in sorted(r["report"]["faces"], key=lambda f: f["face"])]
    assert all(row[5] is not None and row[5] < 0.8 for row in rows)  # model vs design max per face
    summary = dict(panel.summary_rows())
    assert summary["Valid (BRepCheck)"] == "yes" and summary["Faces / edges"] == "20 / 46 (design 20 / 46)"
    assert summary["Max gap between faces"].endswith(" mm")
    panel.settings["mesh_unit"] = "spacings"
    assert not panel.fresh()
    panel.settings["mesh_unit"] = "mm"
    assert panel.fresh()
    with pytest.raises(asbuilt.InvalidInputError, match="surface_tolerance"):
        panel.settings["surface_tolerance"] = 0
        panel.kwargs()
    panel.settings["surface_tolerance"] = 1e-4
    model = panel.apply()  # the kept result: no second run
    assert panel.applied() is model and model.Mesh == "1.5"
    assert doc.UndoCount == undos + 1 and len(doc.Objects) == len(names) + 1
    assert "rebuild_as_built(App.ActiveDocument" in panel.script()
    dev = panel.deviation_map(panel.deviation_compute(panel.deviation_inputs()))
    assert dev.Design == model and dev.Scan == s and dev.PointCount == len(scan.load_cloud(s)["points"])
    # The map measures the scan within the band the model was fitted from (measured from the data).
    band = r["report"]["band"]
    assert band["from_data"] and dev.MaxDistance == model.MaxDistance == max(band["hi"], -band["lo"])
    assert "from the data" in model.Band
    stats = json.loads(dev.Summary)
    # The scan against the model, over the points within 1 mm: the noise, as the report's own
    # scan → model figure says.
    s2m = json.loads(model.Report)["modeling_error"]["scan_to_model"]
    assert stats["overall"]["rms"] == pytest.approx(s2m["rms"], rel=0.05) and abs(stats["overall"]["p50"]) < 0.01
    assert doc.UndoNames[0] == "AsBuilt: deviation map"
    doc.undo()
    doc.undo()
    assert _state(doc) == (names, undos) and panel.applied() is None


class _Picked:
    """An item of ``FreeCADGui.Selection.getSelectionEx()``: an object and its sub-elements."""

    def __init__(self, obj, subs):
        self.Object, self.SubElementNames = obj, tuple(subs)


def test_panel_degree_and_faces_from_the_selection(doc, machined):
    from asbuilt_fc.taskpanels.rebuild_asbuilt import RebuildAsBuilt, faces_from_selection

    design, s = _design_and_scan(doc, machined)
    # Faces picked on the design pre-fill the setting (its edges and other objects' faces not).
    picked = [_Picked(design, ["Face5", "Edge3"]), _Picked(s, ["Face1"]), _Picked(design, ["Face2", "Face5"])]
    assert faces_from_selection(picked, design) == "Face2, Face5"
    assert faces_from_selection([_Picked(design, [])], design) == ""
    names, undos = _state(doc)
    panel = RebuildAsBuilt(design, s, faces=faces_from_selection(picked, design))
    assert panel.settings["faces"] == "Face2, Face5" and panel.settings["degree"] == 3
    panel.settings["degree"] = 4
    assert panel.kwargs()["degree"] == 4 and panel.kwargs()["faces"] == [1, 4]
    for bad in ("Side3", "Face21", "Face0"):
        with pytest.raises(asbuilt.InvalidInputError, match="faces"):
            panel.settings["faces"] = bad
            panel.kwargs()
    with pytest.raises(asbuilt.InvalidInputError, match="degree"):
        panel.settings.update(faces="Face2, Face5", degree=10)
        panel.kwargs()
    panel.settings["degree"] = 4
    r = panel.run()
    assert _state(doc) == (names, undos)
    rep = r["report"]
    assert [f["face"] for f in rep["faces"]] == [1, 4] and [f["degree"] for f in rep["faces"]] == [[4, 4]] * 2
    assert r["params"]["faces"] == [1, 4] and r["params"]["degree"] == [4, 4]
    assert panel.headline().startswith("FAITHFUL") and "2 selected" in panel.headline()
    summary = dict(panel.summary_rows())
    assert summary["Faces rebuilt"] == "Face2, Face5 (2 of 20; 18 kept from the design)" and summary["B-spline degree (u, v)"] == "(4, 4)"
    rows = panel.face_rows()
    # The design's names of the faces, and model vs design measured on each of them.
    assert [row[0] for row in rows] == ["Face2", "Face5"] and all(row[5] is not None for row in rows)
    model = panel.apply()
    assert doc.UndoCount == undos + 1 and doc.UndoNames[0] == "AsBuilt: rebuild as-built"
    assert len(doc.Objects) == len(names) + 1
    shape = model.Shape
    assert shape.isValid() and len(shape.Faces) == 2 and not shape.Solids
    assert {(f.Surface.UDegree, f.Surface.VDegree) for f in shape.Faces} == {(4, 4)}
    assert list(model.Degree) == [4, 4] and list(model.Faces) == ["Face2", "Face5"]
    assert json.loads(model.Params)["faces"] == [1, 4] and model.Mesh == "2x"
    assert model.Faithful and model.FacesOut == 2 and model.FacesDesign == 20
    # Per model face: its FaceK lies over the design face it rebuilt.
    for k, i in enumerate([1, 4]):
        assert shape.Faces[k].CenterOfMass.distanceToPoint(design.Shape.Faces[i].CenterOfMass) < 1.0
    by_face = {f["face"]: f for f in rep["faces"]}
    assert list(model.FaceRms) == [by_face[1]["residual_rms"], by_face[4]["residual_rms"]]
    assert len(model.FaceColors) == 2
    assert model.FaceColors[1][:3] == pytest.approx(panel.face_color(4))
    assert panel.sub_element(4) == (model, "Face2") and panel.sub_element(0) == (design, "Face1")
    assert "faces=[1, 4]" in panel.script() and "degree=4" in panel.script()
    doc.undo()
    assert _state(doc) == (names, undos)


def test_panel_face_settings_reach_the_faces(doc, machined):
    from asbuilt_fc.taskpanels.rebuild_asbuilt import RebuildAsBuilt

    design, s = _design_and_scan(doc, machined)
    names, undos = _state(doc)
    panel = RebuildAsBuilt(design, s, faces="Face2, Face5")
    # As editing a face's Degree or Mesh cell does it: one face at a time, in face order.
    panel.set_override(4, degree=5)
    assert panel.settings["overrides"] == "Face5 degree=5"
    panel.set_override(1, mesh="1x")
    panel.set_override(1, degree="3,4")
    assert panel.settings["overrides"] == "Face2 mesh=1x degree=3,4; Face5 degree=5"
    panel.set_override(1, degree="")
    assert panel.settings["overrides"] == "Face2 mesh=1x; Face5 degree=5"
    # A face not rebuilt, one not in the design, a bad value: an error, the setting as it was.
    for face, kwargs, says in [(0, {"degree": 5}, "Face1 is not among the faces rebuilt"),
                               (40, {"mesh": 1.0}, "Face41 is not in the design"),
                               (1, {"degree": 12}, "degree"), (1, {"mesh": "fine"}, "mesh")]:
        with pytest.raises(asbuilt.InvalidInputError, match=says):
            panel.set_override(face, **kwargs)
        assert panel.settings["overrides"] == "Face2 mesh=1x; Face5 degree=5"
    for bad, says in [("Face2 tol=1", "tol=1"), ("Face2", "mesh=M and/or degree=D"), ("Face2 mesh=1; Face2 degree=4", "twice")]:
        panel.settings["overrides"] = bad
        with pytest.raises(asbuilt.InvalidInputError, match=says):
            panel.kwargs()
    panel.settings["overrides"] = "Face2 mesh=1x; Face5 degree=5"
    r = panel.run()
    assert _state(doc) == (names, undos)
    rep = r["report"]
    assert [f["degree"] for f in rep["faces"]] == [[3, 3], [5, 5]]
    assert rep["faces"][0]["mesh"] == pytest.approx(rep["spacing"]) and rep["faces"][1]["mesh"] == pytest.approx(rep["mesh"])
    rows = panel.face_rows()
    assert [(row[0], row[8], row[9]) for row in rows] == [("Face2", (3, 3), "mesh=1x"), ("Face5", (5, 5), "degree=5")]
    model = panel.apply()
    assert list(model.Overrides) == ["Face2 mesh=1x", "Face5 degree=5"]
    assert [(f.Surface.UDegree, f.Surface.VDegree) for f in model.Shape.Faces] == [(3, 3), (5, 5)]
    assert "overrides={'Face2': {'mesh': '1x'}, 'Face5': {'degree': 5}}" in panel.script()
    doc.undo()
    assert _state(doc) == (names, undos)


SCRIPT = textwrap.dedent(
    """
    import json, sys, traceback
    sys.path.insert(0, {wb!r})
    out = {{}}
    try:
        import FreeCAD, Part
        import numpy as np
        from asbuilt_fc.objects import rebuild_asbuilt, register, scan
        doc = FreeCAD.newDocument("cmd")
        doc.UndoMode = 1
        design = doc.addObject("Part::Feature", "Design")
        design.Shape = Part.read({step!r})
        s = scan.make_scan({ply!r}, doc, units="mm")
        s.Display.Placement = register._placement(np.array({pose!r}).reshape(4, 4), s.GlobalShift)
        doc.recompute()
        n = len(doc.Objects)
        obj = rebuild_asbuilt.rebuild_as_built(doc, design, s)
        out["new"] = len(doc.Objects) - n
        out["faces"] = len(obj.Shape.Faces)
        out["valid"] = obj.Shape.isValid()
        out["faithful"] = json.loads(obj.Report)["faithful"]
        out["colors"] = len(obj.FaceColors)
        out["undo"] = doc.UndoNames[0]
        out["gui"] = FreeCAD.GuiUp
        out["ok"] = True
    except BaseException:
        out["traceback"] = traceback.format_exc()
    with open({marker!r}, "w") as f:
        json.dump(out, f)
    """
)


def test_rebuild_as_built_in_freecadcmd(machined, tmp_path):
    exe = shutil.which("freecadcmd") or shutil.which("FreeCADCmd")
    if exe is None:
        pytest.skip("freecadcmd not installed")
    d, pose = machined
    marker = tmp_path / "marker.json"
    script = tmp_path / "rebuild.py"
    script.write_text(SCRIPT.format(wb=str(WB), step=str(d / "design.step"), ply=str(d / "scan.ply"),
                                    pose=[float(v) for v in pose.reshape(-1)], marker=str(marker)))
    proc = subprocess.run([exe, str(script)], capture_output=True, text=True, timeout=180, cwd=str(REPO))
    assert marker.exists(), f"no marker: freecadcmd said\n{proc.stdout}\n{proc.stderr}"
    out = json.loads(marker.read_text())
    assert out.get("ok"), out.get("traceback")
    assert out["new"] == 1 and out["faces"] == out["colors"] == 20 and out["valid"] and out["faithful"]
    assert out["undo"] == "AsBuilt: rebuild as-built" and not out["gui"]


def test_panel_preselects_the_faces_the_scan_covers(doc, machined):
    """Issue 19 item 4: the panel preselects the faces the segmentation gives enough points
    and says how many are left out; a run of some faces lists the others as left out (with the
    points the segmentation gave them), kept from the design and flagged on the model; faces
    selected by the user are kept as they are."""
    import numpy as np

    from asbuilt_fc.objects import rebuild_asbuilt as model_obj
    from asbuilt_fc.taskpanels.rebuild_asbuilt import MIN_FACE_POINTS, RebuildAsBuilt, coverage_compute

    design, s = _design_and_scan(doc, machined)
    panel = RebuildAsBuilt(design, s)
    cov, band = coverage_compute(panel.inputs)
    n = len(design.Shape.Faces)
    assert sorted(f["face"] for f in cov) == list(range(n))
    assert band["from_data"] and band["lo"] < 0 < band["hi"]
    panel.set_coverage(cov, band)
    want = sorted(f["face"] for f in cov if f["points"] >= MIN_FACE_POINTS and not f["flagged"])
    assert want and panel.preselected
    text = panel.coverage_text()
    if len(want) < n:
        assert panel.face_ids() == want
        assert f"covers {len(want)} of the design's {n} faces" in text and "preselected" in text
        assert f"{n - len(want)} face" in text and "left out" in text and "kept from the design" in text
    else:  # every face covered: the setting stays "every face"
        assert panel.face_ids() == [] and text.startswith(f"The scan covers all {n} faces of the design: every face is rebuilt.")
    assert "Distance band: " in text and "from the data" in text
    # The scan's points on one face only: that face is preselected, the others left out.
    one = RebuildAsBuilt(design, s)
    one.set_coverage([dict(f, points=f["points"] if f["face"] == want[0] else 0, flagged=f["face"] != want[0])
                      for f in cov])
    assert one.face_ids() == [want[0]]
    assert f"{n - 1} faces left out" in one.coverage_text() and "kept from the design" in one.coverage_text()
    # A run of every face that came out invalid points to the covered face; a valid one does not.
    one.result = {"report": {"check": {"valid": False}, "design": {"faces": n}}, "params": {"faces": []}}
    assert one.coverage_hint().startswith(f"The scan covers Face{want[0] + 1} only: put it in Faces")
    one.result["report"]["check"]["valid"] = True
    assert one.coverage_hint() == ""
    # Two of the covered faces only (as a user would narrow it): the others are left out.
    panel.settings["faces"] = f"Face{want[0] + 1}, Face{want[1] + 1}"
    r = panel.run()
    left = r["left_out"]
    assert sorted(f["face"] for f in left) == sorted(set(range(n)) - set(want[:2]))
    counts = np.bincount(r["face"][r["face"] >= 0], minlength=n)
    assert all(f["points"] == counts[f["face"]] for f in left)
    obj = panel.apply()
    assert obj.Valid and obj.FacesOut == 2
    kept = [t for t in obj.Flagged if "kept from the design" in t]
    assert len(kept) == n - 2 and kept[0] == model_obj.left_out_text(left[0])
    # Faces picked by the user stay as picked.
    picked = RebuildAsBuilt(design, s, faces="Face1")
    picked.set_coverage(cov)
    assert picked.face_ids() == [0] and not picked.preselected
