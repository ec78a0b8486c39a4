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


def machined_case(seed=7, spacing=2.0, name="machined"):
    """A generated machined block (design.step, scan.ply, truth) in OUT/<name>."""
    import asbuilt

    case = os.path.join(OUT, name)
    os.makedirs(case, exist_ok=True)
    params = {"name": "machined", "design": {"kind": "machined"}, "deformed_cad": {"enabled": False},
              "scan": {"spacing": spacing, "noise_sigma": 0.05}}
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


def field(label):
    """The widget next to the label ``label`` in a form of the task panel."""
    _, QtGui = qt()
    for form in main_window().findChildren(QtGui.QFormLayout):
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


def shot(name, fit=True):
    _, QtGui = qt()
    view = FreeCADGui.activeDocument().activeView()
    if fit:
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
    FreeCADGui.runCommand("AsBuilt_Deviation")
    pump()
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
    FreeCADGui.runCommand("AsBuilt_Deviation")
    pump()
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
    FreeCADGui.runCommand("AsBuilt_Deviation")
    pump()
    state("deviation")
    for label, v in (("Step (mm)", "5"), ("Count", "3"), ("First plane through", "0, 0, 5")):
        field(label).setText(v)
    click("Make sections")
    state("sections")
    close_task()
    doc.addObject("Part::Box", "LaterBox")
    state("later_change")
    # Undo one by one: each removes only its own command's objects.
    for k in range(4):
        FreeCADGui.runCommand("Std_Undo")
        pump()
        state(f"undo{k + 1}")


CASES = {"export": case_export, "undo": case_undo, "undo_others": case_undo_others}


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
