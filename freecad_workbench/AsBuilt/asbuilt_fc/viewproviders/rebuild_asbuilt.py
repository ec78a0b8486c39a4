"""View provider of ``AsBuilt::AsBuiltModel``: faces coloured by fit error (``FaceColors``),
the design shown again when the model is deleted."""
from .base import BaseViewProvider


class ViewProviderAsBuiltModel(BaseViewProvider):
    icon_name = "AsBuilt_RebuildAsBuilt"

    def updateData(self, obj, prop):
        # A new shape resets the per-face colours: put the fit-error colours back.
        if prop in ("Shape", "FaceColors") and "FaceColors" in obj.PropertiesList:
            from asbuilt_fc.objects.rebuild_asbuilt import show_colors

            try:
                show_colors(obj)
            except Exception:  # never break the view over a colour
                pass

    def onDelete(self, vobj, subelements):
        design = getattr(vobj.Object, "Design", None)
        if design is not None and design.ViewObject is not None:
            design.ViewObject.Visibility = True
        return True
