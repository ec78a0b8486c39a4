"""View provider of ``AsBuilt::Deviation``: its coloured display is its child, a colour-bar
legend is drawn over the 3D view while the map is shown, and double-click opens the task panel
(per-face table, Export report).

The legends follow the document (:func:`refresh_legends`): one per visible map, at the left of
the view (clear of the navigation cube, top right by default), on a light panel so they read on
any background; a map that is hidden, deleted or undone takes its legend with it, a redone one
brings it back. While a map is shown its design is not selectable, so FreeCAD's selection green
(the same green as "in tolerance") never covers it; the task panel outlines a face it lists in
magenta instead.
"""
import json

import FreeCAD
import FreeCADGui

from .base import BaseViewProvider

#: Legends shown: {(document name, object name): (view, node, legend JSON, slot)}.
_legends = {}
#: The strings each legend shows, by the keys of _legends.
_texts = {}
#: Designs made unselectable while a map of theirs is shown: {(doc, design name): Selectable}.
_unselectable = {}
#: Width of one legend panel in view units (the view is 2 units wide).
PANEL_WIDTH = 0.46


def _fmt(v):
    return f"{v:+.3f}"


def make_legend_node(legend, title="deviation (mm)", subtitle="", slot=0, texts=None):
    """A Coin HUD (own orthographic camera, drawn last) with one coloured box per legend entry,
    highest at the top, labelled with its range; grey for no data at the bottom; on a light
    panel at the left of the view (``slot`` k shifts it right by k panel widths). The strings
    drawn are appended to ``texts`` when given."""
    from pivy import coin

    root = coin.SoAnnotation()
    root.setName("AsBuiltLegend")
    cam = coin.SoOrthographicCamera()
    cam.viewportMapping = coin.SoCamera.LEAVE_ALONE
    cam.position = (0, 0, 5)
    cam.height = 2.0
    cam.nearDistance = 0.1
    cam.farDistance = 10
    root.addChild(cam)
    light = coin.SoLightModel()
    light.model = coin.SoLightModel.BASE_COLOR
    root.addChild(light)
    font = coin.SoFont()
    font.size = 13
    root.addChild(font)
    # Boxes top (highest) to bottom, each edge labelled with its value; grey "no data" below.
    entries = list(reversed(legend))
    n = len(entries) + 1
    left = -0.97 + slot * (PANEL_WIDTH + 0.02)
    x0, x1 = left + 0.03, left + 0.09
    top = 0.55
    h = min(0.09, 1.2 / n)
    bottom = top - len(entries) * h - 1.1 * h

    def label(text, x, y, rgb=(0.08, 0.08, 0.08)):
        sep = coin.SoSeparator()
        col = coin.SoBaseColor()
        col.rgb = rgb
        sep.addChild(col)
        tr = coin.SoTranslation()
        tr.translation = (x, y, 0.02)
        sep.addChild(tr)
        t = coin.SoText2()
        t.string = text
        sep.addChild(t)
        root.addChild(sep)
        if texts is not None:
            texts.append(text)

    def quad(rgb, xa, ya, xb, yb, z=0.01):
        sep = coin.SoSeparator()
        mat = coin.SoBaseColor()
        mat.rgb = rgb
        sep.addChild(mat)
        coords = coin.SoCoordinate3()
        coords.point.setValues(0, 4, [(xa, ya, z), (xb, ya, z), (xb, yb, z), (xa, yb, z)])
        sep.addChild(coords)
        face = coin.SoFaceSet()
        face.numVertices.setValue(4)
        sep.addChild(face)
        root.addChild(sep)

    # The panel: a thin dark frame around a near-white field, behind everything else.
    sub_lines = subtitle.split("\n") if subtitle else []
    head = 0.12 + 0.07 * len(sub_lines)
    quad((0.25, 0.25, 0.25), left - 0.004, bottom - 0.05 - 0.006, left + PANEL_WIDTH + 0.004, top + head + 0.006, 0.0)
    quad((0.97, 0.97, 0.97), left, bottom - 0.05, left + PANEL_WIDTH, top + head, 0.005)
    for k, e in enumerate(entries):
        y1 = top - k * h
        quad(tuple(c / 255.0 for c in e["color"]), x0, y1 - h, x1, y1)
        if k == 0:
            label(_fmt(e["hi"]), x1 + 0.02, y1 - 0.012)
        label(_fmt(e["lo"]), x1 + 0.02, y1 - h - 0.012)
    y1 = top - len(entries) * h - 0.4 * h
    quad((160 / 255.0,) * 3, x0, y1 - 0.7 * h, x1, y1)
    label("no data", x1 + 0.02, y1 - 0.35 * h - 0.012)
    label(title, left + 0.02, top + head - 0.06)
    for k, line in enumerate(sub_lines):
        label(line, left + 0.02, top + head - 0.13 - 0.065 * k, (0.25, 0.25, 0.25))
    return root


def _view(doc):
    gdoc = FreeCADGui.getDocument(doc.Name) if doc is not None else None
    view = getattr(gdoc, "ActiveView", None) if gdoc is not None else None
    return view if view is not None and hasattr(view, "getSceneGraph") else None


def _is_deviation(o):
    return getattr(getattr(o, "Proxy", None), "Type", None) == "AsBuilt::Deviation"


def _shown_maps(doc):
    out = []
    for o in doc.Objects:
        try:
            if _is_deviation(o) and o.ViewObject is not None and o.ViewObject.Visibility and o.Legend:
                out.append(o)
        except Exception:  # an object half-way through deletion
            pass
    return out


def _subtitle(o):
    up, lo = getattr(o, "TolUpper", 0.0), getattr(o, "TolLower", 0.0)
    tol = f"±{up:g}" if up == lo else f"+{up:g}/-{lo:g}"
    from asbuilt_fc.objects.deviation import VERDICT_TEXT, verdict_of

    return f"{VERDICT_TEXT[verdict_of(o)]}  tol {tol} mm"


def refresh_legends(doc):
    """Makes the legends in ``doc``'s view match its maps: one per visible map, none for a
    hidden, deleted or undone one; each map's design unselectable while the map is shown."""
    if doc is None or doc.Name not in FreeCAD.listDocuments():
        for key in [k for k in _legends if doc is None or k[0] == getattr(doc, "Name", None)]:
            _legends.pop(key, None)
            _callouts.pop(key, None)
        return
    view = _view(doc)
    shown = _shown_maps(doc)
    wanted = {}
    for slot, o in enumerate(shown):
        wanted[(doc.Name, o.Name)] = (o, slot, o.Legend + "|" + o.Label + "|" + _subtitle(o) + "|" + str(hash(o.Summary))
                                      + "|" + str(list(getattr(o, "LabelledPoints", []) or [])))
    for key in [k for k in _legends if k[0] == doc.Name]:
        v, node, sig, slot = _legends[key]
        w = wanted.get(key)
        if w is None or w[2] != sig or w[1] != slot or v is not view:
            _legends.pop(key)
            try:
                v.getSceneGraph().removeChild(node)
            except Exception:  # the view was closed
                pass
            _hide_callouts(key)
    if view is not None:
        for key, (o, slot, sig) in wanted.items():
            if key in _legends:
                continue
            # "..." not "…": Coin's SoText2 draws Latin-1 only (the ellipsis came out as "&").
            label = o.Label if len(o.Label) <= 24 else o.Label[:21] + "..."
            texts = []
            node = make_legend_node(json.loads(o.Legend or "[]"), title="Deviation (mm)",
                                    subtitle=f"{label}\n{_subtitle(o)}", slot=slot, texts=texts)
            view.getSceneGraph().addChild(node)
            _legends[key] = (view, node, sig, slot)
            _texts[key] = texts
            try:
                _show_callouts(key, view, o)
            except Exception as e:  # the legend stands without them
                FreeCAD.Console.PrintWarning(f"AsBuilt: call-outs of {o.Label}: {e}\n")
    _update_selectable(doc, shown)


def _update_selectable(doc, shown):
    designs = set()
    for o in shown:
        d = getattr(o, "Design", None)
        if d is not None:
            designs.add(d.Name)
    for name in designs:
        key = (doc.Name, name)
        d = doc.getObject(name)
        vo = getattr(d, "ViewObject", None)
        if vo is None or "Selectable" not in vo.PropertiesList:
            continue
        if key not in _unselectable:
            _unselectable[key] = bool(vo.Selectable)
            FreeCADGui.Selection.removeSelection(d)
        if vo.Selectable:
            vo.Selectable = False
        # An as-built model's fit-error face colours would read against the map's legend:
        # neutral grey while the map shows.
        if "FaceColors" in d.PropertiesList and len(d.Shape.Faces) > 0:
            grey = [(0.8, 0.8, 0.8, 0.0)] * len(d.Shape.Faces)
            if [tuple(round(v, 3) for v in c) for c in vo.DiffuseColor] != [tuple(v for v in c) for c in grey]:
                vo.DiffuseColor = grey
    for key in [k for k in _unselectable if k[0] == doc.Name and k[1] not in designs]:
        was = _unselectable.pop(key)
        d = doc.getObject(key[1])
        vo = getattr(d, "ViewObject", None)
        if vo is not None and "Selectable" in vo.PropertiesList:
            vo.Selectable = was
        if d is not None and vo is not None and "FaceColors" in d.PropertiesList:
            try:
                from asbuilt_fc.objects.rebuild_asbuilt import show_colors

                show_colors(d)
            except Exception:
                pass


#: Call-outs of the worst points shown: {key of _legends: (view, node, texts)}.
def _callout_node(coin, root, xyz, rgb, lines):
    """A marker at `xyz` in colour `rgb` with the text `lines` beside it, added under `root`;
    returns its SoText2 (the label layout moves its lines)."""
    sep = coin.SoSeparator()
    col = coin.SoBaseColor()
    col.rgb = rgb
    sep.addChild(col)
    c = coin.SoCoordinate3()
    c.point.setValue(*xyz)
    sep.addChild(c)
    sep.addChild(coin.SoPointSet())
    tr = coin.SoTranslation()
    tr.translation = xyz
    sep.addChild(tr)
    t = coin.SoText2()
    t.string.setValues(0, len(lines), lines)
    sep.addChild(t)
    root.addChild(sep)
    return t


_callouts = {}
#: How many of a map's worst points get a call-out.
CALLOUTS = 5
#: Candidates for the call-outs: this many largest |deviation| of the map's points.
CALLOUT_CANDIDATES = 5000
#: The least distance between two call-outs, as a share of the part's bounding-box diagonal.
#: The worst points of a scan cluster (a bump, a burr, the proud ring of the pawn: its five
#: worst points lie within 3 mm of each other on a 200 mm part), and five call-outs on one spot
#: tell a user one thing five times, printed over each other. 4 % of the diagonal is ~1/25 of
#: the part: places that far apart are distinct areas to look at, and a part still has room for
#: five of them. (Fewer call-outs when the CALLOUT_CANDIDATES worst points hold fewer places.)
CALLOUT_SEPARATION = 0.04
#: The call-outs' label layout: {key of _legends: (view, [(anchor, SoText2, text, first line)], sensor)}.
_layouts = {}
#: The call-outs' font size (px) and a generous advance of one character of it (px).
_FONT_PX = 13
_CHAR_PX = 8.0


def callout_separation(obj, points=None):
    """The least distance (mm) between two call-outs of ``obj``: :data:`CALLOUT_SEPARATION` of
    the design's bounding-box diagonal (the measured points' when the design has no shape)."""
    import numpy as np

    diag = 0.0
    try:
        diag = float(obj.Design.Shape.BoundBox.DiagonalLength)
    except Exception:
        diag = 0.0
    if not (diag > 0.0) and points is not None and len(points):
        p = np.asarray(points, dtype=np.float64)
        diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    return CALLOUT_SEPARATION * diag


def spread_worst(results, count=CALLOUTS, separation=0.0, candidates=CALLOUT_CANDIDATES):
    """Indices of the map's worst points, worst first, each at least ``separation`` (mm) from
    every one kept before it: the worst *places*. The candidates are the ``candidates`` largest
    |deviation| among the measured points (face >= 0), in the core's order (|deviation| down,
    then index), so the first is the summary's worst point."""
    import numpy as np

    d = np.asarray(results["distance"], dtype=np.float64)
    face = np.asarray(results["face"])
    ok = np.flatnonzero((face >= 0) & np.isfinite(d))
    if not len(ok) or count <= 0:
        return []
    a = np.abs(d[ok])
    if len(ok) > candidates:
        part = np.argpartition(-a, candidates - 1)[:candidates]
        ok, a = ok[part], a[part]
    order = np.lexsort((ok, -a))
    pts = np.asarray(results["points"], dtype=np.float64)
    kept = []
    for i in ok[order]:
        p = pts[i]
        if all(np.linalg.norm(p - pts[j]) >= separation for j in kept):
            kept.append(int(i))
            if len(kept) == count:
                break
    return kept


def _label_box(xy, text, line):
    """The screen box (x0, y0, x1, y1; px, y up) of a call-out's text drawn ``line`` lines below its anchor."""
    x, y = xy
    top = y + _FONT_PX - line * _FONT_PX
    return (x, top - _FONT_PX - 3, x + _CHAR_PX * len(text), top + 1)


def _overlap(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _relayout(key):
    """Moves each call-out's text down by whole lines until its screen box is clear of every one
    placed before it (worst first, then the user's labels) and of the other call-outs' markers,
    in the view's current camera (SoText2 advances a line by its font size: 13 px, measured)."""
    lay = _layouts.get(key)
    if lay is None:
        return
    view, items, _ = lay
    try:
        xys = [view.getPointOnScreen(*a) for a, *_r in items]
    except Exception:  # the view was closed
        return
    # The other call-outs' markers (9 px squares) are in the way too.
    marks = [(x - 5, y - 5, x + 5, y + 5) for x, y in xys]
    boxes = []
    for k, ((anchor, node, text, first), xy) in enumerate(zip(items, xys)):
        others = boxes + marks[:k] + marks[k + 1:]
        line = first
        while line < first + 12 and any(_overlap(_label_box(xy, text, line), b) for b in others):
            line += 1
        boxes.append(_label_box(xy, text, line))
        want = [""] * line + ["  " + text]
        if [node.string[i].getString() for i in range(node.string.getNum())] != want:
            node.string.setValues(0, len(want), want)
            node.string.setNum(len(want))


def _show_callouts(key, view, obj):
    """Labels the map's worst places in the 3D view with their deviation (as the HTML report)."""
    from pivy import coin

    from asbuilt_fc.objects import deviation as dev_obj

    summary_worst = [w for w in json.loads(obj.Summary or "{}").get("worst", []) if w.get("face", -1) >= 0]
    picked = list(getattr(obj, "LabelledPoints", []) or [])
    if not summary_worst and not picked:
        return
    results = dev_obj.load_results(obj)
    pts = results["points"]
    worst = [{"index": i, "distance": float(results["distance"][i]), "face": int(results["face"][i])}
             for i in spread_worst(results, CALLOUTS, callout_separation(obj, pts))] if summary_worst else []
    root = coin.SoAnnotation()
    root.setName("AsBuiltCallouts")
    light = coin.SoLightModel()
    light.model = coin.SoLightModel.BASE_COLOR
    root.addChild(light)
    style = coin.SoDrawStyle()
    style.pointSize = 9
    root.addChild(style)
    font = coin.SoFont()
    font.size = _FONT_PX
    root.addChild(font)
    texts = []
    items = []
    for k, w in enumerate(worst):
        x, y, z = (float(v) for v in pts[int(w["index"])])
        text = f"{k + 1}: {w['distance']:+.3f} mm (Face{int(w['face']) + 1})"
        t = _callout_node(coin, root, (x, y, z), (0.0, 0.0, 0.0), ["  " + text])
        texts.append(text)
        items.append(((x, y, z), t, text, 0))
    # The user's labelled points (Label points in the panel), in blue: "P1: +0.123 mm (Face3)".
    ptexts = []
    for e in dev_obj.labelled_points(obj, results):
        x, y, z = e["point"]
        text = dev_obj.label_text(e)
        # On the line below the point (or lower): clear of a worst-point call-out on the same spot.
        t = _callout_node(coin, root, (x, y, z), (0.0, 0.2, 0.8), ["", "  " + text])
        ptexts.append(text)
        items.append(((float(x), float(y), float(z)), t, text, 1))
    view.getSceneGraph().addChild(root)
    _callouts[key] = (view, root, texts)
    _picked[key] = ptexts
    # Two call-outs apart in space can still project onto one spot: the labels are laid out
    # again whenever the camera moves.
    sensor = None
    try:
        sensor = coin.SoNodeSensor(lambda *_a: _relayout(key), None)
        sensor.attach(view.getCameraNode())
    except Exception:
        sensor = None
    _layouts[key] = (view, items, sensor)
    _relayout(key)


#: The labels of the user's points shown, by the keys of _legends.
_picked = {}


def picked_texts(doc=None):
    """The labels of the user's points shown in the 3D view (in ``doc``'s, or all), one list per map."""
    return [_picked.get(k, []) for k in _callouts if doc is None or k[0] == doc.Name]


def _hide_callouts(key):
    _picked.pop(key, None)
    lay = _layouts.pop(key, None)
    if lay is not None and lay[2] is not None:
        try:
            lay[2].detach()
        except Exception:
            pass
    v, node, _ = _callouts.pop(key, (None, None, None))
    if v is not None:
        try:
            v.getSceneGraph().removeChild(node)
        except Exception:
            pass


def callout_texts(doc=None):
    """The call-out labels shown (in ``doc``'s view, or in all), one list per map."""
    return [c[2] for k, c in _callouts.items() if doc is None or k[0] == doc.Name]


def legend_texts(doc=None):
    """The strings of the legends shown (in ``doc``'s view, or in all), one list per legend."""
    return [_texts.get(k, []) for k in _legends if doc is None or k[0] == doc.Name]


def legend_nodes(doc=None):
    """The legend nodes shown (in ``doc``'s view, or in all)."""
    return [v[1] for k, v in _legends.items() if doc is None or k[0] == doc.Name]


def schedule_refresh(doc):
    """:func:`refresh_legends` once the current change (an undo, a deletion) is over."""
    from PySide import QtCore

    name = doc.Name

    def run():
        d = FreeCAD.listDocuments().get(name)
        refresh_legends(d) if d is not None else refresh_legends(None)

    QtCore.QTimer.singleShot(0, run)


def show_legend(obj):
    """Shows the colour bar of deviation object ``obj`` (and of any other map shown)."""
    refresh_legends(obj.Document)
    entry = _legends.get((obj.Document.Name, obj.Name))
    return entry[1] if entry else None


def hide_legend(doc):
    """Brings the legends of ``doc`` up to date (a hidden map's legend goes)."""
    refresh_legends(doc)


class _Observer:
    """Keeps the legends with their maps through undo, redo, deletion and property changes."""

    def slotDeletedObject(self, obj):
        if _is_deviation(obj):
            schedule_refresh(obj.Document)

    def slotCreatedObject(self, obj):
        if _is_deviation(obj):
            schedule_refresh(obj.Document)

    def slotChangedObject(self, obj, prop):
        if prop in ("Legend", "Label", "Passed", "TolUpper", "TolLower", "Summary") and _is_deviation(obj):
            schedule_refresh(obj.Document)
        if prop == "Summary" and _is_deviation(obj):
            _schedule_panel_fill(obj)
        if prop == "LabelledPoints" and _is_deviation(obj):
            schedule_refresh(obj.Document)
            _schedule_panel_fill(obj, "fill_labels")

    def slotUndoDocument(self, doc):
        _schedule_restore(doc)
        schedule_refresh(doc)

    def slotRedoDocument(self, doc):
        _schedule_restore(doc)
        schedule_refresh(doc)

    def slotDeletedDocument(self, doc):
        for key in [k for k in _legends if k[0] == doc.Name]:
            _legends.pop(key, None)
        for key in [k for k in _callouts if k[0] == doc.Name]:
            _callouts.pop(key, None)
        for key in [k for k in _unselectable if k[0] == doc.Name]:
            _unselectable.pop(key, None)


def _schedule_restore(doc):
    """Once an undo or redo is over: each map of ``doc`` whose settings it changed gets the
    results measured before with those settings back (objects.deviation.restore_cached)."""
    from PySide import QtCore

    name = doc.Name

    def run():
        from asbuilt_fc.objects import deviation as dev_obj

        d = FreeCAD.listDocuments().get(name)
        if d is None:
            return
        for o in list(d.Objects):
            try:
                if _is_deviation(o) and dev_obj.restore_cached(o):
                    _schedule_panel_fill(o)
                    schedule_refresh(d)
            except Exception as e:  # the map stays Touched: a recompute measures it
                FreeCAD.Console.PrintWarning(f"AsBuilt: {o.Label}: earlier results not restored: {e}\n")

    QtCore.QTimer.singleShot(0, run)


def _schedule_panel_fill(obj, method="fill"):
    """The open deviation panel of ``obj`` shows its new numbers (a recompute changed them) or
    labels (``method`` "fill_labels": an undo, a redo)."""
    from PySide import QtCore

    def run():
        from asbuilt_fc.commands import worker

        panel = worker._panel
        if panel is not None and getattr(panel, "obj", None) is obj and hasattr(panel, method):
            try:
                getattr(panel, method)()
            except Exception:  # the panel was closed meanwhile
                pass

    QtCore.QTimer.singleShot(0, run)


_observer = None


def install_observer():
    global _observer
    if _observer is None:
        _observer = _Observer()
        FreeCAD.addDocumentObserver(_observer)


install_observer()


class ViewProviderDeviation(BaseViewProvider):
    icon_name = "AsBuilt_Deviation"

    def claimChildren(self):
        disp = getattr(self.Object, "Display", None)
        return [disp] if disp else []

    def doubleClicked(self, vobj):
        from asbuilt_fc.commands import worker
        from asbuilt_fc.commands.deviation import TaskDeviation

        if worker.free_task_view("Deviation map"):
            worker.show_panel(TaskDeviation(vobj.Object), "Deviation map")
        return True

    def onChanged(self, vobj, prop):
        if prop == "Visibility":
            obj = vobj.Object
            if obj is None or obj.Document is None:
                return
            disp = getattr(obj, "Display", None)
            if disp is not None and disp.ViewObject is not None:
                disp.ViewObject.Visibility = vobj.Visibility
            if vobj.Visibility and obj.Document is not None:
                # A map shown hides the other maps of its document (one colour scale at a time).
                for o in _shown_maps(obj.Document):
                    if o is not obj:
                        o.ViewObject.Visibility = False
            schedule_refresh(obj.Document)

    def onDelete(self, vobj, subelements):
        schedule_refresh(vobj.Object.Document)
        disp = getattr(vobj.Object, "Display", None)
        if disp is not None:
            try:
                vobj.Object.Document.removeObject(disp.Name)
            except Exception:
                pass
        return True
