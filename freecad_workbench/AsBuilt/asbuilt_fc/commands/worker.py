"""Runs a long call on a worker thread while the GUI stays live, with progress and Cancel.

The native calls release the GIL, so the Qt event loop keeps running; the progress dialog
reads ``asbuilt.Progress.fraction()`` and its Cancel button calls ``cancel()``, which makes the
call raise ``asbuilt.CancelledError`` at its next check.
"""
import threading

import FreeCADGui


def run_with_progress(title, fn, progress):
    """Calls ``fn()`` on a worker thread; returns its result or raises its exception."""
    from PySide import QtCore, QtGui

    result = {}

    def target():
        try:
            result["value"] = fn()
        except BaseException as e:  # re-raised on the GUI thread
            result["error"] = e

    thread = threading.Thread(target=target, name="AsBuilt worker", daemon=True)
    thread.start()
    dlg = QtGui.QProgressDialog(title, "Cancel", 0, 1000, FreeCADGui.getMainWindow())
    dlg.setWindowTitle("AsBuilt")
    dlg.setWindowModality(QtCore.Qt.WindowModal)
    dlg.setMinimumDuration(400)
    try:
        while thread.is_alive():
            thread.join(0.03)
            QtGui.QApplication.processEvents()
            if dlg.wasCanceled() and not progress.is_cancelled():
                progress.cancel()
            dlg.setValue(int(progress.fraction() * 999))
    finally:
        dlg.reset()
        dlg.close()
        dlg.deleteLater()
    if "error" in result:
        raise result["error"]
    return result["value"]


def show_error(title, err):
    """Report view plus a message box (the report view alone is easy to miss)."""
    import FreeCAD
    from PySide import QtGui

    FreeCAD.Console.PrintError(f"AsBuilt: {title}: {err}\n")
    QtGui.QMessageBox.critical(FreeCADGui.getMainWindow(), f"AsBuilt: {title}", str(err))


def record(line):
    """Records the script equivalent of a command in the console/macro without re-running it."""
    rec = getattr(FreeCADGui, "doCommandSkip", None)
    if rec is not None:
        try:
            rec(line)
        except Exception:
            pass
