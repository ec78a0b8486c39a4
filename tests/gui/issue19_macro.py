"""GUI cases of issue 19, one per FreeCAD run: ``xvfb-run -a freecad issue19_macro.py`` with
ASBUILT_GUI_CASE=<case> and ASBUILT_GUI_OUT=<dir> (result.json and screenshots go there).

Each case drives what a user drives: the toolbar commands (``FreeCADGui.runCommand``), the
task panels' own buttons (found in the main window by their text and ``click()``-ed), the file
dialogs (answered by a timer that types the folder into the dialog and clicks Choose), Undo and
Redo (``Std_Undo``/``Std_Redo``). Error message boxes are recorded instead of shown (a modal box
would block the unattended run).
"""
import json
import os
import sys
import time
import traceback

import FreeCAD
import FreeCADGui

OUT = os.environ["ASBUILT_GUI_OUT"]
CASE = os.environ["ASBUILT_GUI_CASE"]
WB_DIR = os.environ.get("ASBUILT_GUI_WB")
result = {"ok": False, "case": CASE, "errors": [], "dialogs": []}


# ------------------------------------------------------------------------------------ helpers

def qt():
    from PySide import QtCore, QtGui

    return QtCore, QtGui


def pump(n=5, sleep=0.0):
    _, QtGui = qt()
    for _ in range(n):
        QtGui.QApplication.processEvents()
        if sleep:
            time.sleep(sleep)


def setup():
    if WB_DIR and WB_DIR not in sys.path:
        sys.path.insert(0, WB_DIR)
    # Loaded at start-up from the user Mod folder (install.sh links it there), unless a test
    # runs another copy (ASBUILT_TEST_WB, its own HOME).
    result["wb_from_mod"] = "AsBuiltWorkbench" in FreeCADGui.listWorkbenches()
    if "AsBuiltWorkbench" not in FreeCADGui.listWorkbenches():
        exec(open(os.path.join(WB_DIR, "InitGui.py")).read(), {"__name__": "InitGui"})
    FreeCADGui.activateWorkbench("AsBuiltWorkbench")
    from asbuilt_fc.commands import worker

    def record_error(title, err):
        FreeCAD.Console.PrintError(f"AsBuilt: {title}: {err}\n")
        result["errors"].append(f"{title}: {err}")

    worker.show_error = record_error
    # Modules that imported show_error by name get the recorder too.
    for mod in list(sys.modules.values()):
        name = getattr(mod, "__name__", "") or ""
        if name.startswith("asbuilt_fc") and getattr(mod, "show_error", None) is not None \
                and mod is not worker:
            mod.show_error = record_error


def machined_case(seed=7, spacing=2.0, name="machined", scan=None):
    """A generated machined block (design.step, scan.ply, truth) in OUT/<name>; ``scan``
    overrides scan settings (e.g. sphere targets)."""
    import asbuilt

    case = os.path.join(OUT, name)
    os.makedirs(case, exist_ok=True)
    params = {"name": "machined", "design": {"kind": "machined"}, "deformed_cad": {"enabled": False},
              "scan": dict({"spacing": spacing, "noise_sigma": 0.05}, **(scan or {}))}
    truth = asbuilt.synth("machined", seed, case, params)
    return case, truth


def open_design_and_scan(case, truth=None, doc_name="Case"):
    """A document with the case's design and scan; the scan placed at its true pose when
    ``truth`` is given (as a registered scan), else where the scanner saw it."""
    import numpy as np
    import Part

    from asbuilt_fc.objects import register as reg_obj
    from asbuilt_fc.objects import scan as scan_obj

    doc = FreeCAD.newDocument(doc_name)
    doc.UndoMode = 1
    design = doc.addObject("Part::Feature", "Design")
    design.Shape = Part.read(os.path.join(case, "design.step"))
    s = scan_obj.make_scan(os.path.join(case, "scan.ply"), doc, units="mm")
    if truth is not None:
        s.Display.Placement = reg_obj._placement(np.array(truth["scan_pose"]).reshape(4, 4), s.GlobalShift)
    doc.recompute()
    doc.clearUndos()
    return doc, design, s


def select(*objs):
    FreeCADGui.Selection.clearSelection()
    for o in objs:
        if isinstance(o, tuple):
            FreeCADGui.Selection.addSelection(*o)
        else:
            FreeCADGui.Selection.addSelection(o)


def main_window():
    return FreeCADGui.getMainWindow()


def buttons(text):
    """Push buttons of the main window (task panels included) with this text (no '&')."""
    _, QtGui = qt()
    return [b for b in main_window().findChildren(QtGui.QAbstractButton)
            if b.text().replace("&", "") == text]


def click(text):
    found = buttons(text)
    if not found:
        raise RuntimeError(f"no button {text!r} in the main window")
    found[-1].click()
    pump()


def field(label, parent=None):
    """The widget next to the label ``label`` in a form of the task panel (or of ``parent``)."""
    _, QtGui = qt()
    for form in (parent or main_window()).findChildren(QtGui.QFormLayout):
        for row in range(form.rowCount()):
            lab = form.itemAt(row, QtGui.QFormLayout.LabelRole)
            fld = form.itemAt(row, QtGui.QFormLayout.FieldRole)
            if lab and fld and lab.widget() and hasattr(lab.widget(), "text") \
                    and lab.widget().text().replace("&", "") == label:
                return fld.widget()
    raise RuntimeError(f"no field {label!r} in the task panel")


def task_button(text):
    """The task dialog's standard button with this text (OK, Cancel, Close, Apply)."""
    _, QtGui = qt()
    for box in main_window().findChildren(QtGui.QDialogButtonBox):
        for b in box.buttons():
            if b.text().replace("&", "") == text and box.isVisible():
                return b
    return None


def close_task():
    b = task_button("Close") or task_button("Cancel")
    if b is not None:
        b.click()
        pump()
    return b is not None


def answer_folder_dialog(folder, log):
    """When a QFileDialog comes up: types ``folder`` into it and clicks Choose (None: Cancel)."""
    QtCore, QtGui = qt()
    t0 = time.time()

    def poll():
        w = QtGui.QApplication.activeModalWidget()
        if not isinstance(w, QtGui.QFileDialog):
            if time.time() - t0 < 20:
                QtCore.QTimer.singleShot(100, poll)
            return
        log.append(w.windowTitle())
        box = w.findChildren(QtGui.QDialogButtonBox)[0]
        if folder is None:
            box.button(QtGui.QDialogButtonBox.Cancel).click()
            return
        w.findChildren(QtGui.QLineEdit)[0].setText(folder)
        ok = [b for b in box.buttons() if box.buttonRole(b) == QtGui.QDialogButtonBox.AcceptRole]
        ok[0].click()

    QtCore.QTimer.singleShot(100, poll)


def answer_settings(values=None, log=None):
    """When the Deviation map settings dialog comes up: sets ``values`` ({label: value}) and
    clicks OK (``values`` False: Cancel)."""
    QtCore, QtGui = qt()
    t0 = time.time()

    def poll():
        w = QtGui.QApplication.activeModalWidget()
        if w is None or w.objectName() != "AsBuiltDeviationSettings":
            if time.time() - t0 < 30:
                QtCore.QTimer.singleShot(100, poll)
            return
        if log is not None:
            log.append(w.windowTitle())
        box = w.findChildren(QtGui.QDialogButtonBox)[0]
        if values is False:
            box.button(QtGui.QDialogButtonBox.Cancel).click()
            return
        for label, v in (values or {}).items():
            boxes = [c for c in w.findChildren(QtGui.QCheckBox) if c.text() == label]
            f = boxes[0] if boxes else field(label, w)
            f.setChecked(v) if isinstance(f, QtGui.QCheckBox) else f.setValue(v)
        box.button(QtGui.QDialogButtonBox.Ok).click()

    QtCore.QTimer.singleShot(100, poll)


def run_deviation(values=None):
    """The Deviation map command, its settings dialog answered."""
    answer_settings(values, result.setdefault("settings_dialogs", []))
    FreeCADGui.runCommand("AsBuilt_Deviation")
    pump()


def shot(name, fit=True, direction=None):
    """The 3D view saved as OUT/<name>.png: isometric, or looking along ``direction`` (x, y, z)."""
    _, QtGui = qt()
    view = FreeCADGui.activeDocument().activeView()
    if fit:
        if direction is not None and hasattr(view, "setViewDirection"):
            view.setViewDirection(tuple(float(v) for v in direction))
        else:
            view.viewIsometric()
        view.fitAll()
    pump(5)
    png = os.path.join(OUT, name + ".png")
    view.saveImage(png, 1000, 750, "Current")
    result.setdefault("pngs", []).append(png)
    return png


def names(doc):
    return sorted(o.Name for o in doc.Objects)


def placement(obj):
    return [round(v, 6) for v in obj.Placement.toMatrix().A]


def deviations(doc):
    from asbuilt_fc.objects import deviation as dev_obj

    return [o for o in doc.Objects if dev_obj.is_deviation(o)]


def legends(doc=None):
    """The AsBuilt legend nodes in the scene graphs, by document."""
    from asbuilt_fc.viewproviders import deviation as vp

    return vp.legend_nodes(doc) if hasattr(vp, "legend_nodes") else (
        [vp._legends[doc.Name][1]] if doc is not None and doc.Name in vp._legends else [])


# ------------------------------------------------------------------------------------ cases

def case_export():
    """Item 2: the panel's Export report… button asks for a folder and writes there."""
    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    select(design, scan)
    run_deviation()
    result["deviations"] = len(deviations(doc))
    result["export_buttons"] = len(buttons("Export report…"))
    folder = os.path.join(OUT, "chosen")
    os.makedirs(folder, exist_ok=True)
    answer_folder_dialog(folder, result["dialogs"])
    click("Export report…")
    result["chosen_files"] = sorted(os.listdir(folder))
    # Cancelled: nothing is written anywhere.
    before = sorted(os.listdir(os.getcwd()))
    answer_folder_dialog(None, result["dialogs"])
    click("Export report…")
    result["cwd_new"] = sorted(set(os.listdir(os.getcwd())) - set(before))
    result["cwd_false"] = os.path.exists(os.path.join(os.getcwd(), "False"))
    close_task()


def undo_state(doc, scan):
    return {"names": names(doc), "undo": list(doc.UndoNames), "redo": list(doc.RedoNames),
            "pose": placement(scan.Display), "legends": len(legends(doc)),
            "pending": bool(doc.HasPendingTransaction), "active": FreeCAD.getActiveTransaction()}


def case_undo():
    """Item 3: Register to design, then Deviation map, each its own undo step; one Undo takes
    back only the map (and its legend), a second the registration; Redo gives both back."""
    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case)
    steps = result["steps"] = {"start": undo_state(doc, scan)}
    select(design, scan)
    FreeCADGui.runCommand("AsBuilt_RegisterDesign")
    pump()
    steps["registered"] = undo_state(doc, scan)
    result["register_panel"] = bool(FreeCADGui.Control.activeDialog())
    close_task()
    steps["register_closed"] = undo_state(doc, scan)
    select(design, scan)
    run_deviation()
    steps["mapped"] = undo_state(doc, scan)
    close_task()
    steps["map_closed"] = undo_state(doc, scan)
    FreeCADGui.runCommand("Std_Undo")
    pump()
    steps["undo1"] = undo_state(doc, scan)
    FreeCADGui.runCommand("Std_Undo")
    pump()
    steps["undo2"] = undo_state(doc, scan)
    FreeCADGui.runCommand("Std_Redo")
    pump()
    steps["redo1"] = undo_state(doc, scan)
    FreeCADGui.runCommand("Std_Redo")
    pump()
    steps["redo2"] = undo_state(doc, scan)


def case_undo_others():
    """Item 3, the other commands: each of Clean (panel OK), Compute normals, Join stations,
    Rebuild design from NURBS, Make sections (panel button) is one undo step of its own, and a
    later change never joins it; a cancelled or failed command leaves no transaction open."""
    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    steps = result["steps"] = {}

    def state(tag):
        steps[tag] = {"names": names(doc), "undo": list(doc.UndoNames),
                      "pending": bool(doc.HasPendingTransaction), "active": FreeCAD.getActiveTransaction()}

    state("start")
    select(scan)
    FreeCADGui.runCommand("AsBuilt_Normals")
    pump()
    state("normals")
    select(design)
    FreeCADGui.runCommand("AsBuilt_Rebuild")
    pump()
    state("rebuild")
    # A failing command (a scan and no design: Join stations with one scan refuses; a Rebuild of
    # a shape-less selection fails) leaves no transaction open.
    import asbuilt

    real = asbuilt.Progress

    def cancelled():
        p = real()
        p.cancel()
        return p

    asbuilt.Progress = cancelled
    try:
        select(scan)
        FreeCADGui.runCommand("AsBuilt_Normals")
        pump()
    finally:
        asbuilt.Progress = real
    state("normals_cancelled")
    select(design, scan)
    run_deviation()
    state("deviation")
    for label, v in (("Step (mm)", "5"), ("Count", "3"), ("First plane through", "0, 0, 5")):
        field(label).setText(v)
    click("Make sections")
    state("sections")
    close_task()
    # Clean scan: Cancel changes nothing and leaves nothing open; OK is one step.
    select(scan)
    FreeCADGui.runCommand("AsBuilt_Clean")
    pump()
    task_button("Cancel").click()
    pump()
    state("clean_cancelled")
    select(scan)
    FreeCADGui.runCommand("AsBuilt_Clean")
    pump()
    task_button("OK").click()
    pump()
    state("clean")
    # Join stations: a failed join (targets of a radius the scene lacks, no placements to start
    # from) leaves nothing open; one from the placements is one step.
    from asbuilt_fc.objects import scan as scan_obj

    s2 = scan_obj.make_scan(os.path.join(case, "scan.ply"), doc, units="mm", label="station 2")
    s2.Display.Placement = scan.Display.Placement
    doc.recompute()
    state("station2")
    log = []
    answer_join(50.0, False, log)
    select(scan, s2)
    FreeCADGui.runCommand("AsBuilt_JoinStations")
    pump()
    state("join_failed")
    import FreeCAD as App

    s2.Display.Placement = App.Placement(App.Vector(0.3, -0.2, 0.1), App.Rotation(App.Vector(0, 0, 1), 0.5)).multiply(
        scan.Display.Placement)
    doc.recompute()
    state("station2_moved")
    answer_join(0.0, False, log)
    select(scan, s2)
    FreeCADGui.runCommand("AsBuilt_JoinStations")
    pump()
    state("join")
    doc.addObject("Part::Box", "LaterBox")
    state("later_change")
    # Undo one by one: each removes only its own command's objects.
    for k in range(6):
        FreeCADGui.runCommand("Std_Undo")
        pump()
        state(f"undo{k + 1}")


def vis(o):
    return bool(o.ViewObject.Visibility)


def case_legend():
    """Item 5: the legend at the left (clear of the navigation cube), one per visible map; a new
    map hides the previous one and its legend; hiding, deleting or undoing a map takes its legend
    away; the design is neither selected nor selectable (no selection green) while its map shows."""
    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}

    def state(tag, png=None):
        maps = deviations(doc)
        st[tag] = {"maps": [m.Name for m in maps], "visible": [m.Name for m in maps if vis(m)],
                   "displays_visible": [m.Name for m in maps if m.Display and vis(m.Display)],
                   "legends": len(legends(doc)), "callouts": callouts(doc),
                   "design_selected": any(s.Object == design for s in FreeCADGui.Selection.getSelectionEx()),
                   "design_selectable": bool(getattr(design.ViewObject, "Selectable", True))}
        if png:
            st[tag]["png"] = shot(png)

    FreeCADGui.ActiveDocument.ActiveView.setAxisCross(False)
    select(design, scan)
    run_deviation()
    state("first", "legend_first")
    st["first"]["worst"] = json.loads(deviations(doc)[-1].Summary)["worst"][:5]
    # A face row of the panel: outlined in magenta, the design still not selection-green.
    from asbuilt_fc.commands import worker

    worker._panel.table.selectRow(0)
    pump()
    state("row_selected", "legend_row_selected")
    close_task()
    # A second map with another tolerance: the first one and its legend go.
    select(design, scan)
    run_deviation()
    state("second", "legend_second")
    close_task()
    first, second = deviations(doc)
    # The panel's face row: outlined, the design still not selection-green.
    second.ViewObject.Visibility = False
    pump()
    state("second_hidden")
    first.ViewObject.Visibility = True
    pump()
    state("first_shown")
    # Both shown: two legends side by side.
    second.ViewObject.Visibility = True
    pump()
    first.ViewObject.Visibility = True
    pump()
    state("one_at_a_time")
    # Deleted with the Delete command: its legend goes, the design selectable again.
    select(first)
    FreeCADGui.runCommand("Std_Delete")
    pump()
    state("first_deleted")
    FreeCADGui.runCommand("Std_Undo")
    pump()
    state("delete_undone")
    FreeCADGui.runCommand("Std_Undo")
    pump()
    FreeCADGui.runCommand("Std_Undo")
    pump()
    state("all_undone", "legend_all_undone")


def case_tolerance():
    """Item 6: tolerance, pass criterion and max distance asked before the map is made; changed
    in the panel (Update map) or in the property editor (TolUpper, recompute), the map measures
    again: verdict text, legend range, colours and Passed follow."""
    from asbuilt_fc.viewproviders import deviation as vp
    from PySide import QtGui

    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}

    def verdict_text():
        labels = [l for l in main_window().findChildren(QtGui.QLabel) if l.objectName() == "AsBuiltVerdict"]
        return labels[-1].text() if labels else None

    def state(tag, png=None):
        m = deviations(doc)[-1]
        green = sum(1 for c in m.Display.Color if abs(c[0] - 40 / 255) < 0.01 and abs(c[1] - 200 / 255) < 0.01)
        st[tag] = {"tol": [m.TolUpper, m.TolLower], "min_within": m.MinWithin, "max_distance": m.MaxDistance,
                   "passed": bool(m.Passed), "legend": json.loads(m.Legend), "verdict": verdict_text(),
                   "legend_texts": vp.legend_texts(doc), "green_share": green / max(len(m.Display.Color), 1),
                   "touched": "Touched" in m.State, "undo": list(doc.UndoNames), "maps": len(deviations(doc))}
        if png:
            st[tag]["png"] = shot(png)

    select(design, scan)
    run_deviation({"Symmetric (±)": False, "Upper tolerance +": 0.2, "Lower tolerance -": 0.05,
                   "Pass when within ≥": 95.0, "Max distance": 5.0})
    state("made", "tolerance_made")
    from asbuilt_fc.commands import worker

    st["histogram_made"] = {"counts": list(worker._panel.histogram_counts),
                            "pixmap": worker._panel.histogram.pixmap() is not None
                            and not worker._panel.histogram.pixmap().isNull()}
    png = os.path.join(OUT, "histogram_made.png")
    worker._panel.histogram.pixmap().save(png)
    st["histogram_made"]["png"] = png
    # In the panel: symmetric ±2 mm, pass at 90 %, then Update map.
    field("Pass when within ≥").setValue(90.0)
    [c for c in main_window().findChildren(QtGui.QCheckBox) if c.text() == "Symmetric (±)"][-1].setChecked(True)
    field("Upper tolerance +").setValue(2.0)
    click("Update map")
    pump(5)
    state("panel_updated", "tolerance_panel")
    st["histogram_updated"] = {"counts": list(worker._panel.histogram_counts)}
    worker._panel.histogram.pixmap().save(os.path.join(OUT, "histogram_updated.png"))
    # In the property editor's place: TolUpper/TolLower set, the object is touched, a recompute
    # measures again.
    m = deviations(doc)[-1]
    m.TolUpper = 0.3
    m.TolLower = 0.3
    state("property_set")
    FreeCADGui.runCommand("Std_Refresh")
    doc.recompute()
    pump(5)
    state("recomputed", "tolerance_recomputed")
    FreeCADGui.runCommand("Std_Undo")
    pump(5)
    state("update_undone")


def answer_join(radius, coarse, log):
    QtCore, QtGui = qt()
    t0 = time.time()

    def poll():
        w = QtGui.QApplication.activeModalWidget()
        if w is None or w.objectName() != "AsBuiltJoinSettings":
            if time.time() - t0 < 30:
                QtCore.QTimer.singleShot(100, poll)
            return
        log.append([c.text() for c in w.findChildren(QtGui.QCheckBox)])
        w.findChildren(QtGui.QDoubleSpinBox)[0].setValue(radius)
        w.findChildren(QtGui.QCheckBox)[0].setChecked(coarse)
        w.findChildren(QtGui.QDialogButtonBox)[0].button(QtGui.QDialogButtonBox.Ok).click()

    QtCore.QTimer.singleShot(100, poll)


def case_dialogs():
    """Item 7: a command run while an AsBuilt task panel is open closes it and opens its own (no
    "Active task dialog found", no duplicate map); another workbench's dialog makes it refuse
    before it changes anything; a selected group of station scans counts as its scans (the
    scan commands stay active, one-scan commands say so); Join stations offers the geometry-only
    start its message names; the deviation panel fits the combo view; each command its icon."""
    from asbuilt_fc.commands import worker
    from asbuilt_fc.objects import scan as scan_obj
    from PySide import QtGui

    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}
    select(design, scan)
    run_deviation()
    select(design, scan)
    run_deviation()
    st["second_map"] = {"maps": len(deviations(doc)), "errors": list(result["errors"]),
                        "dialog": bool(FreeCADGui.Control.activeDialog()),
                        "panel_map": getattr(getattr(worker._panel, "obj", None), "Name", None),
                        "last_map": deviations(doc)[-1].Name, "legends": len(legends(doc))}
    # The deviation panel inside the combo view.
    combo = [d for d in main_window().findChildren(QtGui.QDockWidget) if d.objectName() == "Combo View"][0]
    st["widths"] = {"combo": combo.width(), "panel_min": worker._panel.form.minimumSizeHint().width()}
    close_task()

    class Foreign:
        def __init__(self):
            self.form = QtGui.QWidget()

        def getStandardButtons(self):
            return int(QtGui.QDialogButtonBox.Cancel)

        def reject(self):
            FreeCADGui.Control.closeDialog()
            return True

    FreeCADGui.Control.showDialog(Foreign())
    n = len(result["errors"])
    select(design, scan)
    FreeCADGui.runCommand("AsBuilt_Deviation")
    pump()
    st["foreign"] = {"maps": len(deviations(doc)), "errors": result["errors"][n:],
                     "dialog": bool(FreeCADGui.Control.activeDialog())}
    FreeCADGui.Control.closeDialog()
    # A group of two station scans.
    s2 = scan_obj.make_scan(os.path.join(case, "scan.ply"), doc, units="mm", label="station 2")
    s2.Display.Placement = scan.Display.Placement  # no pose information: targets or geometry only
    group = doc.addObject("App::DocumentObjectGroup", "Stations")
    group.addObject(scan)
    group.addObject(s2)
    doc.recompute()
    select(group)
    st["group_active"] = {c: bool(FreeCADGui.Command.get(c).isActive())
                          for c in ("AsBuilt_Clean", "AsBuilt_Normals", "AsBuilt_JoinStations")}
    n = len(result["errors"])
    select(design, group)
    st["group_active"]["AsBuilt_Deviation"] = bool(FreeCADGui.Command.get("AsBuilt_Deviation").isActive())
    FreeCADGui.runCommand("AsBuilt_Deviation")
    pump()
    FreeCADGui.runCommand("AsBuilt_Register")
    pump()
    st["group_one_scan"] = {"maps": len(deviations(doc)), "errors": result["errors"][n:]}
    # Join stations with targets of a radius the scene does not have: the reason names the
    # dialog's geometry-only start.
    n = len(result["errors"])
    log = []
    answer_join(50.0, False, log)
    select(group)
    FreeCADGui.runCommand("AsBuilt_JoinStations")
    pump()
    st["join"] = {"checkboxes": log, "errors": result["errors"][n:]}
    # Icons.
    from asbuilt_fc import commands

    icons = {}
    for c in commands.TOOLBAR:
        icons[c] = FreeCADGui.Command.get(c).getInfo().get("pixmap", "")
    st["icons"] = icons
    # The Addon Manager's metadata, read by FreeCAD's own parser.
    md = FreeCAD.Metadata(os.path.join(WB_DIR, "package.xml"))
    wbs = md.Content.get("workbench", [])
    st["metadata"] = {"name": md.Name, "version": md.Version,
                      "classes": [w.Classname for w in wbs],
                      "icon": os.path.isfile(os.path.join(WB_DIR, md.Icon))}


def case_sections():
    """Item 1 in the GUI: Make sections with the panel's defaults (5 planes, 10 mm apart from
    z = 0) on a part 30 mm high: FreeCAD lives on, the panel says which planes missed."""
    from PySide import QtGui

    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    select(design, scan)
    run_deviation()
    result["defaults"] = {k: field(k).text() for k in ("Axis", "First plane through", "Step (mm)", "Count")}
    result["part_z"] = [design.Shape.BoundBox.ZMin, design.Shape.BoundBox.ZMax]
    # Which thread cuts (the GUI must stay live while it does).
    import threading

    import asbuilt

    real, threads = asbuilt.sections, []

    def recording(*a, **k):
        threads.append(threading.current_thread().name)
        return real(*a, **k)

    asbuilt.sections = recording
    try:
        click("Make sections")
    finally:
        asbuilt.sections = real
    result["section_threads"] = threads
    labels = [l for l in main_window().findChildren(QtGui.QLabel) if l.objectName() == "AsBuiltSectionStatus"]
    result["status"] = labels[-1].text() if labels else None
    groups = [o for o in doc.Objects if o.Name.startswith("Sections")]
    result["groups"] = len(groups)
    result["undo"] = list(doc.UndoNames)
    result["alive"] = True


def case_widths():
    """Item 7: the task panels fit the combo view (a scroll bar instead of a wider dock or cut-off
    counts): Clean scan, Deviation map, Register to design, Rebuild as-built, Pick point pairs."""
    from asbuilt_fc.commands import worker
    from PySide import QtGui

    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    combo = [d for d in main_window().findChildren(QtGui.QDockWidget) if d.objectName() == "Combo View"][0]
    st = result["steps"] = {"combo_start": combo.width()}
    for cmd, sel in (("AsBuilt_Clean", (scan,)), ("AsBuilt_Deviation", (design, scan)),
                     ("AsBuilt_RegisterDesign", (design, scan)), ("AsBuilt_RebuildAsBuilt", (design, scan)),
                     ("AsBuilt_PickPairs", (design, scan))):
        select(*sel)
        if cmd == "AsBuilt_Deviation":
            run_deviation()
        else:
            FreeCADGui.runCommand(cmd)
            pump()
        pump(10)
        panel = worker._panel
        form = getattr(panel, "form", None)
        st[cmd] = {"open": bool(FreeCADGui.Control.activeDialog()), "combo": combo.width(),
                   "form_min": form.minimumSizeHint().width() if form is not None else None,
                   "errors": list(result["errors"])}
        png = os.path.join(OUT, f"panel_{cmd}.png")
        main_window().grab().save(png)
        st[cmd]["png"] = png
        close_task()
        pump(5)


def case_step_names():
    """Item 7: a STEP part opened with File > Open (Std_Open, its file dialog answered) or
    imported with File > Import (Std_Import) is named after the file, not after the STEP
    translator that wrote it."""
    case, truth = machined_case()
    step = os.path.join(case, "design.step")
    before = set(FreeCAD.listDocuments())
    answer_folder_dialog(step, result["dialogs"])
    FreeCADGui.runCommand("Std_Open")
    pump(10)
    new = [d for n, d in FreeCAD.listDocuments().items() if n not in before]
    result["opened"] = [[o.Label for o in d.Objects] for d in new]
    result["opened_doc"] = [d.Label for d in new]
    doc = FreeCAD.newDocument("Imported")
    FreeCADGui.setActiveDocument("Imported")
    answer_folder_dialog(step, result["dialogs"])
    FreeCADGui.runCommand("Std_Import")
    pump(10)
    result["imported"] = [o.Label for o in doc.Objects]
    # A file FreeCAD 0.20 reads as a null shape: the user is told.
    null = os.path.join(os.environ["ASBUILT_GUI_DATA"], "step", "bug29241.stp")
    if os.path.exists(null):
        n = len(result["errors"])
        answer_folder_dialog(null, result["dialogs"])
        FreeCADGui.runCommand("Std_Open")
        pump(10)
        result["null_errors"] = result["errors"][n:]


#: Sphere targets of the session's generated case: 6 of radius 8 mm set irregularly around the
#: block, which the 4 stations of its file share (at 1 mm spacing they join, every station within
#: 0.02 mm of its true pose; at 2 mm they are too sparse). The generator's default layout (5
#: targets, nearly symmetric) is not used: its join moves two stations 230 mm off and says
#: success (see the report of this change).
SESSION_TARGETS = {"target_radius": 8.0,
                   "target_centres": [[75, 55, 9], [-80, 50, 21], [-60, -70, 14], [85, -45, 25], [10, 80, 30],
                                      [-20, -85, 5]]}


def scan_objects(doc):
    return [o for o in doc.Objects if getattr(getattr(o, "Proxy", None), "Type", "") == "AsBuilt::Scan"]


def case_session():
    """A design engineer's session on the generated machined part, all through the GUI: open
    the design (File > Open), import the scan (Import scan, its file dialog: four stations),
    join the stations (Join stations on their group, its dialog answered: sphere targets of
    8 mm), clean the largest station (panel OK), register it to the design, deviation map with a
    tolerance entered before it, tolerance changed in the panel, report exported (folder
    dialog), sections made, Rebuild as-built (the covered faces preselected; Run, Apply), the
    Deviation map: scan vs model (with the tolerance set for the design map); then undo step by
    step (each undo gives the document as it was before that command), redo all, save, close,
    reopen (no recompute needed, the maps and their legend back). Screenshots of each step."""
    case, truth = machined_case(spacing=1.0, name="session", scan=SESSION_TARGETS)
    run_session(case, os.path.join(case, "design.step"), os.path.join(case, "scan.ply"), join_radius=8.0)


def pawn_pose():
    """The real pawn's scan → design pose (4x4, mm) from its recorded geometry."""
    import numpy as np

    g = json.load(open(os.path.join(os.environ["ASBUILT_GUI_DATA"], "scanner_sim_pawn", "pawn_geometry.json")))
    u, _, vt = np.linalg.svd(np.array(g["obj_rotation"]))
    rot = u @ vt
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = -1000.0 * rot @ np.array(g["obj_translation"])
    return m


def case_session_pawn():
    """The whole session on the real pawn (PawnTargetv6.step, pawn_ring.ply: one station, the
    ring at the base): as :func:`case_session` without the join (one station) and with the scan
    placed at its recorded pose instead of Register to design (the ring alone is symmetric about
    the pawn's axis: a registration cannot settle its turn), tolerance ±0.1 then ±0.45 mm."""
    pawn = os.path.join(os.environ["ASBUILT_GUI_DATA"], "scanner_sim_pawn")
    run_session(pawn, os.path.join(pawn, "PawnTargetv6.step"), os.path.join(pawn, "pawn_ring.ply"),
                register=False, pose=pawn_pose(), tolerance=(0.1, 0.45), sections=())


def run_session(case, step_path, scan_path, join_radius=None, register=True, tolerance=(0.2, 0.5),
                sections=(("Step (mm)", "8"), ("Count", "3"), ("First plane through", "0, 0, 5")), pose=None):
    """The session of :func:`case_session` on any design and scan (``join_radius`` None: no join
    step; ``register`` False: the scan is placed at ``pose`` (4x4) instead of Register to design,
    e.g. a symmetric part a registration cannot settle)."""
    from asbuilt_fc.commands import worker
    from asbuilt_fc.objects import rebuild_asbuilt as model_obj
    from PySide import QtGui

    st = result["steps"] = {}
    order = []  # the tags of the steps that are one undo step each, in order
    hb = Heartbeat()
    timings = result["timings"] = {}

    look = {}  # the view direction of the pictures once the scan is on the part: from its station

    def snap(tag, doc, png=True, step=True):
        scan_objs = scan_objects(doc)
        st[tag] = {"names": names(doc), "undo": list(doc.UndoNames), "legends": len(legends(doc)),
                   "legend_texts": legends_text(doc),
                   "poses": {o.Name: list(o.Display.Placement.toMatrix().A) for o in scan_objs if o.Display},
                   "visible": sorted(o.Name for o in doc.Objects if o.ViewObject and o.ViewObject.Visibility),
                   "maps": [m.Name for m in deviations(doc)],
                   "map_tol": [[m.TolUpper, m.TolLower] for m in deviations(doc)],
                   "models": [o.Name for o in doc.Objects if model_obj.is_asbuilt_model(o)],
                   "active": FreeCAD.getActiveTransaction()}
        if png:
            FreeCADGui.Selection.clearSelection()  # a click into empty space: no selection green
            st[tag]["png"] = shot("session_" + tag, direction=look.get("direction"))
        if step:
            order.append(tag)

    def timed(tag, fn):
        value, secs, stall = hb.step(fn)
        timings[tag] = {"s": round(secs, 2), "stall": round(stall, 2)}
        FreeCAD.Console.PrintMessage(f"ISSUE19 session {tag}: {secs:.2f} s, stall {stall:.2f} s\n")
        return value

    before = set(FreeCAD.listDocuments())
    answer_folder_dialog(step_path, result["dialogs"])
    timed("open", lambda: (FreeCADGui.runCommand("Std_Open"), pump(10)))
    doc = [d for n, d in FreeCAD.listDocuments().items() if n not in before][0]
    doc.UndoMode = 1
    design = doc.Objects[0]
    st["design_label"] = design.Label
    snap("opened", doc)
    answer_folder_dialog(scan_path, result["dialogs"])
    timed("import", lambda: (FreeCADGui.runCommand("AsBuilt_ImportScan"), pump(10)))
    scans = scan_objects(doc)
    st["imported_scans"] = [[o.Label, o.PointCount] for o in scans]
    groups = [o for o in doc.Objects if o.isDerivedFrom("App::DocumentObjectGroup")]
    # A multi-station file: one scan per station, in a group named after the file. The stations
    # are joined; one station goes on (the one-scan commands refuse several; there is no merge
    # of joined stations yet).
    scan = max(scans, key=lambda o: o.PointCount)
    st["imported_undo"] = list(doc.UndoNames)
    if len(scans) > 1:
        # The other stations hidden (Std_ToggleVisibility on their displays, as Space does): the
        # session goes on with one station, whose map then shows on the part without their points.
        # (FreeCAD records no undo step for it.)
        select(*[o.Display for o in scans if o is not scan])
        FreeCADGui.runCommand("Std_ToggleVisibility")
        pump(5)
    snap("imported", doc)
    before_join = {o.Name: station_pose(o) for o in scans}
    if join_radius is not None:
        log = []
        answer_join(join_radius, False, log)
        select(groups[0])
        timed("join", lambda: (FreeCADGui.runCommand("AsBuilt_JoinStations"), pump(10)))
        pump(10)
        st["join_dialog"] = log
        st["join_verdict"] = label_text("AsBuiltJoinVerdict")
        st["join_stations_table"] = table_texts("AsBuiltJoinStations")
        st["join_pairs_table"] = table_texts("AsBuiltJoinPairs")
        panel_png = os.path.join(OUT, "session_join_panel.png")
        main_window().grab().save(panel_png)
        st["join_panel_png"] = panel_png
        # How far the join moved each station's points (the file's scanner poses are true here).
        st["join_moved_mm"] = {o.Label: station_moved(o, before_join[o.Name]) for o in scans}
        snap("joined", doc)
    if pose is not None:
        from asbuilt_fc.objects import register as reg_obj

        # Placed as a user would type its Placement (no AsBuilt step).
        import numpy as np

        scan.Display.Placement = reg_obj._placement(np.asarray(pose).reshape(4, 4), scan.GlobalShift)
        doc.recompute()
        order.remove("imported")  # undoing the import takes the placed scan away
        snap("placed", doc)
    select(scan)
    timed("clean_panel", lambda: (FreeCADGui.runCommand("AsBuilt_Clean"), pump(5)))
    before_clean = set(o.Name for o in doc.Objects)
    timed("clean", lambda: (task_button("OK").click(), pump(5)))
    cleaned = [o for o in scan_objects(doc) if o.Name not in before_clean][0]
    st["cleaned_points"] = [scan.PointCount, cleaned.PointCount]
    import numpy as np

    # The cleaned copy stays where its source is (joined, placed).
    st["clean_pose_change"] = float(np.abs(station_pose(cleaned) - station_pose(scan)).max())
    snap("cleaned", doc)
    if register:
        select(design, cleaned)
        timed("register", lambda: (FreeCADGui.runCommand("AsBuilt_RegisterDesign"), pump(5)))
        labels = [l.text() for l in main_window().findChildren(QtGui.QLabel)]
        st["register_headline"] = [t for t in labels if t.startswith(("SUCCESS", "AMBIGUOUS", "FAILED"))]
        close_task()
        look["direction"] = view_from_station(cleaned, design)
        snap("registered", doc)
    look["direction"] = view_from_station(cleaned, design)
    select(design, cleaned)
    first, second = tolerance
    timed("map", lambda: run_deviation({"Symmetric (±)": True, "Upper tolerance +": first,
                                         "Pass when within ≥": 95.0}))
    st["verdict_made"] = label_text("AsBuiltVerdict")
    snap("mapped", doc)
    field("Upper tolerance +").setValue(second)
    timed("update_map", lambda: (click("Update map"), pump(5)))
    st["verdict_after_update"] = label_text("AsBuiltVerdict")
    snap("tolerance_changed", doc)
    report = os.path.join(OUT, "report")
    os.makedirs(report)
    answer_folder_dialog(report, result["dialogs"])
    timed("report", lambda: click("Export report…"))
    st["report_files"] = sorted(os.listdir(report))
    for label, v in sections:
        field(label).setText(v)
    timed("sections", lambda: click("Make sections"))
    st["sections_status"] = label_text("AsBuiltSectionStatus")
    snap("sectioned", doc)
    close_task()
    # Rebuild as-built: the panel preselects the faces the scan covers; Run, Apply.
    select(design, cleaned)
    timed("rebuild_panel", lambda: (FreeCADGui.runCommand("AsBuilt_RebuildAsBuilt"), pump(5)))
    st["rebuild_open"] = {"faces": field("Faces").text() if buttons("Run") else None,
                          "coverage": label_text("AsBuiltCoverage"), "design_faces": len(design.Shape.Faces)}
    timed("rebuild_run", lambda: click("Run"))
    st["rebuild_run"] = {"verdict": label_text("AsBuiltRebuildVerdict"), "summary": label_text("AsBuiltRebuildSummary")}
    timed("rebuild_apply", lambda: (task_button("Apply").click(), pump(5)))
    models = [o for o in doc.Objects if model_obj.is_asbuilt_model(o)]
    st["rebuilt_model"] = {"models": len(models), "valid": bool(models and models[-1].Valid),
                           "faithful": bool(models and models[-1].Faithful),
                           "faces": list(models[-1].Faces) if models else None,
                           "flagged": list(models[-1].Flagged) if models else None,
                           "model_visible": bool(models and models[-1].ViewObject.Visibility)}
    snap("rebuilt", doc)
    timed("model_map", lambda: click("Deviation map: scan vs model"))
    maps = deviations(doc)
    st["model_map"] = {"on_model": bool(maps and models and maps[-1].Design == models[-1]),
                       "tol": [maps[-1].TolUpper, maps[-1].TolLower] if maps else None,
                       "min_within": maps[-1].MinWithin if maps else None,
                       "design_map_tol": [maps[0].TolUpper, maps[0].TolLower] if maps else None,
                       "status": label_text("AsBuiltModelMapStatus"),
                       "verdict": json.loads(maps[-1].Summary)["verdict"] if maps else None}
    snap("model_mapped", doc)
    close_task()
    # Undo each step: the document as it was before that command.
    steps = list(order)
    result["order"] = steps
    for k in range(len(steps) - 1):
        timed(f"undo{k + 1}", lambda: (FreeCADGui.runCommand("Std_Undo"), pump(5)))
        snap(f"undo{k + 1}", doc, png=True, step=False)
    for k in range(len(steps) - 1):
        timed(f"redo{k + 1}", lambda: (FreeCADGui.runCommand("Std_Redo"), pump(5)))
    snap("redone", doc, step=False)
    path = os.path.join(OUT, "session.FCStd")
    timed("save", lambda: doc.saveAs(path))
    name = doc.Name
    FreeCAD.closeDocument(name)
    pump(5)
    holder = {}
    t0 = time.time()
    timed("reopen", lambda: (holder.setdefault("doc", FreeCAD.openDocument(path)), pump(10)))
    doc = holder["doc"]
    st["reopen_s"] = time.time() - t0
    st["reopen_touched"] = [o.Name for o in doc.Objects if "Touched" in o.State]
    snap("reopened", doc, step=False)
    # A recompute after reopening measures nothing again (the results are the saved ones).
    import asbuilt

    threads, undo = record_threads(asbuilt, "inspect")
    try:
        timed("recompute_reopened", lambda: (FreeCADGui.runCommand("Std_Refresh"), pump(5)))
    finally:
        undo()
    st["reopen_recompute"] = {"inspects": len(threads), "invalid": [o.Name for o in doc.Objects if "Invalid" in o.State],
                              "touched": [o.Name for o in doc.Objects if "Touched" in o.State],
                              "legend_texts": legends_text(doc)}


def view_from_station(scan, design):
    """The direction from ``scan``'s scanner station (its pose in the file, where the document
    puts the scan) to the middle of ``design``: the pictures then show the faces it saw."""
    import numpy as np

    from asbuilt_fc.objects import scan as scan_obj

    c = scan_obj.load_cloud(scan)
    st = (c.get("stations") or [{}])[0]
    if st.get("pose") is None:
        return None
    origin = np.asarray(st["pose"], dtype=np.float64).reshape(4, 4)[:3, 3] + np.asarray(c["shift"])
    p = station_pose(scan)
    o = p[:3, :3] @ origin + p[:3, 3]
    centre = design.Shape.BoundBox.Center
    d = np.array([centre.x, centre.y, centre.z]) - o
    return (d / np.linalg.norm(d)).tolist()


def station_pose(scan):
    from asbuilt_fc.objects import deviation as dev_obj

    return dev_obj.scan_pose(scan)


def station_moved(scan, before):
    """Largest displacement (mm) of ``scan``'s points from pose ``before`` to its pose now."""
    import numpy as np

    from asbuilt_fc.objects import scan as scan_obj

    c = scan_obj.load_cloud(scan)
    pts = np.asarray(c["points"])[::20] + np.asarray(c["shift"])
    now = station_pose(scan)
    a = pts @ before[:3, :3].T + before[:3, 3]
    b = pts @ now[:3, :3].T + now[:3, 3]
    return float(np.linalg.norm(a - b, axis=1).max())


def label_text(name):
    """The text of the last label named ``name`` in the main window (the task panels), or None."""
    _, QtGui = qt()
    found = [l.text() for l in main_window().findChildren(QtGui.QLabel) if l.objectName() == name]
    return found[-1] if found else None


def table_texts(name):
    """The cells (row by row) of the last table named ``name`` in the main window, or None."""
    _, QtGui = qt()
    found = [t for t in main_window().findChildren(QtGui.QTableWidget) if t.objectName() == name]
    if not found:
        return None
    t = found[-1]
    return [[t.item(i, j).text() if t.item(i, j) else "" for j in range(t.columnCount())] for i in range(t.rowCount())]


def list_texts(name):
    """The items of the last list widget named ``name`` in the main window, or None."""
    _, QtGui = qt()
    found = [t for t in main_window().findChildren(QtGui.QListWidget) if t.objectName() == name]
    return [found[-1].item(i).text() for i in range(found[-1].count())] if found else None


def _property_row(model, parent, want):
    """The value index of the property editor's row whose name (spaces dropped) is ``want``."""
    QtCore, _ = qt()
    for r in range(model.rowCount(parent)):
        i0 = model.index(r, 0, parent)
        if str(model.data(i0, QtCore.Qt.DisplayRole) or "").replace(" ", "") == want:
            return model.index(r, 1, parent)
        found = _property_row(model, i0, want)
        if found is not None:
            return found
    return None


def edit_property(obj, prop, text):
    """Selects ``obj`` (as a click in the tree would), opens the property editor's field of
    ``prop`` (Data tab), types ``text`` and presses Return: FreeCAD's own editor commits it."""
    QtCore, QtGui = qt()
    # The Model tab of the combo view, as the user clicks it (the Tasks tab shows while a panel is
    # open, and the property view does not follow the selection while hidden).
    tabs = [t for t in main_window().findChildren(QtGui.QTabWidget)
            if any(t.tabText(i).replace("&", "") == "Model" for i in range(t.count()))]
    previous = [(t, t.currentIndex()) for t in tabs]
    for t in tabs:
        t.setCurrentIndex([i for i in range(t.count()) if t.tabText(i).replace("&", "") == "Model"][0])
    select(obj)
    pump(20, 0.03)  # the property view follows the selection on a timer
    try:
        _edit_property(prop, text)
    finally:
        for t, i in previous:
            t.setCurrentIndex(i)
        pump(5)


def _edit_property(prop, text):
    QtCore, QtGui = qt()
    for view in main_window().findChildren(QtGui.QTreeView):
        if view.metaObject().className() != "Gui::PropertyEditor::PropertyEditor":
            continue
        m = view.model()
        idx = _property_row(m, QtCore.QModelIndex(), prop)
        if idx is None:
            continue
        view.setCurrentIndex(idx)
        view.edit(idx)
        pump(5)
        editors = [w for w in view.findChildren(QtGui.QAbstractSpinBox) if w.isVisible()] or \
                  [w for w in view.findChildren(QtGui.QLineEdit) if w.isVisible()]
        if not editors:
            raise RuntimeError(f"no editor opened for {prop}")
        ed = editors[0]
        line = ed if isinstance(ed, QtGui.QLineEdit) else ed.findChild(QtGui.QLineEdit)
        line.selectAll()
        line.setText(text)
        QtGui.QApplication.sendEvent(ed, QtGui.QKeyEvent(QtCore.QEvent.KeyPress, QtCore.Qt.Key_Return,
                                                         QtCore.Qt.NoModifier))
        pump(5)
        view.setCurrentIndex(m.index(0, 0, QtCore.QModelIndex()))  # off the row: the editor closes
        pump(5)
        return
    seen = []
    for view in main_window().findChildren(QtGui.QTreeView):
        if view.metaObject().className() == "Gui::PropertyEditor::PropertyEditor":
            m = view.model()
            seen.append([(str(m.data(m.index(r, 0, QtCore.QModelIndex()), QtCore.Qt.DisplayRole)),
                          [str(m.data(m.index(c, 0, m.index(r, 0, QtCore.QModelIndex())), QtCore.Qt.DisplayRole))
                           for c in range(m.rowCount(m.index(r, 0, QtCore.QModelIndex())))])
                         for r in range(m.rowCount(QtCore.QModelIndex()))])
    seen.append([o.Name for o in FreeCADGui.Selection.getSelection()])
    raise RuntimeError(f"no property {prop} in the property editor (groups shown: {seen})")


def record_threads(module, name):
    """Wraps ``module.name`` so each call records the thread it ran on; returns (list, undo)."""
    import threading

    real, threads = getattr(module, name), []

    def recording(*a, **k):
        threads.append(threading.current_thread().name)
        return real(*a, **k)

    setattr(module, name, recording)
    return threads, lambda: setattr(module, name, real)


def case_min_measured():
    """Gap 2 of issue 19: the pass criterion on the measured share of the scan (min_measured,
    core default 50 %) in the settings dialog, the panel and the object (MinMeasured): a map
    with max distance 0.1 mm measures 37 % of the scan: NO DATA at >= 50 %; 30 % in the panel
    (Update map): PASS; 40 % typed into the property editor and Recompute: NO DATA again,
    measured on the worker thread."""
    import asbuilt

    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}
    hb = Heartbeat()

    def state(tag, png=None):
        m = deviations(doc)[-1]
        s = json.loads(m.Summary)
        try:
            panel_value = field("Pass when measured ≥").value()
        except RuntimeError:
            panel_value = None
        st[tag] = {"min_measured": getattr(m, "MinMeasured", None), "measured_share": s.get("measured_share"),
                   "summary_verdict": s.get("verdict"), "passed": bool(m.Passed), "verdict": label_text("AsBuiltVerdict"),
                   "legend_texts": legends_text(doc), "touched": "Touched" in m.State, "undo": list(doc.UndoNames),
                   "panel_measured": panel_value, "maps": len(deviations(doc))}
        if png:
            st[tag]["png"] = shot(png)

    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.1, "Pass when within ≥": 95.0,
                   "Pass when measured ≥": 50.0, "Max distance": 0.1})
    state("made", "min_measured_made")
    field("Pass when measured ≥").setValue(30.0)
    click("Update map")
    pump(5)
    state("panel_updated", "min_measured_panel")
    m = deviations(doc)[-1]
    threads, undo = record_threads(asbuilt, "inspect")
    try:
        edit_property(m, "MinMeasured", "40")
        state("edited")
        _, secs, stall = hb.step(lambda: (FreeCADGui.runCommand("Std_Refresh"), pump(5)))
    finally:
        undo()
    pump(10)
    state("recomputed", "min_measured_recomputed")
    st["recomputed"].update({"threads": threads, "s": secs, "stall": stall})


def case_max_distance_auto():
    """Issue 20 item 1 in FreeCAD: Max distance "auto (from the data)" (0) in the Deviation map
    dialog: the no-data distance is the band the scan's surface spans, measured from the data,
    and the panel says so. Against a fixed 0.1 mm (37 % measured, NO DATA) on the same scan."""
    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}

    def state(tag, png=None):
        m = deviations(doc)[-1]
        s = json.loads(m.Summary)
        st[tag] = {"max_distance": m.MaxDistance, "band": getattr(m, "Band", None),
                   "measured_share": s.get("measured_share"), "verdict": label_text("AsBuiltVerdict"),
                   "spin_text": field("Max distance").text(), "maps": len(deviations(doc))}
        if png:
            st[tag]["png"] = shot(png)

    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.2, "Pass when within ≥": 95.0, "Max distance": 0.1})
    state("fixed", "max_distance_fixed")
    close_task()
    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.2, "Pass when within ≥": 95.0, "Max distance": 0.0})
    state("auto", "max_distance_auto")


def case_color_range():
    """Issue 19, the deviation panel as the peers have it: the colour range and the number of
    bands asked in the Deviation map dialog (±1 mm, 3 bands a side) and changed in the panel
    (4 bands, Update map); the legend follows, and the object keeps them."""
    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}

    def state(tag, png=None):
        m = deviations(doc)[-1]
        st[tag] = {"range": m.ColorRange, "bands": m.ColorBands, "legend": json.loads(m.Legend),
                   "legend_texts": legends_text(doc), "maps": len(deviations(doc))}
        if png:
            st[tag]["png"] = shot(png)

    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.2, "Pass when within ≥": 95.0,
                   "Colour range ±": 1.0, "Colour bands": 3})
    state("made", "color_range_made")
    field("Colour bands").setValue(4)
    click("Update map")
    pump(5)
    state("updated", "color_range_updated")


def case_recompute_pawn():
    """Gap 6 of issue 19 on the real pawn (204 k points measured): the tolerance of a deviation
    map typed into the property editor, then Recompute: the map is measured again on the
    worker thread (progress dialog) while the GUI stays live; verdict, legend and panel follow."""
    import asbuilt

    doc, design, s = pawn_document()
    st = result["steps"] = {}
    hb = Heartbeat()
    select(design, s)
    _, secs, stall = hb.step(lambda: run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.1,
                                                     "Pass when within ≥": 95.0}))
    m = deviations(doc)[-1]
    st["made"] = {"s": secs, "stall": stall, "verdict": label_text("AsBuiltVerdict"), "legend_texts": legends_text(doc),
                  "passed": bool(m.Passed)}
    threads, undo = record_threads(asbuilt, "inspect")
    try:
        edit_property(m, "TolUpper", "0.45")
        edit_property(m, "TolLower", "0.45")
        edit_property(m, "MinWithin", "90")
        st["edited"] = {"touched": "Touched" in m.State, "tol": [m.TolUpper, m.TolLower]}
        _, secs, stall = hb.step(lambda: (FreeCADGui.runCommand("Std_Refresh"), pump(5)))
    finally:
        undo()
    pump(10)
    st["recomputed"] = {"s": secs, "stall": stall, "threads": threads, "touched": "Touched" in m.State,
                        "verdict": label_text("AsBuiltVerdict"), "legend_texts": legends_text(doc),
                        "passed": bool(m.Passed), "png": shot("pawn_recomputed")}


def case_join_rejected():
    """Gap 3 of issue 19: Join stations shows, per station, the sphere candidates it did not take
    and why. The generated block's four stations with five 8 mm targets: joined with a radius of
    7 mm the join fails and the panel lists the candidates turned down ('part of a larger
    surface'); with 8 mm it joins and the panel lists the targets found."""
    import Part
    from PySide import QtGui

    from asbuilt_fc.objects import scan as scan_obj

    case, truth = machined_case(spacing=1.0, name="targets", scan=SESSION_TARGETS)
    doc = FreeCAD.newDocument("Join")
    doc.UndoMode = 1
    design = doc.addObject("Part::Feature", "Design")
    design.Shape = Part.read(os.path.join(case, "design.step"))
    group = scan_obj.import_scan(os.path.join(case, "scan.ply"), doc, units="mm")
    doc.recompute()
    doc.clearUndos()
    scans = scan_obj.scans_in([group])
    st = result["steps"] = {}

    combo = [d for d in main_window().findChildren(QtGui.QDockWidget) if d.objectName() == "Combo View"][0]

    def state(tag):
        from asbuilt_fc.commands import worker

        png = os.path.join(OUT, f"join_{tag}.png")
        main_window().grab().save(png)
        form = getattr(worker._panel, "form_content", None) or getattr(worker._panel, "form", None)
        st.setdefault("widths", {})[tag] = {"combo": combo.width(),
                                            "form_min": form.minimumSizeHint().width() if form is not None else None}
        st[tag] = {"verdict": label_text("AsBuiltJoinVerdict"), "note": label_text("AsBuiltJoinRejectedNote"),
                   "stations": table_texts("AsBuiltJoinStations"), "rejected": list_texts("AsBuiltJoinRejected"),
                   "pairs": table_texts("AsBuiltJoinPairs"), "errors": list(result["errors"]),
                   "undo": list(doc.UndoNames), "png": png,
                   "records": [json.loads(s.StationJoin) if "StationJoin" in s.PropertiesList else None
                               for s in scans]}

    log = []
    answer_join(7.0, False, log)
    select(group)
    FreeCADGui.runCommand("AsBuilt_JoinStations")
    pump(10)
    state("wrong_radius")
    answer_join(8.0, False, log)
    select(group)
    FreeCADGui.runCommand("AsBuilt_JoinStations")
    pump(10)
    state("right_radius")
    st["labels"] = [s.Label for s in scans]
    close_task()


def case_register_group():
    """Item 7: the stations of a multi-station scan, selected as their group, registered to the
    design together: every station moves (by one rigid motion: their relative poses stay), in
    one undo step, onto the true pose."""
    import numpy as np
    import Part

    from asbuilt_fc.objects import scan as scan_obj

    case, truth = machined_case()
    doc = FreeCAD.newDocument("Group")
    doc.UndoMode = 1
    design = doc.addObject("Part::Feature", "Design")
    design.Shape = Part.read(os.path.join(case, "design.step"))
    group = scan_obj.import_scan(os.path.join(case, "scan.ply"), doc, units="mm")
    doc.recompute()
    doc.clearUndos()
    scans = scan_obj.scans_in([group])
    result["stations"] = len(scans)
    before = [np.array(s.Display.Placement.toMatrix().A).reshape(4, 4) for s in scans]
    select(design, group)
    result["active"] = bool(FreeCADGui.Command.get("AsBuilt_RegisterDesign").isActive())
    FreeCADGui.runCommand("AsBuilt_RegisterDesign")
    pump(5)
    after = [np.array(s.Display.Placement.toMatrix().A).reshape(4, 4) for s in scans]
    moves = [a @ np.linalg.inv(b) for a, b in zip(after, before)]
    result["moved"] = [bool(np.abs(m - np.eye(4)).max() > 1e-3) for m in moves]
    result["same_motion"] = max(float(np.abs(m - moves[0]).max()) for m in moves)
    true = np.array(truth["scan_pose"]).reshape(4, 4)
    shift = [s.GlobalShift for s in scans]
    from asbuilt_fc.objects import deviation as dev_obj

    errs = []
    for s in scans:
        p = dev_obj.scan_pose(s)
        errs.append(float(np.abs(p[:3, 3] - true[:3, 3]).max()))
    result["translation_error_mm"] = max(errs)
    result["undo"] = list(doc.UndoNames)
    close_task()


def case_pawn():
    """The real pawn (PawnTargetv6.step, pawn_ring.ply at its recorded pose): deviation map with
    a tolerance entered, the tolerance changed in the panel, sections with the panel's defaults,
    undone step by step."""
    import numpy as np
    import Part
    from PySide import QtGui

    from asbuilt_fc.objects import scan as scan_obj

    data = os.environ["ASBUILT_GUI_DATA"]
    pawn = os.path.join(data, "scanner_sim_pawn")
    doc = FreeCAD.newDocument("Pawn")
    doc.UndoMode = 1
    design = doc.addObject("Part::Feature", "Pawn")
    design.Shape = Part.read(os.path.join(pawn, "PawnTargetv6.step"))
    s = scan_obj.make_scan(os.path.join(pawn, "pawn_ring.ply"), doc, units="mm")
    g = json.load(open(os.path.join(pawn, "pawn_geometry.json")))
    u, _, vt = np.linalg.svd(np.array(g["obj_rotation"]))
    rot = u @ vt
    t = -1000.0 * rot @ np.array(g["obj_translation"])
    s.Display.Placement = FreeCAD.Placement(FreeCAD.Matrix(*rot[0], t[0], *rot[1], t[1], *rot[2], t[2], 0, 0, 0, 1))
    doc.recompute()
    doc.clearUndos()
    st = result["steps"] = {}
    start = names(doc)

    def verdict():
        v = [l.text() for l in main_window().findChildren(QtGui.QLabel) if l.objectName() == "AsBuiltVerdict"]
        return v[-1] if v else None

    select(design, s)
    t0 = time.time()
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.1, "Pass when within ≥": 95.0})
    st["map_s"] = time.time() - t0
    m = deviations(doc)[-1]
    st["made"] = {"verdict": verdict(), "passed": bool(m.Passed), "legend_texts": legends_text(doc),
                  "png": shot("pawn_made")}
    field("Upper tolerance +").setValue(0.45)
    field("Pass when within ≥").setValue(90.0)
    click("Update map")
    pump(5)
    st["updated"] = {"verdict": verdict(), "passed": bool(m.Passed), "legend_texts": legends_text(doc),
                     "png": shot("pawn_updated")}
    result["part_z"] = [design.Shape.BoundBox.ZMin, design.Shape.BoundBox.ZMax]
    click("Make sections")
    labels = [l for l in main_window().findChildren(QtGui.QLabel) if l.objectName() == "AsBuiltSectionStatus"]
    st["sections"] = {"status": labels[-1].text() if labels else None, "undo": list(doc.UndoNames),
                      "png": shot("pawn_sections")}
    close_task()
    for k in range(3):
        FreeCADGui.runCommand("Std_Undo")
        pump(5)
    st["undone"] = {"names": names(doc), "start": start, "legends": len(legends(doc)),
                    "scan_visible": bool(s.Display.ViewObject.Visibility)}


class Heartbeat:
    """A QTimer ticking every 50 ms on the GUI thread: the longest gap between ticks over a step
    is how long the GUI stood still (no repaint, no input) during it."""

    def __init__(self, period=50):
        QtCore, _ = qt()
        self.ticks = []
        self.timer = QtCore.QTimer()
        self.timer.timeout.connect(lambda: self.ticks.append(time.time()))
        self.timer.start(period)

    def step(self, fn):
        """Runs ``fn()`` (then lets the events run for 0.3 s); returns ``(value, seconds, stall)``."""
        t0 = time.time()
        self.ticks.append(t0)
        value = fn()
        t_end = time.time() + 0.3
        while time.time() < t_end:
            pump(1, 0.01)
        t1 = time.time()
        ts = sorted(t for t in self.ticks if t0 <= t <= t1) + [t1]
        stall = max((b - a for a, b in zip(ts, ts[1:])), default=0.0)
        return value, t1 - t0 - 0.3, stall


def pawn_document(name="Pawn"):
    """The real pawn: PawnTargetv6.step and pawn_ring.ply at its recorded pose."""
    import numpy as np
    import Part

    from asbuilt_fc.objects import scan as scan_obj

    data = os.environ["ASBUILT_GUI_DATA"]
    pawn = os.path.join(data, "scanner_sim_pawn")
    doc = FreeCAD.newDocument(name)
    doc.UndoMode = 1
    design = doc.addObject("Part::Feature", "Pawn")
    design.Shape = Part.read(os.path.join(pawn, "PawnTargetv6.step"))
    s = scan_obj.make_scan(os.path.join(pawn, "pawn_ring.ply"), doc, units="mm")
    g = json.load(open(os.path.join(pawn, "pawn_geometry.json")))
    u, _, vt = np.linalg.svd(np.array(g["obj_rotation"]))
    rot = u @ vt
    t = -1000.0 * rot @ np.array(g["obj_translation"])
    s.Display.Placement = FreeCAD.Placement(FreeCAD.Matrix(*rot[0], t[0], *rot[1], t[1], *rot[2], t[2], 0, 0, 0, 1))
    doc.recompute()
    doc.clearUndos()
    return doc, design, s


def case_rebuild_pawn():
    """Issue 19 item 4 on the real pawn: Rebuild as-built with the panel's defaults (the faces
    the scan covers preselected), Run, Apply, Deviation map: scan vs model, each undone and
    redone, save, close, reopen; every step timed and its GUI-thread stall measured by a
    heartbeat timer."""
    from PySide import QtGui

    from asbuilt_fc.objects import rebuild_asbuilt as model_obj

    doc, design, s = pawn_document()
    st = result["steps"] = {}
    hb = Heartbeat()
    start = names(doc)

    def label(name):
        found = [l.text() for l in main_window().findChildren(QtGui.QLabel) if l.objectName() == name]
        return found[-1] if found else None

    def models():
        return [o for o in doc.Objects if model_obj.is_asbuilt_model(o)]

    def record(tag, timing, **more):
        _, secs, stall = timing
        st[tag] = dict({"s": secs, "stall": stall, "names": names(doc), "undo": list(doc.UndoNames),
                        "errors": list(result["errors"])}, **more)
        FreeCAD.Console.PrintMessage(f"ISSUE19 {tag}: {secs:.2f} s, stall {stall:.2f} s\n")

    select(design, s)
    timing = hb.step(lambda: (FreeCADGui.runCommand("AsBuilt_RebuildAsBuilt"), pump(5)))
    faces = field("Faces").text() if buttons("Run") else None
    record("open", timing, faces=faces, coverage=label("AsBuiltCoverage"))
    # A Run cancelled from its progress dialog 1.5 s in: nothing made, the panel says so.
    cancel = {}

    def press_cancel():
        w = [d for d in QtGui.QApplication.topLevelWidgets() if isinstance(d, QtGui.QProgressDialog) and d.isVisible()]
        if w:
            cancel["at"] = time.time()
            w[-1].cancel()

    QtCore, _ = qt()
    QtCore.QTimer.singleShot(1500, press_cancel)
    timing = hb.step(lambda: click("Run"))
    cancel["after_cancel_s"] = time.time() - cancel["at"] if "at" in cancel else None
    record("run_cancelled", timing, verdict=label("AsBuiltRebuildVerdict"), **cancel)
    timing = hb.step(lambda: click("Run"))
    record("run", timing, verdict=label("AsBuiltRebuildVerdict"), summary=label("AsBuiltRebuildSummary"))
    timing = hb.step(lambda: (task_button("Apply").click(), pump(5)))
    m = models()
    record("apply", timing, models=len(m), valid=bool(m and m[-1].Valid), faithful=bool(m and m[-1].Faithful),
           faces_out=m[-1].FacesOut if m else None, flagged=list(m[-1].Flagged) if m else None,
           verdict=label("AsBuiltRebuildVerdict"), png=shot("rebuild_applied"))
    timing = hb.step(lambda: click("Deviation map: scan vs model"))
    maps = deviations(doc)
    record("map", timing, maps=len(maps), legends=legends_text(doc),
           on_model=bool(maps and m and maps[-1].Design == m[-1]), png=shot("rebuild_map"))
    close_task()
    for tag in ("undo_map", "undo_model"):
        record(tag, hb.step(lambda: (FreeCADGui.runCommand("Std_Undo"), pump(5))), legends=len(legends(doc)),
               design_visible=bool(design.ViewObject.Visibility))
    for tag in ("redo_model", "redo_map"):
        record(tag, hb.step(lambda: (FreeCADGui.runCommand("Std_Redo"), pump(5))), legends=len(legends(doc)))
    path = os.path.join(OUT, "pawn_rebuilt.FCStd")
    record("save", hb.step(lambda: doc.saveAs(path)))
    saved = names(doc)
    FreeCAD.closeDocument(doc.Name)
    pump(5)
    holder = {}

    def reopen():
        holder["doc"] = FreeCAD.openDocument(path)
        pump(10)

    timing = hb.step(reopen)
    doc = holder["doc"]
    m = models()
    record("reopen", timing, saved=saved, models=len(m), valid=bool(m and m[-1].Valid),
           touched=[o.Name for o in doc.Objects if "Touched" in o.State],
           heavy_touched=[o.Name for o in doc.Objects if "Touched" in o.State
                          and (model_obj.is_asbuilt_model(o) or getattr(getattr(o, "Proxy", None), "Type", "")
                               == "AsBuilt::Deviation")], legends=legends_text(doc),
           png=shot("rebuild_reopened"))


def callouts(doc):
    from asbuilt_fc.viewproviders import deviation as vp

    return vp.callout_texts(doc) if hasattr(vp, "callout_texts") else []


def legends_text(doc):
    from asbuilt_fc.viewproviders import deviation as vp

    return vp.legend_texts(doc)


def case_real_steps():
    """Every real STEP file: a scan sampled from its own surface (tessellation nodes), the
    Deviation map command with the dialog's defaults, Make sections with the panel's defaults.
    FreeCAD must live through all of them; a file FreeCAD reads as a null shape is an error the
    user is told, not a crash."""
    import numpy as np
    import Part

    import asbuilt
    from asbuilt_fc.objects import scan as scan_obj
    from PySide import QtGui

    folder = os.path.join(os.environ["ASBUILT_GUI_DATA"], "step")
    out = result["files"] = {}
    for fname in sorted(os.listdir(folder)):
        if not fname.lower().endswith((".step", ".stp")):
            continue
        rec = out[fname] = {}
        t0 = time.time()
        doc = FreeCAD.newDocument("Real")
        doc.UndoMode = 1
        try:
            shape = Part.read(os.path.join(folder, fname))
        except Exception as e:
            rec["read_error"] = str(e)
            shape = None
        if shape is None or shape.isNull() or not shape.Faces:
            rec["null"] = True
            FreeCAD.closeDocument(doc.Name)
            continue
        design = doc.addObject("Part::Feature", "Design")
        design.Shape = shape
        diag = shape.BoundBox.DiagonalLength
        verts, _ = shape.tessellate(diag / 200.0)
        pts = np.array([[v.x, v.y, v.z] for v in verts], dtype=np.float64)
        if len(pts) > 20000:
            pts = pts[np.linspace(0, len(pts) - 1, 20000).astype(int)]
        ply = os.path.join(OUT, fname + ".ply")
        asbuilt.write_cloud(ply, pts)
        s = scan_obj.make_scan(ply, doc, units="mm")
        doc.recompute()
        n = len(result["errors"])
        select(design, s)
        run_deviation({})
        rec["maps"] = len(deviations(doc))
        if rec["maps"]:
            click("Make sections")
            labels = [l for l in main_window().findChildren(QtGui.QLabel) if l.objectName() == "AsBuiltSectionStatus"]
            rec["sections"] = labels[-1].text() if labels else None
            rec["passed"] = bool(deviations(doc)[-1].Passed)
            close_task()
        rec["errors"] = result["errors"][n:]
        rec["points"] = len(pts)
        rec["s"] = round(time.time() - t0, 1)
        FreeCAD.closeDocument(doc.Name)
        pump(3)
    result["alive"] = True


def case_preferences():
    """Native: Edit > Preferences > AsBuilt (Std_DlgPreferences, the dialog answered): the
    defaults set there are what the next Import scan (points shown, point size) and Deviation
    map (tolerance, pass criterion, max distance) start from."""
    QtCore, QtGui = qt()
    case, truth = machined_case()
    values = {"ToleranceUpper": 0.25, "ToleranceLower": 0.15, "MinWithin": 90.0, "MinMeasured": 60.0,
              "MaxDistance": 4.0, "DisplayLimit": 5000, "PointSize": 4.0}
    seen = result["pref_widgets"] = []
    t0 = time.time()

    def poll():
        w = QtGui.QApplication.activeModalWidget()
        found = w.findChildren(QtGui.QWidget) if w is not None else []
        mine = {c.objectName()[len("AsBuiltPref"):]: c for c in found if c.objectName().startswith("AsBuiltPref")}
        if not mine:
            if time.time() - t0 < 30:
                QtCore.QTimer.singleShot(200, poll)
            return
        seen.extend(sorted(mine))
        for k, v in values.items():
            mine[k].setValue(v)
        box = [b for b in w.findChildren(QtGui.QDialogButtonBox)][0]
        box.button(QtGui.QDialogButtonBox.Ok).click()

    QtCore.QTimer.singleShot(300, poll)
    FreeCADGui.runCommand("Std_DlgPreferences")
    pump(5)
    import Part

    doc = FreeCAD.newDocument("Prefs")
    design = doc.addObject("Part::Feature", "Design")
    design.Shape = Part.read(os.path.join(case, "design.step"))
    doc.recompute()
    answer_folder_dialog(os.path.join(case, "scan.ply"), result["dialogs"])
    FreeCADGui.runCommand("AsBuilt_ImportScan")
    pump(10)
    from asbuilt_fc.objects import scan as scan_obj

    scans = [o for o in doc.Objects if scan_obj.is_scan(o)]
    result["displayed"] = [[o.PointCount, o.DisplayedPoints, o.Display.ViewObject.PointSize] for o in scans]
    import numpy as np

    from asbuilt_fc.objects import register as reg_obj

    s = max(scans, key=lambda o: o.PointCount)
    select(design, s)
    run_deviation(None)
    m = deviations(doc)[-1]
    result["map"] = [m.TolUpper, m.TolLower, m.MinWithin, m.MaxDistance, getattr(m, "MinMeasured", None)]
    close_task()



def case_nodata():
    """Issue 26 item 2 in the GUI: a deviation map of a scan that measured nothing (placed 1 m
    off its design) says NO DATA, in grey, in the panel and on the legend: never PASS."""
    from asbuilt_fc.viewproviders import deviation as vp
    from PySide import QtGui

    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    p = scan.Display.Placement
    p.Base = p.Base + FreeCAD.Vector(1000, 0, 0)
    scan.Display.Placement = p
    doc.recompute()
    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 1000.0, "Max distance": 5.0})
    labels = []
    for _ in range(100):  # the panel opens once the command has returned
        pump(2, 0.05)
        labels = [l for l in main_window().findChildren(QtGui.QLabel) if l.objectName() == "AsBuiltVerdict"]
        if labels:
            break
    m = deviations(doc)[-1]
    result["nodata"] = {"verdict": labels[-1].text() if labels else None, "legend_texts": vp.legend_texts(doc),
                        "passed": bool(m.Passed), "summary_verdict": json.loads(m.Summary)["verdict"],
                        "png": shot("nodata")}

def translatable_strings(*roots):
    """``(context, text)`` of every ``QT_TRANSLATE_NOOP(...)`` / ``translate(...)`` call with
    literal arguments in the Python files under ``roots``: what lupdate extracts into a .ts file."""
    import ast

    files = []
    for root in roots:
        if os.path.isfile(root):
            files.append(root)
        for dirpath, _, names_ in os.walk(root):
            files += [os.path.join(dirpath, n) for n in names_ if n.endswith(".py")]
    out = set()
    for path in files:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                    and node.func.id in ("QT_TRANSLATE_NOOP", "translate") and len(node.args) >= 2 \
                    and all(isinstance(x, ast.Constant) and isinstance(x.value, str) for x in node.args[:2]):
                out.add((node.args[0].value, node.args[1].value))
    return out


def case_translations():
    """Gap 5 of issue 19: the workbench's strings are ready for translation. A translator that
    knows exactly what lupdate would extract from the sources (the marked strings, in their
    contexts; each rendered as «text», as a compiled .qm would render its translations) is
    installed: every command's menu text and tooltip, the menu, the task panels' titles and the
    settings dialog's title follow it; without it they read as before."""
    QtCore, QtGui = qt()
    from asbuilt_fc import commands
    from asbuilt_fc.commands import worker

    pairs = translatable_strings(os.path.join(WB_DIR, "asbuilt_fc"), os.path.join(WB_DIR, "InitGui.py"))
    result["pairs"] = sorted(pairs)

    def actions():
        out = {}
        for c in commands.TOOLBAR:
            acts = [x for x in main_window().findChildren(QtGui.QAction) if x.objectName() == c]
            out[c] = [acts[0].text(), acts[0].toolTip()] if acts else None
        return out

    def menus():
        return [x.text() for x in main_window().menuBar().actions()]

    def panel_texts(panel):
        """The fixed texts of a panel: buttons, check boxes, group titles, form labels, table headers."""
        form = getattr(panel, "form_content", None) or panel.form
        out = [b.text() for b in form.findChildren(QtGui.QAbstractButton) if b.text()]
        out += [g.title() for g in form.findChildren(QtGui.QGroupBox) if g.title()]
        for f in form.findChildren(QtGui.QFormLayout):
            for row in range(f.rowCount()):
                lab = f.itemAt(row, QtGui.QFormLayout.LabelRole)
                if lab and lab.widget() and hasattr(lab.widget(), "text") and lab.widget().text():
                    out.append(lab.widget().text())
        for t in form.findChildren(QtGui.QTableWidget):
            out += [t.horizontalHeaderItem(i).text() for i in range(t.columnCount()) if t.horizontalHeaderItem(i)]
        return out

    def panel_titles(doc, design, scan, tag):
        titles, dialogs = {}, []
        texts = st.setdefault(tag + "_texts", {})
        progress_titles = st.setdefault(tag + "_progress", [])
        real_run = worker.run_with_progress

        def recording(title, fn, progress):
            progress_titles.append(title)
            return real_run(title, fn, progress)

        worker.run_with_progress = recording
        try:
            answer_settings({}, dialogs)
            select(design, scan)
            FreeCADGui.runCommand("AsBuilt_Deviation")
            pump(10)
            titles["AsBuilt_Deviation"] = worker._panel.form.windowTitle() if worker._panel else None
            texts["AsBuilt_Deviation"] = panel_texts(worker._panel) if worker._panel else None
            # A message box title: Make sections with an axis that is no vector.
            field("Axis").setText("x") if "Axis" in texts["AsBuilt_Deviation"] else \
                field("«Axis»").setText("x")
            click("Make sections" if "Make sections" in texts["AsBuilt_Deviation"] else "«Make sections»")
            st.setdefault(tag + "_errors", list(result["errors"]))
            result["errors"].clear()
            for cmd, sel in (("AsBuilt_Clean", (scan,)), ("AsBuilt_RegisterDesign", (design, scan)),
                             ("AsBuilt_RebuildAsBuilt", (design, scan)), ("AsBuilt_PickPairs", (design, scan))):
                select(*sel)
                FreeCADGui.runCommand(cmd)
                pump(10)
                titles[cmd] = worker._panel.form.windowTitle() if worker._panel else None
                texts[cmd] = panel_texts(worker._panel) if worker._panel else None
                close_task()
            close_task()
        finally:
            worker.run_with_progress = real_run
        result.setdefault("panel_shots", []).append(shot(f"translations_{tag}"))
        return titles, dialogs

    class Marked(QtCore.QTranslator):
        """Translates the extracted strings only (a .qm made from them), as «text»."""

        def translate(self, context, source, disambiguation=None, n=-1):
            key = (context.decode() if isinstance(context, bytes) else context,
                   source.decode() if isinstance(source, bytes) else source)
            return f"«{key[1]}»" if key in pairs else None

    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}
    st["english"] = {"actions": actions(), "menus": menus()}
    st["english"]["panels"], st["english"]["dialogs"] = panel_titles(doc, design, scan, "english")
    def language_changed():
        # What Edit > Preferences > General > Language does after loading a .qm: the main window
        # gets a LanguageChange and FreeCAD retranslates every command and the workbench's menus.
        QtCore.QCoreApplication.sendEvent(main_window(), QtCore.QEvent(QtCore.QEvent.LanguageChange))
        pump(20)

    tr = Marked()
    QtCore.QCoreApplication.installTranslator(tr)
    language_changed()
    try:
        st["marked"] = {"actions": actions(), "menus": menus()}
        st["marked"]["panels"], st["marked"]["dialogs"] = panel_titles(doc, design, scan, "marked")
    finally:
        QtCore.QCoreApplication.removeTranslator(tr)
        language_changed()
    st["removed"] = {"actions": actions(), "menus": menus()}


def case_reopen_untouched():
    """Gap of issue 19: a deviation map made, undone and redone (Std_Undo, Std_Redo), the
    document saved and reopened: no object reads Touched (a recompute would measure nothing)."""
    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}

    def state(tag, d):
        st[tag] = {"touched": [o.Name for o in d.Objects if "Touched" in o.State],
                   "states": {o.Name: list(o.State) for o in d.Objects}, "undo": list(d.UndoNames),
                   "redo": list(d.RedoNames)}

    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.2})
    close_task()
    state("mapped", doc)
    # The same map saved and reopened without undo/redo, for comparison.
    plain = os.path.join(OUT, "plain.FCStd")
    doc.saveAs(plain)
    FreeCAD.closeDocument(doc.Name)
    pump(5)
    d2 = FreeCAD.openDocument(plain)
    pump(10)
    state("plain_reopened", d2)
    FreeCAD.closeDocument(d2.Name)
    pump(5)
    doc, design, scan = open_design_and_scan(case, truth)
    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.2})
    close_task()
    FreeCADGui.runCommand("Std_Undo")
    pump(5)
    state("undone", doc)
    FreeCADGui.runCommand("Std_Redo")
    pump(5)
    state("redone", doc)
    path = os.path.join(OUT, "reopen.FCStd")
    doc.saveAs(path)
    state("saved", doc)
    FreeCAD.closeDocument(doc.Name)
    pump(5)
    doc = FreeCAD.openDocument(path)
    pump(10)
    state("reopened", doc)
    st["reopened"]["png"] = shot("reopen_untouched")
    import asbuilt

    threads, undo = record_threads(asbuilt, "inspect")
    try:
        FreeCADGui.runCommand("Std_Refresh")
        pump(5)
    finally:
        undo()
    state("refreshed", doc)
    st["refreshed"]["inspects"] = len(threads)


def gl_viewport():
    """The 3D view's OpenGL viewport widget (where X mouse events land)."""
    _, QtGui = qt()
    views = [w for w in main_window().findChildren(QtGui.QWidget)
             if w.metaObject().className() in ("Gui::View3DInventorViewer", "SIM::Coin3D::Quarter::QuarterWidget")
             and w.isVisible()]
    if not views:
        raise RuntimeError("no visible 3D viewer: " + str(sorted(set(
            w.metaObject().className() for w in main_window().findChildren(QtGui.QWidget)))))
    return views[-1].viewport() if hasattr(views[-1], "viewport") else views[-1]


def x_click(point, log=None):
    """A real X mouse click (xdotool) on the 3D view where ``point`` (x, y, z) shows: the pointer
    is moved there and the position the viewer's own mouse-move event reports (Coin pixels) is
    compared with the point's (``getPointOnScreen``); the pointer is corrected until they agree
    (under Xvfb the Coin event position was 12 px / 39 px off Qt's mapToGlobal), then clicked."""
    import subprocess

    from pivy import coin

    QtCore, _ = qt()
    view = FreeCADGui.activeDocument().activeView()
    x, y = view.getPointOnScreen(FreeCAD.Vector(*point))  # Coin pixels, y from the bottom
    vp = gl_viewport()
    seen = []

    def moved(node):
        seen.append(tuple(node.getEvent().getPosition().getValue()))

    typ = coin.SoLocation2Event.getClassTypeId()
    cb = view.addEventCallbackPivy(typ, moved)
    g = vp.mapToGlobal(QtCore.QPoint(int(x), int(vp.height() - 1 - y)))
    gx, gy, tries = g.x(), g.y(), []
    try:
        for _ in range(4):
            seen.clear()
            subprocess.run(["xdotool", "mousemove", str(gx), str(gy)], check=True, timeout=20)
            pump(10, 0.02)
            if not seen:  # no move event (already there): nudge
                subprocess.run(["xdotool", "mousemove", str(gx + 3), str(gy + 3)], check=True, timeout=20)
                pump(5, 0.02)
                seen.clear()
                subprocess.run(["xdotool", "mousemove", str(gx), str(gy)], check=True, timeout=20)
                pump(10, 0.02)
            ex, ey = seen[-1] if seen else (x, y)
            tries.append([gx, gy, int(ex), int(ey)])
            if (int(ex), int(ey)) == (int(x), int(y)):
                break
            gx, gy = gx + int(x - ex), gy - int(y - ey)
    finally:
        view.removeEventCallbackPivy(typ, cb)
    subprocess.run(["xdotool", "click", "1"], check=True, timeout=20)
    pump(30, 0.03)
    if log is not None:
        from asbuilt_fc.commands import worker

        panel = worker._panel
        log.append({"coin": [int(x), int(y)], "tries": tries, "viewport": [vp.width(), vp.height()],
                    "coin_size": list(view.getSize()) if hasattr(view, "getSize") else None,
                    "event": list(getattr(panel, "last_click", None) or [])})


def case_label_points():
    """Issue 19: user-picked call-outs. In the deviation panel, "Label points" down, a real X
    click (xdotool) on the map in the 3D view labels the nearest scan point with its deviation
    (P1, P2 ...) in the scene and in the panel's list, one undo step each; Undo/Redo take it
    back and give it back; Clear labels (one step) removes them; they are saved with the
    document and come back on reopening; the HTML report lists them."""
    import numpy as np

    from asbuilt_fc.objects import deviation as dev_obj

    QtCore, QtGui = qt()
    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}
    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.2})
    m = deviations(doc)[-1]
    r = dev_obj.load_results(m)
    pts, dev, face = np.asarray(r["points"]), np.asarray(r["distance"]), np.asarray(r["face"])
    # Targets: measured points on the top face (seen from above), near the middle and a quarter off.
    view = FreeCADGui.activeDocument().activeView()
    view.setViewDirection((0.0, 0.0, -1.0))
    view.fitAll()
    pump(10, 0.02)
    good = (face >= 0) & (np.abs(dev) < 0.3)
    top = np.where(good & (pts[:, 2] >= pts[good, 2].max() - 0.5))[0]
    c = pts[top].mean(axis=0)
    span = pts[top].max(axis=0) - pts[top].min(axis=0)
    targets = []
    for off in ((0.0, 0.0), (0.25, 0.2)):
        aim = c + np.array([off[0] * span[0], off[1] * span[1], 0.0])
        targets.append(int(top[np.argmin(((pts[top, :2] - aim[:2]) ** 2).sum(axis=1))]))
    st["targets"] = [{"index": i, "point": pts[i].tolist(), "deviation": float(dev[i]), "face": int(face[i]) + 1}
                     for i in targets]
    clicks = st["clicks"] = []

    def state(tag, d=None, png=None):
        d = d or doc
        mm = deviations(d)[-1]
        from asbuilt_fc.viewproviders import deviation as vp

        st[tag] = {"labelled": list(mm.LabelledPoints), "list": list_texts("AsBuiltLabelledPoints"),
                   "scene": vp.picked_texts(d), "undo": list(d.UndoNames), "redo": list(d.RedoNames),
                   "status": label_text("AsBuiltLabelStatus"), "touched": "Touched" in mm.State,
                   "selection": [o.Name for o in FreeCADGui.Selection.getSelection()]}
        if png:
            st[tag]["png"] = shot(png, fit=False)

    state("made")
    # A click with the button up labels nothing (the view's own selection).
    x_click(pts[targets[0]], clicks)
    state("not_labelling")
    FreeCADGui.Selection.clearSelection()
    label = [b for b in main_window().findChildren(QtGui.QPushButton) if b.objectName() == "AsBuiltLabelPoints"]
    st["has_button"] = bool(label)
    label[-1].click()
    pump(5)
    st["button_down"] = label[-1].isChecked()
    x_click(pts[targets[0]], clicks)
    state("label1", png="label_points_1")
    x_click(pts[targets[1]], clicks)
    state("label2", png="label_points_2")
    FreeCADGui.runCommand("Std_Undo")
    pump(10)
    state("undo1")
    FreeCADGui.runCommand("Std_Redo")
    pump(10)
    state("redo1")
    label[-1].click()  # up again: a click labels nothing
    pump(5)
    x_click(c + np.array([-0.25 * span[0], -0.2 * span[1], 0.0]), clicks)
    state("button_up")
    # The report lists them.
    folder = os.path.join(OUT, "report")
    os.makedirs(folder, exist_ok=True)
    answer_folder_dialog(folder, result["dialogs"])
    click("Export report…")
    html_path = os.path.join(folder, "report.html")
    st["report_has_section"] = False
    if os.path.isfile(html_path):
        text = open(html_path, encoding="utf-8").read()
        at = text.find("labelled-points")
        st["report_has_section"] = at >= 0
        st["report_section"] = text[at:at + 2000] if at >= 0 else ""
    # Saved with the document, back on reopening (panel and scene).
    path = os.path.join(OUT, "labels.FCStd")
    doc.saveAs(path)
    close_task()
    FreeCAD.closeDocument(doc.Name)
    pump(5)
    doc = FreeCAD.openDocument(path)
    pump(10)
    m = deviations(doc)[-1]
    m.ViewObject.Proxy.doubleClicked(m.ViewObject)
    pump(10)
    view = FreeCADGui.activeDocument().activeView()
    view.setViewDirection((0.0, 0.0, -1.0))
    view.fitAll()
    pump(10)
    state("reopened", doc, png="label_points_reopened")
    click("Clear labels")
    pump(10)
    state("cleared", doc)
    FreeCADGui.runCommand("Std_Undo")
    pump(10)
    state("clear_undone", doc)
    close_task()


def case_property_undo():
    """Issue 19: a map's tolerance typed into the property editor, Recompute, then Std_Undo and
    Std_Redo: what the undo stack holds and what the map shows after each."""
    import asbuilt

    case, truth = machined_case()
    doc, design, scan = open_design_and_scan(case, truth)
    st = result["steps"] = {}
    select(design, scan)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.2, "Pass when within ≥": 95.0})
    close_task()
    m = deviations(doc)[-1]
    threads, undo = record_threads(asbuilt, "inspect")

    name = m.Name

    def state(tag):
        if name not in [x.Name for x in doc.Objects]:  # the Undo took the map away
            st[tag] = {"alive": False, "undo": list(doc.UndoNames), "redo": list(doc.RedoNames)}
            return
        o = json.loads(m.Summary)["overall"]
        st[tag] = {"tol": [m.TolUpper, m.TolLower], "within": o.get("within_share"), "touched": "Touched" in m.State,
                   "undo": list(doc.UndoNames), "redo": list(doc.RedoNames), "inspects": len(threads),
                   "legend": legends_text(doc), "computed_with": m.ComputedWith,
                   "active": FreeCAD.getActiveTransaction() if hasattr(FreeCAD, "getActiveTransaction") else None,
                   "alive": True}

    try:
        state("made")
        edit_property(m, "TolUpper", "0.45")
        state("edited")
        FreeCADGui.runCommand("Std_Refresh")
        pump(10)
        state("recomputed")
        FreeCADGui.runCommand("Std_Undo")
        pump(10)
        state("undo1")
        FreeCADGui.runCommand("Std_Refresh")
        pump(10)
        state("undo1_recomputed")
        FreeCADGui.runCommand("Std_Redo")
        pump(10)
        state("redo1")
        FreeCADGui.runCommand("Std_Refresh")
        pump(10)
        state("redo1_recomputed")
    finally:
        undo()


def callout_scene(view):
    """The worst-point call-outs in ``view``'s scene graph as drawn, whatever made them: dicts
    ``text``, ``anchor`` (world), ``line`` (empty lines above the text), ``screen`` (px, y up)
    and ``box`` (the text's screen box: 13 px lines, 8 px a character, the two leading blanks in)."""
    from pivy import coin

    sg = view.getSceneGraph()
    out = []
    for k in range(sg.getNumChildren()):
        root = sg.getChild(k)
        if str(root.getName()) != "AsBuiltCallouts":
            continue
        for j in range(root.getNumChildren()):
            sep = root.getChild(j)
            if not sep.isOfType(coin.SoSeparator.getClassTypeId()):
                continue
            kids = [sep.getChild(i) for i in range(sep.getNumChildren())]
            col = [c for c in kids if c.isOfType(coin.SoBaseColor.getClassTypeId())][0].rgb[0]
            if tuple(round(v, 3) for v in col.getValue()) != (0.0, 0.0, 0.0):
                continue  # a user's labelled point (blue)
            a = [c for c in kids if c.isOfType(coin.SoCoordinate3.getClassTypeId())][0].point[0].getValue()
            t = [c for c in kids if c.isOfType(coin.SoText2.getClassTypeId())][0]
            lines = [t.string[i].getString() for i in range(t.string.getNum())]
            line = len(lines) - 1
            x, y = view.getPointOnScreen(*a)
            top = y + 13 - 13 * line
            out.append({"text": lines[-1].strip(), "anchor": list(a), "line": line, "screen": [x, y],
                        "box": [x, top - 16, x + 8 * len(lines[-1]), top + 1]})
    return out


def case_callouts_pawn():
    """The worst-point call-outs of the real pawn's map (pawn_ring.ply at its recorded pose,
    ±0.1 mm): the worst points cluster on the proud ring; the call-outs, seen isometric, from
    the station and along the axes, with their anchors and label boxes on the screen."""
    import numpy as np
    import Part

    from asbuilt_fc.objects import scan as scan_obj
    from asbuilt_fc.objects import deviation as dev_obj

    pawn = os.path.join(os.environ["ASBUILT_GUI_DATA"], "scanner_sim_pawn")
    doc = FreeCAD.newDocument("Pawn")
    design = doc.addObject("Part::Feature", "Pawn")
    design.Shape = Part.read(os.path.join(pawn, "PawnTargetv6.step"))
    s = scan_obj.make_scan(os.path.join(pawn, "pawn_ring.ply"), doc, units="mm")
    rot_t = pawn_pose()
    rot, t = rot_t[:3, :3], rot_t[:3, 3]
    s.Display.Placement = FreeCAD.Placement(FreeCAD.Matrix(*rot[0], t[0], *rot[1], t[1], *rot[2], t[2], 0, 0, 0, 1))
    doc.recompute()
    FreeCADGui.ActiveDocument.ActiveView.setAxisCross(False)
    select(design, s)
    run_deviation({"Symmetric (±)": True, "Upper tolerance +": 0.1, "Pass when within ≥": 95.0})
    m = deviations(doc)[-1]
    st = result["steps"] = {}
    st["diagonal"] = design.Shape.BoundBox.DiagonalLength
    r = dev_obj.load_results(m)
    worst = [w for w in json.loads(m.Summary)["worst"] if w["face"] >= 0][:5]
    p = np.asarray(r["points"], dtype=np.float64)[[w["index"] for w in worst]]
    st["summary_worst_spread_mm"] = float(max(np.linalg.norm(a - b) for a in p for b in p))
    st["summary_worst"] = worst
    view = FreeCADGui.activeDocument().activeView()
    views = {"iso": None, "station": view_from_station(s, design), "front": (0, 1, 0), "top": (0, 0, -1),
             "right": (-1, 0, 0)}
    st["views"] = {}
    for name, direction in views.items():
        # As shot(), at the view's own size: the picture shows the labels where the screen does
        # (SoText2 keeps its pixel size in a picture of another size, the anchors scale).
        if direction is not None:
            view.setViewDirection(tuple(float(v) for v in direction))
        else:
            view.viewIsometric()
        view.fitAll()
        pump(10)
        w, h = view.getSize()
        png = os.path.join(OUT, f"callouts_pawn_{name}.png")
        view.saveImage(png, w, h, "Current")
        st["views"][name] = {"png": png, "callouts": callout_scene(view), "size": [w, h]}
    close_task()


CASES = {"callouts_pawn": case_callouts_pawn, "property_undo": case_property_undo, "label_points": case_label_points, "reopen_untouched": case_reopen_untouched, "color_range": case_color_range, "max_distance_auto": case_max_distance_auto, "session_pawn": case_session_pawn, "translations": case_translations, "min_measured": case_min_measured, "recompute_pawn": case_recompute_pawn, "join_rejected": case_join_rejected,
         "rebuild_pawn": case_rebuild_pawn, "nodata": case_nodata, "preferences": case_preferences, "real_steps": case_real_steps, "pawn": case_pawn, "register_group": case_register_group, "session": case_session, "step_names": case_step_names, "widths": case_widths, "dialogs": case_dialogs, "sections": case_sections, "tolerance": case_tolerance, "export": case_export, "undo": case_undo, "undo_others": case_undo_others, "legend": case_legend}


def main():
    setup()
    CASES[CASE]()
    result["ok"] = True


try:
    main()
except BaseException:
    result["traceback"] = traceback.format_exc()
finally:
    with open(os.path.join(OUT, "result.json"), "w") as f:
        json.dump(result, f, indent=1, default=str)
    try:
        for name in list(FreeCAD.listDocuments()):
            FreeCAD.closeDocument(name)
    except Exception:
        pass
    from PySide import QtCore, QtGui

    QtCore.QTimer.singleShot(0, QtGui.QApplication.quit)
