"""Rebuild as-built task panel: the settings (grid mesh size in point spacings or mm, B-spline
tolerance and degree, points per control value, max distance, the design faces to rebuild:
``Face1, Face7``, empty = all, pre-filled with the design faces selected when the command
opened it; per-face settings ``Face3 mesh=1x degree=5; Face7 mesh=0.5``, also set by editing a
face's mesh or degree in the table), **Run** (worker thread, progress and
Cancel; the document is not touched), then the verdict (faithful, valid, faces/edges against
the design, max gap, tangent jump, modeling error both ways, model vs design) and the per-face
table (points, coverage, fit RMS/max, model vs design, mesh, degree, flag). **Apply** adds the model as one
``AsBuilt::AsBuiltModel`` in one undo step ``"AsBuilt: rebuild as-built"`` (faces coloured by
fit RMS); **Deviation map** then adds the Deviation map of the scan against the model. Close
before Apply leaves the document as it was.

The logic is :class:`RebuildAsBuilt` (no Qt), so tests drive it headless;
:class:`TaskRebuildAsBuilt` is its Qt form.
"""
import json

import FreeCAD

import asbuilt
from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import deviation as dev_obj
from asbuilt_fc.objects import rebuild_asbuilt as model_obj

__title__ = QT_TRANSLATE_NOOP("AsBuilt", "Rebuild as-built")

#: Verdict colours (RGB) of the panel's headline.
VERDICT_COLORS = {True: (0, 140, 0), False: (200, 0, 0)}


def _mm(v, digits=4):
    return "–" if v is None else f"{v:.{digits}f} mm"


def faces_from_selection(selection, design):
    """``"Face3, Face7"``: the faces of ``design`` among the sub-elements of ``selection``
    (``FreeCADGui.Selection.getSelectionEx()``: items with ``Object`` and ``SubElementNames``),
    in design order, each once; ``""`` when none (every face). Edges, vertices and other
    objects' faces are left out."""
    ids = set()
    for sel in selection or ():
        o = getattr(sel, "Object", None)
        if o is not design and (getattr(o, "Name", None) != design.Name
                                or getattr(getattr(o, "Document", None), "Name", None) != design.Document.Name):
            continue
        for sub in getattr(sel, "SubElementNames", ()) or ():
            m = asbuilt._FACE_NAME.fullmatch(str(sub).rsplit(".", 1)[-1])
            if m is not None and int(m.group(1)) >= 1:
                ids.add(int(m.group(1)) - 1)
    return ", ".join(f"Face{i + 1}" for i in sorted(ids))


#: Fewest scan points a face needs to be preselected (the segmentation's ``min_points``: under it
#: a face has too little data to fit).
MIN_FACE_POINTS = 50


def coverage_compute(inputs, max_distance=None, progress=None):
    """The segmentation's per-face coverage of the scan (worker thread, no document access):
    ``([{"face", "points", "covered", "flagged"}, ...], band)`` of :func:`asbuilt.segment`."""
    from asbuilt_fc.objects.clean import read_source

    brep, source, pose = inputs
    cloud = read_source(source)
    r = asbuilt.segment(brep, cloud, pose=pose, max_distance=max_distance, min_points=MIN_FACE_POINTS,
                        progress=progress)
    return r["faces"], r.get("band")


class RebuildAsBuilt:
    """The Rebuild as-built panel without Qt: settings, run, result rows, apply.

    Nothing here changes a document before :meth:`apply`; :meth:`run` touches no document (safe
    on a worker thread).
    """

    def __init__(self, design, scan, faces=""):
        """``faces``: the design faces to rebuild, as the ``faces`` setting takes them
        (``"Face1, Face7"``, or ids / names in a list; empty = every face), e.g. from
        :func:`faces_from_selection`."""
        self.design, self.scan = design, scan
        self.doc = design.Document
        self.inputs = model_obj.inputs_of(design, scan)  # raises for a bad selection
        if not isinstance(faces, str):
            faces = ", ".join(f"Face{i + 1}" for i in asbuilt._face_ids(faces))
        self.settings = {"mesh": 2.0, "mesh_unit": "spacings", "surface_tolerance": 1e-4,
                         "points_per_control": 25.0, "max_distance": None, "degree": 3, "faces": faces,
                         "overrides": ""}
        self.result = None
        self._result_key = None
        self.made = None  # the object of the last apply
        self.deviation = None
        self.coverage = None  # per face (by id) the segmentation's coverage, once known
        self.band = None  # the distance band the coverage was measured in
        self.coverage_error = None
        self.preselected = False  # the faces setting came from the coverage

    # -- coverage ----------------------------------------------------------------------------
    def set_coverage(self, faces, band=None):
        """Takes :func:`coverage_compute`'s per-face list (and band); when no faces were
        selected, the faces setting becomes the faces the scan covers (at least
        :data:`MIN_FACE_POINTS` points each). A scan that covers none leaves it empty (every
        face)."""
        self.coverage = {int(f["face"]): f for f in faces}
        self.band = band
        if not self.settings["faces"].strip():
            ids = self.covered_faces()
            if ids:
                # Every face covered: the setting stays empty (every face, the whole model).
                if len(ids) < len(self.design.Shape.Faces):
                    self.settings["faces"] = ", ".join(f"Face{i + 1}" for i in ids)
                self.preselected = True

    def covered_faces(self):
        """Design face ids with at least :data:`MIN_FACE_POINTS` scan points (sorted)."""
        return sorted(i for i, f in (self.coverage or {}).items()
                      if f["points"] >= MIN_FACE_POINTS and not f.get("flagged"))

    def coverage_text(self):
        """What the panel says of the coverage: how many faces the scan covers, which are
        preselected and how many are left out (kept from the design)."""
        n = len(self.design.Shape.Faces)
        if self.coverage is None:
            return (f"Scan coverage not known ({self.coverage_error}): every face is rebuilt unless Faces says "
                    "which" if self.coverage_error else "Scan coverage not measured")
        ids = self.covered_faces()
        if not ids:
            return (f"The scan covers none of the design's {n} faces with {MIN_FACE_POINTS} points or more: "
                    "is it registered?")
        if len(ids) == n:
            return f"The scan covers all {n} faces of the design: every face is rebuilt."
        names = ", ".join(f"Face{i + 1} ({self.coverage[i]['points']} points, "
                          f"{100 * self.coverage[i]['covered']:.0f} % of its area)" for i in ids[:6])
        more = f" and {len(ids) - 6} more" if len(ids) > 6 else ""
        left = n - len(ids)
        text = f"The scan covers {len(ids)} of the design's {n} faces: {names}{more}"
        text += " — preselected in Faces." if self.preselected else "."
        if left:
            text += (f" {left} face{'s' if left != 1 else ''} left out (fewer than {MIN_FACE_POINTS} scan points: "
                     "too little data): kept from the design and flagged.")
        if self.band:
            text += f" Distance band: {dev_obj.band_text(self.band)}."
        return text

    # -- settings ----------------------------------------------------------------------------
    def mesh(self):
        """``mesh=`` of :func:`asbuilt.rebuild`: ``"2x"`` or mm."""
        s = self.settings
        return f"{float(s['mesh']):g}x" if s["mesh_unit"] == "spacings" else float(s["mesh"])

    def kwargs(self):
        """The keyword arguments of :func:`asbuilt_fc.objects.rebuild_asbuilt.compute` (checked)."""
        s = self.settings
        mesh = self.mesh()
        asbuilt._mesh_params(mesh)
        for name in ("surface_tolerance", "points_per_control"):
            v = float(s[name])
            if not v > 0:
                raise asbuilt.InvalidInputError(f"{name} = {v!r}: expected a number > 0")
        u, v = asbuilt._degree_param(s["degree"])
        return {"mesh": mesh, "max_distance": asbuilt._max_distance_param(s["max_distance"]),
                "points_per_control": float(s["points_per_control"]),
                "surface_tolerance": float(s["surface_tolerance"]),
                "degree": u if u == v else (u, v), "faces": self.face_ids() or None,
                "overrides": self.overrides()}

    def overrides(self):
        """The per-face settings (the ``overrides`` text) as :func:`asbuilt.rebuild` takes
        them, checked against the design and the faces rebuilt; None when there are none."""
        ov = model_obj.overrides_from_text(self.settings.get("overrides"))
        n, rebuilt = len(self.design.Shape.Faces), self.face_ids()
        for o in asbuilt._overrides_param(ov):
            name = f"Face{o['face'] + 1}"
            if o["face"] >= n:
                raise asbuilt.InvalidInputError(f"overrides: {name} is not in the design ({n} faces)")
            if rebuilt and o["face"] not in rebuilt:
                raise asbuilt.InvalidInputError(f"overrides: {name} is not among the faces rebuilt")
        return ov

    def set_override(self, face, mesh=None, degree=None):
        """Sets design face ``face``'s (0-based) own ``mesh`` (``"1x"`` or mm) and/or ``degree``
        in the ``overrides`` text, keeping what is not given; ``""`` drops that setting (the face
        then follows the run's)."""
        # On the core's list (face ids, mesh in mm or spacings, degree pairs), checked as it goes.
        current = {o["face"]: o for o in asbuilt._overrides_param(model_obj.overrides_from_text(self.settings["overrides"]))}
        mine = current.get(face, {"face": face})
        if isinstance(degree, str):
            degree = model_obj.degree_from_text(degree) if degree.strip() else ""
        for key, value, fields in (("mesh", mesh, ("mesh", "mesh_spacings")), ("degree", degree, ("degree",))):
            if value is None:
                continue
            for f in fields:
                mine.pop(f, None)
            if value != "":
                mine.update(asbuilt._overrides_param({face: {key: value}})[0])
        current[face] = mine
        old = self.settings["overrides"]
        self.settings["overrides"] = "; ".join(model_obj.overrides_text(o for o in current.values() if len(o) > 1))
        try:
            self.overrides()
        except asbuilt.InvalidInputError:
            self.settings["overrides"] = old
            raise

    def face_ids(self):
        """The ``faces`` setting as sorted 0-based design face ids; [] = every face. Raises
        :class:`asbuilt.InvalidInputError` naming ``faces`` for a name that is not a face of
        the design."""
        ids = asbuilt._face_ids(self.settings.get("faces"))
        n = len(self.design.Shape.Faces)
        bad = [i for i in ids if i >= n]
        if bad:
            raise asbuilt.InvalidInputError(f"faces: Face{bad[0] + 1} is not in the design ({n} faces)")
        return ids

    def _key(self):
        return json.dumps(self.kwargs(), sort_keys=True)

    def fresh(self):
        """True when :attr:`result` was run with the current settings."""
        return self.result is not None and self._result_key == self._key()

    # -- worker-thread part ------------------------------------------------------------------
    def run(self, progress=None):
        """Runs the rebuild with the current settings; keeps and returns the result."""
        key = self._key()
        r = model_obj.compute(self.inputs, progress=progress, **self.kwargs())
        self.result, self._result_key, self.made = r, key, None
        return r

    # -- result rows -------------------------------------------------------------------------
    def _report(self):
        if self.result is None:
            raise asbuilt.AsBuiltError("rebuild as-built: run first")
        return self.result["report"]

    def rebuilt_faces(self):
        """The design face ids the kept result rebuilt (sorted); [] when it rebuilt every face."""
        return list((self.result or {}).get("params", {}).get("faces") or [])

    def coverage_hint(self):
        """After a run that is not valid: the faces the scan covers, when they are not what was
        run (the faces without data are then kept from the design, and the model is valid
        whenever the design is); ``""`` otherwise."""
        r = self._report()
        ids = self.covered_faces()
        if r["check"]["valid"] or not ids or ids == (self.rebuilt_faces() or list(range(r["design"]["faces"]))):
            return ""
        names = ", ".join(f"Face{i + 1}" for i in ids)
        return (f"The scan covers {names} only: put {'them' if len(ids) > 1 else 'it'} in Faces and Run again to "
                "rebuild the covered faces and keep the others from the design.")

    def headline(self):
        r = self._report()
        subset = self.rebuilt_faces()
        if r["faithful"]:
            if subset:
                return (f"FAITHFUL: valid, with the {len(subset)} selected face(s) of the design and the "
                        f"{len(r['edges'])} edges they use")
            return "FAITHFUL: valid, with the design's faces, edges and solids"
        why = []
        if not r["check"]["valid"]:
            why.append("BRepCheck finds it invalid")
        if subset:  # against the selected faces and their edges
            want = {"faces": (len(subset), "selected"), "edges": (len(r["edges"]), "selected faces'")}
        else:
            want = {k: (r["design"][k], "design's") for k in ("faces", "edges", "solids")}
        for k, (n, whose) in want.items():
            if r["output"][k] != n:
                why.append(f"{r['output'][k]} {k} for the {whose} {n}")
        why += r["failures"]
        return "NOT FAITHFUL: " + ("; ".join(why) or "see the report")

    def summary_rows(self):
        """``(label, value)`` rows of the verdict."""
        r = self._report()
        me = r.get("modeling_error") or {}
        m2s, s2m = me.get("model_to_scan") or {}, me.get("scan_to_model") or {}
        d, o = r["design"], r["output"]
        mvd = (self.result.get("model_vs_design") or {}).get("overall") or {}
        closed = f"{r['check']['closed_solids']} of {r['check']['solids']}"
        subset = self.rebuilt_faces()
        degrees = ", ".join(sorted({"({}, {})".format(*f["degree"]) for f in r["faces"] if "degree" in f})) or "–"
        rows = [
            ("Valid (BRepCheck)", "yes" if r["check"]["valid"] else "NO"),
            ("Faces / edges", f"{o['faces']} / {o['edges']} (design {d['faces']} / {d['edges']})"),
            ("Faces rebuilt", ", ".join(f"Face{i + 1}" for i in subset[:8]) + ("…" if len(subset) > 8 else "")
             + f" ({len(subset)} of {d['faces']}; {d['faces'] - len(subset)} kept from the design)"
             if subset else f"all {d['faces']}"),
            ("B-spline degree (u, v)", degrees),
            ("Solids closed", f"{closed} (design {d['solids']})"),
            ("Max gap between faces", _mm(r["max_gap"])),
            ("Max tangent-edge normal jump", f"{r['max_tangent_jump_deg']:.3f}°"),
            ("Modeling error, model → scan (max / RMS)",
             f"{_mm(m2s.get('max'))} / {_mm(m2s.get('rms'))}" if m2s else "not measured"),
            ("Scan → model (RMS / p95)", f"{_mm(s2m.get('rms'))} / {_mm(s2m.get('p95'))}" if s2m else "not measured"),
            ("Model vs design (max / RMS)", f"{_mm(mvd.get('max'))} / {_mm(mvd.get('rms'))}" if mvd else "not measured"),
            ("Distance band", dev_obj.band_text(r.get("band"))),
            ("Points on faces", f"{r['assigned']} of {r['points']}"),
            ("Point spacing / grid mesh", f"{r['spacing']:.3f} / {r['mesh']:.3f} mm"),
            ("Faces flagged", str(sum(1 for f in r["faces"] if f.get("flag")))),
            ("Time", f"{sum(r['seconds'].values()):.1f} s"),
        ]
        return rows

    def face_rows(self):
        """Per face rebuilt, in design order: ``(FaceN, points, coverage 0-1, fit RMS, fit max,
        model vs design max or None, flag or "", grid mesh mm, degree (u, v), own settings)``;
        ``FaceN`` is the design's name of the face (``Face{face+1}`` of the report), also when
        only some faces were rebuilt; own settings is the face's override (``"mesh=1x
        degree=5"``) or ``""``."""
        r = self._report()
        mvd = {f["face"]: f for f in (self.result.get("model_vs_design") or {}).get("faces", [])}
        own = {o["face"]: model_obj.override_settings_text(o) for o in self.result.get("params", {}).get("overrides") or ()}
        return [(f"Face{f['face'] + 1}", f["points"], f["covered"], f["residual_rms"], f["residual_max"],
                 mvd.get(f["face"], {}).get("max"), f.get("flag") or "", f.get("mesh"), tuple(f.get("degree", (3, 3))),
                 own.get(f["face"], ""))
                for f in sorted(r["faces"], key=lambda f: f["face"])]

    def sub_element(self, face):
        """``(object, "FaceK")`` that shows design face ``face`` (0-based): the applied model's
        face over it (its faces are the rebuilt ones in design order), else the design's own."""
        m = self.applied()
        if m is not None:
            ids = model_obj.model_face_ids(self.rebuilt_faces(), len(m.Shape.Faces))
            if face in ids:
                return m, f"Face{ids.index(face) + 1}"
        return self.design, f"Face{face + 1}"

    def face_color(self, face):
        """The colour (r, g, b in 0-1) Apply gives face ``face`` (0-based)."""
        r = self._report()
        lo, hi = model_obj.color_range(r)
        f = next(f for f in r["faces"] if f["face"] == face)
        return model_obj.face_colors([f["residual_rms"]], [f["points"]], lo, hi)[0]

    # -- document ----------------------------------------------------------------------------
    def apply(self, progress=None):
        """Adds the model of the current settings (running them first when the kept result is
        for other settings) in one undo step; returns the new object. Nothing changes on an
        error."""
        if not self.fresh():
            self.run(progress)
        self.made = model_obj.rebuild_as_built(self.doc, self.design, self.scan, result=self.result)
        self.doc.recompute()
        return self.made

    def applied(self):
        """The object :meth:`apply` made from the kept result, while it is in the document."""
        m = self.made
        try:
            return m if m is not None and self.doc.getObject(m.Name) is m else None
        except Exception:  # deleted (e.g. undone)
            return None

    def deviation_inputs(self):
        """What :meth:`deviation_compute` needs, read on the GUI thread (after :meth:`apply`):
        the model and scan, and the map's settings (the tolerance the user set for the scan
        against the design, the model's max distance: :func:`model_obj.deviation_settings`)."""
        if self.applied() is None:
            raise asbuilt.AsBuiltError("apply the model first")
        return dev_obj.inputs_of(self.made, self.scan), model_obj.deviation_settings(self.made)

    @staticmethod
    def deviation_compute(inputs, progress=None):
        """The scan against the model (worker thread), with the settings of
        :meth:`deviation_inputs`: :func:`asbuilt_fc.objects.deviation.compute`."""
        inputs, s = inputs
        return dev_obj.compute(inputs, s["tol"], max_distance=s["max_distance"], scale=s["scale"], progress=progress,
                               min_within=s["min_within"], min_measured=s["min_measured"])

    def deviation_map(self, result=None, settings=None):
        """Adds the Deviation map of the scan against the applied model (with ``settings`` of
        :meth:`deviation_inputs` when ``result`` was measured with them); returns it."""
        if self.applied() is None:
            raise asbuilt.AsBuiltError("apply the model first")
        s = dict(settings or model_obj.deviation_settings(self.made))
        s.pop("source", None)
        self.deviation = model_obj.deviation_map(self.made, result=result, **s)
        return self.deviation

    def script(self):
        """The console line that repeats :meth:`apply`."""
        return ("from asbuilt_fc.objects import rebuild_asbuilt\n"
                f"rebuild_asbuilt.rebuild_as_built(App.ActiveDocument, App.ActiveDocument.getObject({self.design.Name!r}), "
                f"App.ActiveDocument.getObject({self.scan.Name!r}), "
                + ", ".join(f"{k}={v!r}" for k, v in self.kwargs().items()) + ")")


def map_status_text(obj, source):
    """What the panel says of the map of the scan against the model: its verdict and the
    tolerance it took, and from where."""
    up, lo = obj.TolUpper, obj.TolLower
    tol = f"±{up:g}" if up == lo else f"+{up:g}/-{lo:g}"
    whence = "the preferences' default" if source == "preferences" else f"as {source}"
    return (f"{obj.Label}: {dev_obj.VERDICT_TEXT[dev_obj.verdict_of(obj)]} at {tol} mm ({whence}), pass at "
            f"≥ {100 * dev_obj.min_within_of(obj):g} % within")


class TaskRebuildAsBuilt:
    """The Qt form of :class:`RebuildAsBuilt` (``Gui.Control.showDialog(TaskRebuildAsBuilt(m))``)."""

    COLUMNS = [QT_TRANSLATE_NOOP("AsBuilt", "Face"), QT_TRANSLATE_NOOP("AsBuilt", "Points"), QT_TRANSLATE_NOOP("AsBuilt", "Coverage %"), QT_TRANSLATE_NOOP("AsBuilt", "Fit RMS (mm)"), QT_TRANSLATE_NOOP("AsBuilt", "Fit max (mm)"), QT_TRANSLATE_NOOP("AsBuilt", "vs design max (mm)"), QT_TRANSLATE_NOOP("AsBuilt", "Mesh (mm)"), QT_TRANSLATE_NOOP("AsBuilt", "Degree"), QT_TRANSLATE_NOOP("AsBuilt", "Flag")]
    #: Table columns a user edits: a face's own mesh size and degree.
    MESH_COLUMN, DEGREE_COLUMN = 6, 7

    def __init__(self, model):
        from PySide import QtGui

        self.model = model
        w = QtGui.QWidget()
        w.setWindowTitle(translate("AsBuilt", __title__))
        lay = QtGui.QVBoxLayout(w)
        lay.addWidget(QtGui.QLabel(f"<b>{model.design.Label}</b> (design) from <b>{model.scan.Label}</b> (scan)"))
        self.coverage = QtGui.QLabel(model.coverage_text())
        self.coverage.setObjectName("AsBuiltCoverage")
        self.coverage.setWordWrap(True)
        lay.addWidget(self.coverage)
        form = QtGui.QFormLayout()
        row = QtGui.QHBoxLayout()
        self.mesh = QtGui.QDoubleSpinBox()
        self.mesh.setDecimals(3)
        self.mesh.setRange(0.001, 1e4)
        self.mesh.setValue(model.settings["mesh"])
        self.mesh_unit = QtGui.QComboBox()
        self.mesh_unit.addItems(["× point spacing", "mm"])
        row.addWidget(self.mesh)
        row.addWidget(self.mesh_unit)
        form.addRow(translate("AsBuilt", "Grid mesh size"), row)
        self.tolerance = QtGui.QLineEdit(f"{model.settings['surface_tolerance']:g}")
        self.tolerance.setToolTip(translate("AsBuilt", "Largest distance between a face's B-spline and its as-built offset surface (mm)"))
        form.addRow(translate("AsBuilt", "Surface tolerance (mm)"), self.tolerance)
        self.ppc = QtGui.QDoubleSpinBox()
        self.ppc.setRange(0.1, 1e6)
        self.ppc.setValue(model.settings["points_per_control"])
        self.ppc.setToolTip(translate("AsBuilt", "Fewest scan points per control value of a face's offset field"))
        form.addRow(translate("AsBuilt", "Points per control"), self.ppc)
        self.max_distance = QtGui.QDoubleSpinBox()
        self.max_distance.setDecimals(3)
        # 0 is "auto": the band measured from the data (the default).
        self.max_distance.setRange(0.0, 1e4)
        self.max_distance.setSpecialValueText(translate("AsBuilt", "auto (from the data)"))
        self.max_distance.setValue(model.settings["max_distance"] or 0.0)
        self.max_distance.setToolTip(translate("AsBuilt", "Points farther than this from the design are left out (mm); auto: the band "
                                     "of distances the scan's surface spans, measured from the data"))
        form.addRow(translate("AsBuilt", "Max distance (mm)"), self.max_distance)
        self.degree = QtGui.QSpinBox()
        self.degree.setRange(2, 9)
        d = model.settings["degree"]
        self.degree.setValue(int(d if isinstance(d, int) else max(d)))
        self.degree.setToolTip(translate("AsBuilt", "Degree of the faces' B-spline surfaces in both directions (3: bicubic)"))
        form.addRow(translate("AsBuilt", "B-spline degree"), self.degree)
        self.faces = QtGui.QLineEdit(model.settings["faces"])
        self.faces.setPlaceholderText(translate("AsBuilt", "e.g. Face1, Face7 — empty = all"))
        self.faces.setToolTip(translate("AsBuilt", "Design faces to rebuild, e.g. Face1, Face7 (empty = all); the model then has only "
                              "those faces, on the edges they use. Pre-filled with the design faces selected when "
                              "the command started."))
        form.addRow(translate("AsBuilt", "Faces"), self.faces)
        self.overrides = QtGui.QLineEdit(model.settings["overrides"])
        self.overrides.setPlaceholderText(translate("AsBuilt", "e.g. Face3 mesh=1x degree=5; Face7 mesh=0.5"))
        self.overrides.setToolTip(translate("AsBuilt", "Faces with settings of their own: mesh (1x = one point spacing, or mm) and/or "
                                  "degree (5 or 3,5), faces separated by ';'. Editing a face's Mesh or Degree "
                                  "cell in the table after a run sets it too; an empty cell goes back to the run's."))
        form.addRow(translate("AsBuilt", "Face settings"), self.overrides)
        lay.addLayout(form)
        self.run_button = QtGui.QPushButton(translate("AsBuilt", "Run"))
        self.run_button.clicked.connect(self.on_run)
        run_row = QtGui.QHBoxLayout()
        run_row.addWidget(self.run_button)
        self.live = QtGui.QCheckBox(translate("AsBuilt", "Refit on face edits"))
        self.live.setChecked(True)
        self.live.setToolTip(translate("AsBuilt", "After a run, editing a face's Mesh or Degree cell fits again at once, so the "
                             "table shows that face's new fit error (a run takes seconds on most parts)"))
        run_row.addWidget(self.live)
        lay.addLayout(run_row)
        self.verdict = QtGui.QLabel(translate("AsBuilt", "Run fits the model; Apply adds it to the document."))
        self.verdict.setObjectName("AsBuiltRebuildVerdict")
        self.verdict.setWordWrap(True)
        lay.addWidget(self.verdict)
        self.summary = QtGui.QLabel("")
        self.summary.setObjectName("AsBuiltRebuildSummary")
        self.summary.setWordWrap(True)
        lay.addWidget(self.summary)
        self.table = QtGui.QTableWidget(0, len(self.COLUMNS))
        self.table.setHorizontalHeaderLabels([translate("AsBuilt", c) for c in self.COLUMNS])
        self.table.setEditTriggers(QtGui.QAbstractItemView.DoubleClicked | QtGui.QAbstractItemView.EditKeyPressed)
        self.table.setSelectionBehavior(QtGui.QAbstractItemView.SelectRows)
        self.table.itemSelectionChanged.connect(self.on_select)
        self.table.itemChanged.connect(self.on_edit)
        self._filling = False
        lay.addWidget(self.table)
        self.dev_button = QtGui.QPushButton(translate("AsBuilt", "Deviation map: scan vs model"))
        self.dev_button.setEnabled(False)
        self.dev_button.setToolTip(translate("AsBuilt", "Measure the scan against the applied model, with the tolerance of your map of the "
                                   "scan against the design (else the preferences' default)"))
        self.dev_button.clicked.connect(self.on_deviation)
        lay.addWidget(self.dev_button)
        self.dev_status = QtGui.QLabel("")
        self.dev_status.setObjectName("AsBuiltModelMapStatus")
        self.dev_status.setWordWrap(True)
        lay.addWidget(self.dev_status)
        self.form = w

    # -- widgets <-> model -------------------------------------------------------------------
    def sync(self):
        """Widgets → :attr:`model` settings."""
        s = self.model.settings
        s["mesh"] = float(self.mesh.value())
        s["mesh_unit"] = "spacings" if self.mesh_unit.currentIndex() == 0 else "mm"
        text = self.tolerance.text().strip()
        try:
            s["surface_tolerance"] = float(text)
        except ValueError:
            raise asbuilt.InvalidInputError(f"surface tolerance {text!r}: expected a number (mm)") from None
        s["points_per_control"] = float(self.ppc.value())
        s["max_distance"] = float(self.max_distance.value()) or None
        s["degree"] = int(self.degree.value())
        s["faces"] = self.faces.text().strip()
        s["overrides"] = self.overrides.text().strip()
        self.model.kwargs()  # checks them

    def show_error(self, err):
        """The error in the panel's verdict line (the document is unchanged)."""
        import html

        self.verdict.setText(f"<b style='color: rgb(200, 0, 0)'>Error: {html.escape(str(err))}</b><br>"
                             "Nothing was changed in the document.")

    def show_result(self):
        from PySide import QtCore, QtGui

        m = self.model
        ok = m.result["report"]["faithful"]
        r, g, b = VERDICT_COLORS[bool(ok)]
        import html

        hint = m.coverage_hint()
        self.verdict.setText(f"<b style='color: rgb({r}, {g}, {b})'>{html.escape(m.headline(), quote=False)}</b>"
                             + (f"<br>{html.escape(hint, quote=False)}" if hint else ""))
        self.summary.setText("<table>" + "".join(f"<tr><td>{k}</td><td>&nbsp;{v}</td></tr>"
                                                 for k, v in m.summary_rows()) + "</table>")
        rows = m.face_rows()
        self._filling = True
        self.table.setRowCount(len(rows))
        for k, (name, pts, cov, rms, mx, vsd, flag, mesh, degree, own) in enumerate(rows):
            u, v = degree
            cells = [name, str(pts), f"{100 * cov:.1f}", f"{rms:.4f}" if pts else "–", f"{mx:.4f}" if pts else "–",
                     "–" if vsd is None else f"{vsd:.4f}", "–" if mesh is None else f"{mesh:.3f}",
                     f"{u}" if u == v else f"{u},{v}", flag]
            col = m.face_color(int(name[4:]) - 1)
            for j, text in enumerate(cells):
                item = QtGui.QTableWidgetItem(text)
                editable = j in (self.MESH_COLUMN, self.DEGREE_COLUMN)
                if not editable:
                    item.setFlags(item.flags() & ~QtCore.Qt.ItemIsEditable)
                if j == 0:
                    item.setBackground(QtGui.QColor(int(255 * col[0]), int(255 * col[1]), int(255 * col[2])))
                if editable:
                    item.setToolTip("The face's own setting (edit: 1x or mm for the mesh, 5 or 3,5 for the degree; "
                                    "empty = the run's)" + (f"; now: {own}" if own else ""))
                    if own:
                        font = item.font()
                        font.setBold(True)
                        item.setFont(font)
                elif flag:
                    item.setToolTip(flag)
                self.table.setItem(k, j, item)
        self.table.resizeColumnsToContents()
        self._filling = False

    # -- actions -----------------------------------------------------------------------------
    def on_run(self):
        """Runs the rebuild (worker thread) and shows the result; returns it (None when
        cancelled or failed: the error is shown)."""
        from asbuilt_fc.commands import worker

        progress = asbuilt.Progress()
        try:
            self.sync()
            r = worker.run_with_progress(translate("AsBuilt", "Rebuilding {0} as built").format(self.model.design.Label),
                                         lambda: self.model.run(progress), progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: rebuild as-built cancelled\n")
            self.verdict.setText("Cancelled: nothing was changed.")
            return None
        except Exception as e:
            self.show_error(e)
            worker.show_error(__title__, e)
            return None
        self.show_result()
        self.dev_button.setEnabled(False)
        return r

    def on_apply(self):
        """Adds the model (running first when the settings changed); returns it or None."""
        from asbuilt_fc.commands import worker

        try:
            self.sync()
            if not self.model.fresh() and self.on_run() is None:
                return None
            if self.model.applied() is not None:
                FreeCAD.Console.PrintMessage("AsBuilt: this result is in the document already\n")
                return self.model.applied()
            obj = self.model.apply()
            worker.record(self.model.script())
            if FreeCAD.GuiUp:
                # The design and scan picked for the command stay selected otherwise: the
                # design then shows selection green (the map's "in tolerance" green) under
                # the model and its map.
                import FreeCADGui

                FreeCADGui.Selection.clearSelection()
        except Exception as e:
            self.show_error(e)
            worker.show_error(__title__, e)
            return None
        self.dev_button.setEnabled(True)
        return obj

    def on_deviation(self):
        """Adds the Deviation map of the scan against the applied model; returns it or None."""
        from asbuilt_fc.commands import worker

        progress = asbuilt.Progress()
        try:
            inputs = self.model.deviation_inputs()
            result = worker.run_with_progress(translate("AsBuilt", "Measuring the scan against the model"),
                                              lambda: self.model.deviation_compute(inputs, progress), progress)
            if progress.is_cancelled():
                raise asbuilt.CancelledError("cancelled")
            obj = self.model.deviation_map(result, inputs[1])
            obj.Document.recompute()
            self.dev_status.setText(map_status_text(obj, inputs[1]["source"]))
            if FreeCAD.GuiUp:
                from asbuilt_fc.viewproviders.deviation import show_legend

                show_legend(obj)
            return obj
        except asbuilt.CancelledError:
            FreeCAD.Console.PrintMessage("AsBuilt: deviation map cancelled\n")
        except Exception as e:
            worker.show_error(translate("AsBuilt", "Deviation map"), e)
        return None

    def on_edit(self, item):
        """A face's Mesh or Degree cell edited: that face's own setting, in Face settings (the
        next Run uses it)."""
        if self._filling or item.column() not in (self.MESH_COLUMN, self.DEGREE_COLUMN):
            return
        face = int(self.table.item(item.row(), 0).text()[4:]) - 1
        text = item.text().strip()
        try:
            self.sync()
            if item.column() == self.MESH_COLUMN:
                self.model.set_override(face, mesh=text)
            else:
                self.model.set_override(face, degree=text)
        except Exception as e:
            self.show_error(e)
            return
        self.overrides.setText(self.model.settings["overrides"])
        if self.live.isChecked():
            # After this signal returns: the run refills the table the edit came from.
            from PySide import QtCore

            self.verdict.setText("Face settings changed: fitting again…")
            QtCore.QTimer.singleShot(0, self.on_run)
        else:
            self.verdict.setText("Face settings changed: Run to fit with them.")

    def on_select(self):
        import FreeCADGui

        rows = sorted(set(i.row() for i in self.table.selectedItems()))
        FreeCADGui.Selection.clearSelection()
        if rows:
            target, sub = self.model.sub_element(int(self.table.item(rows[0], 0).text()[4:]) - 1)
            FreeCADGui.Selection.addSelection(target, sub)

    def getStandardButtons(self):
        from PySide import QtGui

        return int(QtGui.QDialogButtonBox.Apply | QtGui.QDialogButtonBox.Close)

    def clicked(self, button):
        from PySide import QtGui

        if button == QtGui.QDialogButtonBox.Apply:
            self.on_apply()

    def reject(self):
        """Closes; before Apply the document is as it was."""
        import FreeCADGui

        FreeCADGui.Selection.clearSelection()
        FreeCADGui.Control.closeDialog()
        return True
