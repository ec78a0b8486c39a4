# AsBuilt workbench, application part: runs headless (freecadcmd, FreeCAD as a library).
# No Gui or Qt import here.
import FreeCAD

FreeCAD.addImportType("Point cloud (*.ply *.xyz *.csv *.txt *.asc)", "asbuilt_fc.importers")
