"""Rebuild design from NURBS: rebuilds the selected Part objects from the exact NURBS data of
their faces (worker thread), as ``AsBuilt::Rebuild`` objects, in one transaction."""
import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import rebuild as rebuild_obj
from asbuilt_fc.objects.base import transaction
from . import worker

__title__ = QT_TRANSLATE_NOOP("AsBuilt_Rebuild", "Rebuild design from NURBS")
__doc__ = QT_TRANSLATE_NOOP(
    "AsBuilt_Rebuild",
    "Rebuild the selected Part objects from the NURBS data of their faces, following their "
    "topology; the report (faces, deviation, validity) is kept on the result")


def _selected_sources():
    out = []
    for o in FreeCADGui.Selection.getSelection():
        shape = getattr(o, "Shape", None)
        if shape is not None and not shape.isNull() and shape.Faces:
            out.append(o)
    return out


class CommandRebuild:
    def GetResources(self):
        return {
            "Pixmap": asbuilt_fc.icon("AsBuilt_Rebuild"),
            "MenuText": __title__,
            "ToolTip": __doc__,
        }

    def IsActive(self):
        if FreeCAD.ActiveDocument is None:
            return False
        return any(hasattr(o, "Shape") for o in FreeCADGui.Selection.getSelection())

    def Activated(self):
        self.run(_selected_sources())

    def run(self, sources, sew_tolerance=None):
        """Rebuilds ``sources``; returns the new objects ([] when cancelled or failed)."""
        if not sources:
            worker.show_error(__title__, "select one or more Part objects with faces")
            return []
        doc = sources[0].Document
        progress = asbuilt.Progress()
        try:
            breps = [rebuild_obj.source_brep(s) for s in sources]

            def work():
                for b in breps:
                    rebuild_obj.compute_roundtrip(b, sew_tolerance, progress)

            worker.run_with_progress(translate("AsBuilt", "Rebuilding {0} object(s) from NURBS").format(len(sources)), work, progress)
            made = []
            with transaction(doc, "AsBuilt: rebuild"):
                for s in sources:
                    made.append(rebuild_obj.make_rebuild(s, sew_tolerance, doc=doc))
            for s in sources:
                worker.record(
                    "from asbuilt_fc.objects import rebuild\n"
                    f"rebuild.make_rebuild(App.ActiveDocument.getObject({s.Name!r}), {sew_tolerance!r})"
                )
            return made
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: rebuild cancelled\n")
        except Exception as e:
            worker.show_error(__title__, e)
        return []


FreeCADGui.addCommand("AsBuilt_Rebuild", CommandRebuild())
