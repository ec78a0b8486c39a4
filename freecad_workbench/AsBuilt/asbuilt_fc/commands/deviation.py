"""Deviation map: select a design (Part object) and an AsBuilt scan; the exact deviations are
measured on a worker thread and added as an ``AsBuilt::Deviation`` with a coloured display, a
colour-bar legend in the 3D view, and a task panel with the per-face table (selecting a row
highlights the face) and Export report. One undo step; Cancel leaves the document as it was.
"""
import json
import os

import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc.objects import deviation as dev_obj
from asbuilt_fc.objects import scan as scan_obj
from . import worker

__title__ = "Deviation map"
__doc__ = ("Colour the selected scan by its exact signed distance to the selected design, with "
           "statistics per face, a verdict against the tolerance and an HTML/JSON/CSV report")


def _selection():
    sel = FreeCADGui.Selection.getSelection()
    scans = [o for o in sel if scan_obj.is_scan(o)]
    designs = [o for o in sel if not scan_obj.is_scan(o) and hasattr(o, "Shape") and not o.Shape.isNull()
               and o.Shape.Faces]
    return designs, scans


class CommandDeviation:
    def GetResources(self):
        return {"Pixmap": asbuilt_fc.icon("AsBuilt_Deviation"), "MenuText": __title__, "ToolTip": __doc__}

    def IsActive(self):
        if FreeCAD.ActiveDocument is None:
            return False
        designs, scans = _selection()
        return bool(designs) and bool(scans)

    def Activated(self):
        designs, scans = _selection()
        if not designs or not scans:
            worker.show_error(__title__, "select a design (Part object) and an AsBuilt scan")
            return
        if not worker.free_task_view(__title__):
            return
        obj = self.run(designs[0], scans[0])
        if obj is not None:
            worker.show_panel(TaskDeviation(obj), __title__)

    def run(self, design, scan, tol=0.1, face_tolerances=None, max_distance=10.0, mode="shortest",
            scale="banded"):
        """Measures and adds the deviation object; returns it, or None when cancelled or failed
        (the error is shown, the document unchanged)."""
        progress = asbuilt.Progress()
        try:
            up, lo = (tol, tol) if not isinstance(tol, (tuple, list)) else tol
            ft = dev_obj.parse_face_tolerances(face_tolerances)
            inputs = dev_obj.inputs_of(design, scan)
            result = worker.run_with_progress(
                f"Measuring {scan.Label} against {design.Label}",
                lambda: dev_obj.compute(inputs, (up, lo), ft, max_distance, mode, scale, progress),
                progress,
            )
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            obj = dev_obj.make_deviation(design, scan, (up, lo), face_tolerances, max_distance, mode, scale,
                                         result=result)
            worker.record(
                "from asbuilt_fc.objects import deviation\n"
                f"deviation.make_deviation(App.ActiveDocument.getObject({design.Name!r}), "
                f"App.ActiveDocument.getObject({scan.Name!r}), ({up!r}, {lo!r}), {face_tolerances!r}, "
                f"{max_distance!r}, {mode!r}, {scale!r})"
            )
            if FreeCAD.GuiUp:
                from asbuilt_fc.viewproviders.deviation import show_legend

                show_legend(obj)
            return obj
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: deviation map cancelled\n")
        except Exception as e:
            worker.show_error(__title__, e)
        return None


class TaskDeviation:
    """Task panel: verdict, overall numbers, the per-face table and Export report."""

    COLUMNS = ["Face", "Points", "Min", "Max", "Mean", "RMS", "P50", "Within %", "Tolerance", "Verdict"]

    def __init__(self, obj):
        from PySide import QtGui

        self.obj = obj
        s = json.loads(obj.Summary or "{}")
        w = QtGui.QWidget()
        w.setWindowTitle(__title__)
        lay = QtGui.QVBoxLayout(w)
        o = s.get("overall", {})
        verdict = QtGui.QLabel(
            f"<b style='font-size:16px;color:{'#2a9d3a' if obj.Passed else '#c62828'}'>"
            f"{'PASS' if obj.Passed else 'FAIL'}</b> &nbsp; {o.get('count', 0)} points, "
            f"{s.get('no_data', 0)} without data<br>median {o.get('p50', float('nan')):+.4f} mm, "
            f"RMS {o.get('rms', float('nan')):.4f} mm, {100 * o.get('within_share', 0):.2f} % within")
        lay.addWidget(verdict)
        faces = [f for f in s.get("faces", []) if f["summary"]["count"] > 0]
        self.table = QtGui.QTableWidget(len(faces), len(self.COLUMNS))
        self.table.setHorizontalHeaderLabels(self.COLUMNS)
        self.table.setSelectionBehavior(QtGui.QAbstractItemView.SelectRows)
        self.table.setEditTriggers(QtGui.QAbstractItemView.NoEditTriggers)
        self.faces = []
        for row, f in enumerate(faces):
            m, t = f["summary"], f["tolerance"]
            tol = f"±{t['upper']}" if t["upper"] == t["lower"] else f"+{t['upper']}/-{t['lower']}"
            cells = [f"Face{f['face'] + 1}", str(m["count"]), f"{m['min']:+.4f}", f"{m['max']:+.4f}",
                     f"{m['mean']:+.4f}", f"{m['rms']:.4f}", f"{m['p50']:+.4f}",
                     f"{100 * m['within_share']:.2f}", tol, "pass" if f["pass"] else "FAIL"]
            for col, text in enumerate(cells):
                item = QtGui.QTableWidgetItem(text)
                if not f["pass"]:
                    item.setBackground(QtGui.QColor(253, 236, 234))
                self.table.setItem(row, col, item)
            self.faces.append(f["face"])
        self.table.resizeColumnsToContents()
        self.table.itemSelectionChanged.connect(self.on_select)
        lay.addWidget(self.table)
        button = QtGui.QPushButton("Export report…")
        # clicked(bool) passes `checked`: never let it reach on_export's folder.
        button.clicked.connect(lambda *_: self.on_export())
        lay.addWidget(button)
        # Sections: planes normal to an axis.
        box = QtGui.QGroupBox("Sections")
        grid = QtGui.QFormLayout(box)
        self.sec_axis = QtGui.QLineEdit("0, 0, 1")
        self.sec_origin = QtGui.QLineEdit("0, 0, 0")
        self.sec_step = QtGui.QLineEdit("10")
        self.sec_count = QtGui.QLineEdit("5")
        self.sec_slab = QtGui.QLineEdit("1")
        for label, edit in (("Axis", self.sec_axis), ("First plane through", self.sec_origin),
                            ("Step (mm)", self.sec_step), ("Count", self.sec_count),
                            ("Slab ± (mm)", self.sec_slab)):
            grid.addRow(label, edit)
        make = QtGui.QPushButton("Make sections")
        make.clicked.connect(self.on_sections)
        grid.addRow(make)
        lay.addWidget(box)
        self.form = w

    def on_sections(self):
        """Cuts design and scan by the planes in the Sections fields; returns the group."""
        try:
            vec = lambda t: [float(x) for x in t.replace(";", ",").split(",")]  # noqa: E731
            axis, origin = vec(self.sec_axis.text()), vec(self.sec_origin.text())
            if len(axis) != 3 or len(origin) != 3:
                raise asbuilt.InvalidInputError("axis and first plane need three numbers each (x, y, z)")
            group = dev_obj.make_sections(self.obj, axis=axis, origin=origin, step=float(self.sec_step.text()),
                                          count=int(self.sec_count.text()), slab=float(self.sec_slab.text()))
            self.obj.Document.recompute()
            return group
        except Exception as e:
            worker.show_error("Sections", e)
        return None

    def selected_face(self):
        rows = sorted(set(i.row() for i in self.table.selectedItems()))
        return self.faces[rows[0]] if rows else None

    def on_select(self):
        """Selects the row's face of the design and outlines it in magenta (a colour no map
        uses: the design is not selectable, so no selection green, while its map is shown)."""
        face = self.selected_face()
        FreeCADGui.Selection.clearSelection()
        self.clear_outline()
        if face is not None and self.obj.Design is not None:
            FreeCADGui.Selection.addSelection(self.obj.Design, f"Face{face + 1}")
            self.outline = face_outline(self.obj.Design, face)

    def clear_outline(self):
        view, node = getattr(self, "outline", None) or (None, None)
        self.outline = None
        if view is not None:
            try:
                view.getSceneGraph().removeChild(node)
            except Exception:
                pass

    def on_export(self, folder=None):
        """Asks for a folder (unless given) and writes the report there (off the GUI thread,
        with progress and Cancel); returns the files, or None when cancelled or failed."""
        from PySide import QtGui

        if folder is None:
            folder = QtGui.QFileDialog.getExistingDirectory(FreeCADGui.getMainWindow(), "Report folder")
            if not folder:
                return None
        if not isinstance(folder, (str, os.PathLike)):
            raise TypeError(f"report folder: expected a path, got {folder!r}")
        folder = os.fspath(folder)
        overwrite = False
        if os.path.exists(os.path.join(folder, "report.html")):
            answer = QtGui.QMessageBox.question(
                FreeCADGui.getMainWindow(), "Export report",
                f"{folder} already holds a report. Replace it?",
                QtGui.QMessageBox.Yes | QtGui.QMessageBox.No, QtGui.QMessageBox.No)
            if answer != QtGui.QMessageBox.Yes:
                return None
            overwrite = True
        progress = asbuilt.Progress()
        try:
            inputs = dev_obj.report_inputs(self.obj)
            files = worker.run_with_progress(
                f"Writing the report of {self.obj.Label}",
                lambda: dev_obj.write_report(inputs, folder, overwrite=overwrite, progress=progress),
                progress)
            FreeCAD.Console.PrintMessage(f"AsBuilt: report written to {os.path.join(folder, 'report.html')}\n")
            return files
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: export report cancelled\n")
        except Exception as e:
            worker.show_error("Export report", e)
        return None

    def getStandardButtons(self):
        from PySide import QtGui

        return int(QtGui.QDialogButtonBox.Close)

    def reject(self):
        self.clear_outline()
        FreeCADGui.Selection.clearSelection()
        FreeCADGui.Control.closeDialog()
        return True


def face_outline(design, face, rgb=(1.0, 0.0, 1.0), width=4.0):
    """Draws the edges of ``design``'s face ``face`` (0-based) over the 3D view; returns
    ``(view, node)`` (None when there is no view)."""
    from pivy import coin

    gdoc = FreeCADGui.getDocument(design.Document.Name)
    view = getattr(gdoc, "ActiveView", None)
    if view is None or not hasattr(view, "getSceneGraph"):
        return None
    shape = design.Shape.Faces[face]
    pl = design.getGlobalPlacement() if hasattr(design, "getGlobalPlacement") else design.Placement
    shape = shape.copy()
    shape.Placement = pl
    root = coin.SoAnnotation()
    style = coin.SoDrawStyle()
    style.lineWidth = width
    root.addChild(style)
    light = coin.SoLightModel()
    light.model = coin.SoLightModel.BASE_COLOR
    root.addChild(light)
    col = coin.SoBaseColor()
    col.rgb = rgb
    root.addChild(col)
    diag = max(shape.BoundBox.DiagonalLength, 1e-6)
    for e in shape.Edges:
        try:
            pts = e.discretize(Deflection=diag / 500.0)
        except Exception:
            continue
        if len(pts) < 2:
            continue
        coords = coin.SoCoordinate3()
        coords.point.setValues(0, len(pts), [(p.x, p.y, p.z) for p in pts])
        root.addChild(coords)
        line = coin.SoLineSet()
        line.numVertices.setValue(len(pts))
        root.addChild(line)
    view.getSceneGraph().addChild(root)
    return view, root


FreeCADGui.addCommand("AsBuilt_Deviation", CommandDeviation())
