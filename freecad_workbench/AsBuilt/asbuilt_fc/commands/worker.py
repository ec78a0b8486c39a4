"""Runs a long call on a worker thread while the GUI stays live, with progress and Cancel.

The native calls release the GIL, so the Qt event loop keeps running; the progress dialog
reads ``asbuilt.Progress.fraction()`` and its Cancel button calls ``cancel()``, which makes the
call raise ``asbuilt.CancelledError`` at its next check.
"""
import threading

import FreeCADGui
from asbuilt_fc import QT_TRANSLATE_NOOP, translate  # noqa: F401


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
    dlg = QtGui.QProgressDialog(title, translate("AsBuilt", "Cancel"), 0, 1000, FreeCADGui.getMainWindow())
    dlg.setWindowTitle(translate("AsBuilt", "AsBuilt"))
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


def _install_long_runner():
    """Recomputes of AsBuilt objects (a property edited in the property editor) measure on a
    worker thread with this progress dialog, as the commands do."""
    from asbuilt_fc.objects import base

    base.long_runner = run_with_progress


_install_long_runner()

#: The AsBuilt task panel shown last (FreeCAD does not give the Python object of its dialog).
_panel = None


def _is_open(panel):
    """True while ``panel``'s form is still in the task view (FreeCAD deletes it on close)."""
    form = getattr(panel, "form", None)
    if form is None:
        return False
    try:
        import shiboken2

        if not shiboken2.isValid(form):
            return False
    except ImportError:
        pass
    try:
        return form.parent() is not None
    except RuntimeError:  # deleted
        return False


def free_task_view(title):
    """Makes room for a command's task panel: an AsBuilt panel still open is closed as its
    Close/Cancel button would (its reject), another workbench's dialog is refused with a
    message. Returns True when the task view is free. Call it before the command changes
    anything, so a refused command changes nothing."""
    global _panel
    if not FreeCADGui.Control.activeDialog():
        _panel = None
        return True
    if _panel is not None and not _is_open(_panel):
        _panel = None  # closed since: the open dialog is not ours
    if _panel is not None:
        panel, _panel = _panel, None
        try:
            panel.reject()
        except Exception as e:  # a panel that fails to close still goes
            import FreeCAD

            FreeCAD.Console.PrintWarning(f"AsBuilt: closing the previous task panel: {e}\n")
        if FreeCADGui.Control.activeDialog():
            FreeCADGui.Control.closeDialog()
        if not FreeCADGui.Control.activeDialog():
            return True
    show_error(title, "another task dialog is open: finish it (OK or Cancel in the Tasks tab of the "
                      "combo view), then run this command again")
    return False


def fit_combo_view(panel):
    """Puts ``panel.form`` in a scroll area when it is wider than the combo view would be, so the
    task view gets a scroll bar instead of cutting off the right-hand side (counts, buttons)."""
    from PySide import QtCore, QtGui

    form = getattr(panel, "form", None)
    if form is None or isinstance(form, (list, tuple)) or getattr(panel, "_scroll_wrapped", False):
        return
    if form.minimumSizeHint().width() <= 240:
        return
    scroll = QtGui.QScrollArea()
    scroll.setWindowTitle(form.windowTitle())
    scroll.setWindowIcon(form.windowIcon())
    scroll.setWidgetResizable(True)
    scroll.setFrameShape(QtGui.QFrame.NoFrame)
    scroll.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarAsNeeded)
    scroll.setMinimumHeight(min(640, form.sizeHint().height() + 24))
    scroll.setWidget(form)
    panel.form_content = form
    panel.form = scroll
    panel._scroll_wrapped = True


def show_panel(panel, title="AsBuilt"):
    """Shows an AsBuilt task panel (closing the previous AsBuilt one).

    While the calling command's undo step is still open (it made changes), the panel is shown
    just after the command returns: ``Control.showDialog`` keeps the running command's
    transaction open until the dialog closes, so everything done later (the next command's
    map, sections) would join this command's undo step."""
    import FreeCAD
    from PySide import QtCore

    def show():
        global _panel
        if not free_task_view(title):
            return
        fit_combo_view(panel)
        FreeCADGui.Control.showDialog(panel)
        _panel = panel

    get = getattr(FreeCAD, "getActiveTransaction", None)
    if get is not None and get() is not None:
        QtCore.QTimer.singleShot(0, show)
    else:
        show()
    return panel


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
