# AsBuilt workbench, application part: runs headless (freecadcmd, FreeCAD as a library).
# No Gui or Qt import here.
import FreeCAD

# The same list as asbuilt_fc.commands.import_scan.FILTER (no asbuilt_fc import here: Init.py
# runs at every FreeCAD start and must stay light).
FreeCAD.addImportType(
    "AsBuilt point cloud (*.e57 *.ply *.pcd *.las *.laz *.ptx *.pts *.xyz *.asc *.txt *.csv)",
    "asbuilt_fc.importers",
)
