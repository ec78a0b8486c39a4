"""AsBuilt preferences (Edit > Preferences > AsBuilt): the defaults a new deviation map starts
from (tolerance, pass criterion, max distance, colour scale) and how scans are shown (points
displayed at most, point size). Stored under ``User parameter:BaseApp/Preferences/Mod/AsBuilt``.
"""
import FreeCAD

PARAM = "User parameter:BaseApp/Preferences/Mod/AsBuilt"

#: name: (kind, default, label, minimum, maximum, decimals or None, suffix, tooltip)
SETTINGS = {
    "ToleranceUpper": ("float", 0.1, "Upper tolerance +", 0.0, 1000.0, 4, " mm",
                       "Largest allowed deviation outside the material, for a new map"),
    "ToleranceLower": ("float", 0.1, "Lower tolerance -", 0.0, 1000.0, 4, " mm",
                       "Largest allowed deviation into the material (entered positive), for a new map"),
    "MinWithin": ("float", 100.0, "Pass when within ≥", 0.0, 100.0, 1, " %",
                  "A face, and the part, passes when at least this share of its points is within tolerance"),
    "MinMeasured": ("float", 50.0, "Pass when measured ≥", 0.0, 100.0, 1, " %",
                    "The part is judged only when at least this share of the scan's points is measured; below it "
                    "the verdict is NO DATA"),
    "MaxDistance": ("float", 10.0, "Max distance", 0.001, 1e6, 3, " mm",
                    "Points farther than this from the design are 'no data'"),
    "ScaleKind": ("choice", "banded", "Colour scale", ["banded", "continuous"], None, None, "",
                  "Banded: green inside the tolerance, bands outside; continuous: one colour ramp"),
    "DisplayLimit": ("int", 2_000_000, "Points displayed at most", 1000, 100_000_000, None, "",
                     "A scan with more points is shown decimated (its full cloud stays in the document)"),
    "PointSize": ("float", 2.0, "Point size", 1.0, 20.0, 1, " px", "Size of the displayed scan points"),
}


def _group():
    return FreeCAD.ParamGet(PARAM)


def get(name):
    """The preference ``name`` (its default when never set)."""
    kind, default = SETTINGS[name][0], SETTINGS[name][1]
    g = _group()
    if kind == "float":
        return g.GetFloat(name, float(default))
    if kind == "int":
        return g.GetInt(name, int(default))
    v = g.GetString(name, str(default))
    return v if v in SETTINGS[name][3] else default


def set(name, value):  # noqa: A001 - the counterpart of get
    kind = SETTINGS[name][0]
    g = _group()
    if kind == "float":
        g.SetFloat(name, float(value))
    elif kind == "int":
        g.SetInt(name, int(value))
    else:
        g.SetString(name, str(value))


class PreferencePage:
    """The page in Edit > Preferences (``FreeCADGui.addPreferencePage(PreferencePage, "AsBuilt")``)."""

    def __init__(self, parent=None):
        from PySide import QtGui

        self.form = QtGui.QWidget(parent)
        self.form.setWindowTitle("AsBuilt")
        lay = QtGui.QVBoxLayout(self.form)
        groups = {"Deviation map": ("ToleranceUpper", "ToleranceLower", "MinWithin", "MinMeasured", "MaxDistance",
                                    "ScaleKind"),
                  "Scans": ("DisplayLimit", "PointSize")}
        self.widgets = {}
        for title, names in groups.items():
            box = QtGui.QGroupBox(title)
            form = QtGui.QFormLayout(box)
            for name in names:
                kind, default, label, lo, hi, decimals, suffix, tip = SETTINGS[name]
                if kind == "choice":
                    w = QtGui.QComboBox()
                    w.addItems(lo)
                elif kind == "int":
                    w = QtGui.QSpinBox()
                    w.setRange(lo, hi)
                    w.setSingleStep(100_000)
                else:
                    w = QtGui.QDoubleSpinBox()
                    w.setRange(lo, hi)
                    w.setDecimals(decimals)
                    w.setSuffix(suffix)
                w.setObjectName("AsBuiltPref" + name)
                w.setToolTip(tip)
                form.addRow(label, w)
                self.widgets[name] = w
            lay.addWidget(box)
        lay.addStretch(1)

    def loadSettings(self):
        for name, w in self.widgets.items():
            v = get(name)
            if SETTINGS[name][0] == "choice":
                w.setCurrentIndex(max(0, w.findText(v)))
            else:
                w.setValue(v)

    def saveSettings(self):
        for name, w in self.widgets.items():
            set(name, w.currentText() if SETTINGS[name][0] == "choice" else w.value())
