"""View provider of ``AsBuilt::Scan``: its display cloud is its child."""
from .base import BaseViewProvider


class ViewProviderScan(BaseViewProvider):
    icon_name = "AsBuilt_Scan"

    def claimChildren(self):
        disp = getattr(self.Object, "Display", None)
        return [disp] if disp else []

    def onDelete(self, vobj, subelements):
        disp = getattr(vobj.Object, "Display", None)
        if disp is not None:
            try:
                vobj.Object.Document.removeObject(disp.Name)
            except Exception:
                pass
        return True
