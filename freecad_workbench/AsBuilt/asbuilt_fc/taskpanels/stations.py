"""Join stations task panel: what a join did, shown after every run (joined or failed).

The verdict (joined from the targets or the placements, or failed and why: nothing changed),
per station its points, the sphere targets found and the candidates it did not take, the
candidates themselves with their centre (document frame, mm), inlier count and the reason the
core gives (``rejected_spheres``: "part of a larger surface", "a solid, not a sphere's
surface", ...), and per pair the shared targets, ICP figures and the residual after the
adjustment. The document is not changed by the panel; Close closes it.
"""
import html

import FreeCAD

from asbuilt_fc import QT_TRANSLATE_NOOP, translate
from asbuilt_fc.objects import stations as st_obj

__title__ = QT_TRANSLATE_NOOP("AsBuilt", "Join stations")

#: Headline colours.
OK_COLOUR, FAIL_COLOUR = "#2a9d3a", "#c62828"


def _mm(v, digits=4):
    return "–" if v is None else f"{v:.{digits}f}"


def headline(result, reason_text=str):
    """The verdict line: joined (from what, pairs, residuals) or failed (the reason in the
    GUI's words, ``reason_text``), as HTML."""
    if result["success"]:
        used = [e for e in result["edges"] if e["used"]]
        worst = max((e["residual_mm"] for e in used if e.get("residual_mm") is not None), default=0.0)
        worst_deg = max((e["residual_deg"] for e in used if e.get("residual_deg") is not None), default=0.0)
        tr = [t["residual"] for t in result.get("targets", [])]
        targets = (f", {len(tr)} target views (largest residual {max(tr):.4f} mm)" if tr else "")
        return (f"<b style='font-size:15px;color:{OK_COLOUR}'>JOINED</b> from the {result['started_from']}: "
                f"{len(used)} pair{'s' if len(used) != 1 else ''} used, largest pair residual {worst:.4f} mm / "
                f"{worst_deg:.4f}°{targets}")
    reason = html.escape(reason_text(result["verdict"].get("reason", "")), quote=False)
    return (f"<b style='font-size:15px;color:{FAIL_COLOUR}'>FAILED</b>: {reason}<br>Nothing was changed: the "
            "scans stay where they were.")


def station_rows(result, labels):
    """``(scan, points, targets found, candidates not taken, start)`` per station."""
    return [(label, int(st["points"]), len(st["spheres"]), len(st.get("rejected_spheres") or []), str(st["start"]))
            for label, st in zip(labels, result["stations"])]


def pair_rows(result, labels):
    """``(pair, shared targets, their worst fit mm, ICP RMS mm, overlap %, residual mm / deg,
    used, note)`` per pair."""
    rows = []
    for e in result["edges"]:
        icp = e.get("icp") or {}
        tr = e.get("target_residuals") or []
        rows.append((f"{labels[e['from']]} ← {labels[e['to']]}", str(len(tr)), _mm(max(tr) if tr else None),
                     _mm(icp.get("rms")), "–" if not icp else f"{100 * icp['overlap']:.1f}",
                     "–" if e.get("residual_mm") is None else f"{e['residual_mm']:.4f} / {e['residual_deg']:.4f}",
                     "yes" if e["used"] else "no",
                     e.get("note") or ""))
    return rows


def rejected_text(label, centre, points, why):
    """One candidate as the panel lists it."""
    return f"{label}: {points} points at ({', '.join(f'{v:.2f}' for v in centre)}) mm: {why}"


class TaskJoinStations:
    """The result of a Join stations run (``Gui.Control.showDialog(TaskJoinStations(r, scans))``)."""

    def __init__(self, result, scans, target_radius=None, reason_text=str):
        from PySide import QtCore, QtGui

        self.result = result
        labels = [s.Label for s in scans]
        w = QtGui.QWidget()
        w.setWindowTitle(translate("AsBuilt", __title__))
        lay = QtGui.QVBoxLayout(w)
        self.verdict = QtGui.QLabel(headline(result, reason_text))
        self.verdict.setObjectName("AsBuiltJoinVerdict")
        self.verdict.setWordWrap(True)
        lay.addWidget(self.verdict)
        lay.addWidget(self._heading("Stations"))
        self.stations = self._table("AsBuiltJoinStations", ["Scan", "Points", "Targets found",
                                                            "Candidates not taken", "Start"],
                                    station_rows(result, labels))
        lay.addWidget(self.stations)
        lay.addWidget(self._heading("Sphere candidates not taken for targets"))
        rows = st_obj.rejected_rows(result, labels)
        if target_radius:
            note = (f"Searched for spheres of radius {target_radius:g} mm. " +
                    (f"{len(rows)} candidate{'s' if len(rows) != 1 else ''} turned down (at most 10 per station, "
                     "those with the most points), with the reason:" if rows else
                     "No candidate was turned down."))
        else:
            note = "No sphere targets searched (radius 0): the scans started from their placements."
        self.rejected_note = QtGui.QLabel(note)
        self.rejected_note.setObjectName("AsBuiltJoinRejectedNote")
        self.rejected_note.setWordWrap(True)
        lay.addWidget(self.rejected_note)
        # A list that wraps (the reasons are long; the combo view is narrow): one line per candidate.
        self.rejected = QtGui.QListWidget()
        self.rejected.setObjectName("AsBuiltJoinRejected")
        self.rejected.setWordWrap(True)
        self.rejected.setUniformItemSizes(False)
        self.rejected.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarAlwaysOff)
        self.rejected.setResizeMode(QtGui.QListView.Adjust)
        for label, c, n, why in rows:
            self.rejected.addItem(rejected_text(label, c, n, why))
        self.rejected.setToolTip(translate("AsBuilt", "Where each candidate is (document coordinates, mm) and why it is not a sphere "
                                 "target of the radius given: a wrong radius shows as many candidates turned down"))
        self.rejected.setMinimumHeight(min(40 + 40 * len(rows), 240) if rows else 30)
        lay.addWidget(self.rejected)
        lay.addWidget(self._heading("Pairs"))
        self.pairs = self._table("AsBuiltJoinPairs", ["Pair", "Shared targets", "Target fit max (mm)", "ICP RMS (mm)",
                                                      "Overlap %", "Residual (mm / °)", "Used", "Note"],
                                 pair_rows(result, labels))
        self.pairs.setToolTip(translate("AsBuilt", "Per pair of stations: the targets both see and how well one rigid motion fits them "
                              "(a fit of millimetres for targets of a known layout is a wrong match), the ICP on "
                              "their overlap, and the pair's residual after the adjustment"))
        lay.addWidget(self.pairs)
        lay.addStretch(1)
        self.form = w

    @staticmethod
    def _heading(text):
        from PySide import QtGui

        label = QtGui.QLabel(f"<b>{html.escape(text)}</b>")
        label.setWordWrap(True)  # never wider than the combo view
        return label

    @staticmethod
    def _table(name, columns, rows):
        from PySide import QtGui

        t = QtGui.QTableWidget(len(rows), len(columns))
        t.setObjectName(name)
        t.setHorizontalHeaderLabels(columns)
        t.setEditTriggers(QtGui.QAbstractItemView.NoEditTriggers)
        t.setSelectionBehavior(QtGui.QAbstractItemView.SelectRows)
        for i, row in enumerate(rows):
            for j, text in enumerate(row):
                item = QtGui.QTableWidgetItem(str(text))
                if len(str(text)) > 30:
                    item.setToolTip(str(text))
                t.setItem(i, j, item)
        t.resizeColumnsToContents()
        t.setMinimumHeight(min(60 + 24 * len(rows), 220))
        return t

    # A report, not an edit: the user's commands (Undo included) stay available while it shows.
    def isAllowedAlterDocument(self):
        return True

    def isAllowedAlterView(self):
        return True

    def isAllowedAlterSelection(self):
        return True

    def getStandardButtons(self):
        from PySide import QtGui

        return int(QtGui.QDialogButtonBox.Close)

    def reject(self):
        import FreeCADGui

        FreeCADGui.Control.closeDialog()
        return True

    def accept(self):
        return self.reject()


def log_result(result, labels):
    """The join's rejected candidates in the report view, one line per station that has any."""
    for label, st in zip(labels, result["stations"]):
        rej = st.get("rejected_spheres") or []
        if rej:
            why = "; ".join(f"{x['points']} points: {x['reason']}" for x in rej[:3])
            FreeCAD.Console.PrintMessage(f"AsBuilt: {label}: {len(st['spheres'])} targets, {len(rej)} candidates "
                                         f"not taken ({why}{'; …' if len(rej) > 3 else ''})\n")
