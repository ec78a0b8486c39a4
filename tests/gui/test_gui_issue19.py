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
        (tmp_path / "home").mkdir()
        env["HOME"] = str(tmp_path / "home")
    env.update(extra_env or {})
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", "freecad", str(HERE / "issue19_macro.py")]
    try:
        proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)
        log = proc.stdout + proc.stderr
        rc = proc.returncode
    except subprocess.TimeoutExpired as e:
        log, rc = f"timeout\n{e.stdout}\n{e.stderr}", None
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
    """Issue 19 item 3, the other commands: normals, rebuild, deviation map and Make sections
    each one undo step, a cancelled command leaves nothing open, a later change joins none."""
    res = run_case("undo_others", tmp_path)
    s = res["steps"]
    assert res["errors"] == [], res["errors"]
    for tag, st in s.items():
        assert st["active"] is None and not st["pending"], (tag, st)
    assert s["normals"]["undo"][:1] == ["AsBuilt: compute normals"]
    assert s["rebuild"]["undo"][:1] == ["AsBuilt: rebuild"]
    assert s["normals_cancelled"]["undo"] == s["rebuild"]["undo"]
    assert s["deviation"]["undo"][:1] == ["AsBuilt: deviation map"]
    assert s["sections"]["undo"][:1] == ["AsBuilt: sections"]
    # The box added by hand is no AsBuilt step.
    assert s["later_change"]["undo"] == s["sections"]["undo"]
    assert s["undo1"]["names"] == sorted(s["deviation"]["names"] + ["LaterBox"])
    assert s["undo2"]["names"] == sorted(s["rebuild"]["names"] + ["LaterBox"])
    assert s["undo3"]["names"] == sorted(s["normals"]["names"] + ["LaterBox"])
