"""Issue 19 in the real FreeCAD GUI under Xvfb: each test runs one case of issue19_macro.py
(toolbar commands, task-panel buttons, file dialogs answered by a timer, Undo/Redo) and checks
what the user sees."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
WB = REPO / "freecad_workbench" / "AsBuilt"
# ASBUILT_TEST_WB: run the cases against another copy of the workbench (e.g. an older commit,
# to see a test fail before its fix); FreeCAD then gets a HOME of its own, so the workbench
# linked into the user Mod folder is not the one loaded.
WB_OVERRIDE = os.environ.get("ASBUILT_TEST_WB")
DATA = REPO.parent / "shared" / "data" / "real"


def run_case(case, tmp_path, timeout=240, extra_env=None):
    if not (shutil.which("freecad") and shutil.which("xvfb-run")):
        pytest.skip("freecad or xvfb-run not installed")
    wb = Path(WB_OVERRIDE) if WB_OVERRIDE else WB
    if not (wb / "asbuilt" / "_native.abi3.so").exists():
        pytest.skip("native module not built: run freecad_workbench/install.sh")
    out = tmp_path / "out"
    cwd = tmp_path / "cwd"  # FreeCAD's working directory: nothing may land here
    out.mkdir()
    cwd.mkdir()
    env = dict(os.environ)
    env.update(
        ASBUILT_GUI_OUT=str(out),
        ASBUILT_GUI_CASE=case,
        ASBUILT_GUI_WB=str(wb),
        ASBUILT_GUI_DATA=str(DATA),
        QTWEBENGINE_CHROMIUM_FLAGS="--no-sandbox",
        QT_QPA_PLATFORM="xcb",
        PYTHONPATH=str(wb),
    )
    if WB_OVERRIDE:
        (tmp_path / "home").mkdir(exist_ok=True)
        env["HOME"] = str(tmp_path / "home")
    env.update(extra_env or {})
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", "freecad", str(HERE / "issue19_macro.py")]
    # Its own session, so a run that times out takes FreeCAD and Xvfb down with it.
    proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out_text, err_text = proc.communicate(timeout=timeout)
        log, rc = out_text + err_text, proc.returncode
    except subprocess.TimeoutExpired:
        import signal

        os.killpg(proc.pid, signal.SIGKILL)
        out_text, err_text = proc.communicate()
        log, rc = f"timeout\n{out_text}\n{err_text}", None
    res_file = out / "result.json"
    assert res_file.exists(), f"the macro wrote no result (rc {rc}):\n{log[-4000:]}"
    res = json.loads(res_file.read_text())
    res["_rc"], res["_log"], res["_cwd"] = rc, log, cwd
    assert res["ok"], res.get("traceback", "") + log[-3000:]
    return res


def test_export_report_asks_for_folder(tmp_path):
    """Issue 19 item 2: Export report… opens a folder dialog and writes the report there;
    cancelled, it writes nothing (it used to write into ./False)."""
    res = run_case("export", tmp_path)
    assert res["deviations"] == 1 and res["export_buttons"] >= 1
    assert res["dialogs"] and len(res["dialogs"]) == 2, res["dialogs"]
    assert "report.html" in res["chosen_files"], res["chosen_files"]
    assert not res["cwd_false"] and res["cwd_new"] == []
    assert list(res["_cwd"].iterdir()) == []
    assert res["errors"] == [], res["errors"]


def test_undo_register_then_map(tmp_path):
    """Issue 19 item 3: Register to design leaves no transaction open; the deviation map made
    after it is its own undo step: Undo removes only the map (and its legend), a second Undo
    the registration; Redo gives both back."""
    res = run_case("undo", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    start, reg, mapped = s["start"], s["registered"], s["mapped"]
    assert reg["pose"] != start["pose"], "the registration did not move the scan"
    assert reg["undo"][:1] == ["AsBuilt: register to design"]
    # Nothing left open after the command: a later change must not join the registration.
    assert s["register_closed"]["active"] is None and not s["register_closed"]["pending"]
    new = sorted(set(mapped["names"]) - set(reg["names"]))
    assert len(new) == 2, new  # the Deviation and its display
    assert mapped["undo"][:2] == ["AsBuilt: deviation map", "AsBuilt: register to design"], mapped["undo"]
    assert mapped["legends"] == 1
    assert s["map_closed"]["active"] is None and not s["map_closed"]["pending"]
    u1 = s["undo1"]
    assert u1["names"] == reg["names"], "one Undo should remove the map's objects only"
    assert u1["pose"] == reg["pose"], "one Undo should keep the registration"
    assert u1["legends"] == 0, "the legend outlived its undone map"
    assert u1["redo"][:1] == ["AsBuilt: deviation map"]
    u2 = s["undo2"]
    assert u2["pose"] == start["pose"] and u2["names"] == start["names"]
    r1, r2 = s["redo1"], s["redo2"]
    assert r1["pose"] == reg["pose"] and r1["names"] == reg["names"]
    assert r2["names"] == mapped["names"] and r2["pose"] == reg["pose"]
    assert r2["legends"] == 1, "the legend should come back with its redone map"


def test_undo_other_commands(tmp_path):
    """Issue 19 item 3, the other commands: normals, rebuild, deviation map, Make sections, Clean
    (panel OK) and Join stations each one undo step; a cancelled (normals, Clean's Cancel) or
    failed (join) command leaves nothing open and adds no step; a later change joins none."""
    res = run_case("undo_others", tmp_path)
    s = res["steps"]
    for tag, st in s.items():
        assert st["active"] is None and not st["pending"], (tag, st)
    assert s["normals"]["undo"][:1] == ["AsBuilt: compute normals"]
    assert s["rebuild"]["undo"][:1] == ["AsBuilt: rebuild"]
    assert s["normals_cancelled"]["undo"] == s["rebuild"]["undo"]
    assert s["deviation"]["undo"][:1] == ["AsBuilt: deviation map"]
    assert s["sections"]["undo"][:1] == ["AsBuilt: sections"]
    assert s["clean_cancelled"]["undo"] == s["sections"]["undo"]
    assert s["clean_cancelled"]["names"] == s["sections"]["names"]
    assert s["clean"]["undo"][:1] == ["AsBuilt: clean"]
    assert s["join_failed"]["undo"] == s["station2"]["undo"], "a failed join is no step"
    assert s["join"]["undo"][:1] == ["AsBuilt: join stations"]
    # The box added by hand is no AsBuilt step.
    assert s["later_change"]["undo"] == s["join"]["undo"]
    # Undo one by one: join, the second station's import (set-up), clean, sections, map, rebuild,
    # normals; each takes back only its own command's objects.
    box = ["LaterBox"]
    assert s["undo1"]["undo"] == s["station2"]["undo"]
    for k, tag in enumerate(("station2", "clean", "sections", "deviation", "rebuild", "normals")):
        assert s[f"undo{k + 1}"]["names"] == sorted(s[tag]["names"] + box), (k + 1, tag)
    assert len(res["errors"]) == 1 and "join stations failed" in res["errors"][0]


def _colour_share(png, box, rgb, tol=40, step=2):
    """Share of the pixels in ``box`` (x0, y0, x1, y1 as fractions) within ``tol`` of ``rgb``."""
    import sys

    sys.path.insert(0, "/usr/lib/freecad-python3/lib")
    from PySide2 import QtGui

    img = QtGui.QImage(png)
    assert not img.isNull(), png
    w, h = img.width(), img.height()
    n = hit = 0
    for y in range(int(box[1] * h), int(box[3] * h), step):
        for x in range(int(box[0] * w), int(box[2] * w), step):
            c = img.pixelColor(x, y)
            n += 1
            if abs(c.red() - rgb[0]) <= tol and abs(c.green() - rgb[1]) <= tol and abs(c.blue() - rgb[2]) <= tol:
                hit += 1
    return hit / max(n, 1)


def test_legend_follows_maps(tmp_path):
    """Issue 19 item 5: the legend sits at the left, on a light panel, clear of the navigation
    cube (top right); one legend per visible map; a new map hides the previous map and its
    legend; hiding, deleting or undoing a map removes its legend; the design shows no selection
    green while its map is shown."""
    res = run_case("legend", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    first = s["first"]
    assert first["legends"] == 1 and len(first["visible"]) == 1
    # The worst points labelled in the 3D view with their deviation, as in the HTML report.
    worst = [w for w in first["worst"] if w["face"] >= 0]
    assert len(first["callouts"]) == 1 and len(first["callouts"][0]) == 5, first["callouts"]
    assert first["callouts"][0][0] == f"1: {worst[0]['distance']:+.3f} mm (Face{worst[0]['face'] + 1})"
    assert not first["design_selected"] and not first["design_selectable"]
    # The legend's red top box and its light panel are in the left quarter of the picture; the
    # top-right corner (navigation cube) holds no legend colours.
    png = first["png"]
    assert _colour_share(png, (0.0, 0.1, 0.25, 0.9), (225, 25, 25), 30) > 0.002
    assert _colour_share(png, (0.0, 0.1, 0.25, 0.9), (247, 247, 247), 6) > 0.05
    assert _colour_share(png, (0.75, 0.0, 1.0, 0.3), (225, 25, 25), 30) < 0.0005
    # A face row picked in the panel: a magenta outline, no selection green on the design.
    row = s["row_selected"]["png"]
    assert _colour_share(row, (0.25, 0.2, 0.8, 0.9), (255, 0, 255), 40) > 0.001
    # FreeCAD's shaded selection green (about 150, 250, 150: 65 % of this area with the design
    # selected and no map; measured) is nowhere.
    assert _colour_share(row, (0.25, 0.2, 0.8, 0.9), (150, 250, 150), 40) < 0.001
    second = s["second"]
    assert len(second["maps"]) == 2 and second["visible"] == [second["maps"][1]]
    assert second["displays_visible"] == [second["maps"][1]] and second["legends"] == 1
    assert not second["design_selected"] and not second["design_selectable"]
    assert s["second_hidden"]["legends"] == 0 and s["second_hidden"]["visible"] == []
    assert s["second_hidden"]["callouts"] == [] and s["all_undone"]["callouts"] == []
    assert s["second_hidden"]["design_selectable"], "no map shown: the design is selectable again"
    assert s["first_shown"]["legends"] == 1 and s["first_shown"]["visible"] == [second["maps"][0]]
    assert s["one_at_a_time"]["legends"] == 1 and len(s["one_at_a_time"]["visible"]) == 1
    assert s["first_deleted"]["legends"] == 0 and len(s["first_deleted"]["maps"]) == 1
    assert s["first_deleted"]["design_selectable"]
    assert s["delete_undone"]["legends"] == 1 and len(s["delete_undone"]["maps"]) == 2
    assert s["all_undone"]["legends"] == 0 and s["all_undone"]["maps"] == []


def test_tolerance_inputs_recompute(tmp_path):
    """Issue 19 item 6: the command asks for tolerance (+upper/-lower or symmetric), pass
    criterion and max distance before the map; the panel's fields (Update map) and the
    object's TolUpper/TolLower (touched, recompute) measure again, and the verdict text, the
    legend's range and the map colours follow."""
    res = run_case("tolerance", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    assert res["settings_dialogs"] == ["Deviation map settings"]
    made = s["made"]
    assert made["tol"] == [0.2, 0.05] and made["min_within"] == 95.0 and made["max_distance"] == 5.0
    band = [e for e in made["legend"] if e["color"] == [40, 200, 60]]
    assert band and abs(band[0]["lo"] + 0.05) < 1e-9 and abs(band[0]["hi"] - 0.2) < 1e-9
    assert "FAIL" in made["verdict"] and "+0.2/-0.05" in made["verdict"] and "95 %" in made["verdict"]
    assert any("+0.2/-0.05" in t for t in made["legend_texts"][0]), made["legend_texts"]
    up = s["panel_updated"]
    assert up["tol"] == [2.0, 2.0] and up["min_within"] == 90.0
    band = [e for e in up["legend"] if e["color"] == [40, 200, 60]]
    assert band and abs(band[0]["lo"] + 2.0) < 1e-9 and abs(band[0]["hi"] - 2.0) < 1e-9
    assert up["passed"] and "PASS" in up["verdict"] and "±2" in up["verdict"]
    assert up["green_share"] > made["green_share"] + 0.2, (made["green_share"], up["green_share"])
    assert len(up["legend_texts"]) == 1 and any("±2" in t for t in up["legend_texts"][0])
    assert "+2.000" in up["legend_texts"][0] and "-2.000" in up["legend_texts"][0]
    assert up["undo"][:2] == ["AsBuilt: deviation settings", "AsBuilt: deviation map"]
    assert s["property_set"]["touched"]
    rc = s["recomputed"]
    assert not rc["touched"] and rc["tol"] == [0.3, 0.3]
    band = [e for e in rc["legend"] if e["color"] == [40, 200, 60]]
    assert band and abs(band[0]["hi"] - 0.3) < 1e-9
    assert any("±0.3" in t for t in rc["legend_texts"][0]) and "±0.3" in rc["verdict"]
    assert made["green_share"] < rc["green_share"] < up["green_share"]
    assert rc["maps"] == 1
    # The panel's histogram: every measured point in one of its bins, redrawn over the new range.
    h0, h1 = s["histogram_made"], s["histogram_updated"]
    measured = 11982  # points with a face (the count the verdict gives)
    assert h0["pixmap"] and sum(h0["counts"]) == measured and sum(h1["counts"]) == measured
    assert h0["counts"] != h1["counts"]


def test_task_dialogs_groups_join_icons(tmp_path):
    """Issue 19 item 7: a command run while an AsBuilt panel is open replaces it (no "Active task
    dialog found", no duplicate map); a foreign dialog makes it refuse before changing anything;
    a group of station scans counts as its scans; one-scan commands (deviation map, refine pose)
    refuse several scans with a reason; Join stations' failure names a check box its dialog has (no `coarse` the GUI lacks);
    the deviation panel is no wider than the combo view; every command has its own icon."""
    res = run_case("dialogs", tmp_path)
    s = res["steps"]
    sm = s["second_map"]
    assert sm["errors"] == [] and sm["maps"] == 2 and sm["dialog"] and sm["panel_map"] == sm["last_map"]
    assert sm["legends"] == 1
    assert s["widths"]["panel_min"] <= s["widths"]["combo"], s["widths"]
    f = s["foreign"]
    assert f["maps"] == 2 and f["dialog"] and len(f["errors"]) == 1 and "another task dialog" in f["errors"][0]
    assert all(s["group_active"].values()), s["group_active"]
    g = s["group_one_scan"]
    assert g["maps"] == 2 and len(g["errors"]) == 2 and all("2 scans selected" in e for e in g["errors"]), g
    assert g["errors"][1].startswith("Refine pose")
    j = s["join"]
    assert j["checkboxes"] and any("coarse" in t for t in j["checkboxes"][0])
    assert len(j["errors"]) == 1 and "`coarse`" not in j["errors"][0], j["errors"]
    assert "targets missing" in j["errors"][0] and "Start from the geometry alone" in j["errors"][0]
    icons = [os.path.basename(p) for p in s["icons"].values()]
    assert len(set(icons)) == len(icons), s["icons"]
    assert s["metadata"] == {"name": "AsBuilt", "version": "0.1.0", "classes": ["AsBuiltWorkbench"], "icon": True}


def test_sections_plane_misses_part(tmp_path):
    """Issue 19 item 1 in the GUI: Make sections with the panel's defaults on a part shorter
    than 40 mm: FreeCAD stays alive and the panel says which planes missed."""
    res = run_case("sections", tmp_path)
    assert res["errors"] == [], res["errors"]
    assert res["defaults"] == {"Axis": "0, 0, 1", "First plane through": "0, 0, 0", "Step (mm)": "10", "Count": "5"}
    assert res["part_z"][1] - res["part_z"][0] < 40
    assert res["alive"] and res["groups"] == 1 and res["undo"][:1] == ["AsBuilt: sections"]
    assert "miss" in res["status"] and "0, 0, 40" in res["status"], res["status"]
    assert res["section_threads"] == ["AsBuilt worker"], "the cut ran on the GUI thread"


def test_task_panels_fit_combo_view(tmp_path):
    """Issue 19 item 7: the task panels (Clean scan, Deviation map, Register to design, Rebuild
    as-built, Pick point pairs) are no wider than the combo view: what does not fit scrolls."""
    res = run_case("widths", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    for cmd in ("AsBuilt_Clean", "AsBuilt_Deviation", "AsBuilt_RegisterDesign", "AsBuilt_RebuildAsBuilt",
                "AsBuilt_PickPairs"):
        st = s[cmd]
        assert st["open"], cmd
        assert st["form_min"] <= s["combo_start"] and st["combo"] == s["combo_start"], (cmd, st, s["combo_start"])


def test_step_parts_named_after_file(tmp_path):
    """Issue 19 item 7: File > Open and File > Import of an OCCT-written STEP (dialogs answered)
    name the part after the file ("design"), not "Open CASCADE STEP translator 7.6 1"."""
    res = run_case("step_names", tmp_path)
    assert res["dialogs"][:2] == ["Open document", "Import file"], res["dialogs"]
    assert res["opened"] == [["design"]] and res["opened_doc"] == ["design"]
    assert res["imported"] == ["design"]
    # bug29241.stp (AP242) FreeCAD 0.20 reads as a null shape: said, not silently empty.
    if "null_errors" in res:
        assert len(res["null_errors"]) == 1 and "no geometry" in res["null_errors"][0], res["null_errors"]


def _check_session(res, steps, undo_names, tol):
    """What every whole-session run must show: no error, each undo the document as it was
    before its command (objects, scan poses, visibility, maps and their tolerance, legends,
    models), redo all, the reopened document as saved (poses to the last digit, maps, models,
    the legend) with nothing measured again by a recompute, and the GUI never still for 1 s
    (save, FreeCAD's own zip of the full-precision files, aside)."""
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    assert res["order"] == steps, res["order"]
    assert s[steps[-1]]["undo"] == [f"AsBuilt: {n}" for n in reversed(undo_names)], s[steps[-1]]["undo"]
    for tag in steps + ["redone", "reopened"]:
        assert s[tag]["active"] is None, (tag, s[tag]["active"])
    for k in range(1, len(steps)):
        now, was = s[f"undo{k}"], s[steps[-1 - k]]
        for key in ("names", "poses", "maps", "map_tol", "legends", "visible", "models"):
            assert now[key] == was[key], (k, steps[-1 - k], key, now[key], was[key])
    red, last = s["redone"], s[steps[-1]]
    for key in ("names", "poses", "maps", "map_tol", "legends", "visible", "models"):
        assert red[key] == last[key], key
    back = s["reopened"]
    for key in ("names", "maps", "map_tol", "models"):
        assert back[key] == red[key], key
    # FreeCAD 0.20 alone reopens a Points display's Placement rounded to 6 digits (~2e-5 here).
    assert back["poses"].keys() == red["poses"].keys()
    worst = max(abs(a - b) for k in red["poses"] for a, b in zip(red["poses"][k], back["poses"][k]))
    assert worst < 1e-12, f"a pose changed by {worst} over save and reopen"
    assert back["legends"] == 1 and any(f"±{tol:g}" in t for t in back["legend_texts"][0]), back["legend_texts"]
    rc = s["reopen_recompute"]
    assert rc["inspects"] == 0 and rc["invalid"] == [] and rc["touched"] == [], rc
    assert s["reopen_s"] < 20
    # Rebuild as-built: the faces the scan covers preselected, the others kept from the design.
    op = s["rebuild_open"]
    assert op["faces"] and "preselected in Faces" in op["coverage"] and "left out" in op["coverage"], op
    assert "FAITHFUL: valid" in s["rebuild_run"]["verdict"] and "NOT FAITHFUL" not in s["rebuild_run"]["verdict"]
    m = s["rebuilt_model"]
    assert m["models"] == 1 and m["valid"] and m["faithful"] and ", ".join(m["faces"]) == op["faces"], m
    assert any("kept from the design" in f for f in m["flagged"]), m["flagged"]
    # The model's fit-error colours show under no deviation legend (the design map is hidden by
    # Apply, and back with its Undo).
    assert s["rebuilt"]["legends"] == 0 and s["rebuilt"]["maps"] == s["sectioned"]["maps"]
    # The map of the scan against the model takes the tolerance set for the design map.
    mm = s["model_map"]
    assert mm["on_model"] and mm["tol"] == mm["design_map_tol"] == [tol, tol], mm
    assert f"±{tol:g} mm (as " in mm["status"] and mm["verdict"] == "pass", mm
    assert any(f"±{tol:g}" in t for t in s["model_mapped"]["legend_texts"][0])
    slow = {k: v for k, v in res["timings"].items() if v["stall"] >= 1.0 and k != "save"}
    assert not slow, f"the GUI stood still >= 1 s in {slow}"


def test_whole_session(tmp_path):
    """Issue 19, a whole session on the generated machined part through the GUI: open the
    design (File > Open), import the scan (its file dialog: four stations), join the stations
    (Join stations on their group, 8 mm sphere targets: every station within 0.1 mm of the true
    pose the file gives), clean (panel OK: the copy keeps its station's pose), register to the
    design, a deviation map with the tolerance entered before it, the tolerance changed in the
    panel (verdict and legend follow), the report exported (folder dialog), sections, Rebuild
    as-built (covered faces preselected; Run, Apply), Deviation map: scan vs model (at the
    design map's tolerance); undo step by step, each giving the document as it was before that
    command; redo all; save, reopen: the same objects, the scan's pose to the last digit, the
    maps and legend, nothing measured again. Screenshots of every step in the artefacts."""
    res = run_case("session", tmp_path, timeout=600)
    s = res["steps"]
    print("timings", res["timings"])
    assert res["dialogs"] == ["Open document", "Import scan", "Report folder"], res["dialogs"]
    assert len(s["imported_scans"]) == 4, s["imported_scans"]
    assert "JOINED" in s["join_verdict"] and "from the placements" in s["join_verdict"], s["join_verdict"]
    assert [len(r) for r in s["join_stations_table"]] == [5] * 4 and all(int(r[2]) >= 3 for r in s["join_stations_table"])
    assert all(v < 0.1 for v in s["join_moved_mm"].values()), s["join_moved_mm"]
    assert s["cleaned_points"][1] < s["cleaned_points"][0]
    assert s["clean_pose_change"] < 1e-9, s["clean_pose_change"]
    assert s["register_headline"], "no verdict in the Register to design panel"
    assert "±0.5" in s["verdict_after_update"] and s["tolerance_changed"]["map_tol"] == [[0.5, 0.5]]
    assert "report.html" in s["report_files"]
    steps = ["opened", "imported", "joined", "cleaned", "registered", "mapped", "tolerance_changed", "sectioned",
             "rebuilt", "model_mapped"]
    names = ["import scan", "join stations", "clean", "register to design", "deviation map", "deviation settings",
             "sections", "rebuild as-built", "deviation map"]
    _check_session(res, steps, names, 0.5)


def test_whole_session_pawn(tmp_path):
    """Issue 19, the whole session on the real pawn (PawnTargetv6.step, pawn_ring.ply, one
    station): open, import, the scan placed at its recorded pose (the ring alone cannot fix the
    pawn's turn: no Register to design), clean (the copy keeps the pose), map at ±0.1 mm FAIL
    (the ring is 0.2 mm proud), ±0.45 mm in the panel PASS, report, sections, Rebuild as-built
    (Face20 preselected, 45 faces kept from the design), map vs model at ±0.45 mm; undo each
    step, redo, save, reopen."""
    if not (DATA / "scanner_sim_pawn" / "pawn_ring.ply").exists():
        pytest.skip(f"real data not found under {DATA}")
    res = run_case("session_pawn", tmp_path, timeout=600)
    s = res["steps"]
    print("timings", res["timings"])
    assert s["clean_pose_change"] < 1e-9, s["clean_pose_change"]
    assert "FAIL" in s["verdict_made"] and "PASS" in s["verdict_after_update"], (s["verdict_made"], s["verdict_after_update"])
    assert s["rebuild_open"]["faces"] == "Face20" and "45 faces left out" in s["rebuild_open"]["coverage"]
    steps = ["opened", "placed", "cleaned", "mapped", "tolerance_changed", "sectioned", "rebuilt", "model_mapped"]
    names = ["import scan", "clean", "deviation map", "deviation settings", "sections", "rebuild as-built",
             "deviation map"]
    _check_session(res, steps, names, 0.45)


def test_min_measured_in_panel_and_property(tmp_path):
    """Issue 19, pass criterion on the measured share (core default 50 %: below it NO DATA):
    asked in the Deviation map dialog, in the panel and as the map's MinMeasured. Max distance
    0.1 mm measures 37 % of the generated scan: NO DATA at >= 50 % (the panel says why); 30 % in
    the panel and Update map: PASS; 40 % typed into the property editor, then Recompute: NO DATA,
    measured again on the worker thread, the panel following."""
    res = run_case("min_measured", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    made, up, ed, rc = s["made"], s["panel_updated"], s["edited"], s["recomputed"]
    assert made["min_measured"] == 50.0 and abs(made["measured_share"] - 0.373) < 0.01
    assert made["summary_verdict"] == "no_data" and "NO DATA" in made["verdict"] and "≥ 50 %" in made["verdict"]
    assert any("NO DATA" in t for t in made["legend_texts"][0])
    assert up["min_measured"] == 30.0 and up["summary_verdict"] == "pass" and up["passed"] and "PASS" in up["verdict"]
    assert up["undo"][:2] == ["AsBuilt: deviation settings", "AsBuilt: deviation map"]
    assert any("PASS" in t for t in up["legend_texts"][0])
    assert ed["min_measured"] == 40.0 and ed["touched"] and ed["summary_verdict"] == "pass"
    assert not rc["touched"] and rc["summary_verdict"] == "no_data" and not rc["passed"]
    assert "NO DATA" in rc["verdict"] and rc["panel_measured"] == 40.0
    assert rc["threads"] == ["AsBuilt worker"], rc["threads"]
    assert rc["maps"] == 1


def test_property_edit_recomputes_off_gui_thread_pawn(tmp_path):
    """Issue 19, a property-editor edit of a map's tolerance on the real pawn (204 k points):
    TolUpper/TolLower/MinWithin typed into the property editor, Recompute: the map is measured
    again on the worker thread, with the progress dialog, and the GUI never stands still for a
    second (it froze for the whole measurement before); the verdict goes FAIL -> PASS."""
    if not (DATA / "scanner_sim_pawn" / "pawn_ring.ply").exists():
        pytest.skip(f"real data not found under {DATA}")
    res = run_case("recompute_pawn", tmp_path)
    s = res["steps"]
    print("made", s["made"]["s"], s["made"]["stall"], "recomputed", s["recomputed"]["s"], s["recomputed"]["stall"])
    assert res["errors"] == [], res["errors"]
    assert not s["made"]["passed"] and "FAIL" in s["made"]["verdict"]
    assert s["edited"]["touched"] and s["edited"]["tol"] == [0.45, 0.45]
    rc = s["recomputed"]
    assert rc["threads"] == ["AsBuilt worker"], rc["threads"]
    assert not rc["touched"] and rc["passed"] and "PASS" in rc["verdict"] and "±0.45" in rc["verdict"]
    assert any("±0.45" in t for t in rc["legend_texts"][0])
    assert rc["stall"] < 1.0, rc


def test_join_shows_rejected_spheres(tmp_path):
    """Issue 19, Join stations shows what each station's sphere search turned down, and why:
    the generated block's four stations with six 8 mm targets. Joined with a 7 mm radius the
    join fails (nothing changes) and its panel lists per station the candidates not taken,
    with centre, points and the core's reason ('part of a larger surface'); with 8 mm it joins,
    the panel lists the targets found per station, every pair's figures and no candidate
    turned down; the panel fits the combo view."""
    res = run_case("join_rejected", tmp_path)
    s = res["steps"]
    wrong, right = s["wrong_radius"], s["right_radius"]
    assert len(res["errors"]) == 1 and "join stations failed" in res["errors"][0], res["errors"]
    assert "FAILED" in wrong["verdict"] and "Nothing was changed" in wrong["verdict"]
    assert wrong["undo"] == [] and wrong["records"] == [None] * 4
    assert "radius 7 mm" in wrong["note"] and "turned down" in wrong["note"]
    per_station = [int(r[3]) for r in wrong["stations"]]
    assert len(wrong["rejected"]) == sum(per_station) and all(n > 0 for n in per_station), wrong["stations"]
    for label in s["labels"]:
        assert any(t.startswith(label + ":") for t in wrong["rejected"]), label
    assert all(" points at (" in t and "part of a larger surface" in t for t in wrong["rejected"]), wrong["rejected"][:3]
    assert "JOINED" in right["verdict"] and right["undo"] == ["AsBuilt: join stations"]
    assert [int(r[2]) for r in right["stations"]] == [6, 5, 6, 4], right["stations"]
    assert right["rejected"] == [] and "No candidate was turned down" in right["note"]
    assert len(right["pairs"]) == 6 and all(len(r) == 8 for r in right["pairs"])
    # Each pair's shared targets fit one rigid motion to the noise (sigma 0.05 mm; 0.011-0.016
    # measured): the panel shows it, a wrong match would read in millimetres.
    assert all(float(r[2]) < 0.05 for r in right["pairs"]), right["pairs"]
    assert all(r is not None and r["verdict"]["status"] == "success" and "rejected_spheres" in r for r in right["records"])
    for tag, w in s["widths"].items():
        assert w["form_min"] <= w["combo"], (tag, w)


def test_strings_ready_for_translation(tmp_path):
    """Issue 19, native: the workbench's strings are marked for lupdate (QT_TRANSLATE_NOOP in
    the command's context for menu texts and tooltips, "AsBuilt" for panel and dialog titles,
    "Workbench" for the menu). A translator holding exactly the extracted strings (rendered
    «text») retranslates every command's menu text and tooltip, the AsBuilt menu, the task
    panels' titles and the settings dialog's title, the panels' buttons, check boxes, group
    titles, form labels and table headers, the progress dialogs' texts and the message boxes'
    titles; without it everything reads as before. The
    workbench loads from the Mod folder at start-up (a name InitGui.py's class body used from
    its module scope used to stop it)."""
    res = run_case("translations", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    assert res["wb_from_mod"] or WB_OVERRIDE
    en, marked, removed = s["english"], s["marked"], s["removed"]
    expected = {"AsBuilt_ImportScan": "Import scan", "AsBuilt_Clean": "Clean scan", "AsBuilt_Normals": "Compute normals",
                "AsBuilt_JoinStations": "Join stations", "AsBuilt_RegisterDesign": "Register to design",
                "AsBuilt_PickPairs": "Pick point pairs", "AsBuilt_Register": "Refine pose",
                "AsBuilt_Deviation": "Deviation map", "AsBuilt_RebuildAsBuilt": "Rebuild as-built",
                "AsBuilt_Rebuild": "Rebuild design from NURBS"}
    assert {c: a[0] for c, a in en["actions"].items()} == expected
    assert removed["actions"] == en["actions"] and removed["menus"] == en["menus"]
    for cmd, text in expected.items():
        t, tip = marked["actions"][cmd]
        assert t == f"«{text}»", (cmd, t)
        body = en["actions"][cmd][1].split("</h3>", 1)[-1].split("<br>")[0]
        assert f"«{body}»" in tip, (cmd, tip)
    assert "«AsBuilt»" in marked["menus"] and "AsBuilt" in en["menus"]
    panels = {"AsBuilt_Deviation": "Deviation map", "AsBuilt_Clean": "Clean scan",
              "AsBuilt_RegisterDesign": "Register to design", "AsBuilt_RebuildAsBuilt": "Rebuild as-built",
              "AsBuilt_PickPairs": "Pick point pairs"}
    assert en["panels"] == panels
    assert marked["panels"] == {c: f"«{t}»" for c, t in panels.items()}
    assert en["dialogs"] == ["Deviation map settings"] and marked["dialogs"] == ["«Deviation map settings»"]
    assert ["AsBuilt", "Join stations"] in res["pairs"]
    # The panels' own texts (buttons, check boxes, group titles, form labels, table headers), the
    # progress dialogs' texts and the message boxes' titles follow the translator too.
    for cmd, texts in s["english_texts"].items():
        assert texts, cmd
        marked_texts = s["marked_texts"][cmd]
        assert len(marked_texts) == len(texts), cmd
        unmarked = [t for t in marked_texts if not t.startswith("«")]
        assert unmarked == [], (cmd, unmarked)
    assert "Label points" in s["english_texts"]["AsBuilt_Deviation"]
    assert "«Label points»" in s["marked_texts"]["AsBuilt_Deviation"]
    assert s["english_progress"] and len(s["marked_progress"]) == len(s["english_progress"])
    assert all(t.startswith("«") and not t.startswith("««") for t in s["marked_progress"]), s["marked_progress"]
    assert "Measuring scan against Design" in s["english_progress"]
    assert "«Measuring scan against Design»" in s["marked_progress"]
    assert [e.split(":")[0] for e in s["english_errors"]] == ["Sections"]
    assert [e.split(":")[0] for e in s["marked_errors"]] == ["«Sections»"]


def test_register_station_group(tmp_path):
    """Issue 19 item 7: with the four stations of a scan selected (as their group), Register to
    design moves every one of them by the same rigid motion, onto the true pose, in one undo
    step (it used to move the first only, silently)."""
    res = run_case("register_group", tmp_path)
    assert res["errors"] == [], res["errors"]
    assert res["stations"] == 4 and res["active"]
    assert all(res["moved"]), res["moved"]
    assert res["same_motion"] < 1e-9
    # 0.155 mm measured (the generated part is deformed, the fit is to the design)
    assert res["translation_error_mm"] < 0.3, res["translation_error_mm"]
    assert res["undo"] == ["AsBuilt: register to design"]


def test_pawn_tolerance_sections_undo(tmp_path):
    """Issue 19 on the real pawn (PawnTargetv6.step, pawn_ring.ply): a deviation map at ±0.1 mm
    / 95 % fails (the ring is 0.2 mm proud), at ±0.45 mm / 90 % in the panel it passes, the
    legend follows; sections with the panel's defaults say what they cut; three undos give the
    document back as it was, without legend."""
    scan = DATA / "scanner_sim_pawn" / "pawn_ring.ply"
    if not scan.exists():
        pytest.skip(f"real data not found under {DATA}")
    res = run_case("pawn", tmp_path, timeout=400)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    assert "FAIL" in s["made"]["verdict"] and not s["made"]["passed"]
    assert any("±0.1" in t for t in s["made"]["legend_texts"][0])
    assert "PASS" in s["updated"]["verdict"] and s["updated"]["passed"], s["updated"]["verdict"]
    assert any("±0.45" in t for t in s["updated"]["legend_texts"][0])
    # The ring covers the base only: of the planes at z = 0..40 mm most see no scan point.
    assert s["sections"]["status"].startswith("5 sections made.") and "no scan points" in s["sections"]["status"], \
        s["sections"]["status"]
    assert s["sections"]["undo"][:3] == ["AsBuilt: sections", "AsBuilt: deviation settings", "AsBuilt: deviation map"]
    u = s["undone"]
    assert u["names"] == u["start"] and u["legends"] == 0 and u["scan_visible"]


def test_real_step_files_panel_defaults(tmp_path):
    """Issue 19, done-when: no crash with any panel default on any of the real STEP files. For
    each file in data/real/step a scan sampled from its own surface, the Deviation map command
    with the dialog's defaults and Make sections with the panel's: FreeCAD lives, no error, the
    panel says what the planes did (two files used to fail with "Line through identic points":
    a zero-length deviation whisker)."""
    if not (DATA / "step").is_dir():
        pytest.skip(f"real data not found under {DATA}")
    res = run_case("real_steps", tmp_path, timeout=500)
    assert res["alive"]
    files = res["files"]
    assert len(files) >= 9, sorted(files)
    for name, rec in files.items():
        if rec.get("null"):
            continue  # FreeCAD 0.20 reads it as a null shape (DESIGN.md): nothing to map
        assert rec["maps"] == 1 and rec["errors"] == [], (name, rec)
        assert rec["sections"] and ("made" in rec["sections"] or "miss the part" in rec["sections"]), (name, rec)


def test_preferences_page(tmp_path):
    """Issue 19, native: Edit > Preferences > AsBuilt (the real dialog, answered by a timer)
    sets the defaults of the next Import scan (points displayed at most, point size) and of the
    Deviation map dialog (tolerance +upper/-lower, pass criterion, max distance). FreeCAD runs
    with a HOME of its own: the user's preferences are not touched."""
    (tmp_path / "home").mkdir(exist_ok=True)
    res = run_case("preferences", tmp_path, extra_env={"HOME": str(tmp_path / "home")})
    assert res["errors"] == [], res["errors"]
    assert {"ToleranceUpper", "ToleranceLower", "MinWithin", "MinMeasured", "MaxDistance", "DisplayLimit",
            "PointSize", "ScaleKind"} <= set(res["pref_widgets"]), res["pref_widgets"]
    # The file's four stations share the 5000 displayed points in proportion to their sizes.
    shown = [d[1] for d in res["displayed"]]
    assert len(shown) == 4 and 4990 <= sum(shown) <= 5000, res["displayed"]
    assert all(size == 4.0 for _, _, size in res["displayed"]), res["displayed"]
    assert res["map"] == [0.25, 0.15, 90.0, 4.0, 60.0], res["map"]


def test_a_map_that_measured_nothing_says_no_data(tmp_path):
    """Issue 26 item 2 through the GUI: a scan 1 m off its design, mapped at ±1000 mm, used to
    say PASS; the panel and the legend say NO DATA (grey) and Passed is false."""
    res = run_case("nodata", tmp_path)
    assert res["errors"] == [], res["errors"]  # the panel's figures were None.__format__ on no data
    r = res["nodata"]
    assert r["summary_verdict"] == "no_data" and not r["passed"], r
    assert "NO DATA" in (r["verdict"] or "") and "PASS" not in r["verdict"], r["verdict"]
    assert any("NO DATA" in t for texts in r["legend_texts"] for t in texts), r["legend_texts"]


def test_rebuild_pawn_coverage_no_freeze(tmp_path):
    """Issue 19 item 4 on the real pawn (46 faces, the scan covers Face20): Rebuild as-built
    opens with the covered faces preselected and says how many are left out; Run, Apply and
    Deviation map: scan vs model each keep the GUI live (a 50 ms heartbeat timer never stops for
    1 s); the model is valid; undo/redo each step; save and reopen in under a second with
    nothing recomputed (the model, its validity and the map's legend come back)."""
    res = run_case("rebuild_pawn", tmp_path, timeout=900)
    s = res["steps"]
    stalls = {k: round(v["stall"], 2) for k, v in s.items()}
    times = {k: round(v["s"], 2) for k, v in s.items()}
    print("times", times, "stalls", stalls)
    assert s["open"]["faces"] == "Face20", s["open"]["faces"]
    assert s["open"]["coverage"] and "45" in s["open"]["coverage"] and "left out" in s["open"]["coverage"]
    c = s["run_cancelled"]
    assert c.get("at") and c["verdict"] == "Cancelled: nothing was changed." and c["names"] == s["open"]["names"], c
    assert s["run"]["verdict"] and "FAITHFUL: valid" in s["run"]["verdict"] \
        and "NOT FAITHFUL" not in s["run"]["verdict"], s["run"]["verdict"]
    assert s["apply"]["models"] == 1 and s["apply"]["valid"], s["apply"]
    assert s["apply"]["undo"][:1] == ["AsBuilt: rebuild as-built"]
    assert s["map"]["maps"] == 1 and s["map"]["on_model"] and s["map"]["legends"], s["map"]
    assert s["map"]["undo"][:2] == ["AsBuilt: deviation map", "AsBuilt: rebuild as-built"]
    assert s["undo_map"]["names"] == s["apply"]["names"] and s["undo_map"]["legends"] == 0
    assert s["undo_model"]["names"] == s["open"]["names"]
    assert s["redo_map"]["names"] == s["map"]["names"] and s["redo_map"]["legends"] == 1
    r = s["reopen"]
    assert r["names"] == r["saved"] and r["models"] == 1 and r["valid"] and r["heavy_touched"] == []
    assert r["legends"], "the map's legend should be back after reopening"
    assert res["errors"] == [], res["errors"]
    assert any("Face1: kept from the design" in f for f in s["apply"]["flagged"]), s["apply"]["flagged"]
    # Under the model and its map the design is not selection green (the map's in-tolerance
    # green): the command's selection is cleared by Apply.
    for tag in ("apply", "map"):
        assert _colour_share(s[tag]["png"], (0.25, 0.1, 0.8, 0.95), (150, 250, 150), 40) < 0.001, tag
    # Save is FreeCAD's own zip of the document (the scan's and the map's full-precision files:
    # 1.2 s here), the one step not measured against the second.
    slow = {k: v for k, v in stalls.items() if v >= 1.0 and k != "save"}
    assert not slow, f"the GUI stood still >= 1 s in {slow} (step times {times})"


def test_max_distance_auto_in_the_deviation_dialog(tmp_path):
    """Issue 20 item 1 in FreeCAD: "auto (from the data)" as the Deviation map's max distance
    (the spin box at 0): the no-data distance follows the part. The same scan at a fixed 0.1 mm
    is 37 % measured (NO DATA); auto measures the part's surface (91 % of the uncleaned scan: the
    rest are its sphere targets and outliers; the band -0.65..+0.50 mm for a deformation of up to
    0.5 mm and sigma 0.05 mm), the object keeps MaxDistance 0 with the band measured, and the
    panel says it."""
    res = run_case("max_distance_auto", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    fixed, auto = s["fixed"], s["auto"]
    assert abs(fixed["measured_share"] - 0.373) < 0.02 and "NO DATA" in fixed["verdict"], fixed
    assert auto["max_distance"] == 0.0 and auto["spin_text"] == "auto (from the data)", auto
    assert "from the data" in auto["band"] and "max distance auto:" in auto["verdict"], auto
    assert auto["measured_share"] >= 0.85 and "NO DATA" not in auto["verdict"], auto


def test_color_range_and_bands_in_dialog_and_panel(tmp_path):
    """Issue 19: colour range and bands asked up front (±1 mm, 3 bands a side beyond ±0.2) and
    changed in the panel (4 bands): the legend spans ±1 with that many bands, and the object
    keeps both."""
    res = run_case("color_range", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    made, up = s["made"], s["updated"]
    assert (made["range"], made["bands"]) == (1.0, 3) and (up["range"], up["bands"]) == (1.0, 4), (made, up)
    assert up["maps"] == made["maps"] == 1
    for st, bands in ((made, 3), (up, 4)):
        texts = " ".join(str(t) for t in st["legend_texts"])
        assert "+1.000" in texts and "-1.000" in texts, texts
        # The banded legend: the tolerance band, then `bands` bands a side out to the range.
        assert len(st["legend"]) >= 2 * bands + 1, (bands, st["legend"])
    assert len(up["legend"]) > len(made["legend"]), (made["legend"], up["legend"])


def test_reopen_after_undo_redo_untouched(tmp_path):
    """Issue 19: a map made, undone, redone, saved and reopened shows as up to date: no object
    Touched, and Refresh measures nothing. It used to come back with the registered scan's
    display Touched (with or without undo/redo): the exact Placement given back after the
    reopen touched it."""
    res = run_case("reopen_untouched", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    assert s["redone"]["undo"][:1] == ["AsBuilt: deviation map"], s["redone"]
    for tag in ("mapped", "plain_reopened", "redone", "saved", "reopened", "refreshed"):
        assert s[tag]["touched"] == [], (tag, s[tag]["states"])
    assert s["refreshed"]["inspects"] == 0, "a recompute after reopening measured again"


def test_label_points_on_map(tmp_path):
    """Issue 19, the deviation panel: user-picked call-outs. With "Label points" down, a real X
    click (xdotool) on the map labels the nearest scan point with its signed deviation (P1, P2),
    in the 3D scene and the panel's list, each label one undo step; Undo/Redo, Clear labels (one
    step, undone), save/reopen keep them right; with the button up a click labels nothing; the
    HTML report lists them."""
    if not shutil.which("xdotool"):
        pytest.skip("xdotool not installed (tests/bootstrap.sh installs it)")
    res = run_case("label_points", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    assert s["has_button"] and s["button_down"]
    assert s["not_labelling"]["labelled"] == [] and s["not_labelling"]["list"] == []
    t1, t2 = s["targets"]

    def text(k, t):
        return f"P{k}: {t['deviation']:+.3f} mm (Face{t['face']})"

    l1, l2 = s["label1"], s["label2"]
    assert l1["labelled"] == [t1["index"]], (l1, t1, res["steps"]["clicks"])
    assert l1["list"] == [text(1, t1)] and l1["scene"] == [[text(1, t1)]], l1
    assert l1["undo"][:1] == ["AsBuilt: label point"] and not l1["touched"]
    assert l1["selection"] == [], "the labelling click also selected"
    assert l2["labelled"] == [t1["index"], t2["index"]]
    assert l2["list"] == [text(1, t1), text(2, t2)] and l2["scene"] == [[text(1, t1), text(2, t2)]]
    assert l2["undo"][:2] == ["AsBuilt: label point"] * 2
    u = s["undo1"]
    assert u["labelled"] == [t1["index"]] and u["list"] == [text(1, t1)] and u["scene"] == [[text(1, t1)]], u
    assert u["redo"][:1] == ["AsBuilt: label point"]
    r = s["redo1"]
    assert r["list"] == l2["list"] and r["scene"] == l2["scene"]
    assert s["button_up"]["labelled"] == l2["labelled"] and s["button_up"]["undo"] == r["undo"]
    assert s["report_has_section"]
    for t in (t1, t2):
        assert f"{t['deviation']:+.4f}" in s["report_section"]
    ro = s["reopened"]
    assert ro["labelled"] == l2["labelled"] and ro["list"] == l2["list"] and ro["scene"] == l2["scene"], ro
    assert not ro["touched"]
    c = s["cleared"]
    assert c["labelled"] == [] and c["list"] == [] and c["scene"] in ([], [[]])
    assert c["undo"][:1] == ["AsBuilt: clear point labels"]
    cu = s["clear_undone"]
    assert cu["list"] == l2["list"] and cu["scene"] == l2["scene"]


def test_property_edit_undo(tmp_path):
    """Issue 19: a map's tolerance typed into the property editor is an undo step of its own
    ("AsBuilt: edit TolUpper"; FreeCAD 0.20's editor opens none, so Ctrl+Z used to take the
    whole map away). Recompute measures with it; Ctrl+Z gives the previous tolerance and the
    previous map back at once (the results measured with it, nothing measured again, up to
    date), Ctrl+Y the new ones; a recompute after either measures nothing and keeps the redo."""
    res = run_case("property_undo", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    made, ed, rc = s["made"], s["edited"], s["recomputed"]
    assert ed["tol"] == [0.45, 0.2] and ed["touched"]
    assert ed["undo"] == ["AsBuilt: edit TolUpper", "AsBuilt: deviation map"], ed["undo"]
    assert ed["active"] is None
    assert not rc["touched"] and rc["within"] > made["within"] and rc["inspects"] == 1
    assert rc["undo"] == ed["undo"]
    assert rc["legend"] != made["legend"]
    u = s["undo1"]
    assert u["alive"] and u["tol"] == [0.2, 0.2], u
    assert u["redo"] == ["AsBuilt: edit TolUpper"] and u["undo"] == ["AsBuilt: deviation map"]
    assert not u["touched"] and u["within"] == made["within"] and u["computed_with"] == made["computed_with"]
    assert u["legend"] == made["legend"] and u["inspects"] == 1, "the undo measured again"
    ur = s["undo1_recomputed"]
    assert not ur["touched"] and ur["within"] == made["within"] and ur["inspects"] == 1
    assert ur["redo"] == ["AsBuilt: edit TolUpper"], "the recompute lost the redo step"
    r = s["redo1"]
    assert r["tol"] == [0.45, 0.2] and r["undo"] == ed["undo"]
    assert not r["touched"] and r["within"] == rc["within"] and r["legend"] == rc["legend"] and r["inspects"] == 1
    rr = s["redo1_recomputed"]
    assert not rr["touched"] and rr["within"] == rc["within"] and rr["inspects"] == 1


def test_worst_callouts_spread_and_readable(tmp_path):
    """The deviation map's call-outs are the worst *places*: on the real pawn (its five worst
    points all on the proud ring, within a millimetre or so of each other) the call-outs are
    the worst points at least 4 % of the design's diagonal apart, numbered worst first (1: the
    map's worst point), and no two labels print over each other, seen isometric, from the
    station and along three axes (their screen boxes from the scene as drawn), nor over
    another call-out's marker."""
    if not (DATA / "scanner_sim_pawn" / "pawn_ring.ply").exists():
        pytest.skip(f"real data not found under {DATA}")
    import math

    res = run_case("callouts_pawn", tmp_path, timeout=400)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    sep = 0.04 * s["diagonal"]
    print("diagonal", s["diagonal"], "summary worst spread (mm)", s["summary_worst_spread_mm"])
    worst = s["summary_worst"][0]
    for name, v in s["views"].items():
        c = v["callouts"]
        print(name, v["png"], [(e["text"], e["line"], [round(x) for x in e["screen"]]) for e in c])
        assert len(c) == 5, (name, c)
        assert [e["text"].split(":")[0] for e in c] == ["1", "2", "3", "4", "5"], c
        assert c[0]["text"] == f"1: {worst['distance']:+.3f} mm (Face{worst['face'] + 1})", c[0]
        mags = [abs(float(e["text"].split(":")[1].split("mm")[0])) for e in c]
        assert mags == sorted(mags, reverse=True), mags
        for i in range(len(c)):
            for j in range(i):
                d = math.dist(c[i]["anchor"], c[j]["anchor"])
                assert d >= sep - 1e-6, (name, c[i]["text"], c[j]["text"], d, sep)
                a, b = c[i]["box"], c[j]["box"]
                assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), (name, c[i], c[j])
        # Nor does a label hide another call-out's marker (a 9 px square).
        for i in range(len(c)):
            for j in range(len(c)):
                (x, y), a = c[j]["screen"], c[i]["box"]
                assert i == j or not (a[0] < x + 5 and x - 5 < a[2] and a[1] < y + 5 and y - 5 < a[3]), (name, c[i], c[j])
