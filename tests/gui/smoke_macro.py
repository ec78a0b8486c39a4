"""GUI smoke test, run as `xvfb-run -a freecad smoke_macro.py` with ASBUILT_SMOKE_OUT=<dir>.

Activates the AsBuilt workbench, imports a scan and rebuilds a STEP part through the workbench
commands, saves a screenshot of the 3D view and writes result.json; then quits FreeCAD.
"""
import json
import os
import sys
import time
import traceback

import FreeCAD
import FreeCADGui

OUT = os.environ["ASBUILT_SMOKE_OUT"]
SCAN = os.environ["ASBUILT_SMOKE_SCAN"]
STEP = os.environ["ASBUILT_SMOKE_STEP"]
WB_DIR = os.environ.get("ASBUILT_SMOKE_WB")
result = {"ok": False}


def main():
    from PySide import QtCore, QtGui

    if WB_DIR and WB_DIR not in sys.path:
        sys.path.insert(0, WB_DIR)
    if "AsBuiltWorkbench" not in FreeCADGui.listWorkbenches():
        # Not linked into the user Mod folder: load the GUI init from the checkout.
        exec(open(os.path.join(WB_DIR, "InitGui.py")).read(), {"__name__": "InitGui"})
    FreeCADGui.activateWorkbench("AsBuiltWorkbench")
    result["workbench"] = FreeCADGui.activeWorkbench().name()
    # Message boxes would block an unattended run: fail instead.
    from asbuilt_fc.commands import worker

    def fail_box(title, err):
        raise RuntimeError(f"{title}: {err}")

    worker.show_error = fail_box

    doc = FreeCAD.newDocument("Smoke")
    doc.UndoMode = 1
    import Part

    src = doc.addObject("Part::Feature", "Part")
    src.Shape = Part.read(STEP)
    doc.recompute()
    FreeCADGui.Selection.clearSelection()
    FreeCADGui.Selection.addSelection(src)
    result["rebuild_active"] = bool(FreeCADGui.Command.get("AsBuilt_Rebuild").isActive()) \
        if hasattr(FreeCADGui, "Command") else None
    FreeCADGui.runCommand("AsBuilt_Rebuild")
    rebuilt = [o for o in doc.Objects if getattr(getattr(o, "Proxy", None), "Type", "") == "AsBuilt::Rebuild"]
    result["rebuilt"] = len(rebuilt)
    result["rebuilt_faces"] = len(rebuilt[0].Shape.Faces) if rebuilt else 0
    result["source_faces"] = len(src.Shape.Faces)
    result["valid"] = bool(rebuilt and rebuilt[0].Shape.isValid())

    from asbuilt_fc.commands.import_scan import CommandImportScan

    scan = CommandImportScan().run(SCAN, units="mm")
    result["scan_points"] = scan.PointCount if scan else 0
    result["undo_names"] = list(doc.UndoNames)

    # A cancelled rebuild leaves the document as it was (a fresh source: no cached result).
    import asbuilt

    box = doc.addObject("Part::Box", "Box")
    doc.recompute()
    before, undos = sorted(o.Name for o in doc.Objects), doc.UndoCount
    real_progress = asbuilt.Progress

    def cancelled_progress():
        p = real_progress()
        p.cancel()
        return p

    asbuilt.Progress = cancelled_progress
    try:
        FreeCADGui.Selection.clearSelection()
        FreeCADGui.Selection.addSelection(box)
        FreeCADGui.runCommand("AsBuilt_Rebuild")
    finally:
        asbuilt.Progress = real_progress
    result["cancel_unchanged"] = (sorted(o.Name for o in doc.Objects) == before and doc.UndoCount == undos)
    doc.removeObject(box.Name)

    # Put the scan next to the part so both show in one picture.
    if scan is not None and rebuilt:
        bb = rebuilt[0].Shape.BoundBox
        sb = scan.Display.Points.BoundBox
        scan.Display.Placement.Base = FreeCAD.Vector(bb.XMax - sb.XMin + bb.XLength * 0.2,
                                                     bb.Center.y - sb.Center.y, bb.Center.z - sb.Center.z)
    view = FreeCADGui.activeDocument().activeView()
    view.viewIsometric()
    view.fitAll()
    for _ in range(5):
        QtGui.QApplication.processEvents()
    png = os.path.join(OUT, "smoke.png")
    view.saveImage(png, 800, 600, "White")
    result["png"] = png
    deviation_map()
    clean_and_normals()
    rebuild_as_built()
    result["ok"] = True


def deviation_map():
    """The Deviation map command on the real pawn: coloured scan, legend, task panel."""
    import numpy as np
    from PySide import QtGui
    import Part

    from asbuilt_fc.commands.deviation import CommandDeviation, TaskDeviation
    from asbuilt_fc.objects import scan as scan_obj

    doc = FreeCAD.newDocument("Dev")
    doc.UndoMode = 1
    design = doc.addObject("Part::Feature", "Pawn")
    design.Shape = Part.read(os.environ["ASBUILT_SMOKE_PAWN_STEP"])
    s = scan_obj.make_scan(SCAN, doc, units="mm")
    g = json.load(open(os.environ["ASBUILT_SMOKE_PAWN_POSE"]))
    u, _, vt = np.linalg.svd(np.array(g["obj_rotation"]))
    rot = u @ vt
    t = -1000.0 * rot @ np.array(g["obj_translation"])
    s.Display.Placement = FreeCAD.Placement(FreeCAD.Matrix(*rot[0], t[0], *rot[1], t[1], *rot[2], t[2], 0, 0, 0, 1))
    doc.recompute()
    FreeCADGui.Selection.clearSelection()
    FreeCADGui.Selection.addSelection(design)
    FreeCADGui.Selection.addSelection(s)
    result["deviation_active"] = bool(FreeCADGui.Command.get("AsBuilt_Deviation").isActive()) \
        if hasattr(FreeCADGui, "Command") else None
    obj = CommandDeviation().run(design, s, tol=0.1)
    result["deviation_points"] = obj.PointCount if obj else 0
    result["deviation_passed"] = bool(obj.Passed) if obj else None
    result["undo_names_dev"] = list(doc.UndoNames)
    panel = TaskDeviation(obj)
    FreeCADGui.Control.showDialog(panel)
    result["panel_rows"] = panel.table.rowCount()
    panel.table.selectRow(0)
    sel = FreeCADGui.Selection.getSelectionEx()
    result["row_selects_face"] = [x.SubElementNames for x in sel if x.Object == design]
    panel.sec_origin.setText("0, 0, 4")
    panel.sec_step.setText("2")
    panel.sec_count.setText("3")
    panel.sec_slab.setText("0.3")
    group = panel.on_sections()
    result["section_objects"] = len(group.Group) if group else 0
    view = FreeCADGui.activeDocument().activeView()
    view.viewIsometric()
    view.fitAll()
    for _ in range(5):
        QtGui.QApplication.processEvents()
    png = os.path.join(OUT, "deviation.png")
    view.saveImage(png, 800, 600, "White")
    result["deviation_png"] = png
    FreeCADGui.Control.closeDialog()


def clean_and_normals():
    """Clean scan task panel (Preview colours the display, Cancel, then OK) and Compute normals."""
    from PySide import QtGui

    from asbuilt_fc.objects import scan as scan_obj
    from asbuilt_fc.taskpanels.clean import TaskClean

    doc = FreeCAD.newDocument("Clean")
    doc.UndoMode = 1
    s = scan_obj.make_scan(SCAN, doc, units="mm", display_limit=50000)
    FreeCADGui.Selection.clearSelection()
    FreeCADGui.Selection.addSelection(s)
    names, undos = sorted(o.Name for o in doc.Objects), doc.UndoCount
    panel = TaskClean([s])
    FreeCADGui.Control.showDialog(panel)
    panel.checks["statistical"].setChecked(True)
    counts = panel.preview()
    result["clean_counts"] = counts
    result["clean_labels"] = {f: lab.text() for f, lab in panel.count_labels.items()}
    result["clean_overlay"] = [ov.showing for ov in panel.overlays]
    result["clean_display_hidden"] = not s.Display.ViewObject.Visibility
    view = FreeCADGui.activeDocument().activeView()
    view.viewIsometric()
    view.fitAll()
    for _ in range(5):
        QtGui.QApplication.processEvents()
    png = os.path.join(OUT, "clean_preview.png")
    view.saveImage(png, 800, 600, "White")
    result["clean_png"] = png
    panel.reject()
    result["clean_cancel_unchanged"] = (sorted(o.Name for o in doc.Objects) == names
                                        and doc.UndoCount == undos and bool(s.Display.ViewObject.Visibility))
    panel = TaskClean([s])
    FreeCADGui.Control.showDialog(panel)
    result["clean_ok_preview_kept"] = panel.preview()["kept"]
    result["clean_ok"] = bool(panel.accept())
    made = getattr(panel, "made", [])
    result["clean_made_points"] = made[0].PointCount if made else 0
    result["clean_new_objects"] = len(doc.Objects) - len(names)
    result["clean_undo"] = [doc.UndoCount - undos] + list(doc.UndoNames[:1])
    FreeCADGui.Selection.clearSelection()
    FreeCADGui.Selection.addSelection(made[0])
    result["normals_active"] = bool(FreeCADGui.Command.get("AsBuilt_Normals").isActive()) \
        if hasattr(FreeCADGui, "Command") else None
    FreeCADGui.runCommand("AsBuilt_Normals")
    c = scan_obj.load_cloud(made[0])
    result["normals_stored"] = None if c["normals"] is None else len(c["normals"])
    result["normals_undo"] = list(doc.UndoNames[:1])


def rebuild_as_built():
    """Rebuild as-built on a generated machined block: the command is active for design + scan,
    the panel runs (worker thread), Apply adds one model coloured by fit error (DiffuseColor per
    face) in one undo step, Deviation map adds the scan against the model; editing a face's Degree
    cell sets its own degree."""
    import tempfile

    import numpy as np
    from PySide import QtCore, QtGui
    import Part

    import asbuilt
    from asbuilt_fc.objects import register as reg_obj
    from asbuilt_fc.objects import scan as scan_obj
    from asbuilt_fc.taskpanels.rebuild_asbuilt import RebuildAsBuilt, TaskRebuildAsBuilt

    case = tempfile.mkdtemp(prefix="asbuilt_smoke_machined_", dir=OUT)
    params = {"name": "machined", "design": {"kind": "machined"}, "deformed_cad": {"enabled": False},
              "scan": {"spacing": 2.0, "noise_sigma": 0.05}}
    truth = asbuilt.synth("machined", 7, case, params)
    doc = FreeCAD.newDocument("AsBuiltModel")
    doc.UndoMode = 1
    design = doc.addObject("Part::Feature", "Design")
    design.Shape = Part.read(os.path.join(case, "design.step"))
    s = scan_obj.make_scan(os.path.join(case, "scan.ply"), doc, units="mm")
    s.Display.Placement = reg_obj._placement(np.array(truth["scan_pose"]).reshape(4, 4), s.GlobalShift)
    doc.recompute()
    FreeCADGui.Selection.clearSelection()
    FreeCADGui.Selection.addSelection(design)
    FreeCADGui.Selection.addSelection(s)
    result["rba_active"] = bool(FreeCADGui.Command.get("AsBuilt_RebuildAsBuilt").isActive()) \
        if hasattr(FreeCADGui, "Command") else None
    names, undos = sorted(o.Name for o in doc.Objects), doc.UndoCount
    panel = TaskRebuildAsBuilt(RebuildAsBuilt(design, s))
    FreeCADGui.Control.showDialog(panel)
    panel.mesh.setValue(2.0)
    run = panel.on_run()
    result["rba_run_unchanged"] = sorted(o.Name for o in doc.Objects) == names and doc.UndoCount == undos
    result["rba_faithful"] = bool(run and run["report"]["faithful"])
    result["rba_rows"] = panel.table.rowCount()
    result["rba_verdict"] = panel.verdict.text()
    panel.clicked(QtGui.QDialogButtonBox.Apply)
    made = [o for o in doc.Objects if o.Name not in names]
    result["rba_new"] = len(made)
    result["rba_undo"] = [doc.UndoCount - undos] + list(doc.UndoNames[:1])
    obj = made[0] if made else None
    result["rba_faces"] = len(obj.Shape.Faces) if obj else 0
    result["rba_design_hidden"] = not design.ViewObject.Visibility
    result["rba_diffuse"] = len(obj.ViewObject.DiffuseColor) if obj else 0
    result["rba_diffuse_matches"] = bool(obj) and all(
        abs(a - b) < 1.5 / 255 for c, d in zip(obj.ViewObject.DiffuseColor, obj.FaceColors) for a, b in zip(c[:3], d[:3]))
    result["rba_dev_enabled"] = panel.dev_button.isEnabled()
    dev = panel.on_deviation()
    result["rba_dev_points"] = dev.PointCount if dev else 0
    # While the map of the scan against the model shows, the model is neutral grey (its fit-RMS
    # colours would read against the map's legend); hidden, the map gives them back.
    for _ in range(5):
        QtGui.QApplication.processEvents()
    result["rba_model_grey_under_map"] = bool(obj) and all(
        abs(c[0] - 0.8) < 0.01 and abs(c[1] - 0.8) < 0.01 for c in obj.ViewObject.DiffuseColor)
    dev.ViewObject.Visibility = False
    for _ in range(5):
        QtGui.QApplication.processEvents()
    result["rba_model_colours_back"] = bool(obj) and all(
        abs(a - b) < 1.5 / 255 for c, d in zip(obj.ViewObject.DiffuseColor, obj.FaceColors) for a, b in zip(c[:3], d[:3]))
    dev.Display.ViewObject.Visibility = False
    s.Display.ViewObject.Visibility = False
    view = FreeCADGui.activeDocument().activeView()
    view.viewIsometric()
    view.fitAll()
    for _ in range(5):
        QtGui.QApplication.processEvents()
    png = os.path.join(OUT, "asbuilt_model.png")
    view.saveImage(png, 800, 600, "White")
    result["rba_png"] = png
    # Editing Face3's Degree cell sets its own degree in Face settings; other cells are read-only.
    row = [panel.table.item(k, 0).text() for k in range(panel.table.rowCount())].index("Face3")
    panel.table.item(row, panel.DEGREE_COLUMN).setText("5")
    result["rba_override_text"] = panel.overrides.text()
    # Refit on face edits (on by default): once the event loop runs, the table shows Face3's new
    # fit, of degree 5, and the verdict the new run's headline.
    before_run = panel.model.result
    for _ in range(50):
        QtGui.QApplication.processEvents()
        if panel.model.result is not before_run:
            break
        time.sleep(0.1)
    row = [panel.table.item(k, 0).text() for k in range(panel.table.rowCount())].index("Face3")
    result["rba_live_refit"] = panel.model.result is not before_run
    result["rba_live_degree"] = [f["degree"] for f in panel.model.result["report"]["faces"] if f["face"] == 2]
    result["rba_live_verdict"] = panel.verdict.text()
    result["rba_points_editable"] = bool(panel.table.item(row, 1).flags() & QtCore.Qt.ItemIsEditable)
    result["rba_degree_editable"] = bool(panel.table.item(row, panel.DEGREE_COLUMN).flags() & QtCore.Qt.ItemIsEditable)
    panel.reject()
    # A face of the design picked with the scan: the command's panel starts with that face, the
    # degree spin box at 3; Apply adds a model of that face alone.
    FreeCADGui.Selection.clearSelection()
    FreeCADGui.Selection.addSelection(design, "Face3")
    FreeCADGui.Selection.addSelection(s)
    import asbuilt_fc.taskpanels.rebuild_asbuilt as rba_panel

    opened, cls = [], rba_panel.TaskRebuildAsBuilt

    class Recording(cls):
        def __init__(self, model):
            super().__init__(model)
            opened.append(self)

    rba_panel.TaskRebuildAsBuilt = Recording
    try:
        FreeCADGui.runCommand("AsBuilt_RebuildAsBuilt")
    finally:
        rba_panel.TaskRebuildAsBuilt = cls
    sub = opened[0] if opened else None
    result["rba_sub_faces"] = sub.faces.text() if sub else None
    result["rba_sub_degree"] = sub.degree.value() if sub else None
    if sub is not None:
        names = [o.Name for o in doc.Objects]
        sub.degree.setValue(4)
        design.ViewObject.Visibility = True
        sub.clicked(QtGui.QDialogButtonBox.Apply)
        result["rba_sub_design_shown"] = bool(design.ViewObject.Visibility)
        made = [o for o in doc.Objects if o.Name not in names]
        result["rba_sub_rows"] = [sub.table.item(k, 0).text() for k in range(sub.table.rowCount())]
        result["rba_sub_model"] = [len(made[0].Shape.Faces), list(made[0].Faces), list(made[0].Degree)] if made else None
        sub.reject()


try:
    main()
except BaseException:
    result["traceback"] = traceback.format_exc()
finally:
    with open(os.path.join(OUT, "result.json"), "w") as f:
        json.dump(result, f, indent=1)
    try:
        for name in list(FreeCAD.listDocuments()):
            FreeCAD.closeDocument(name)
    except Exception:
        pass
    from PySide import QtCore, QtGui

    QtCore.QTimer.singleShot(0, QtGui.QApplication.quit)
