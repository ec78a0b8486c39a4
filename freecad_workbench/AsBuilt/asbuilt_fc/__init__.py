"""FreeCAD side of AsBuilt: document objects, view providers, commands and importers.

``objects`` never imports FreeCADGui (it runs headless); ``viewproviders`` and ``commands``
are GUI-only.
"""
import os

#: Folder of the workbench (the one holding Init.py).
WB_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Folder of the icons.
ICON_DIR = os.path.join(WB_DIR, "Resources", "icons")


def icon(name):
    """Absolute path of ``Resources/icons/<name>.svg``."""
    return os.path.join(ICON_DIR, name + ".svg")
