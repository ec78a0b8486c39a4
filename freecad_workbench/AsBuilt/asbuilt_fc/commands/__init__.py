"""GUI commands, registered on import (by ``InitGui.Initialize``)."""
from . import clean, deviation, import_scan, normals, rebuild, rebuild_asbuilt, register, stations  # noqa: F401 - registers the commands

#: Toolbar and menu, in pipeline order.
TOOLBAR = ["AsBuilt_ImportScan", "AsBuilt_Clean", "AsBuilt_Normals", "AsBuilt_JoinStations", "AsBuilt_RegisterDesign", "AsBuilt_PickPairs", "AsBuilt_Register", "AsBuilt_Deviation", "AsBuilt_RebuildAsBuilt", "AsBuilt_Rebuild"]
MENU = ["AsBuilt_ImportScan", "AsBuilt_Clean", "AsBuilt_Normals", "AsBuilt_JoinStations", "AsBuilt_RegisterDesign", "AsBuilt_PickPairs", "AsBuilt_Register", "AsBuilt_Deviation", "AsBuilt_RebuildAsBuilt", "AsBuilt_Rebuild"]
