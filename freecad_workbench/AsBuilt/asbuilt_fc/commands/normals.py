"""Compute normals: PCA normals (k = 20) of the selected AsBuilt scans, estimated on a worker
thread (GIL released, progress and Cancel) and stored with the points in each scan's cloud
file, in one transaction ``"AsBuilt: compute normals"``. Oriented towards each station's
scanner origin when the scan has scanner poses, else consistently over the neighbour graph.
Cancel leaves the document as it was.
"""
import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import normals as normals_obj
from asbuilt_fc.objects import clean as clean_obj
from asbuilt_fc.objects import scan as scan_obj
from asbuilt_fc.objects.base import transaction
from . import worker

__title__ = QT_TRANSLATE_NOOP("AsBuilt_Normals", "Compute normals")
__doc__ = QT_TRANSLATE_NOOP(
    "AsBuilt_Normals",
    "Estimate the normals of the selected scans (PCA over 20 neighbours; facing the scanner "
    "of each station when the scan has scanner poses, else consistently oriented) and store "
    "them with the points")


def _selected_scans():
    return scan_obj.scans_in(FreeCADGui.Selection.getSelection())


class CommandNormals:
    def GetResources(self):
        return {"Pixmap": asbuilt_fc.icon("AsBuilt_Normals"), "MenuText": __title__, "ToolTip": __doc__}

    def IsActive(self):
        if FreeCAD.ActiveDocument is None:
            return False
        return bool(_selected_scans())

    def Activated(self):
        self.run(_selected_scans())

    def run(self, scans, k=20, orientation="auto"):
        """Computes and stores the normals of each scan of ``scans``; returns the scans ([] when
        cancelled or failed: the error is shown and the document is unchanged)."""
        if not scans:
            worker.show_error(__title__, "select an AsBuilt scan")
            return []
        doc = scans[0].Document
        progress = asbuilt.Progress()
        try:
            sources = [(clean_obj.source_of(s), s.SourceFile) for s in scans]

            def work():
                out = []
                for src, path in sources:
                    cloud = clean_obj.read_source(src)
                    out.append((cloud, normals_obj.compute_normals(cloud, k, orientation, path, progress)))
                return out

            results = worker.run_with_progress(translate("AsBuilt", "Normals of {0} scan(s)").format(len(scans)), work, progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            with transaction(doc, "AsBuilt: compute normals"):
                for s, (cloud, r) in zip(scans, results):
                    normals_obj.store_normals(s, r, k, doc=doc, cloud=cloud)
            for s in scans:
                worker.record(
                    "from asbuilt_fc.objects import normals\n"
                    f"normals.make_normals(App.ActiveDocument.getObject({s.Name!r}), k={k!r}, "
                    f"orientation={orientation!r})"
                )
            doc.recompute()
            return list(scans)
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: compute normals cancelled\n")
        except Exception as e:
            worker.show_error(__title__, e)
        return []


FreeCADGui.addCommand("AsBuilt_Normals", CommandNormals())
