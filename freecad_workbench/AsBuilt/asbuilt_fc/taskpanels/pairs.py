"""Pick point pairs: a manual start for registration. Click a point on the scan, then the
same feature on the design, three times or more; **Apply** computes the pose of the pairs
(Kabsch), refines it by ICP on the exact faces and moves the scan, in one undo step
``"AsBuilt: register from point pairs"``; each pair's residual is shown.

The logic is :class:`PairPicker` (no Qt), so tests drive it headless; :class:`TaskPickPairs`
is its Qt form, fed by a selection observer (a click on an object gives its picked point).
"""
import numpy as np

import FreeCAD

import asbuilt
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import deviation as dev_obj
from asbuilt_fc.objects import register as reg_obj

__title__ = QT_TRANSLATE_NOOP("AsBuilt", "Pick point pairs")


class PairPicker:
    """Pairs of (scan point, design point) picked in the document frame."""

    def __init__(self, design, scan):
        self.design, self.scan = design, scan
        self.scan_points, self.design_points = [], []
        self.result = None

    def pick(self, obj_name, point):
        """Takes a click at ``point`` (document frame) on object ``obj_name``: a scan point
        starts a pair, a design point completes it. Returns ``"scan"``, ``"design"`` or None
        (a click elsewhere, or out of turn)."""
        p = np.array([float(point[0]), float(point[1]), float(point[2])])
        is_scan = obj_name in (self.scan.Name, getattr(self.scan.Display, "Name", None))
        if is_scan and len(self.scan_points) == len(self.design_points):
            self.scan_points.append(p)
            return "scan"
        if obj_name == self.design.Name and len(self.scan_points) == len(self.design_points) + 1:
            self.design_points.append(p)
            return "design"
        return None

    def pairs(self):
        """Complete pairs: ``(scan points in the scan's source frame, design points)``."""
        n = len(self.design_points)
        inv = np.linalg.inv(dev_obj.scan_pose(self.scan))
        src = [inv[:3, :3] @ q + inv[:3, 3] for q in self.scan_points[:n]]
        return np.array(src).reshape(-1, 3), np.array(self.design_points[:n]).reshape(-1, 3)

    def undo_last(self):
        """Drops the last click."""
        if len(self.scan_points) > len(self.design_points):
            self.scan_points.pop()
        elif self.design_points:
            self.design_points.pop()
            self.scan_points.pop()

    def apply(self, max_distance=5.0, progress=None):
        """Pose of the pairs, refined by ICP, applied in one undo step; returns the result dict
        with ``pair_residuals`` (mm). Raises :class:`asbuilt.InvalidInputError` for fewer than
        three pairs or collinear picks, and when ICP finds no design from there."""
        from asbuilt_fc.objects.clean import read_source

        src, dst = self.pairs()
        if len(src) < 3:
            raise asbuilt.InvalidInputError(f"{len(src)} complete pairs: pick at least 3")
        start, residuals = asbuilt.pose_from_pairs(src, dst)
        brep, source, _ = reg_obj.inputs_of(self.design, self.scan)
        r = asbuilt.refine_pose(brep, read_source(source), pose=np.asarray(start).reshape(4, 4),
                                max_distance=max_distance, progress=progress)
        r["pair_residuals"] = list(residuals)
        reg_obj.apply_pose(self.design, self.scan, r, name="AsBuilt: register from point pairs")
        self.result = r
        return r


class TaskPickPairs:
    """The Qt form of :class:`PairPicker`, with a selection observer feeding it."""

    def __init__(self, picker):
        import FreeCADGui
        from PySide import QtGui

        self.picker = picker
        self.form = QtGui.QWidget()
        self.form.setWindowTitle(translate("AsBuilt", __title__))
        lay = QtGui.QVBoxLayout(self.form)
        lay.addWidget(QtGui.QLabel("Click a point on the scan, then the same feature on the design; "
                                   "three pairs or more, spread out."))
        self.list = QtGui.QListWidget()
        lay.addWidget(self.list)
        undo = QtGui.QPushButton(translate("AsBuilt", "Remove last click"))
        undo.clicked.connect(self._undo)
        lay.addWidget(undo)
        self.status = QtGui.QLabel("")
        self.status.setWordWrap(True)
        lay.addWidget(self.status)
        FreeCADGui.Selection.addObserver(self)

    def addSelection(self, doc, obj, sub, pnt):  # FreeCAD selection observer
        if self.picker.pick(obj, pnt) is not None:
            self._refresh()

    def _refresh(self):
        self.list.clear()
        for k, s in enumerate(self.picker.scan_points):
            d = self.picker.design_points[k] if k < len(self.picker.design_points) else None
            text = f"{k + 1}: scan ({s[0]:.2f}, {s[1]:.2f}, {s[2]:.2f})"
            text += f" -> design ({d[0]:.2f}, {d[1]:.2f}, {d[2]:.2f})" if d is not None else " -> pick on the design"
            self.list.addItem(text)

    def _undo(self):
        self.picker.undo_last()
        self._refresh()

    def _close(self):
        import FreeCADGui

        FreeCADGui.Selection.removeObserver(self)
        FreeCADGui.Control.closeDialog()

    def accept(self):
        try:
            r = self.picker.apply()
        except Exception as e:
            self.status.setText(str(e))
            return False
        res = ", ".join("%.3f" % v for v in r["pair_residuals"])
        FreeCAD.Console.PrintMessage(f"AsBuilt: registered from {len(r['pair_residuals'])} pairs (residuals {res} mm), "
                                     f"ICP RMS {r['rms']:.4f} mm\n")
        self._close()
        return True

    def reject(self):
        self._close()
        return True
