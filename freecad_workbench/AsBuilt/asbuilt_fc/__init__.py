"""FreeCAD side of AsBuilt: document objects, view providers, commands and importers.

``objects`` never imports FreeCADGui (it runs headless); ``viewproviders`` and ``commands``
are GUI-only.
"""
import os

try:  # FreeCAD's translation layer (0.20+): strings marked for lupdate, translated at run time
    from FreeCAD import Qt as _Qt

    QT_TRANSLATE_NOOP = _Qt.QT_TRANSLATE_NOOP
    translate = _Qt.translate
except ImportError:  # pragma: no cover - FreeCAD without it: shown as written
    def QT_TRANSLATE_NOOP(context, text):
        return text

    def translate(context, text):
        return text

#: Folder of the workbench (the one holding Init.py).
WB_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Folder of the icons.
ICON_DIR = os.path.join(WB_DIR, "Resources", "icons")


def icon(name):
    """Absolute path of ``Resources/icons/<name>.svg``."""
    return os.path.join(ICON_DIR, name + ".svg")
