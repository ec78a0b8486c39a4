"""Deviation map: select a design (Part object) and an AsBuilt scan; the exact deviations are
measured on a worker thread and added as an ``AsBuilt::Deviation`` with a coloured display, a
colour-bar legend in the 3D view, and a task panel with the per-face table (selecting a row
highlights the face) and Export report. One undo step; Cancel leaves the document as it was.
"""
import html
import json
import os

import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import deviation as dev_obj
from asbuilt_fc.objects import scan as scan_obj
from . import worker

__title__ = QT_TRANSLATE_NOOP("AsBuilt_Deviation", "Deviation map")
__doc__ = QT_TRANSLATE_NOOP(
    "AsBuilt_Deviation",
    "Colour the selected scan by its exact signed distance to the selected design, with "
    "statistics per face, a verdict against the tolerance and an HTML/JSON/CSV report")


#: The task panel's title.
PANEL_TITLE = QT_TRANSLATE_NOOP("AsBuilt", "Deviation map")


def _selection():
    sel = FreeCADGui.Selection.getSelection()
    scans = scan_obj.scans_in(sel)
    designs = [o for o in sel if not scan_obj.is_scan(o) and not o.isDerivedFrom("App::DocumentObjectGroup")
               and hasattr(o, "Shape") and not o.Shape.isNull() and o.Shape.Faces]
    return designs, scans


def one_scan(title, scans):
    """True for one scan; with several (e.g. the stations of a group) says that one is needed
    instead of silently taking the first."""
    if len(scans) == 1:
        return True
    names = ", ".join(s.Label for s in scans[:4]) + (", …" if len(scans) > 4 else "")
    worker.show_error(title, f"{len(scans)} scans selected ({names}): {title} works on one scan at a time; "
                             f"select one of them (Register to design takes several stations together).")
    return False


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
        if not one_scan(__title__, scans):
            return
        if not worker.free_task_view(__title__):
            return
        settings = ask_settings()
        if settings is None:
            return
        from asbuilt_fc import preferences as prefs

        obj = self.run(designs[0], scans[0], tol=settings["tol"], max_distance=settings["max_distance"],
                       min_within=settings["min_within"], scale=prefs.get("ScaleKind"),
                       min_measured=settings["min_measured"], color_range=settings["color_range"],
                       bands=settings["bands"])
        if obj is not None:
            # The design stays unselected under its map: selection green reads as "in tolerance".
            FreeCADGui.Selection.clearSelection()
            worker.show_panel(TaskDeviation(obj), __title__)

    def run(self, design, scan, tol=0.1, face_tolerances=None, max_distance=10.0, mode="shortest",
            scale="banded", min_within=1.0, min_measured=dev_obj.DEFAULT_MIN_MEASURED, color_range=0.0, bands=5):
        """Measures and adds the deviation object; returns it, or None when cancelled or failed
        (the error is shown, the document unchanged)."""
        progress = asbuilt.Progress()
        try:
            up, lo = (tol, tol) if not isinstance(tol, (tuple, list)) else tol
            ft = dev_obj.parse_face_tolerances(face_tolerances)
            inputs = dev_obj.inputs_of(design, scan)
            result = worker.run_with_progress(
                translate("AsBuilt", "Measuring {0} against {1}").format(scan.Label, design.Label),
                lambda: dev_obj.compute(inputs, (up, lo), ft, max_distance, mode, scale, progress,
                                        min_within=min_within, min_measured=min_measured, color_range=color_range,
                                        bands=bands),
                progress,
            )
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            obj = dev_obj.make_deviation(design, scan, (up, lo), face_tolerances, max_distance, mode, scale,
                                         result=result, min_within=min_within, min_measured=min_measured,
                                         color_range=color_range, bands=bands)
            worker.record(
                "from asbuilt_fc.objects import deviation\n"
                f"deviation.make_deviation(App.ActiveDocument.getObject({design.Name!r}), "
                f"App.ActiveDocument.getObject({scan.Name!r}), ({up!r}, {lo!r}), {face_tolerances!r}, "
                f"{max_distance!r}, {mode!r}, {scale!r}, min_within={min_within!r}, min_measured={min_measured!r}, "
                f"color_range={color_range!r}, bands={bands!r})"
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


#: The settings the last map was made with (the next one starts from them); None: from the
#: preferences.
_last = None


def _defaults():
    from asbuilt_fc import preferences as prefs

    if _last is not None:
        return dict(_last)
    return {"tol": (prefs.get("ToleranceUpper"), prefs.get("ToleranceLower")),
            "min_within": prefs.get("MinWithin") / 100.0, "min_measured": prefs.get("MinMeasured") / 100.0,
            "max_distance": prefs.get("MaxDistance"), "color_range": 0.0, "bands": 5}


def _remember(values):
    global _last
    _last = dict(values)


class SettingsForm:
    """Tolerance (symmetric, or +upper/-lower), pass criteria (minimum % within, minimum %
    of the scan measured) and max distance, as a form (``self.widget``); :meth:`values` reads it."""

    def __init__(self, tol=(0.1, 0.1), min_within=1.0, max_distance=10.0,
                 min_measured=dev_obj.DEFAULT_MIN_MEASURED, color_range=0.0, bands=5):
        from PySide import QtGui

        self.widget = QtGui.QWidget()
        form = QtGui.QFormLayout(self.widget)
        form.setFieldGrowthPolicy(QtGui.QFormLayout.AllNonFixedFieldsGrow)

        def spin(value, lo, hi, decimals, step, suffix):
            b = QtGui.QDoubleSpinBox()
            b.setDecimals(decimals)
            b.setRange(lo, hi)
            b.setSingleStep(step)
            b.setValue(value)
            b.setSuffix(suffix)
            return b

        self.symmetric = QtGui.QCheckBox(translate("AsBuilt", "Symmetric (±)"))
        self.symmetric.setChecked(abs(tol[0] - tol[1]) < 1e-12)
        self.upper = spin(tol[0], 0.0, 1000.0, 4, 0.01, " mm")
        self.lower = spin(tol[1], 0.0, 1000.0, 4, 0.01, " mm")
        self.within = spin(100.0 * min_within, 0.0, 100.0, 1, 1.0, " %")
        self.measured = spin(100.0 * min_measured, 0.0, 100.0, 1, 5.0, " %")
        # 0 is "auto": the band measured from the data (a part deformed past any fixed number).
        self.max_distance = spin(max_distance or 0.0, 0.0, 1e6, 3, 1.0, " mm")
        self.max_distance.setSpecialValueText(translate("AsBuilt", "auto (from the data)"))
        # 0 is the core's automatic range (from the tolerance).
        self.color_range = spin(color_range or 0.0, 0.0, 1e6, 4, 0.05, " mm")
        self.color_range.setSpecialValueText(translate("AsBuilt", "from the tolerance"))
        self.color_range.setToolTip(translate("AsBuilt", "The colours span ±this; beyond it a point takes the end colour"))
        self.bands = QtGui.QSpinBox()
        self.bands.setRange(1, 50)
        self.bands.setValue(int(bands))
        self.bands.setToolTip(translate("AsBuilt", "Colour bands on each side of the tolerance (banded scale)"))
        self.upper.setToolTip(translate("AsBuilt", "Largest allowed deviation outside the material"))
        self.lower.setToolTip(translate("AsBuilt", "Largest allowed deviation into the material (entered positive)"))
        self.within.setToolTip(translate("AsBuilt", "A face, and the part, passes when at least this share of its points is within tolerance"))
        self.measured.setToolTip(translate("AsBuilt", "The part is judged only when at least this share of the scan's points is measured "
                                 "(found a face within the max distance); below it the verdict is NO DATA"))
        self.max_distance.setToolTip(translate("AsBuilt", "Points farther than this from the design are 'no data'; auto: the band of "
                                     "distances the scan's surface spans, measured from the data"))
        form.addRow("", self.symmetric)
        form.addRow(translate("AsBuilt", "Upper tolerance +"), self.upper)
        form.addRow(translate("AsBuilt", "Lower tolerance -"), self.lower)
        form.addRow(translate("AsBuilt", "Pass when within ≥"), self.within)
        form.addRow(translate("AsBuilt", "Pass when measured ≥"), self.measured)
        form.addRow(translate("AsBuilt", "Max distance"), self.max_distance)
        form.addRow(translate("AsBuilt", "Colour range ±"), self.color_range)
        form.addRow(translate("AsBuilt", "Colour bands"), self.bands)
        self.symmetric.toggled.connect(self._sync)
        self.upper.valueChanged.connect(self._sync)
        self._sync()

    def _sync(self, *_):
        sym = self.symmetric.isChecked()
        self.lower.setEnabled(not sym)
        if sym and self.lower.value() != self.upper.value():
            self.lower.setValue(self.upper.value())

    def set_values(self, tol, min_within, max_distance, min_measured=dev_obj.DEFAULT_MIN_MEASURED, color_range=0.0,
                   bands=5):
        self.symmetric.setChecked(abs(tol[0] - tol[1]) < 1e-12)
        self.upper.setValue(tol[0])
        self.lower.setValue(tol[1])
        self.within.setValue(100.0 * min_within)
        self.measured.setValue(100.0 * min_measured)
        self.max_distance.setValue(max_distance or 0.0)
        self.color_range.setValue(color_range or 0.0)
        self.bands.setValue(int(bands))

    def values(self):
        return {"tol": (self.upper.value(), self.lower.value()), "min_within": self.within.value() / 100.0,
                "min_measured": self.measured.value() / 100.0, "max_distance": self.max_distance.value(),
                "color_range": self.color_range.value(), "bands": self.bands.value()}


def ask_settings():
    """The map settings from a small dialog before the map is made (None when cancelled)."""
    from PySide import QtGui

    dlg = QtGui.QDialog(FreeCADGui.getMainWindow())
    dlg.setObjectName("AsBuiltDeviationSettings")
    dlg.setWindowTitle(translate("AsBuilt", "Deviation map settings"))
    lay = QtGui.QVBoxLayout(dlg)
    form = SettingsForm(**_defaults())
    lay.addWidget(form.widget)
    box = QtGui.QDialogButtonBox(QtGui.QDialogButtonBox.Ok | QtGui.QDialogButtonBox.Cancel)
    box.accepted.connect(dlg.accept)
    box.rejected.connect(dlg.reject)
    lay.addWidget(box)
    try:
        if dlg.exec_() != QtGui.QDialog.Accepted:
            return None
        values = form.values()
    finally:
        dlg.setParent(None)  # out of the main window's children now, deleted later
        dlg.deleteLater()
    _remember(values)
    return values


class TaskDeviation:
    """Task panel: verdict, overall numbers, tolerance settings (Update map measures again),
    the per-face table, Export report and Sections."""

    COLUMNS = [QT_TRANSLATE_NOOP("AsBuilt", "Face"), QT_TRANSLATE_NOOP("AsBuilt", "Points"),
               QT_TRANSLATE_NOOP("AsBuilt", "Min"), QT_TRANSLATE_NOOP("AsBuilt", "Max"),
               QT_TRANSLATE_NOOP("AsBuilt", "Mean"), QT_TRANSLATE_NOOP("AsBuilt", "RMS"),
               QT_TRANSLATE_NOOP("AsBuilt", "P50"), QT_TRANSLATE_NOOP("AsBuilt", "Within %"),
               QT_TRANSLATE_NOOP("AsBuilt", "Tolerance"), QT_TRANSLATE_NOOP("AsBuilt", "Verdict")]

    def __init__(self, obj):
        from PySide import QtCore, QtGui

        self.obj = obj
        self.outline = None
        # (worker.show_panel puts it in a scroll area when wider than the combo view)
        w = QtGui.QWidget()
        w.setWindowTitle(translate("AsBuilt", PANEL_TITLE))
        lay = QtGui.QVBoxLayout(w)
        self.verdict = QtGui.QLabel()
        self.verdict.setWordWrap(True)
        self.verdict.setObjectName("AsBuiltVerdict")
        lay.addWidget(self.verdict)
        box = QtGui.QGroupBox(translate("AsBuilt", "Tolerance"))
        bl = QtGui.QVBoxLayout(box)
        self.settings = SettingsForm((obj.TolUpper, obj.TolLower), dev_obj.min_within_of(obj), obj.MaxDistance,
                                     dev_obj.min_measured_of(obj), getattr(obj, "ColorRange", 0.0),
                                     getattr(obj, "ColorBands", 5))
        bl.addWidget(self.settings.widget)
        update = QtGui.QPushButton(translate("AsBuilt", "Update map"))
        update.setToolTip(translate("AsBuilt", "Measure again with these settings (one undo step)"))
        update.clicked.connect(lambda *_: self.on_update())
        bl.addWidget(update)
        lay.addWidget(box)
        self.histogram = QtGui.QLabel()
        self.histogram.setObjectName("AsBuiltHistogram")
        self.histogram.setToolTip(translate("AsBuilt", "Deviations of the measured points over the legend's range, coloured as the map; "
                                  "the tolerance band between the dashed lines, counts beyond the range at the ends"))
        self.histogram_counts = []
        lay.addWidget(self.histogram)
        self.table = QtGui.QTableWidget(0, len(self.COLUMNS))
        self.table.setHorizontalHeaderLabels([translate("AsBuilt", c) for c in self.COLUMNS])
        self.table.setSelectionBehavior(QtGui.QAbstractItemView.SelectRows)
        self.table.setEditTriggers(QtGui.QAbstractItemView.NoEditTriggers)
        self.table.setMinimumHeight(160)
        self.faces = []
        self.fill()
        self.table.itemSelectionChanged.connect(self.on_select)
        lay.addWidget(self.table)
        # Labelled points: while "Label points" is down, a click on the map labels its nearest
        # point with the deviation there (P1, P2 ..., kept in LabelledPoints, one undo step each).
        box = QtGui.QGroupBox(translate("AsBuilt", "Labelled points"))
        pl = QtGui.QVBoxLayout(box)
        row = QtGui.QHBoxLayout()
        self.label_button = QtGui.QPushButton(translate("AsBuilt", "Label points"))
        self.label_button.setObjectName("AsBuiltLabelPoints")
        self.label_button.setCheckable(True)
        self.label_button.setToolTip(translate(
            "AsBuilt", "While down, a click on the map in the 3D view labels the nearest scan point with its "
                       "deviation (one undo step per label)"))
        self.label_button.toggled.connect(lambda on: self.set_labelling(on))
        row.addWidget(self.label_button)
        clear = QtGui.QPushButton(translate("AsBuilt", "Clear labels"))
        clear.setToolTip(translate("AsBuilt", "Remove the labelled points (one undo step)"))
        clear.clicked.connect(lambda *_: self.on_clear_labels())
        row.addWidget(clear)
        pl.addLayout(row)
        self.label_list = QtGui.QListWidget()
        self.label_list.setObjectName("AsBuiltLabelledPoints")
        self.label_list.setMaximumHeight(90)
        pl.addWidget(self.label_list)
        self.label_status = QtGui.QLabel("")
        self.label_status.setObjectName("AsBuiltLabelStatus")
        self.label_status.setWordWrap(True)
        pl.addWidget(self.label_status)
        lay.addWidget(box)
        self._pick = None  # (view, event type, callback) while labelling
        self.fill_labels()
        button = QtGui.QPushButton(translate("AsBuilt", "Export report…"))
        # clicked(bool) passes `checked`: never let it reach on_export's folder.
        button.clicked.connect(lambda *_: self.on_export())
        lay.addWidget(button)
        # Sections: planes normal to an axis.
        box = QtGui.QGroupBox(translate("AsBuilt", "Sections"))
        grid = QtGui.QFormLayout(box)
        self.sec_axis = QtGui.QLineEdit("0, 0, 1")
        self.sec_origin = QtGui.QLineEdit("0, 0, 0")
        self.sec_step = QtGui.QLineEdit("10")
        self.sec_count = QtGui.QLineEdit("5")
        self.sec_slab = QtGui.QLineEdit("1")
        for label, edit in ((QT_TRANSLATE_NOOP("AsBuilt", "Axis"), self.sec_axis),
                            (QT_TRANSLATE_NOOP("AsBuilt", "First plane through"), self.sec_origin),
                            (QT_TRANSLATE_NOOP("AsBuilt", "Step (mm)"), self.sec_step),
                            (QT_TRANSLATE_NOOP("AsBuilt", "Count"), self.sec_count),
                            (QT_TRANSLATE_NOOP("AsBuilt", "Slab ± (mm)"), self.sec_slab)):
            grid.addRow(translate("AsBuilt", label), edit)
        make = QtGui.QPushButton(translate("AsBuilt", "Make sections"))
        make.clicked.connect(lambda *_: self.on_sections())
        grid.addRow(make)
        lay.addWidget(box)
        self.section_status = QtGui.QLabel("")
        self.section_status.setWordWrap(True)
        self.section_status.setObjectName("AsBuiltSectionStatus")
        lay.addWidget(self.section_status)
        lay.addStretch(1)
        self.form = w

    def fill(self):
        """Verdict and per-face table from the object's results."""
        from PySide import QtGui

        obj = self.obj
        s = json.loads(obj.Summary or "{}")
        o = s.get("overall", {})
        up, lo = obj.TolUpper, obj.TolLower
        if hasattr(self, "settings"):
            self.settings.set_values((up, lo), dev_obj.min_within_of(obj), obj.MaxDistance, dev_obj.min_measured_of(obj),
                                     getattr(obj, "ColorRange", 0.0), getattr(obj, "ColorBands", 5))
        tol = f"±{up:g}" if up == lo else f"+{up:g}/-{lo:g}"
        v = dev_obj.verdict_of(obj)
        why = ""
        if v == "no_data":
            why = (f"<br>too little measured to judge: {100 * (s.get('measured_share') or 0):.1f} % of the scan, "
                   f"the pass criterion asks ≥ {100 * dev_obj.min_measured_of(obj):g} % "
                   f"(is it registered, in the right unit, of this part?)")
        self.verdict.setText(
            f"<b style='font-size:16px;color:{dev_obj.VERDICT_COLOUR[v]}'>"
            f"{dev_obj.VERDICT_TEXT[v]}</b> &nbsp; tolerance {tol} mm, pass at "
            f"≥ {100 * dev_obj.min_within_of(obj):g} % within<br>{o.get('count', 0)} points, "
            f"{s.get('no_data', 0)} without data ({100 * (s.get('measured_share') or 0):.1f} % measured, "
            f"≥ {100 * dev_obj.min_measured_of(obj):g} % needed)<br>median {dev_obj.number(o, 'p50'):+.4f} mm, "
            f"RMS {dev_obj.number(o, 'rms'):.4f} mm, {100 * dev_obj.number(o, 'within_share', 0.0):.2f} % within{why}"
            + (f"<br>max distance auto: {html.escape(obj.Band)}" if getattr(obj, "Band", "") else ""))
        try:
            self.draw_histogram()
        except Exception as e:  # the numbers above still stand
            FreeCAD.Console.PrintWarning(f"AsBuilt: histogram: {e}\n")
        faces = [f for f in s.get("faces", []) if f["summary"]["count"] > 0]
        self.table.blockSignals(True)
        self.table.clearContents()
        self.table.setRowCount(len(faces))
        self.faces = []
        for row, f in enumerate(faces):
            m, t = f["summary"], f["tolerance"]
            ftol = f"±{t['upper']}" if t["upper"] == t["lower"] else f"+{t['upper']}/-{t['lower']}"
            cells = [f"Face{f['face'] + 1}", str(m["count"]), f"{m['min']:+.4f}", f"{m['max']:+.4f}",
                     f"{m['mean']:+.4f}", f"{m['rms']:.4f}", f"{m['p50']:+.4f}",
                     f"{100 * m['within_share']:.2f}", ftol,
                     {"pass": "pass", "fail": "FAIL", "no_data": "no data"}.get(f.get("verdict"), "pass" if f["pass"] else "FAIL")]
            for col, text in enumerate(cells):
                item = QtGui.QTableWidgetItem(text)
                if f.get("verdict", "pass" if f["pass"] else "fail") == "fail":
                    item.setBackground(QtGui.QColor(253, 236, 234))
                self.table.setItem(row, col, item)
            self.faces.append(f["face"])
        self.table.resizeColumnsToContents()
        self.table.blockSignals(False)

    def draw_histogram(self, width=250, height=110, bins=40):
        """The deviations of the measured points, binned over the legend's range (outside it:
        the end bars), each bin in the colour the map gives it, the tolerance as dashed lines."""
        import numpy as np
        from PySide import QtCore, QtGui

        obj = self.obj
        legend = json.loads(obj.Legend or "[]")
        r = dev_obj.load_results(obj)
        d = np.asarray(r["distance"], dtype=np.float64)[np.asarray(r["face"]) >= 0]
        d = d[np.isfinite(d)]
        if not legend or not len(d):
            self.histogram.clear()
            self.histogram_counts = []
            return
        lo, hi = legend[0]["lo"], legend[-1]["hi"]
        counts, edges = np.histogram(np.clip(d, lo, hi), bins=bins, range=(lo, hi))
        self.histogram_counts = [int(c) for c in counts]
        pix = QtGui.QPixmap(width, height)
        pix.fill(QtGui.QColor(250, 250, 250))
        p = QtGui.QPainter(pix)
        top = max(int(counts.max()), 1)
        x0, x1, y0, y1 = 6, width - 6, 6, height - 18
        bw = (x1 - x0) / bins
        for k, c in enumerate(counts):
            mid = 0.5 * (edges[k] + edges[k + 1])
            col = next((e["color"] for e in legend if e["lo"] <= mid <= e["hi"]), [160, 160, 160])
            h = (y1 - y0) * c / top
            p.fillRect(QtCore.QRectF(x0 + k * bw, y1 - h, max(bw - 1, 1), h), QtGui.QColor(*col))
        pen = QtGui.QPen(QtGui.QColor(40, 40, 40))
        pen.setStyle(QtCore.Qt.DashLine)
        p.setPen(pen)
        for t in (obj.TolUpper, -obj.TolLower):
            if lo < t < hi:
                x = x0 + (t - lo) / (hi - lo) * (x1 - x0)
                p.drawLine(QtCore.QPointF(x, y0), QtCore.QPointF(x, y1))
        p.setPen(QtGui.QColor(40, 40, 40))
        p.drawLine(x0, y1, x1, y1)
        p.drawText(QtCore.QRectF(3, y1 + 2, width - 6, 14), QtCore.Qt.AlignLeft, f"{lo:+.3f}")
        p.drawText(QtCore.QRectF(3, y1 + 2, width - 6, 14), QtCore.Qt.AlignRight, f"{hi:+.3f} mm")
        p.end()
        self.histogram.setPixmap(pix)

    def on_update(self):
        """Measures again with the panel's settings (worker thread, progress, Cancel) and
        stores the new results, settings included, in one undo step; returns True if done."""
        from asbuilt_fc.objects.base import transaction

        v = self.settings.values()
        obj = self.obj
        settings = dev_obj.settings_of(obj)
        settings.update(v)
        if dev_obj.signature(settings) == obj.ComputedWith:
            return False
        progress = asbuilt.Progress()
        try:
            inputs = dev_obj.inputs_of(obj.Design, obj.Scan)
            result = worker.run_with_progress(
                translate("AsBuilt", "Measuring {0} again").format(obj.Label),
                lambda: dev_obj.compute(inputs, settings["tol"], settings["face_tolerances"], settings["max_distance"],
                                        settings["mode"], settings["scale"], progress,
                                        min_within=settings["min_within"], min_measured=settings["min_measured"],
                                        color_range=settings["color_range"], bands=settings["bands"]),
                progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            with transaction(obj.Document, "AsBuilt: deviation settings"):
                obj.TolUpper, obj.TolLower = settings["tol"]
                obj.MinWithin = 100.0 * settings["min_within"]
                obj.MinMeasured = 100.0 * settings["min_measured"]
                obj.MaxDistance = settings["max_distance"]
                obj.ColorRange, obj.ColorBands = settings["color_range"], settings["bands"]
                dev_obj.apply_result(obj, result, settings, inputs)
            obj.purgeTouched()
            _remember(v)
            self.fill()
            if FreeCAD.GuiUp:
                from asbuilt_fc.viewproviders.deviation import refresh_legends

                refresh_legends(obj.Document)
            return True
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: update map cancelled\n")
        except Exception as e:
            worker.show_error(translate("AsBuilt", "Update map"), e)
        return False

    def on_sections(self):
        """Cuts design and scan by the planes in the Sections fields; returns the group."""
        try:
            vec = lambda t: [float(x) for x in t.replace(";", ",").split(",")]  # noqa: E731
            axis, origin = vec(self.sec_axis.text()), vec(self.sec_origin.text())
            if len(axis) != 3 or len(origin) != 3:
                raise asbuilt.InvalidInputError("axis and first plane need three numbers each (x, y, z)")
            count = int(self.sec_count.text())
            step, slab = float(self.sec_step.text()), float(self.sec_slab.text())
            inputs = dev_obj.section_inputs(self.obj)
            # Off the GUI thread (the cut itself cannot stop half-way: Cancel drops its result).
            progress = asbuilt.Progress()
            profiles = worker.run_with_progress(
                translate("AsBuilt", "Cutting {0} by {1} planes").format(self.obj.Label, count),
                lambda: dev_obj.compute_sections(inputs, axis, origin, step, count, slab),
                progress)
            if progress.is_cancelled():
                FreeCAD.Console.PrintMessage("AsBuilt: sections cancelled\n")
                return None
            group = dev_obj.make_sections(self.obj, axis=axis, origin=origin, step=step, count=count, slab=slab,
                                          profiles=profiles)
            self.obj.Document.recompute()
            missed, empty = [], 0
            for f in group.Group:
                if "SectionData" in f.PropertiesList:
                    data = json.loads(f.SectionData)
                    if f.Shape.isNull() or not f.Shape.Edges:
                        missed.append(", ".join(f"{v:g}" for v in data["plane"]["origin"]))
                    elif not data.get("points_used"):
                        empty += 1
            if missed and len(missed) == count:
                text = (f"All {count} planes miss the part: no section. Move the first plane into the part "
                        f"or shorten the step.")
            elif missed:
                made = count - len(missed)
                text = (f"{made} section{'s' if made != 1 else ''} made; {len(missed)} of the {count} planes "
                        f"miss the part (through {'; '.join(missed)}).")
            else:
                text = f"{count} section{'s' if count != 1 else ''} made."
            if empty:
                text += f" {empty} of them have no scan points within the slab (design profile only)."
            self.section_status.setText(text)
            FreeCAD.Console.PrintMessage(f"AsBuilt: sections: {text}\n")
            return group
        except Exception as e:
            worker.show_error(translate("AsBuilt", "Sections"), e)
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
            folder = QtGui.QFileDialog.getExistingDirectory(FreeCADGui.getMainWindow(),
                                                            translate("AsBuilt", "Report folder"))
            if not folder:
                return None
        if not isinstance(folder, (str, os.PathLike)):
            raise TypeError(f"report folder: expected a path, got {folder!r}")
        folder = os.fspath(folder)
        overwrite = False
        if os.path.exists(os.path.join(folder, "report.html")):
            answer = QtGui.QMessageBox.question(
                FreeCADGui.getMainWindow(), translate("AsBuilt", "Export report"),
                translate("AsBuilt", "{0} already holds a report. Replace it?").format(folder),
                QtGui.QMessageBox.Yes | QtGui.QMessageBox.No, QtGui.QMessageBox.No)
            if answer != QtGui.QMessageBox.Yes:
                return None
            overwrite = True
        progress = asbuilt.Progress()
        try:
            inputs = dev_obj.report_inputs(self.obj)
            files = worker.run_with_progress(
                translate("AsBuilt", "Writing the report of {0}").format(self.obj.Label),
                lambda: dev_obj.write_report(inputs, folder, overwrite=overwrite, progress=progress),
                progress)
            FreeCAD.Console.PrintMessage(f"AsBuilt: report written to {os.path.join(folder, 'report.html')}\n")
            return files
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: export report cancelled\n")
        except Exception as e:
            worker.show_error(translate("AsBuilt", "Export report"), e)
        return None

    def fill_labels(self):
        """The list of labelled points from the object (after a label, a clear, an undo)."""
        try:
            entries = dev_obj.labelled_points(self.obj)
        except Exception as e:  # a missing results file: no labels to list
            FreeCAD.Console.PrintWarning(f"AsBuilt: labelled points: {e}\n")
            entries = []
        self.label_list.clear()
        for e in entries:
            self.label_list.addItem(dev_obj.label_text(e))

    def set_labelling(self, on):
        """Starts (``on``) or stops labelling points with clicks on the 3D view."""
        from pivy import coin

        if self._pick is not None:
            view, typ, cb = self._pick
            self._pick = None
            try:
                view.removeEventCallbackPivy(typ, cb)
            except Exception:  # the view was closed
                pass
        if on:
            from asbuilt_fc.viewproviders.deviation import _view

            view = _view(self.obj.Document)
            if view is None or not hasattr(view, "addEventCallbackPivy"):
                self.label_status.setText(translate("AsBuilt", "No 3D view to click in."))
                self.label_button.setChecked(False)
                return
            typ = coin.SoMouseButtonEvent.getClassTypeId()
            cb = view.addEventCallbackPivy(typ, self._on_click)
            self._pick = (view, typ, cb)
            self.label_status.setText(translate("AsBuilt", "Click on the map to label the nearest point."))
        elif self.label_button.isChecked():
            self.label_button.setChecked(False)

    def _on_click(self, node):
        """Coin event callback: a left click labels the point under it (after the event)."""
        from pivy import coin
        from PySide import QtCore

        try:
            ev = node.getEvent()
            if ev.getButton() != coin.SoMouseButtonEvent.BUTTON1:
                return
            node.setHandled()  # no selection from this click
            if ev.getState() != coin.SoButtonEvent.DOWN:
                return
            x, y = ev.getPosition().getValue()
            QtCore.QTimer.singleShot(0, lambda: self.label_at((int(x), int(y))))
        except Exception as e:  # never out of an event callback
            FreeCAD.Console.PrintError(f"AsBuilt: label point: {e}\n")

    def label_at(self, pos):
        """Labels the map point nearest to what is under view position ``pos`` (Coin pixels,
        from the bottom left); returns its entry or None (nothing there)."""
        try:
            view = self._pick[0] if self._pick else None
            if view is None:
                return None
            self.last_click = tuple(pos)
            try:  # the map undone or deleted meanwhile: labelling stops, quietly
                alive = self.obj.Document.getObject(self.obj.Name) is not None
            except Exception:
                alive = False
            if not alive:
                self.set_labelling(False)
                self.label_status.setText(translate("AsBuilt", "The map is gone: nothing to label."))
                return None
            key = (self.obj.Results, self.obj.PointCount)
            if getattr(self, "_pick_points", (None, None))[0] != key:
                self._pick_points = (key, dev_obj.load_results(self.obj)["points"])
            index = pick_index(view, self._pick_points[1], pos)
            if index is None:
                self.label_status.setText(translate("AsBuilt", "Nothing under the cursor: click on the map's points."))
                return None
            entry = dev_obj.add_label(self.obj, index)
            worker.record("from asbuilt_fc.objects import deviation\n"
                          f"deviation.add_label(App.ActiveDocument.getObject({self.obj.Name!r}), {index})")
            self.label_status.setText(translate("AsBuilt", "Labelled:") + " " + dev_obj.label_text(entry))
            self.refresh_labels()
            return entry
        except Exception as e:
            worker.show_error(translate("AsBuilt", "Label points"), e)
        return None

    def refresh_labels(self):
        """The panel's list and the 3D call-outs after the labels changed."""
        from asbuilt_fc.viewproviders.deviation import refresh_legends

        self.fill_labels()
        refresh_legends(self.obj.Document)

    def on_clear_labels(self):
        """Removes every label (one undo step); returns True when there were some."""
        try:
            done = dev_obj.clear_labels(self.obj)
            self.refresh_labels()
            return done
        except Exception as e:
            worker.show_error(translate("AsBuilt", "Clear labels"), e)
        return False

    def getStandardButtons(self):
        from PySide import QtGui

        return int(QtGui.QDialogButtonBox.Close)

    def reject(self):
        try:
            self.set_labelling(False)
        except Exception:
            pass
        self.clear_outline()
        FreeCADGui.Selection.clearSelection()
        FreeCADGui.Control.closeDialog()
        return True


def pick_index(view, points, pos, radius=10.0, depth_band=1.0):
    """Index of the point of ``points`` (n x 3, document frame) the user clicked at view pixel
    ``pos`` (Coin's: from the bottom left): of the points drawn within ``radius`` pixels of it,
    those within ``depth_band`` mm of the front-most, the nearest on screen; None without any.
    The points are projected with the camera's matrix, its pixel scale taken from the view
    (``getPoint`` of three pixels), so a million points take one numpy pass."""
    import numpy as np

    pts = np.asarray(points, dtype=np.float64)
    if not len(pts):
        return None
    cam = view.getCameraNode()
    m = np.array(cam.getViewVolume().getMatrix().getValue(), dtype=np.float64)

    def ndc(p):
        h = np.c_[np.atleast_2d(p), np.ones(len(np.atleast_2d(p)))] @ m
        return h[:, :2] / h[:, 3:4]

    ref = ndc(np.array([list(view.getPoint(0, 0)), list(view.getPoint(100, 0)), list(view.getPoint(0, 100))]))
    sx, sy = (ref[1, 0] - ref[0, 0]) / 100.0, (ref[2, 1] - ref[0, 1]) / 100.0
    if not sx or not sy:
        return None
    uv = ndc(pts)
    px = (uv[:, 0] - ref[0, 0]) / sx - float(pos[0])
    py = (uv[:, 1] - ref[0, 1]) / sy - float(pos[1])
    d2 = px * px + py * py
    near = np.where(d2 <= radius * radius)[0]
    if not len(near):
        return None
    direction = np.array(list(view.getViewDirection()), dtype=np.float64)
    depth = pts[near] @ direction
    keep = near[depth <= depth.min() + depth_band]
    return int(keep[np.argmin(d2[keep])])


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
