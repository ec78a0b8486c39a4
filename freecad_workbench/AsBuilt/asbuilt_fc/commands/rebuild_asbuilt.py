"""Rebuild as-built: select a design (Part object) and a registered AsBuilt scan (its display's
Placement is its pose, as Register to design sets it); a task panel takes the settings, runs the
rebuild on a worker thread (progress and Cancel), shows the verdict and the per-face fit, and
Apply adds the exact as-built model (one B-spline face per design face, sewn with the design's
topology, faces coloured by fit error) in one transaction ``"AsBuilt: rebuild as-built"``
(see :mod:`asbuilt_fc.taskpanels.rebuild_asbuilt`). A failure or Cancel leaves the document as
it was.

Faces of the design selected with it (``Face3`` sub-elements, e.g. picked in the 3D view) pre-fill
the panel's Faces setting: only those faces are rebuilt, on the edges they use.

Not to be confused with "Rebuild design from NURBS" (:mod:`.rebuild`), which rebuilds a design
from its own NURBS data.
"""
import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import rebuild_asbuilt as model_obj
from . import worker
from .deviation import _selection, one_scan

__title__ = QT_TRANSLATE_NOOP("AsBuilt_RebuildAsBuilt", "Rebuild as-built")
__doc__ = QT_TRANSLATE_NOOP(
    "AsBuilt_RebuildAsBuilt",
    "Fit the exact as-built CAD model of the selected registered scan, with the selected "
    "design as prior: one B-spline face per design face, sewn with the design's topology, "
    "coloured by fit error. Select faces of the design (e.g. Face3) to rebuild only those: "
    "the panel's Faces setting starts with them")


class CommandRebuildAsBuilt:
    def GetResources(self):
        return {"Pixmap": asbuilt_fc.icon("AsBuilt_RebuildAsBuilt"), "MenuText": __title__, "ToolTip": __doc__}

    def IsActive(self):
        if FreeCAD.ActiveDocument is None:
            return False
        designs, scans = _selection()
        return bool(designs) and bool(scans)

    def Activated(self):
        from asbuilt_fc.taskpanels.rebuild_asbuilt import (RebuildAsBuilt, TaskRebuildAsBuilt, coverage_compute,
                                                           faces_from_selection)

        designs, scans = _selection()
        if not designs or not scans:
            worker.show_error(__title__, "select a design (Part object) and a registered AsBuilt scan")
            return
        if not one_scan(__title__, scans):
            return
        try:
            faces = faces_from_selection(FreeCADGui.Selection.getSelectionEx(), designs[0])
        except Exception as e:
            worker.show_error(__title__, e)
            return
        if not worker.free_task_view(__title__):
            return
        try:
            model = RebuildAsBuilt(designs[0], scans[0], faces=faces)
        except Exception as e:
            worker.show_error(__title__, e)
            return
        # Which faces the scan covers (the segmentation, off the GUI thread): the panel
        # preselects them unless faces were selected, and says how many are left out.
        progress = asbuilt.Progress()
        try:
            cov = worker.run_with_progress(translate("AsBuilt", "Finding the faces of {0} that {1} covers").format(designs[0].Label, scans[0].Label),
                                           lambda: coverage_compute(model.inputs, model.settings["max_distance"],
                                                                    progress), progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            model.set_coverage(*cov)
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: rebuild as-built cancelled\n")
            return
        except Exception as e:  # the panel still opens: every face, and why
            model.coverage_error = str(e)
            FreeCAD.Console.PrintWarning(f"AsBuilt: {__title__}: scan coverage: {e}\n")
        try:
            panel = TaskRebuildAsBuilt(model)
        except Exception as e:
            worker.show_error(__title__, e)
            return
        worker.show_panel(panel, __title__)

    def run(self, design, scan, mesh="2x", max_distance=None, points_per_control=25.0, surface_tolerance=1e-4,
            degree=3, faces=None):
        """Rebuilds and adds the model without the panel (scripts, tests); returns it, or None
        when cancelled or failed (the error is shown, the document unchanged)."""
        progress = asbuilt.Progress()
        try:
            inputs = model_obj.inputs_of(design, scan)
            result = worker.run_with_progress(
                translate("AsBuilt", "Rebuilding {0} as built from {1}").format(design.Label, scan.Label),
                lambda: model_obj.compute(inputs, mesh, max_distance, points_per_control, surface_tolerance,
                                          degree=degree, faces=faces, progress=progress),
                progress,
            )
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            obj = model_obj.rebuild_as_built(design.Document, design, scan, result=result)
            design.Document.recompute()
            worker.record(
                "from asbuilt_fc.objects import rebuild_asbuilt\n"
                f"rebuild_asbuilt.rebuild_as_built(App.ActiveDocument, App.ActiveDocument.getObject({design.Name!r}), "
                f"App.ActiveDocument.getObject({scan.Name!r}), mesh={mesh!r}, max_distance={max_distance!r}, "
                f"points_per_control={points_per_control!r}, surface_tolerance={surface_tolerance!r}, "
                f"degree={degree!r}, faces={faces!r})"
            )
            return obj
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: rebuild as-built cancelled\n")
        except Exception as e:
            worker.show_error(__title__, e)
        return None


FreeCADGui.addCommand("AsBuilt_RebuildAsBuilt", CommandRebuildAsBuilt())
