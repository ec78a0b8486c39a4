"""FreeCAD GUI under Xvfb: workbench, import-scan and rebuild commands, and a screenshot that
shows the result (enough non-white pixels)."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
WB = REPO / "freecad_workbench" / "AsBuilt"
DATA = REPO.parent / "shared" / "data" / "real"


def test_gui_smoke(tmp_path):
    if not (shutil.which("freecad") and shutil.which("xvfb-run")):
        pytest.skip("freecad or xvfb-run not installed")
    if not (WB / "asbuilt" / "_native.abi3.so").exists():
        pytest.skip("native module not built: run freecad_workbench/install.sh")
    scan = DATA / "scanner_sim_pawn" / "pawn_ring.ply"
    step = DATA / "step" / "screw.step"
    if not (scan.exists() and step.exists()):
        pytest.skip(f"real data not found under {DATA}")
    env = dict(os.environ)
    env.update(
        ASBUILT_SMOKE_OUT=str(tmp_path),
        ASBUILT_SMOKE_SCAN=str(scan),
        ASBUILT_SMOKE_STEP=str(step),
        ASBUILT_SMOKE_WB=str(WB),
        ASBUILT_SMOKE_PAWN_STEP=str(DATA / "scanner_sim_pawn" / "PawnTargetv6.step"),
        ASBUILT_SMOKE_PAWN_POSE=str(DATA / "scanner_sim_pawn" / "pawn_geometry.json"),
        QTWEBENGINE_CHROMIUM_FLAGS="--no-sandbox",
        QT_QPA_PLATFORM="xcb",
        PYTHONPATH=str(WB),
    )
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", "freecad", str(HERE / "smoke_macro.py")]
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=150)
        log = proc.stdout + proc.stderr
    except subprocess.TimeoutExpired as e:
        log = f"timeout\n{e.stdout}\n{e.stderr}"
    res_file = tmp_path / "result.json"
    assert res_file.exists(), f"the macro wrote no result:\n{log[-4000:]}"
    res = json.loads(res_file.read_text())
    assert res["ok"], res.get("traceback", "") + log[-3000:]
    assert res["workbench"] == "AsBuiltWorkbench"
    assert res["rebuilt"] == 1 and res["rebuilt_faces"] == res["source_faces"] == 10 and res["valid"]
    assert res["scan_points"] == 204162
    assert res["cancel_unchanged"]
    assert "AsBuilt: rebuild" in res["undo_names"] and "AsBuilt: import scan" in res["undo_names"]

    sys.path.insert(0, "/usr/lib/freecad-python3/lib")
    from PySide2 import QtGui  # FreeCAD's Qt, only to read the PNG

    img = QtGui.QImage(res["png"])
    assert not img.isNull() and img.width() == 800 and img.height() == 600
    step_px = 4
    total = drawn = 0
    for y in range(0, img.height(), step_px):
        for x in range(0, img.width(), step_px):
            c = img.pixelColor(x, y)
            total += 1
            if c.red() < 235 or c.green() < 235 or c.blue() < 235:
                drawn += 1
    # The part and the scan cover a good share of the fitted view.
    assert drawn / total > 0.03, f"only {drawn}/{total} non-background pixels in {res['png']}"


    # Deviation map: the command ran in one undo step, the panel lists faces and selects them,
    # and the picture shows the colour map (saturated yellow/red points: the band is 0.22 mm
    # proud of a ±0.1 tolerance) and the legend's red and blue boxes at the left (clear of the
    # navigation cube, top right).
    assert res["deviation_points"] == 204162 and res["deviation_passed"] is False
    assert "AsBuilt: deviation map" in res["undo_names_dev"]
    assert res["section_objects"] == 9
    assert res["panel_rows"] >= 1 and res["row_selects_face"] and res["row_selects_face"][0][0].startswith("Face")
    img = QtGui.QImage(res["deviation_png"])
    warm = legend_red = legend_blue = 0
    for y in range(0, img.height(), 2):
        for x in range(0, img.width(), 2):
            c = img.pixelColor(x, y)
            r, g, b = c.red(), c.green(), c.blue()
            if r > 200 and b < 80 and (g > 150 or g < 60) and x > 0.3 * img.width():
                warm += 1
            if x < 0.3 * img.width():
                legend_red += r > 200 and g < 60 and b < 60  # noqa: E501
                legend_blue += b > 200 and r < 60 and g < 80
    assert warm > 200, f"colour map: only {warm} warm pixels in {res['deviation_png']}"
    assert legend_red > 20 and legend_blue > 20, f"legend: red {legend_red}, blue {legend_blue} px"

    # Clean scan panel: Preview counts per filter, the display coloured (overlay shown, the
    # display hidden), Cancel changes nothing, OK adds one scan (+ display) in one undo step
    # with exactly the previewed count; Compute normals stores one normal per point.
    c = res["clean_counts"]
    assert c and c["points"] == 204162 and 0 < c["kept"] < c["points"]
    assert c["removed"]["statistical"] > 0
    assert res["clean_labels"]["statistical"] == f"−{c['removed']['statistical']}"
    assert res["clean_labels"]["voxel"] == "–"
    assert res["clean_overlay"] == [True] and res["clean_display_hidden"]
    assert res["clean_cancel_unchanged"]
    assert res["clean_ok"] and res["clean_new_objects"] == 2
    assert res["clean_made_points"] == res["clean_ok_preview_kept"] > 0
    assert res["clean_undo"] == [1, "AsBuilt: clean"]
    assert res["normals_active"] is not False
    assert res["normals_stored"] == res["clean_made_points"]
    assert res["normals_undo"] == ["AsBuilt: compute normals"]
    img = QtGui.QImage(res["clean_png"])
    red = 0
    for y in range(0, img.height(), 2):
        for x in range(0, img.width(), 2):
            col = img.pixelColor(x, y)
            red += col.red() > 180 and col.green() < 150 and col.blue() < 80
    assert red > 20, f"preview: only {red} red/orange pixels in {res['clean_png']}"

    # Rebuild as-built: the panel runs without touching the document, Apply adds one model in
    # one undo step with one fit-error colour per face on the view, Deviation map maps the scan
    # against it; the picture shows the coloured faces (saturated, not the grey of a plain part).
    assert res["rba_active"] is not False
    assert res["rba_run_unchanged"] and res["rba_faithful"] and res["rba_rows"] == 20
    assert "FAITHFUL" in res["rba_verdict"]
    assert res["rba_new"] == 1 and res["rba_undo"] == [1, "AsBuilt: rebuild as-built"]
    assert res["rba_faces"] == res["rba_diffuse"] == 20 and res["rba_diffuse_matches"]
    # The whole model stands in for the design, which is hidden; a model of some faces is not.
    assert res["rba_design_hidden"]
    assert res["rba_dev_enabled"] and res["rba_dev_points"] > 10000
    assert res["rba_model_grey_under_map"] and res["rba_model_colours_back"]
    img = QtGui.QImage(res["rba_png"])
    vivid = 0
    for y in range(0, img.height(), 2):
        for x in range(0, img.width(), 2):
            c = img.pixelColor(x, y)
            vivid += max(c.red(), c.green(), c.blue()) - min(c.red(), c.green(), c.blue()) > 120
    assert vivid > 500, f"only {vivid} saturated pixels in {res['rba_png']}"
    # Opened with Face3 of the design selected: the panel rebuilds that face alone.
    assert res["rba_override_text"] == "Face3 degree=5"
    assert res["rba_live_refit"] and res["rba_live_degree"] == [[5, 5]], (res["rba_live_refit"], res["rba_live_degree"])
    assert "changed" not in res["rba_live_verdict"], res["rba_live_verdict"]
    assert res["rba_degree_editable"] and not res["rba_points_editable"]
    assert res["rba_sub_faces"] == "Face3" and res["rba_sub_degree"] == 3
    assert res["rba_sub_rows"] == ["Face3"] and res["rba_sub_model"] == [1, ["Face3"], [4, 4]]
    assert res["rba_sub_design_shown"]
