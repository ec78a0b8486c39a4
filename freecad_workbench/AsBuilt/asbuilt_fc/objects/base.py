"""Common proxy behaviour: persistence of the type string and property migration."""
import FreeCAD


class BaseProxy:
    """Proxy base: holds only the ``Type`` string; everything else lives in typed properties.

    FreeCAD 0.20 saves proxies through ``__getstate__``/``__setstate__`` (0.21+ prefers
    ``dumps``/``loads``), so both names are defined.
    """

    Type = "AsBuilt::Base"

    def __init__(self, obj):
        obj.Proxy = self
        self.ensure_properties(obj)

    def properties(self):
        """List of ``(type, name, group, doc, default)``; ``default`` None leaves FreeCAD's."""
        return []

    def ensure_properties(self, obj):
        """Adds the properties that are missing (new objects, and old files: migration)."""
        for typ, name, group, doc, default in self.properties():
            if name not in obj.PropertiesList:
                obj.addProperty(typ, name, group, doc)
                if default is not None:
                    setattr(obj, name, default)

    def onDocumentRestored(self, obj):
        self.ensure_properties(obj)

    def __getstate__(self):
        return {"Type": self.Type}

    def __setstate__(self, state):
        if isinstance(state, dict) and state.get("Type"):
            self.Type = state["Type"]

    dumps = __getstate__
    loads = __setstate__


#: How a long computation inside a proxy's ``execute`` runs (``runner(title, fn, progress)``
#: returns ``fn()``): with the GUI up, :mod:`asbuilt_fc.commands.worker` sets it to a worker
#: thread with a progress dialog and Cancel, so a recompute after a property edit does not
#: freeze the window; headless (None) ``fn`` runs in place.
long_runner = None


def run_long(title, fn, progress=None):
    """Runs ``fn()`` (a computation that touches no document) through :data:`long_runner`
    when it is set and this is the GUI thread; in place otherwise (or without the
    ``asbuilt.Progress`` the runner's Cancel needs). Returns its result or raises its
    exception."""
    import threading

    runner = long_runner
    if runner is None or progress is None or threading.current_thread() is not threading.main_thread():
        return fn()
    return runner(title, fn, progress)


def report_error(obj, err):
    """Prints ``AsBuilt: <label>: <err>`` to the report view."""
    label = getattr(obj, "Label", str(obj))
    FreeCAD.Console.PrintError(f"AsBuilt: {label}: {err}\n")


class transaction:
    """``with transaction(doc, "AsBuilt: verb"):`` one undo step; aborted on any exception.

    Nested use (a transaction already open on ``doc`` by a caller) joins the outer one.
    FreeCAD opens a transaction lazily (``HasPendingTransaction`` stays False until the first
    change), so the ones opened here are also tracked by document: an inner ``openTransaction``
    would otherwise rename the outer one and commit it early.
    """

    _open = set()  # names of documents with a transaction opened by this class

    def __init__(self, doc, name):
        self.doc = doc
        self.name = name
        self.own = False

    def __enter__(self):
        key = self.doc.Name
        if key not in transaction._open and not self.doc.HasPendingTransaction:
            self.doc.openTransaction(self.name)
            transaction._open.add(key)
            self.own = True
        return self

    def __exit__(self, typ, value, tb):
        if self.own:
            transaction._open.discard(self.doc.Name)
            pending = self.doc.HasPendingTransaction
            if typ is None:
                self.doc.commitTransaction()
            else:
                self.doc.abortTransaction()
            if not pending:
                # Nothing changed: the document never opened it, so commit/abort above left
                # the application's active transaction set, and the next change anywhere
                # would be recorded under this name. Close it (inside a GUI command FreeCAD
                # ignores a non-abort close; the command closes it when it returns).
                close_active(self.name, abort=typ is not None)
        return False


def close_active(name, abort=False):
    """Closes the application's active transaction if it is ``name`` (FreeCAD >= 0.19)."""
    get = getattr(FreeCAD, "getActiveTransaction", None)
    close = getattr(FreeCAD, "closeActiveTransaction", None)
    if get is None or close is None:
        return
    active = get()
    if active and active[0] == name:
        close(abort)
