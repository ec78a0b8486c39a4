"""View provider of ``AsBuilt::Rebuild``: claims its source, shows it again when deleted."""
from .base import BaseViewProvider


class ViewProviderRebuild(BaseViewProvider):
    icon_name = "AsBuilt_Rebuild"

    def claimChildren(self):
        src = getattr(self.Object, "Source", None)
        return [src] if src else []

    def onDelete(self, vobj, subelements):
        src = getattr(vobj.Object, "Source", None)
        if src is not None and src.ViewObject is not None:
            src.ViewObject.Visibility = True
        return True
