# AsBuilt workbench, GUI part.
import os

import FreeCAD
import FreeCADGui


class AsBuiltWorkbench(FreeCADGui.Workbench):
    """Scan to CAD: import scans, compare them with the design, rebuild as-built NURBS models."""

    MenuText = "AsBuilt"
    ToolTip = "Scan-to-CAD deviation and as-built NURBS models"

    def __init__(self):
        import asbuilt_fc

        self.__class__.Icon = asbuilt_fc.icon("AsBuilt")

    def Initialize(self):
        from asbuilt_fc import commands

        # Pipeline order: input, then model.
        self.appendToolbar("AsBuilt", commands.TOOLBAR)
        self.appendMenu("AsBuilt", commands.MENU)

    def Activated(self):
        # STEP parts named after their file, not "Open CASCADE STEP translator 7.6 1".
        try:
            from asbuilt_fc import step_names

            step_names.install()
        except Exception as e:  # never in the way of the workbench
            FreeCAD.Console.PrintWarning(f"AsBuilt: STEP names: {e}\n")

    def Deactivated(self):
        pass

    def GetClassName(self):
        return "Gui::PythonWorkbench"


FreeCADGui.addWorkbench(AsBuiltWorkbench())

# Edit > Preferences > AsBuilt: defaults of a new deviation map, scan display.
try:
    from asbuilt_fc.preferences import PreferencePage as _AsBuiltPreferences

    FreeCADGui.addPreferencePage(_AsBuiltPreferences, "AsBuilt")
except Exception as _e:  # never in the way of FreeCAD's start
    FreeCAD.Console.PrintWarning(f"AsBuilt: preferences page: {_e}\n")
