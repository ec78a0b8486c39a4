"""FreeCAD import hooks for point clouds (registered by Init.py with ``addImportType``).

``open(path)`` makes a new document, ``insert(path, docname)`` adds to an existing one; both
create an ``AsBuilt::Scan`` and its display, or for a multi-station file (E57, PTX) a group
with one scan per station (see :mod:`asbuilt_fc.objects.scan`). An error is
reported in the report view and raised; the document is left as it was.
"""
import os

import FreeCAD

from asbuilt_fc.objects.base import report_error

# FreeCAD calls open()/insert() by these names.
_builtin_open = open


def open(filename):  # noqa: A001 - the name FreeCAD calls
    """Creates a document named after the file and imports the scan into it."""
    name = os.path.splitext(os.path.basename(filename))[0] or "Scan"
    doc = FreeCAD.newDocument(_doc_name(name))
    _import(filename, doc)
    return doc


def insert(filename, docname):
    """Imports the scan into the document ``docname`` (created if missing)."""
    try:
        doc = FreeCAD.getDocument(docname)
    except NameError:
        doc = FreeCAD.newDocument(docname)
    FreeCAD.setActiveDocument(doc.Name)
    return _import(filename, doc)


def _import(filename, doc):
    from asbuilt_fc.objects.scan import import_scan

    try:
        return import_scan(filename, doc)
    except Exception as e:
        report_error(os.path.basename(filename), e)
        raise


def _doc_name(name):
    keep = "".join(c if c.isalnum() else "_" for c in name)
    return keep if keep and not keep[0].isdigit() else "Scan_" + keep
