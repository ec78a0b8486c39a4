"""Clean scan: runs the outlier filters on the selected AsBuilt scan (worker thread, GIL
released) and adds the kept points as a new scan, in one transaction ``"AsBuilt: clean"``.

The source scan stays; Cancel leaves the document as it was.
"""
import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc.objects import clean as clean_obj
from asbuilt_fc.objects import scan as scan_obj
from asbuilt_fc.objects.base import transaction
from . import worker

__title__ = "Clean scan"
__doc__ = ("Remove outliers from the selected scan (small isolated clusters, then points off the "
           "local surface; radius from the measured spacing) into a new scan; the original stays")


def _selected_scans():
    return [o for o in FreeCADGui.Selection.getSelection() if scan_obj.is_scan(o)]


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
        return any(scan_obj.is_scan(o) for o in FreeCADGui.Selection.getSelection())

    def Activated(self):
        self.run(_selected_scans())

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

            results = worker.run_with_progress(f"Cleaning {len(scans)} scan(s)", work, progress)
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
