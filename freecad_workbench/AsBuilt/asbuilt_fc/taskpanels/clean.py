"""Clean scan task panel: the filter stack as rows (on/off and parameters), Preview (how many
points each filter removes, and the scan's display coloured by removal reason), OK (a new
cleaned scan, one undo step ``"AsBuilt: clean"``) and Cancel (the document as it was).

The logic is :class:`CleanStack` (no Qt, no document changes until :meth:`CleanStack.apply`),
so tests drive it headless; :class:`TaskClean` is its Qt form. Defaults come from the median
point spacing measured on the scan, as ``asbuilt clean`` derives them: the default stack
(floating clusters, small clusters, then the surface residual, at a radius of 3 x the
spacing), the other filters off, voxel size 2 x the spacing, mean shift off.
"""
import json

import FreeCAD

import asbuilt
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import clean as clean_obj
from asbuilt_fc.objects import scan as scan_obj
from asbuilt_fc.objects.base import transaction

__title__ = QT_TRANSLATE_NOOP("AsBuilt", "Clean scan")

#: The filters in the order the stack runs them: ``(filter, label, reason, tooltip)``;
#: ``reason`` is the ``asbuilt.clean_cloud`` reason name of the points the filter removes.
FILTERS = [
    ("crop", QT_TRANSLATE_NOOP("AsBuilt", "Crop to box"), "cropped",
     "Keep the points inside the box (global coordinates, mm); 'remove inside' inverts it"),
    ("duplicates", QT_TRANSLATE_NOOP("AsBuilt", "Duplicates"), "duplicate",
     "Remove points within the tolerance (mm) of an earlier kept point; 0: exact duplicates"),
    ("floating", QT_TRANSLATE_NOOP("AsBuilt", "Floating clusters"), "floating_cluster",
     "Volumetric blobs off the surface (birds, cables, people) go: groups of at least min points "
     "enclosed by their neighbours (deeper than margin x their radius) and on no sheet (no plane "
     "through them holds half their neighbours within band x their radius), grown into their "
     "shells. Off: volumetric structure such as vegetation stays"),
    ("statistical", QT_TRANSLATE_NOOP("AsBuilt", "Statistical outliers"), "statistical",
     "A point goes when its mean distance to its k neighbours exceeds mean + std ratio x sigma"),
    ("radius", QT_TRANSLATE_NOOP("AsBuilt", "Radius outliers"), "radius",
     "A point goes when fewer than min neighbours other points lie within the radius"),
    ("clusters", QT_TRANSLATE_NOOP("AsBuilt", "Small clusters"), "small_cluster",
     "Connected clusters (points linked within the radius) smaller than min points, or than "
     "min fraction of the largest cluster, go: far, isolated and drifting noise"),
    ("surface_residual", QT_TRANSLATE_NOOP("AsBuilt", "Off the surface"), "surface_residual",
     "A point goes when its distance to its k neighbours' plane exceeds ratio robust scales: "
     "near-surface outliers"),
    ("voxel", QT_TRANSLATE_NOOP("AsBuilt", "Voxel downsampling"), "voxel",
     "Keep the point nearest the centroid of each voxel of this size (mm)"),
]

#: Parameters shown per filter: ``(name, label, kind)``, kind ``int``, ``float``, ``vec3`` or
#: ``bool``.
PARAMS = {
    "crop": [("min", QT_TRANSLATE_NOOP("AsBuilt", "min"), "vec3"), ("max", QT_TRANSLATE_NOOP("AsBuilt", "max"), "vec3"), ("invert", QT_TRANSLATE_NOOP("AsBuilt", "remove inside"), "bool")],
    "duplicates": [("tolerance", QT_TRANSLATE_NOOP("AsBuilt", "tolerance"), "float")],
    "floating": [("min_points", QT_TRANSLATE_NOOP("AsBuilt", "min points"), "int"), ("margin", QT_TRANSLATE_NOOP("AsBuilt", "margin"), "float"), ("band", QT_TRANSLATE_NOOP("AsBuilt", "band"), "float")],
    "statistical": [("k", QT_TRANSLATE_NOOP("AsBuilt", "k"), "int"), ("std_ratio", QT_TRANSLATE_NOOP("AsBuilt", "std ratio"), "float")],
    "radius": [("min_neighbours", QT_TRANSLATE_NOOP("AsBuilt", "min neighbours"), "int")],
    "clusters": [("min_points", QT_TRANSLATE_NOOP("AsBuilt", "min points"), "int"), ("min_fraction", QT_TRANSLATE_NOOP("AsBuilt", "min fraction"), "float")],
    "surface_residual": [("k", QT_TRANSLATE_NOOP("AsBuilt", "k"), "int"), ("ratio", QT_TRANSLATE_NOOP("AsBuilt", "ratio"), "float"), ("scale_floor", QT_TRANSLATE_NOOP("AsBuilt", "scale floor"), "float")],
    "voxel": [("size", QT_TRANSLATE_NOOP("AsBuilt", "size"), "float")],
}

#: Mean-shift parameters shown (``asbuilt.mean_shift`` keywords). The edge cap is
#: ``feature_shift_factor``: how many noise σ a point at a sharp edge may move (0: no cap).
MEAN_SHIFT_PARAMS = [("k", QT_TRANSLATE_NOOP("AsBuilt", "k"), "int"), ("normal_bandwidth", QT_TRANSLATE_NOOP("AsBuilt", "normal bandwidth"), "float"),
                     ("feature_shift_factor", QT_TRANSLATE_NOOP("AsBuilt", "edge cap σ"), "float")]

#: Preview colour (RGB) of the points each reason removes: reds and oranges.
REASON_COLORS = {
    "non_finite": (120, 0, 0),
    "cropped": (150, 20, 20),
    "statistical": (230, 20, 20),
    "radius": (255, 70, 0),
    "duplicate": (255, 175, 0),
    "small_cluster": (200, 0, 70),
    "surface_residual": (255, 130, 0),
    "voxel": (255, 210, 60),
    "floating_cluster": (170, 0, 130),
}

#: Radius of the radius and cluster filters as a multiple of the spacing (the core's default).
RADIUS_FACTOR = 3.0


def default_rows(spacing, bbox):
    """The rows of the default stack for a cloud of median spacing ``spacing`` (mm) and global
    bounding box ``bbox`` ((xmin, ymin, zmin), (xmax, ymax, zmax)): {filter: {enabled, params}}."""
    s = spacing if spacing and spacing > 0 else 1.0
    lo, hi = bbox
    return {
        "crop": {"enabled": False, "params": {"min": [float(v) for v in lo], "max": [float(v) for v in hi],
                                              "invert": False}},
        "duplicates": {"enabled": False, "params": {"tolerance": 0.0}},
        "floating": {"enabled": True, "params": {"min_points": 40, "margin": 0.2, "band": 0.1}},
        "statistical": {"enabled": False, "params": {"k": 20, "std_ratio": 2.0}},
        "radius": {"enabled": False, "params": {"min_neighbours": 4}},
        "clusters": {"enabled": True, "params": {"min_points": 20, "min_fraction": 0.01}},
        "surface_residual": {"enabled": True, "params": {"k": 20, "ratio": 5.0, "scale_floor": 0.5}},
        "voxel": {"enabled": False, "params": {"size": 2.0 * s}},
    }


def reason_palette(names):
    """(len(names), 3) uint8: the preview colour of each reason code (row 0, kept: unused)."""
    import numpy as np

    return np.array([REASON_COLORS.get(n, (255, 0, 0)) for n in names], dtype=np.uint8)


def preview_colors(base, reasons, names):
    """Per-point preview colours, float32 (N, 3) in [0, 1]: ``base`` (N, 3) (uint8 0-255 or
    float 0-1) for kept points (reason 0), the reason's colour for the others. numpy only."""
    import numpy as np

    base = np.asarray(base)
    b = base.astype(np.float32) / 255.0 if base.dtype == np.uint8 else base.astype(np.float32, copy=False)
    pal = reason_palette(names).astype(np.float32) / 255.0
    reasons = np.asarray(reasons)
    return np.where((reasons > 0)[:, None], pal[reasons], b).astype(np.float32, copy=False)


def packed_rgba(colors):
    """float (N, 3) colours in [0, 1] as coin's packed 0xRRGGBBAA uint32 (opaque), numpy only
    (``SoPackedColor`` takes them about 5 x faster than float triples)."""
    import numpy as np

    u = np.clip(np.rint(np.asarray(colors, dtype=np.float32) * 255.0), 0, 255).astype(np.uint32)
    return (u[:, 0] << 24) | (u[:, 1] << 16) | (u[:, 2] << 8) | np.uint32(255)


def display_base_colors(cloud, idx, mode, shape_color):
    """The colours a scan's display shows for its points ``idx`` (None: all): the point colours
    in ``"Color"`` mode, the intensity grey in ``"Intensity"`` mode, else ``shape_color``;
    float32 (n, 3) in [0, 1]."""
    import numpy as np

    n = len(cloud["points"]) if idx is None else len(idx)
    pick = (lambda a: a) if idx is None else (lambda a: a[idx])
    if mode == "Color" and cloud.get("colors") is not None:
        return pick(cloud["colors"]).astype(np.float32) / 255.0
    if mode == "Intensity" and cloud.get("intensity") is not None:
        g = pick(scan_obj.grey_values(cloud["intensity"]))
        return np.repeat(g[:, None], 3, axis=1).astype(np.float32)
    c = np.asarray(tuple(shape_color)[:3], dtype=np.float32)
    return np.broadcast_to(c, (n, 3)).copy()


class CleanStack:
    """The Clean scan panel without Qt: rows, parameters, preview and apply.

    Nothing here changes a document before :meth:`apply`; :meth:`load` and :meth:`run` touch no
    document at all (safe on a worker thread).
    """

    def __init__(self, scans):
        scans = list(scans)
        if not scans:
            raise asbuilt.InvalidInputError("select an AsBuilt scan")
        for s in scans:
            if not scan_obj.is_scan(s):
                raise asbuilt.InvalidInputError(f"{getattr(s, 'Label', s)} is not an AsBuilt scan")
        self.scans = scans
        self.doc = scans[0].Document
        self.sources = [clean_obj.source_of(s) for s in scans]
        self.clouds = None
        self.spacings = None
        self.rows = None
        #: Radius (mm) of the radius and cluster filters; None: RADIUS_FACTOR x each scan's spacing.
        self.radius = None
        self.mean_shift = {"enabled": False,
                           "params": {"k": 20, "normal_bandwidth": 0.3, "feature_shift_factor": 1.0}}
        self.results = None
        self._results_key = None

    # -- worker-thread part ------------------------------------------------------------------
    def load(self, progress=None):
        """Reads the clouds, measures their spacing and sets the default rows; returns self."""
        import numpy as np

        self.clouds = [clean_obj.read_source(src) for src in self.sources]
        self.spacings = [asbuilt.clean_cloud(c["points"], {"steps": []}, progress=progress)["summary"]["spacing_mm"]
                         for c in self.clouds]
        los, his = [], []
        for c in self.clouds:
            p = c["points"]
            if len(p):
                los.append(p.min(axis=0) + np.array(c["shift"]))
                his.append(p.max(axis=0) + np.array(c["shift"]))
        bbox = ((np.min(los, axis=0), np.max(his, axis=0)) if los else (np.zeros(3), np.zeros(3)))
        self.rows = default_rows(self.spacing, bbox)
        return self

    def run(self, progress=None):
        """Runs the filter stack on every scan (no mean shift: it removes nothing) and keeps the
        results for :meth:`counts`, the preview colours and :meth:`apply`."""
        self._require_loaded()
        key = self._key()
        self.results = [clean_obj.compute_clean(c, self.params(i), progress=progress)
                        for i, c in enumerate(self.clouds)]
        self._results_key = key
        return self.results

    def results_for_apply(self, progress=None):
        """What :meth:`apply` adds: the preview's results when they are for the current rows
        (else the stack runs now), with the mean shift when it is on."""
        if not self.fresh():
            self.run(progress)
        ms = self.mean_shift_option()
        return [clean_obj.smooth_clean(r, mean_shift=ms, progress=progress) for r in self.results]

    # -- parameters --------------------------------------------------------------------------
    @property
    def spacing(self):
        """Median point spacing (mm) of the first scan (the defaults are made from it)."""
        return self.spacings[0] if self.spacings else 0.0

    def auto_radius(self):
        """The radius the radius and cluster filters use on the first scan when ``radius`` is None."""
        return RADIUS_FACTOR * self.spacing

    def params(self, i=0):
        """The ``CleanParams`` dict run on scan ``i`` (the crop box moved into its shifted frame)."""
        self._require_loaded()
        shift = self.clouds[i]["shift"] if self.clouds else (0.0, 0.0, 0.0)
        steps = []
        for f, _label, _reason, _tip in FILTERS:
            row = self.rows[f]
            if not row["enabled"]:
                continue
            p = row["params"]
            if f == "crop":
                lo = [float(a) - float(b) for a, b in zip(p["min"], shift)]
                hi = [float(a) - float(b) for a, b in zip(p["max"], shift)]
                steps.append({"filter": "crop", "region": {"box": {"min": lo, "max": hi}},
                              "invert": bool(p["invert"])})
            elif f == "voxel":
                steps.append({"filter": "voxel", "size": float(p["size"]), "mode": "nearest_to_centroid"})
            else:
                steps.append(dict({"filter": f}, **p))
        return {"radius": None if self.radius is None else float(self.radius),
                "radius_factor": RADIUS_FACTOR, "steps": steps}

    def mean_shift_option(self):
        """``mean_shift=`` for :func:`asbuilt_fc.objects.clean.make_clean`: False or its options
        (an edge cap of 0 is none)."""
        if not self.mean_shift["enabled"]:
            return False
        opts = dict(self.mean_shift["params"])
        if not opts.get("feature_shift_factor"):
            opts["feature_shift_factor"] = None
        return opts

    def _key(self):
        return json.dumps([self.params(i) for i in range(len(self.scans))], sort_keys=True)

    def fresh(self):
        """True when the kept results were run with the current rows."""
        return self.results is not None and self._results_key == self._key()

    def _require_loaded(self):
        if self.rows is None:
            raise asbuilt.AsBuiltError("clean panel: load() first")

    # -- results -----------------------------------------------------------------------------
    def counts(self):
        """Summed over the scans: ``points``, ``kept``, ``removed`` {filter: points it removes}
        and ``non_finite``; None before a run."""
        if self.results is None:
            return None
        out = {"points": 0, "kept": 0, "removed": {f: 0 for f, *_ in FILTERS}, "non_finite": 0}
        for r in self.results:
            s = r["summary"]
            out["points"] += s["points"]
            out["kept"] += s["kept"]
            out["non_finite"] += s["removed"].get("non_finite", 0)
            for f, _label, reason, _tip in FILTERS:
                out["removed"][f] += s["removed"].get(reason, 0)
        return out

    def display_reasons(self, i):
        """The reason codes of scan ``i``'s displayed points (its display is decimated), or None
        before a run or when the display does not match the cloud."""
        if self.results is None:
            return None
        s = self.scans[i]
        reasons = self.results[i]["reasons"]
        idx = scan_obj.display_indices(len(reasons), s.DisplayLimit)
        shown = reasons if idx is None else reasons[idx]
        if s.DisplayedPoints and len(shown) != s.DisplayedPoints:
            return None
        return shown

    # -- document ----------------------------------------------------------------------------
    def apply(self, results=None):
        """Adds the cleaned scans (one per scan) in one transaction ``"AsBuilt: clean"``; the
        sources stay. ``results`` from :meth:`results_for_apply` (else computed here).
        On any error the document is left as it was. Returns the new scans."""
        if results is None:
            results = self.results_for_apply()
        ms = self.mean_shift_option()
        doc = self.doc
        before = set(o.Name for o in doc.Objects)
        made = []
        try:
            with transaction(doc, "AsBuilt: clean"):
                for i, (s, r) in enumerate(zip(self.scans, results)):
                    made.append(clean_obj.make_clean(s, self.params(i), mean_shift=ms, doc=doc, result=r))
        except BaseException:
            scan_obj._remove_leftovers(doc, [o for o in doc.Objects if o.Name not in before])
            raise
        doc.recompute()
        return made

    def script(self):
        """The console lines that repeat :meth:`apply`."""
        ms = self.mean_shift_option()
        return ["from asbuilt_fc.objects import clean\n"
                f"clean.make_clean(App.ActiveDocument.getObject({s.Name!r}), {self.params(i)!r}, "
                f"mean_shift={ms!r})" for i, s in enumerate(self.scans)]


def _fmt(v):
    return f"{v:.6g}"


class TaskClean:
    """Qt form of :class:`CleanStack` (``Gui.Control.showDialog(TaskClean(scans))``).

    Opening reads the scans and measures their spacing on a worker thread; it raises
    ``asbuilt.CancelledError`` when that is cancelled.
    """

    def __init__(self, scans, stack=None):
        from PySide import QtGui

        from asbuilt_fc.commands import worker
        from asbuilt_fc.viewproviders.clean import RemovalPreview

        self.stack = stack or CleanStack(scans)
        if self.stack.rows is None:
            progress = asbuilt.Progress()
            worker.run_with_progress(translate("AsBuilt", "Reading {0} scan(s)").format(len(self.stack.scans)),
                                     lambda: self.stack.load(progress), progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
        self.overlays = [RemovalPreview(s, c) for s, c in zip(self.stack.scans, self.stack.clouds)]
        st = self.stack
        w = QtGui.QWidget()
        w.setWindowTitle(translate("AsBuilt", __title__))
        lay = QtGui.QVBoxLayout(w)
        npts = sum(len(c["points"]) for c in st.clouds)
        names = ", ".join(s.Label for s in st.scans)
        self.info = QtGui.QLabel(f"<b>{names}</b>: {npts} points, median spacing {_fmt(st.spacing)} mm")
        self.info.setWordWrap(True)
        lay.addWidget(self.info)
        form = QtGui.QFormLayout()
        self.radius_edit = QtGui.QLineEdit(_fmt(st.auto_radius()))
        self.radius_edit.setToolTip(f"Radius of the radius and cluster filters (default {RADIUS_FACTOR:g} x the "
                                    "median spacing of each scan)")
        self._radius_text = self.radius_edit.text()
        form.addRow(translate("AsBuilt", "Radius (mm)"), self.radius_edit)
        lay.addLayout(form)

        grid = QtGui.QGridLayout()
        self.checks, self.fields, self.count_labels = {}, {}, {}
        for row, (f, label, reason, tip) in enumerate(FILTERS):
            cb = QtGui.QCheckBox(translate("AsBuilt", label))
            cb.setChecked(st.rows[f]["enabled"])
            cb.setToolTip(tip)
            swatch = QtGui.QLabel()
            swatch.setFixedSize(12, 12)
            swatch.setStyleSheet("background-color: rgb(%d, %d, %d)" % REASON_COLORS[reason])
            params = QtGui.QWidget()
            pl = QtGui.QHBoxLayout(params)
            pl.setContentsMargins(0, 0, 0, 0)
            self.fields[f] = self._param_widgets(pl, PARAMS[f], st.rows[f]["params"])
            count = QtGui.QLabel("–")
            count.setToolTip(translate("AsBuilt", "points this filter removes (Preview)"))
            grid.addWidget(cb, row, 0)
            grid.addWidget(swatch, row, 1)
            grid.addWidget(params, row, 2)
            grid.addWidget(count, row, 3)
            self.checks[f] = cb
            self.count_labels[f] = count
        row = len(FILTERS)
        self.ms_check = QtGui.QCheckBox(translate("AsBuilt", "Mean shift"))
        self.ms_check.setChecked(st.mean_shift["enabled"])
        self.ms_check.setToolTip(translate("AsBuilt", "Smooth the kept points along their normals (seed 000 eq. 1-2): moves points"))
        params = QtGui.QWidget()
        pl = QtGui.QHBoxLayout(params)
        pl.setContentsMargins(0, 0, 0, 0)
        self.ms_fields = self._param_widgets(pl, MEAN_SHIFT_PARAMS, st.mean_shift["params"])
        self.ms_fields["feature_shift_factor"][1].setToolTip(
            "At a sharp edge a point moves at most this many noise sigma, so the edge is not "
            "rounded off (0: no cap, edges smoothed like the rest)")
        grid.addWidget(self.ms_check, row, 0)
        grid.addWidget(params, row, 2)
        grid.addWidget(QtGui.QLabel(translate("AsBuilt", "moves points")), row, 3)
        lay.addLayout(grid)
        self.preview_button = QtGui.QPushButton(translate("AsBuilt", "Preview"))
        self.preview_button.setToolTip(translate("AsBuilt", "Run the stack: points removed per filter, and the scan coloured by "
                                       "removal reason (the document does not change)"))
        self.preview_button.clicked.connect(self.preview)
        lay.addWidget(self.preview_button)
        self.total = QtGui.QLabel(translate("AsBuilt", "Preview shows what each filter removes."))
        self.total.setWordWrap(True)
        lay.addWidget(self.total)
        self.form = w

    def _param_widgets(self, layout, spec, values):
        from PySide import QtGui

        out = {}
        for name, label, kind in spec:
            v = values[name]
            if kind == "bool":
                wdg = QtGui.QCheckBox(translate("AsBuilt", label))
                wdg.setChecked(bool(v))
            else:
                layout.addWidget(QtGui.QLabel(translate("AsBuilt", label)))
                if kind == "int":
                    wdg = QtGui.QSpinBox()
                    wdg.setRange(0, 1_000_000)
                    wdg.setValue(int(v))
                else:
                    # Coordinates keep 0.001 mm at survey scale (1e6 mm and more).
                    text = ", ".join(f"{x:.10g}" for x in v) if kind == "vec3" else _fmt(v)
                    wdg = QtGui.QLineEdit(text)
                    wdg.setProperty("initial", text)
                    wdg.setMinimumWidth(150 if kind == "vec3" else 60)
            layout.addWidget(wdg)
            out[name] = (kind, wdg)
        return out

    @staticmethod
    def _read(fields, values):
        """Writes the widgets into ``values``; a text field the user did not edit keeps its exact
        value (the field shows it rounded)."""
        for name, (kind, wdg) in fields.items():
            if kind == "bool":
                values[name] = bool(wdg.isChecked())
            elif kind == "int":
                values[name] = int(wdg.value())
            else:
                text = wdg.text().strip()
                if text == wdg.property("initial"):
                    continue
                try:
                    if kind == "vec3":
                        v = [float(x) for x in text.replace(";", ",").split(",")]
                        if len(v) != 3:
                            raise ValueError
                        values[name] = v
                    else:
                        values[name] = float(text)
                except ValueError:
                    raise asbuilt.InvalidInputError(
                        f"{name} = {text!r}: expected {'three numbers x, y, z' if kind == 'vec3' else 'a number'}"
                    ) from None

    def sync(self):
        """Widgets → :attr:`stack`."""
        st = self.stack
        for f, *_ in FILTERS:
            st.rows[f]["enabled"] = bool(self.checks[f].isChecked())
            self._read(self.fields[f], st.rows[f]["params"])
        st.mean_shift["enabled"] = bool(self.ms_check.isChecked())
        self._read(self.ms_fields, st.mean_shift["params"])
        text = self.radius_edit.text().strip()
        if text != self._radius_text:
            try:
                st.radius = float(text)
            except ValueError:
                raise asbuilt.InvalidInputError(f"radius = {text!r}: expected a number (mm)") from None

    def preview(self):
        """Runs the stack (worker thread), shows the counts and colours the displays; returns
        the counts (None when cancelled or failed)."""
        from asbuilt_fc.commands import worker

        progress = asbuilt.Progress()
        try:
            self.sync()
            worker.run_with_progress(translate("AsBuilt", "Preview: running the filters"), lambda: self.stack.run(progress), progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: clean preview cancelled\n")
            return None
        except Exception as e:
            worker.show_error(__title__, e)
            return None
        c = self.stack.counts()
        for f, *_ in FILTERS:
            on = self.stack.rows[f]["enabled"]
            self.count_labels[f].setText(f"−{c['removed'][f]}" if on else "–")
        removed = c["points"] - c["kept"]
        share = 100.0 * removed / c["points"] if c["points"] else 0.0
        extra = f", {c['non_finite']} non-finite" if c["non_finite"] else ""
        self.total.setText(f"Keeps <b>{c['kept']}</b> of {c['points']} points; removes {removed} "
                           f"({share:.2f} %){extra}.")
        for i, ov in enumerate(self.overlays):
            shown = self.stack.display_reasons(i)
            if shown is not None:
                ov.show(shown, self.stack.results[i]["reason_names"])
        return c

    def restore(self):
        for ov in self.overlays:
            ov.restore()

    def getStandardButtons(self):
        from PySide import QtGui

        return int(QtGui.QDialogButtonBox.Ok | QtGui.QDialogButtonBox.Cancel)

    def accept(self):
        """Adds the cleaned scans (one undo step) and closes; on an error the panel stays."""
        import FreeCADGui

        from asbuilt_fc.commands import worker

        progress = asbuilt.Progress()
        try:
            self.sync()
            results = worker.run_with_progress(translate("AsBuilt", "Cleaning"), lambda: self.stack.results_for_apply(progress), progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            self.restore()
            self.made = self.stack.apply(results)
            for line in self.stack.script():
                worker.record(line)
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: clean scan cancelled\n")
            return False
        except Exception as e:
            worker.show_error(__title__, e)
            return False
        FreeCADGui.Control.closeDialog()
        return True

    def reject(self):
        """Closes with the document as it was (the displays restored)."""
        import FreeCADGui

        self.restore()
        FreeCADGui.Control.closeDialog()
        return True
