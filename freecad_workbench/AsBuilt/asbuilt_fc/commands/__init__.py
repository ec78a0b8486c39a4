"""GUI commands, registered on import (by ``InitGui.Initialize``)."""
from . import import_scan, rebuild  # noqa: F401 - registers the commands

#: Toolbar and menu, in pipeline order.
TOOLBAR = ["AsBuilt_ImportScan", "AsBuilt_Rebuild"]
MENU = ["AsBuilt_ImportScan", "AsBuilt_Rebuild"]
