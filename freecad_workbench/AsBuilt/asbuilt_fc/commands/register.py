"""Register to design: select a design (Part object) and an AsBuilt scan anywhere; coarse
registration (descriptors + RANSAC) then ICP on the exact faces (worker thread, progress and
Cancel) moves the scan onto it in one transaction ``"AsBuilt: register to design"`` unless the
verdict is failed, and the result panel shows the verdict, residuals and alternatives.

Refine pose: select a design (Part object) and an AsBuilt scan placed roughly on it; ICP
against the design's exact faces (worker thread, progress and Cancel) moves the scan onto it,
in one transaction ``"AsBuilt: refine pose"``. The RMS, overlap and iterations are reported in
the report view and kept on the scan (``Registration``). Cancel or a failure leaves the
document as it was.
"""
import FreeCAD
import FreeCADGui

import asbuilt
import asbuilt_fc
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import register as reg_obj
from . import worker
from .deviation import _selection, one_scan

__title__ = QT_TRANSLATE_NOOP("AsBuilt_Register", "Refine pose")
__doc__ = QT_TRANSLATE_NOOP(
    "AsBuilt_Register",
    "Move the selected scan onto the selected design: point-to-plane ICP against the exact "
    "faces from where the scan is now (robust to outliers and partial coverage)")


class CommandRegister:
    def GetResources(self):
        return {"Pixmap": asbuilt_fc.icon("AsBuilt_Register"), "MenuText": __title__, "ToolTip": __doc__}

    def IsActive(self):
        if FreeCAD.ActiveDocument is None:
            return False
        designs, scans = _selection()
        return bool(designs) and bool(scans)

    def Activated(self):
        designs, scans = _selection()
        if not designs or not scans:
            worker.show_error(__title__, "select a design (Part object) and an AsBuilt scan")
            return
        if not one_scan(__title__, scans):
            return
        self.run(designs[0], scans[0])

    def run(self, design, scan, max_distance=5.0, lock=(), faces=()):
        """Refines and applies the pose; returns the result dict, or None when cancelled or
        failed (the error is shown, the document unchanged)."""
        progress = asbuilt.Progress()
        try:
            inputs = reg_obj.inputs_of(design, scan)
            r = worker.run_with_progress(
                translate("AsBuilt", "Registering {0} on {1}").format(scan.Label, design.Label),
                lambda: reg_obj.compute(inputs, max_distance, lock, faces, progress),
                progress,
            )
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            reg_obj.apply_pose(design, scan, r)
            worker.record(
                "from asbuilt_fc.objects import register\n"
                f"register.refine_pose(App.ActiveDocument.getObject({design.Name!r}), "
                f"App.ActiveDocument.getObject({scan.Name!r}), {max_distance!r}, {tuple(lock)!r}, {tuple(faces)!r})"
            )
            state = "converged" if r["converged"] else "NOT converged"
            FreeCAD.Console.PrintMessage(
                f"AsBuilt: {scan.Label} on {design.Label}: {state} in {len(r['iterations'])} iterations, "
                f"RMS {r['rms']:.4f} mm, overlap {100 * r['overlap']:.1f} %\n")
            return r
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: refine pose cancelled\n")
        except Exception as e:
            worker.show_error(__title__, e)
        return None


class CommandRegisterDesign:
    def GetResources(self):
        return {"Pixmap": asbuilt_fc.icon("AsBuilt_RegisterDesign"),
                "MenuText": QT_TRANSLATE_NOOP("AsBuilt_RegisterDesign", "Register to design"),
                "ToolTip": QT_TRANSLATE_NOOP("AsBuilt_RegisterDesign",
                                             "Move the selected scan onto the selected design from anywhere: coarse "
                                             "registration, then ICP on the exact faces; says whether the result is "
                                             "sure, ambiguous (symmetric part) or failed")}

    def IsActive(self):
        return CommandRegister.IsActive(self)

    def Activated(self):
        designs, scans = _selection()
        if not designs or not scans:
            worker.show_error(translate("AsBuilt", "Register to design"), "select a design (Part object) and an AsBuilt scan")
            return
        if not worker.free_task_view("Register to design"):
            return
        # Several scans (the stations of one scan): registered together, all moved alike.
        r = self.run(designs[0], scans[0] if len(scans) == 1 else scans)
        if r is not None:
            from asbuilt_fc.taskpanels import register as panel

            worker.show_panel(panel.TaskRegister(panel.RegisterResult(designs[0], scans[0], r, scans=scans)),
                              "Register to design")

    def run(self, design, scan, voxel=None, max_distance=5.0):
        """Registers and applies the pose unless failed; returns the result dict, or None when
        cancelled or on an error (shown, the document unchanged)."""
        progress = asbuilt.Progress()
        many = isinstance(scan, (list, tuple))
        try:
            if many:
                inputs = reg_obj.inputs_of_many(design, scan)
                label = f"{len(scan)} scans"
                fn = lambda: reg_obj.compute_register_many(inputs, voxel, max_distance, progress=progress)  # noqa: E731
            else:
                inputs = reg_obj.inputs_of(design, scan)
                label = scan.Label
                fn = lambda: reg_obj.compute_register(inputs, voxel, max_distance, progress=progress)  # noqa: E731
            r = worker.run_with_progress(translate("AsBuilt", "Registering {0} to {1}").format(label, design.Label), fn, progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            if r["verdict"] != "failed" and many:
                reg_obj.apply_pose_many(design, scan, r)
                FreeCAD.Console.PrintMessage(f"AsBuilt: {label} to {design.Label}: {r['verdict']}: {r['reason']}\n")
                return r
            if r["verdict"] != "failed":
                reg_obj.apply_pose(design, scan, r, name="AsBuilt: register to design")
                worker.record(
                    "from asbuilt_fc.objects import register\n"
                    f"register.register_to_design(App.ActiveDocument.getObject({design.Name!r}), "
                    f"App.ActiveDocument.getObject({scan.Name!r}), {voxel!r}, {max_distance!r})"
                )
            FreeCAD.Console.PrintMessage(f"AsBuilt: {label} to {design.Label}: {r['verdict']}: {r['reason']}\n")
            return r
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: registration cancelled\n")
        except Exception as e:
            worker.show_error(translate("AsBuilt", "Register to design"), e)
        return None


class CommandPickPairs:
    def GetResources(self):
        return {"Pixmap": asbuilt_fc.icon("AsBuilt_PickPairs"),
                "MenuText": QT_TRANSLATE_NOOP("AsBuilt_PickPairs", "Pick point pairs"),
                "ToolTip": QT_TRANSLATE_NOOP("AsBuilt_PickPairs",
                                             "Register the selected scan on the selected design from three or more "
                                             "point pairs picked in the 3D view, refined by ICP")}

    def IsActive(self):
        return CommandRegister.IsActive(self)

    def Activated(self):
        from asbuilt_fc.taskpanels import pairs

        designs, scans = _selection()
        if not designs or not scans:
            worker.show_error(translate("AsBuilt", "Pick point pairs"), "select a design (Part object) and an AsBuilt scan")
            return
        if not one_scan("Pick point pairs", scans):
            return
        if not worker.free_task_view("Pick point pairs"):
            return
        FreeCADGui.Selection.clearSelection()
        worker.show_panel(pairs.TaskPickPairs(pairs.PairPicker(designs[0], scans[0])), "Pick point pairs")


FreeCADGui.addCommand("AsBuilt_Register", CommandRegister())
FreeCADGui.addCommand("AsBuilt_PickPairs", CommandPickPairs())
FreeCADGui.addCommand("AsBuilt_RegisterDesign", CommandRegisterDesign())
