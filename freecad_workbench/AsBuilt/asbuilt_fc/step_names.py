"""Objects read from STEP files named after the file, not after the program that wrote it.

OCCT-written STEP files (ours among them) carry the product name "Open CASCADE STEP translator
7.6 1", and FreeCAD's importer (``ImportGui.open``/``insert``, what File > Open and File >
Import call) names the objects after it. :func:`install` wraps those two functions so the
objects of a file that gives no better name are labelled with the file's name (``design``,
``design 2`` ...), and a new document opened from the file with it too.
"""
import os
import re

import FreeCAD

#: Labels that name the writer, not the part.
TRANSLATOR = re.compile(r"^\s*(Open CASCADE STEP translator|Open CASCADE|OCCT STEP)\b", re.IGNORECASE)


def rename(objs, filename):
    """Labels ``objs`` named after the translator with ``filename``'s name; returns how many."""
    stem = os.path.splitext(os.path.basename(str(filename)))[0] or "part"
    n = 0
    for o in objs:
        if TRANSLATOR.match(o.Label or ""):
            o.Label = stem
            n += 1
    return n


def check_read(objs, filename):
    """Tells the user when a STEP/IGES file gave nothing to work with (FreeCAD 0.20 reads some
    AP242 files as a null shape): no object, or only objects without faces."""
    shapes = [o.Shape for o in objs if hasattr(o, "Shape")]
    if any(not s.isNull() and (s.Faces or s.Edges) for s in shapes):
        return True
    msg = (f"{os.path.basename(str(filename))}: FreeCAD read no geometry from this file (a null shape: "
           f"FreeCAD 0.20 cannot read some AP242 files). Export it again as AP214 or AP203, or as BREP/IGES.")
    try:
        from asbuilt_fc.commands import worker

        worker.show_error("Open", msg)
    except Exception:
        FreeCAD.Console.PrintError(f"AsBuilt: {msg}\n")
    return False


def _is_cad(filename):
    return str(filename).lower().endswith((".step", ".stp", ".iges", ".igs"))


def install():
    """Wraps ``ImportGui.open``/``insert`` (and ``Import``'s) once; safe to call again."""
    for modname in ("ImportGui", "Import"):
        try:
            mod = __import__(modname)
        except ImportError:
            continue
        if getattr(mod, "_asbuilt_step_names", False):
            continue
        orig_open, orig_insert = getattr(mod, "open", None), getattr(mod, "insert", None)
        if orig_open is None or orig_insert is None:
            continue

        def _open(name, *args, _orig=orig_open, **kw):
            before = set(FreeCAD.listDocuments())
            r = _orig(name, *args, **kw)
            for key, doc in FreeCAD.listDocuments().items():
                if key not in before:
                    rename(doc.Objects, name)
                    if doc.Label.startswith("Unnamed"):
                        doc.Label = os.path.splitext(os.path.basename(str(name)))[0]
                    if _is_cad(name):
                        check_read(doc.Objects, name)
            return r

        def _insert(name, docname=None, *args, _orig=orig_insert, **kw):
            doc = FreeCAD.getDocument(docname) if docname else FreeCAD.ActiveDocument
            before = set(o.Name for o in doc.Objects) if doc is not None else set()
            r = _orig(name, docname, *args, **kw) if docname is not None else _orig(name, *args, **kw)
            if doc is not None:
                new = [o for o in doc.Objects if o.Name not in before]
                rename(new, name)
                if _is_cad(name):
                    check_read(new, name)
            return r

        mod.open, mod.insert = _open, _insert
        mod._asbuilt_step_names = True
