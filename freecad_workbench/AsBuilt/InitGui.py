# AsBuilt workbench, GUI part.
import os

import FreeCAD
import FreeCADGui


class AsBuiltWorkbench(FreeCADGui.Workbench):
    """Scan to CAD: import scans, compare them with the design, rebuild as-built NURBS models."""

    MenuText = "AsBuilt"
    ToolTip = "Scan-to-CAD deviation and as-built NURBS models"

    def __init__(self):
        # FreeCAD runs this file with names of its own scope out of the class body's and the
        # methods' reach: everything is imported here.
        import asbuilt_fc
        from asbuilt_fc import QT_TRANSLATE_NOOP

        cls = self.__class__
        cls.Icon = asbuilt_fc.icon("AsBuilt")
        cls.MenuText = QT_TRANSLATE_NOOP("Workbench", "AsBuilt")
        cls.ToolTip = QT_TRANSLATE_NOOP("Workbench", "Scan-to-CAD deviation and as-built NURBS models")

    def Initialize(self):
        from asbuilt_fc import QT_TRANSLATE_NOOP, commands

        # Pipeline order: input, then model.
        self.appendToolbar(QT_TRANSLATE_NOOP("Workbench", "AsBuilt"), commands.TOOLBAR)
        self.appendMenu(QT_TRANSLATE_NOOP("Workbench", "AsBuilt"), commands.MENU)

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
