"""View provider of ``AsBuilt::Deviation``: its coloured display is its child, a colour-bar
legend is drawn over the 3D view while the map is shown, and double-click opens the task panel
(per-face table, Export report)."""
import json

import FreeCADGui

from .base import BaseViewProvider

# The legend node currently in a view, by document name (one legend per document's view).
_legends = {}


def _fmt(v):
    return f"{v:+.3f}"


def make_legend_node(legend, title="deviation (mm)"):
    """A Coin HUD (own orthographic camera, drawn last) with one coloured box per legend entry,
    highest at the top, labelled with its range; grey for no data at the bottom."""
    from pivy import coin

    root = coin.SoAnnotation()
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
    # Boxes top (highest) to bottom, each edge labelled with its value; grey "no data" below.
    entries = list(reversed(legend))
    n = len(entries) + 1
    x0, x1, top, h = 0.66, 0.74, 0.85, min(0.11, 1.6 / n)

    def label(text, y):
        sep = coin.SoSeparator()
        col = coin.SoBaseColor()
        col.rgb = (0.1, 0.1, 0.1)
        sep.addChild(col)
        tr = coin.SoTranslation()
        tr.translation = (x1 + 0.02, y - 0.015, 0)
        sep.addChild(tr)
        t = coin.SoText2()
        t.string = text
        sep.addChild(t)
        root.addChild(sep)

    def box(color, y0, y1):
        sep = coin.SoSeparator()
        mat = coin.SoBaseColor()
        mat.rgb = tuple(c / 255.0 for c in color)
        sep.addChild(mat)
        coords = coin.SoCoordinate3()
        coords.point.setValues(0, 4, [(x0, y0, 0), (x1, y0, 0), (x1, y1, 0), (x0, y1, 0)])
        sep.addChild(coords)
        face = coin.SoFaceSet()
        face.numVertices.setValue(4)
        sep.addChild(face)
        root.addChild(sep)

    for k, e in enumerate(entries):
        y1 = top - k * h
        box(e["color"], y1 - h, y1)
        if k == 0:
            label(_fmt(e["hi"]), y1)
        label(_fmt(e["lo"]), y1 - h)
    y1 = top - len(entries) * h - 0.3 * h
    box([160, 160, 160], y1 - 0.7 * h, y1)
    label("no data", y1 - 0.35 * h)
    head = coin.SoSeparator()
    hc = coin.SoBaseColor()
    hc.rgb = (0.1, 0.1, 0.1)
    head.addChild(hc)
    ht = coin.SoTranslation()
    ht.translation = (x0, top + 0.04, 0)
    head.addChild(ht)
    t = coin.SoText2()
    t.string = title
    head.addChild(t)
    root.addChild(head)
    return root


def show_legend(obj):
    """Shows the colour bar of deviation object ``obj`` in its document's active 3D view
    (replacing any other AsBuilt legend there)."""
    hide_legend(obj.Document)
    gdoc = FreeCADGui.getDocument(obj.Document.Name)
    view = getattr(gdoc, "ActiveView", None)
    if view is None or not hasattr(view, "getSceneGraph"):
        return None
    node = make_legend_node(json.loads(obj.Legend or "[]"))
    view.getSceneGraph().addChild(node)
    _legends[obj.Document.Name] = (view, node)
    return node


def hide_legend(doc):
    """Removes the AsBuilt legend from ``doc``'s view, if one is shown."""
    view, node = _legends.pop(doc.Name, (None, None))
    if view is not None:
        try:
            view.getSceneGraph().removeChild(node)
        except Exception:  # the view was closed
            pass


class ViewProviderDeviation(BaseViewProvider):
    icon_name = "AsBuilt_Deviation"

    def claimChildren(self):
        disp = getattr(self.Object, "Display", None)
        return [disp] if disp else []

    def doubleClicked(self, vobj):
        from asbuilt_fc.commands.deviation import TaskDeviation

        FreeCADGui.Control.showDialog(TaskDeviation(vobj.Object))
        return True

    def onChanged(self, vobj, prop):
        if prop == "Visibility":
            disp = getattr(vobj.Object, "Display", None)
            if disp is not None:
                disp.ViewObject.Visibility = vobj.Visibility
            if vobj.Visibility:
                show_legend(vobj.Object)
            else:
                hide_legend(vobj.Object.Document)

    def onDelete(self, vobj, subelements):
        hide_legend(vobj.Object.Document)
        disp = getattr(vobj.Object, "Display", None)
        if disp is not None:
            try:
                vobj.Object.Document.removeObject(disp.Name)
            except Exception:
                pass
        return True
