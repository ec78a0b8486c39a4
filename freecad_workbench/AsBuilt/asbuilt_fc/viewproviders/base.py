"""Common view-provider behaviour."""
import asbuilt_fc


class BaseViewProvider:
    """Keeps the object, a constant icon and no Python state (restored by class name)."""

    icon_name = "AsBuilt"

    def __init__(self, vobj):
        vobj.Proxy = self

    def attach(self, vobj):
        self.ViewObject = vobj
        self.Object = vobj.Object

    def getIcon(self):
        return asbuilt_fc.icon(self.icon_name)

    def __getstate__(self):
        return None

    def __setstate__(self, state):
        return None

    dumps = __getstate__
    loads = __setstate__
