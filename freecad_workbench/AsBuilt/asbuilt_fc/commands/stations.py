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
from asbuilt_fc.objects import scan as scan_obj
from asbuilt_fc.objects import stations as st_obj
from . import worker

__title__ = "Join stations"
__doc__ = ("Join the selected scans (one scanner station each) into the first one's frame: sphere "
           "targets, ICP on the overlaps, global adjustment")


def _scans():
    return [o for o in FreeCADGui.Selection.getSelection() if scan_obj.is_scan(o)]


def _ask_radius():
    """The target radius (mm) from the user, 0 for no targets, None when cancelled."""
    from PySide import QtGui

    value, ok = QtGui.QInputDialog.getDouble(
        FreeCADGui.getMainWindow(), "AsBuilt: join stations",
        "Sphere target radius (mm), 0 for none (start from the current placements):", 0.0, 0.0, 1e6, 3)
    return value if ok else None


class CommandJoinStations:
    def GetResources(self):
        return {"Pixmap": asbuilt_fc.icon("AsBuilt_JoinStations"), "MenuText": __title__, "ToolTip": __doc__}

    def IsActive(self):
        return FreeCAD.ActiveDocument is not None and len(_scans()) >= 2

    def Activated(self):
        radius = _ask_radius()
        if radius is None:
            return
        self.run(_scans(), radius if radius > 0 else None)

    def run(self, scans, target_radius=None):
        """Joins and applies; returns the result dict, or None when cancelled or failed (the
        error is shown, the document unchanged)."""
        progress = asbuilt.Progress()
        try:
            inputs = st_obj.inputs_of(scans)
            r = worker.run_with_progress(
                f"Joining {len(scans)} stations",
                lambda: st_obj.compute(inputs, target_radius, None if target_radius else True, None, progress),
                progress,
            )
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            st_obj.apply_poses(scans, r)
            names = ", ".join(f"App.ActiveDocument.getObject({s.Name!r})" for s in scans)
            worker.record(
                "from asbuilt_fc.objects import stations\n"
                f"stations.join_stations([{names}], {target_radius!r})"
            )
            used = [e for e in r["edges"] if e["used"]]
            worst = max((e["residual_mm"] for e in used), default=0.0)
            FreeCAD.Console.PrintMessage(
                f"AsBuilt: {len(scans)} stations joined from the {r['started_from']}: {len(used)} pairs, "
                f"largest pair residual {worst:.4f} mm, {len(r['targets'])} target views\n")
            return r
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: join stations cancelled\n")
        except Exception as e:
            worker.show_error(__title__, e)
        return None


FreeCADGui.addCommand("AsBuilt_JoinStations", CommandJoinStations())
