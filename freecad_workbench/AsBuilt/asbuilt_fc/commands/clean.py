"""Clean scan: a task panel with the filter stack of the selected AsBuilt scans (each
filter on/off with its parameters, defaults from the measured spacing), Preview (points each
filter removes, the scan coloured by removal reason) and OK, which adds the kept points as a
new scan in one transaction ``"AsBuilt: clean"`` (see :mod:`asbuilt_fc.taskpanels.clean`).
The filters run on a worker thread with the GIL released.

The source scan stays; Cancel leaves the document as it was. :meth:`CommandClean.run` is the
same without the panel (scripts, tests).
"""
import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import clean as clean_obj
from asbuilt_fc.objects import scan as scan_obj
from asbuilt_fc.objects.base import transaction
from . import worker

__title__ = QT_TRANSLATE_NOOP("AsBuilt_Clean", "Clean scan")
__doc__ = QT_TRANSLATE_NOOP(
    "AsBuilt_Clean",
    "Remove outliers from the selected scan into a new scan (task panel: filter stack with "
    "defaults from the measured spacing, preview of what each filter removes); the original stays")


def _selected_scans():
    return scan_obj.scans_in(FreeCADGui.Selection.getSelection())


class CommandClean:
    def GetResources(self):
        return {
            "Pixmap": asbuilt_fc.icon("AsBuilt_Clean"),
            "MenuText": __title__,
            "ToolTip": __doc__,
        }

    def IsActive(self):
        if FreeCAD.ActiveDocument is None:
            return False
        return bool(_selected_scans())

    def Activated(self):
        from asbuilt_fc.taskpanels.clean import TaskClean

        scans = _selected_scans()
        if not scans:
            worker.show_error(__title__, "select an AsBuilt scan")
            return
        if not worker.free_task_view(__title__):
            return
        try:
            panel = TaskClean(scans)
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: clean scan cancelled\n")
            return
        except Exception as e:
            worker.show_error(__title__, e)
            return
        worker.show_panel(panel, __title__)

    def run(self, scans, params=None, normals=False, mean_shift=False):
        """Cleans each scan of ``scans``; returns the new scan objects ([] when cancelled or
        failed: the error is shown and the document is unchanged)."""
        if not scans:
            worker.show_error(__title__, "select an AsBuilt scan")
            return []
        doc = scans[0].Document
        progress = asbuilt.Progress()
        try:
            sources = [clean_obj.source_of(s) for s in scans]

            def work():
                return [clean_obj.compute_clean(clean_obj.read_source(src), params, normals,
                                                mean_shift, progress) for src in sources]

            results = worker.run_with_progress(translate("AsBuilt", "Cleaning {0} scan(s)").format(len(scans)), work, progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            made = []
            before = set(o.Name for o in doc.Objects)
            try:
                with transaction(doc, "AsBuilt: clean"):
                    for s, r in zip(scans, results):
                        made.append(clean_obj.make_clean(s, params, normals, mean_shift, doc=doc, result=r))
            except BaseException:
                scan_obj._remove_leftovers(doc, [o for o in doc.Objects if o.Name not in before])
                raise
            for s in scans:
                worker.record(
                    "from asbuilt_fc.objects import clean\n"
                    f"clean.make_clean(App.ActiveDocument.getObject({s.Name!r}), {params!r}, "
                    f"normals={normals!r}, mean_shift={mean_shift!r})"
                )
            doc.recompute()
            return made
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: clean scan cancelled\n")
        except Exception as e:
            worker.show_error(__title__, e)
        return []


FreeCADGui.addCommand("AsBuilt_Clean", CommandClean())
