"""Clean scan preview in the 3D view: a scan's display coloured by removal reason.

Only the view changes: while the preview shows, the scan's ``Points::Feature`` display is
hidden and a coin point set of the same points (same placement and point size) is drawn with
per-point colours (kept points their display colour, removed ones the colour of their reason);
:meth:`RemovalPreview.restore` removes it and puts the display's visibility back. The
document's data (points, colours, properties) is never written.
"""
import FreeCADGui

from asbuilt_fc.objects import scan as scan_obj


class RemovalPreview:
    """Removal-reason colouring of one scan's display (see the module doc)."""

    def __init__(self, scan, cloud):
        import numpy as np

        self.scan = scan
        self.disp = scan.Display
        self.idx = scan_obj.display_indices(len(cloud["points"]), scan.DisplayLimit)
        pts = cloud["points"] if self.idx is None else cloud["points"][self.idx]
        self.points = np.ascontiguousarray(pts, dtype=np.float32)
        vobj = getattr(self.disp, "ViewObject", None)
        if vobj is not None:
            from asbuilt_fc.taskpanels.clean import display_base_colors

            self.base = display_base_colors(cloud, self.idx, vobj.DisplayMode, vobj.ShapeColor)
        else:
            self.base = np.full((len(self.points), 3), 0.8, dtype=np.float32)
        self.node = None
        self.material = None
        self.view = None
        self.visibility = None

    def _build(self):
        from pivy import coin

        import FreeCAD

        gdoc = FreeCADGui.getDocument(self.scan.Document.Name)
        view = getattr(gdoc, "ActiveView", None)
        if view is None or not hasattr(view, "getSceneGraph"):
            return False
        vobj = self.disp.ViewObject
        pl = self.disp.getGlobalPlacement() if hasattr(self.disp, "getGlobalPlacement") else self.disp.Placement
        sep = coin.SoSeparator()
        tr = coin.SoTransform()
        tr.translation.setValue(pl.Base.x, pl.Base.y, pl.Base.z)
        q = pl.Rotation.Q
        tr.rotation.setValue(q[0], q[1], q[2], q[3])
        style = coin.SoDrawStyle()
        style.pointSize = max(1.0, float(getattr(vobj, "PointSize", 2.0)))
        light = coin.SoLightModel()
        light.model = coin.SoLightModel.BASE_COLOR
        binding = coin.SoMaterialBinding()
        binding.value = coin.SoMaterialBinding.PER_VERTEX
        mat = coin.SoPackedColor()
        coords = coin.SoCoordinate3()
        coords.point.setValues(0, len(self.points), self.points)
        ps = coin.SoPointSet()
        ps.numPoints = len(self.points)
        for n in (tr, style, light, binding, mat, coords, ps):
            sep.addChild(n)
        view.getSceneGraph().addChild(sep)
        self.view, self.node, self.material = view, sep, mat
        self.visibility = bool(vobj.Visibility)
        vobj.Visibility = False
        FreeCAD.Console.PrintLog(f"AsBuilt: clean preview of {self.scan.Label}: {len(self.points)} points\n")
        return True

    def show(self, reasons, names):
        """Colours the displayed points by ``reasons`` (codes of ``names``, one per displayed
        point); returns the colours (float32 (n, 3)) or None when there is no 3D view."""
        from asbuilt_fc.taskpanels.clean import preview_colors

        if self.disp is None or len(reasons) != len(self.points):
            return None
        colors = preview_colors(self.base, reasons, names)
        if self.node is None and not self._build():
            return None
        from asbuilt_fc.taskpanels.clean import packed_rgba

        self.material.orderedRGBA.setValues(0, len(colors), packed_rgba(colors))
        return colors

    def restore(self):
        """Removes the preview and restores the display's visibility."""
        if self.node is None:
            return
        try:
            self.view.getSceneGraph().removeChild(self.node)
        except Exception:  # the view was closed
            pass
        try:
            self.disp.ViewObject.Visibility = self.visibility
        except Exception:  # the display was deleted meanwhile
            pass
        self.node = self.material = self.view = None

    @property
    def showing(self):
        return self.node is not None
