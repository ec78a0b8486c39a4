"""Import scan: reads a point cloud (worker thread) and adds it as an ``AsBuilt::Scan``, or
a group of scans, one per station, for multi-station files.

The full float64 cloud is kept in the document; a float32 ``Points::Feature`` shows it.
Cancel leaves the document as it was.
"""
import os

import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import scan as scan_obj
from . import worker

__title__ = QT_TRANSLATE_NOOP("AsBuilt_ImportScan", "Import scan")
__doc__ = QT_TRANSLATE_NOOP("AsBuilt_ImportScan",
                            "Import a point cloud (E57, PLY, PCD, LAS/LAZ, PTX, PTS, XYZ/ASC/TXT/CSV) in full precision")

FILTER = ("Point cloud (*.e57 *.ply *.pcd *.las *.laz *.ptx *.pts *.xyz *.asc *.txt *.csv);;"
          "All files (*)")


class CommandImportScan:
    def GetResources(self):
        return {
            "Pixmap": asbuilt_fc.icon("AsBuilt_ImportScan"),
            "MenuText": __title__,
            "ToolTip": __doc__,
        }

    def IsActive(self):
        return True

    def Activated(self):
        from PySide import QtGui

        path, _ = QtGui.QFileDialog.getOpenFileName(FreeCADGui.getMainWindow(), __title__, "", FILTER)
        if path:
            self.run(path)

    def run(self, path, units=None):
        """Imports ``path`` into the active document (a new one if none); returns the scan
        object (or the group of station scans), or None when cancelled or failed (the error
        is shown)."""
        progress = asbuilt.Progress()
        try:
            cloud = worker.run_with_progress(
                translate("AsBuilt", "Reading {0}").format(os.path.basename(path)),
                lambda: asbuilt.read_cloud(path, units=units),
                progress,
            )
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            from asbuilt_fc import preferences as prefs

            doc = FreeCAD.ActiveDocument or FreeCAD.newDocument()
            obj = scan_obj.import_scan(path, doc, units=units, cloud=cloud, display_limit=prefs.get("DisplayLimit"))
            size = prefs.get("PointSize")
            for s in scan_obj.scans_in([obj]):
                vo = getattr(s.Display, "ViewObject", None) if s.Display is not None else None
                if vo is not None and "PointSize" in vo.PropertiesList:
                    vo.PointSize = size
            worker.record(
                "from asbuilt_fc.objects import scan\n"
                f"scan.import_scan({path!r}, App.ActiveDocument, units={units!r})"
            )
            FreeCADGui.SendMsgToActiveView("ViewFit")
            return obj
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: import scan cancelled\n")
        except Exception as e:
            worker.show_error(__title__, e)
        return None


FreeCADGui.addCommand("AsBuilt_ImportScan", CommandImportScan())
