"""Register to design, its result panel: the verdict and why, score, RMS, overlap, the
per-face residuals, the motions the scan does not fix and, for an ambiguous result, the
alternative poses with their fit; "Use this pose" applies an alternative (one undo step each),
"Residual colour map" runs Deviation on the registered scan.

The logic is :class:`RegisterResult` (no Qt), so tests drive it headless; :class:`TaskRegister`
is its Qt form.
"""
import FreeCAD

from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import register as reg_obj

__title__ = QT_TRANSLATE_NOOP("AsBuilt", "Register to design")

#: Verdict colours (RGB) of the panel's headline.
VERDICT_COLORS = {"success": (0, 140, 0), "ambiguous": (200, 120, 0), "failed": (200, 0, 0)}


class RegisterResult:
    """A registration result on a design and a scan, with what the panel shows."""

    def __init__(self, design, scan, result, scans=None):
        self.design, self.scan, self.result = design, scan, result
        #: All the scans registered together (the stations of one scan), the first is ``scan``.
        self.scans = list(scans) if scans else [scan]

    def headline(self):
        r = self.result
        together = f" ({len(self.scans)} scans registered together, all moved alike)" if len(self.scans) > 1 else ""
        return f"{r['verdict'].upper()}: {r['reason']}{together}"

    def summary_rows(self):
        """``(label, value)`` rows: score, RMS, overlap, ICP iterations."""
        r = self.result
        return [
            (translate("AsBuilt", "Within {0} mm").format("%.3f" % r["score_distance"]), "%.1f %%" % (100 * r["score"])),
            (translate("AsBuilt", "RMS"), "%.4f mm" % r["rms"]),
            (translate("AsBuilt", "Overlap"), "%.1f %%" % (100 * r["overlap"])),
            (translate("AsBuilt", "ICP iterations"),
             "%d%s" % (len(r["iterations"]), "" if r["converged"] else translate("AsBuilt", " (not converged)"))),
        ]

    def face_rows(self):
        """``(FaceN, points, mean mm, RMS mm)`` per face with inliers, worst RMS first."""
        rows = [(f"Face{f['face'] + 1}", f["count"], f["mean"], f["rms"]) for f in self.result["face_residuals"]]
        return sorted(rows, key=lambda r: -r[3])

    def weak_rows(self):
        """The unobserved motions, in words."""
        out = []
        for w in self.result["weak"]:
            d = ", ".join("%.4f" % v for v in w["direction"])
            if w["axis_point"] is None:
                out.append(f"translation along ({d})")
            else:
                p = ", ".join("%.2f" % v for v in w["axis_point"])
                out.append(f"rotation about ({d}) through ({p})")
        return out

    def alternative_rows(self):
        """``(index, fit, score)`` of the alternatives, best first."""
        return [(i, a["fit"], a["score"]) for i, a in enumerate(self.result["alternatives"])]

    def use_alternative(self, i):
        """Moves the scan to alternative ``i`` in one undo step."""
        pose = self.result["alternatives"][i]["pose"]
        if len(self.scans) > 1:
            reg_obj.apply_pose_many(self.design, self.scans, self.result, name="AsBuilt: use alternative pose",
                                    pose=pose)
            return
        reg_obj.apply_pose(self.design, self.scan, self.result, name="AsBuilt: use alternative pose", pose=pose)

    def colour_map(self):
        """A Deviation object of the registered scan on the design (its colour map shows the
        residuals); returns it."""
        from asbuilt_fc.objects import deviation as dev_obj

        return dev_obj.make_deviation(self.design, self.scan)


class TaskRegister:
    """The Qt form of :class:`RegisterResult`."""

    def __init__(self, result):
        from PySide import QtGui

        self.model = result
        self.form = QtGui.QWidget()
        self.form.setWindowTitle(translate("AsBuilt", __title__))
        lay = QtGui.QVBoxLayout(self.form)
        head = QtGui.QLabel(result.headline())
        head.setWordWrap(True)
        r, g, b = VERDICT_COLORS.get(result.result["verdict"], (0, 0, 0))
        head.setStyleSheet(f"font-weight: bold; color: rgb({r}, {g}, {b});")
        lay.addWidget(head)
        grid = QtGui.QFormLayout()
        for label, value in result.summary_rows():
            grid.addRow(label, QtGui.QLabel(value))
        lay.addLayout(grid)
        for text in result.weak_rows():
            lay.addWidget(QtGui.QLabel(translate("AsBuilt", "Not fixed:") + " " + text))
        faces = QtGui.QTableWidget(0, 4)
        faces.setHorizontalHeaderLabels([translate("AsBuilt", "Face"), translate("AsBuilt", "Points"),
                                         translate("AsBuilt", "Mean (mm)"), translate("AsBuilt", "RMS (mm)")])
        for row in result.face_rows():
            k = faces.rowCount()
            faces.insertRow(k)
            for j, v in enumerate((row[0], str(row[1]), "%.4f" % row[2], "%.4f" % row[3])):
                faces.setItem(k, j, QtGui.QTableWidgetItem(v))
        lay.addWidget(faces)
        self.alts = QtGui.QListWidget()
        for i, fit, score in result.alternative_rows():
            self.alts.addItem(f"Alternative {i + 1}: fit {fit:.3f}, score {score:.3f}")
        if result.result["alternatives"]:
            lay.addWidget(QtGui.QLabel(translate("AsBuilt", "Other poses that fit")))
            lay.addWidget(self.alts)
            use = QtGui.QPushButton(translate("AsBuilt", "Use this pose"))
            use.clicked.connect(self._use)
            lay.addWidget(use)
        cmap = QtGui.QPushButton(translate("AsBuilt", "Residual colour map"))
        cmap.clicked.connect(self._colour_map)
        lay.addWidget(cmap)

    def _use(self):
        k = self.alts.currentRow()
        if k >= 0:
            self.model.use_alternative(k)

    def _colour_map(self):
        self.model.colour_map()
        FreeCAD.ActiveDocument.recompute()

    def getStandardButtons(self):
        from PySide import QtGui

        return int(QtGui.QDialogButtonBox.Close)

    def reject(self):
        import FreeCADGui

        FreeCADGui.Control.closeDialog()
        return True
