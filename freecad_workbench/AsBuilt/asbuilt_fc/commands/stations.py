"""Join stations: select two or more AsBuilt scans of one object, one scanner station each; they
are joined into the first one's frame (sphere targets of a known radius, pairwise ICP on the
overlaps, pose-graph adjustment) on a worker thread with progress and Cancel, and every scan's
pose (its display's Placement) is set in one transaction ``"AsBuilt: join stations"``. Without
targets the scans start from where they are placed now. A failed join (targets missing, no
overlap, an inconsistent loop) is reported with its reason and leaves the document as it was.
"""
import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import scan as scan_obj
from asbuilt_fc.objects import stations as st_obj
from . import worker

__title__ = QT_TRANSLATE_NOOP("AsBuilt_JoinStations", "Join stations")
__doc__ = QT_TRANSLATE_NOOP(
    "AsBuilt_JoinStations",
    "Join the selected scans (one scanner station each) into the first one's frame: sphere "
    "targets, ICP on the overlaps, global adjustment")


def _scans():
    return scan_obj.scans_in(FreeCADGui.Selection.getSelection())


#: What the GUI calls the core's geometry-only start (``coarse``).
COARSE_TEXT = "Start from the geometry alone (coarse; distinctive shapes only)"


def _ask_settings():
    """``(target radius mm or None, coarse)`` from the user, None when cancelled."""
    from PySide import QtGui

    dlg = QtGui.QDialog(FreeCADGui.getMainWindow())
    dlg.setObjectName("AsBuiltJoinSettings")
    dlg.setWindowTitle(translate("AsBuilt", "AsBuilt: join stations"))
    lay = QtGui.QFormLayout(dlg)
    radius = QtGui.QDoubleSpinBox()
    radius.setRange(0.0, 1e6)
    radius.setDecimals(3)
    radius.setSuffix(" mm")
    radius.setToolTip(translate("AsBuilt", "0: no targets; the scans start from their current placements"))
    lay.addRow(translate("AsBuilt", "Sphere target radius"), radius)
    coarse = QtGui.QCheckBox(COARSE_TEXT)
    coarse.setToolTip(translate("AsBuilt", "Places stations that neither targets nor placements place, from their shape alone "
                      "(multi-start ICP); a symmetric scene is reported ambiguous"))
    lay.addRow(coarse)
    box = QtGui.QDialogButtonBox(QtGui.QDialogButtonBox.Ok | QtGui.QDialogButtonBox.Cancel)
    box.accepted.connect(dlg.accept)
    box.rejected.connect(dlg.reject)
    lay.addRow(box)
    try:
        if dlg.exec_() != QtGui.QDialog.Accepted:
            return None
        return (radius.value() or None), coarse.isChecked()
    finally:
        dlg.setParent(None)
        dlg.deleteLater()


def gui_reason(text):
    """The core's reason in the GUI's words (its ``coarse`` option is a check box here)."""
    return str(text).replace("enable the geometry-only start `coarse`", f"tick '{COARSE_TEXT}' in the Join "
                             "stations dialog")


class CommandJoinStations:
    def GetResources(self):
        return {"Pixmap": asbuilt_fc.icon("AsBuilt_JoinStations"), "MenuText": __title__, "ToolTip": __doc__}

    def IsActive(self):
        return FreeCAD.ActiveDocument is not None and len(_scans()) >= 2

    def Activated(self):
        scans = _scans()
        if not worker.free_task_view(__title__):
            return
        answer = _ask_settings()
        if answer is None:
            return
        radius, coarse = answer
        self.run(scans, radius, coarse=coarse)

    def run(self, scans, target_radius=None, coarse=False, panel=True):
        """Joins and applies; returns the result dict, or None when cancelled or failed (the
        error is shown, the document unchanged). The Join stations panel then shows what the
        join did, a failed one included: per station the targets found and the sphere
        candidates it did not take, and why."""
        from asbuilt_fc.taskpanels import stations as st_panel

        progress = asbuilt.Progress()
        r = None
        try:
            inputs = st_obj.inputs_of(scans)
            one_file = st_obj.stations_of_one_file(scans)
            r = worker.run_with_progress(
                translate("AsBuilt", "Joining {0} stations").format(len(scans)),
                lambda: st_obj.compute(inputs, target_radius, False if coarse else (None if target_radius else True),
                                       {"coarse": {}} if coarse else None, progress, one_file),
                progress,
            )
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            st_panel.log_result(r, [s.Label for s in scans])
            st_obj.apply_poses(scans, r)
            names = ", ".join(f"App.ActiveDocument.getObject({s.Name!r})" for s in scans)
            worker.record(
                "from asbuilt_fc.objects import stations\n"
                f"stations.join_stations([{names}], {target_radius!r}"
                + (", use_placements=False, params={'coarse': {}})" if coarse else ")")
            )
            used = [e for e in r["edges"] if e["used"]]
            worst = max((e["residual_mm"] for e in used if e.get("residual_mm") is not None), default=0.0)
            FreeCAD.Console.PrintMessage(
                f"AsBuilt: {len(scans)} stations joined from the {r['started_from']}: {len(used)} pairs, "
                f"largest pair residual {worst:.4f} mm, {len(r['targets'])} target views\n")
            return r
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: join stations cancelled\n")
            r = None
        except Exception as e:
            more = ""
            if r is not None and any(st.get("rejected_spheres") for st in r["stations"]):
                more = " The Join stations panel lists the sphere candidates each station did not take, and why."
            worker.show_error(__title__, gui_reason(e) + more)
        finally:
            if panel and r is not None:
                worker.show_panel(st_panel.TaskJoinStations(r, scans, target_radius, gui_reason), __title__)
        return None


FreeCADGui.addCommand("AsBuilt_JoinStations", CommandJoinStations())
