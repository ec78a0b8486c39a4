"""Exact Placements of the AsBuilt displays across save and reopen.

FreeCAD 0.20 saves a ``Points::Feature``'s point kernel with its transformation written to 6
significant digits (``<Points ... mtrx="0.979546 ... 13.8152 ...">``), and on reopen that matrix
overrides the feature's own, exactly saved, Placement: a registered scan comes back up to
~4e-5 mm and 1e-6 rad off the pose it was measured in (and its display touched). So before a
save every AsBuilt display (the ``Display`` of a scan or deviation map) keeps its exact
Placement as text (``ExactPlacement``, 17 digits), and after a reopen a Placement that is the
6-digit rounding of it gets the exact value back.
"""
import json

import FreeCAD

PROP = "ExactPlacement"


def _displays(doc):
    out = []
    for o in doc.Objects:
        t = getattr(getattr(o, "Proxy", None), "Type", "")
        if t.startswith("AsBuilt::") and "Display" in o.PropertiesList:
            d = o.Display
            if d is not None and d.isDerivedFrom("Points::Feature"):
                out.append(d)
    return out


def _matrix(pl):
    m = pl.toMatrix()
    return [m.A11, m.A12, m.A13, m.A14, m.A21, m.A22, m.A23, m.A24, m.A31, m.A32, m.A33, m.A34]


def remember(doc):
    """Writes every AsBuilt display's Placement as exact text (before a save)."""
    for d in _displays(doc):
        text = json.dumps({"matrix": [repr(v) for v in _matrix(d.Placement)]})
        if PROP not in d.PropertiesList:
            d.addProperty("App::PropertyString", PROP, "Display",
                          "The Placement to 17 digits (FreeCAD 0.20 reopens a Points feature's to 6)")
            d.setEditorMode(PROP, 2)
            try:  # an output: keeping it does not touch the display
                d.setPropertyStatus(PROP, ["Output", "NoModify"])
            except Exception:
                pass
        if d.getPropertyByName(PROP) != text:
            setattr(d, PROP, text)


def restore(doc):
    """Puts the exact Placements back (after a reopen) where the reopened one is their rounding."""
    for d in _displays(doc):
        restore_display(d)


def restore_display(d):
    """:func:`restore` for one display (a scan's or map's ``onDocumentRestored`` calls it:
    after the point kernel has overridden the Placement)."""
    if d is None or PROP not in d.PropertiesList or not d.getPropertyByName(PROP):
        return
    try:
        exact = [float(v) for v in json.loads(d.getPropertyByName(PROP))["matrix"]]
    except (ValueError, KeyError, TypeError):
        return
    now = _matrix(d.Placement)
    if exact != now and all(abs(a - b) <= 1e-5 * max(1.0, abs(a)) for a, b in zip(exact, now)):
        was_touched = "Touched" in d.State
        d.Placement = FreeCAD.Placement(FreeCAD.Matrix(*exact, 0.0, 0.0, 0.0, 1.0))
        # The saved pose given back, not a change: the display stays up to date (it read as
        # Touched after every reopen of a registered scan, and its map with it).
        if not was_touched:
            d.purgeTouched()


class _Observer:
    def slotStartSaveDocument(self, doc, filename):
        try:
            remember(doc)
        except Exception as e:  # never in the way of a save
            FreeCAD.Console.PrintWarning(f"AsBuilt: exact placements not kept: {e}\n")


_observer = None


def install():
    global _observer
    if _observer is None:
        _observer = _Observer()
        FreeCAD.addDocumentObserver(_observer)


def restore_display_of(obj):
    """After a reopen, gives ``obj``'s display its exact Placement back; a failure is reported,
    never raised, so it cannot stop a document from opening."""
    from .base import report_error

    try:
        restore_display(obj.Display)
    except Exception as e:
        report_error(obj, f"exact placement not restored: {e}")
