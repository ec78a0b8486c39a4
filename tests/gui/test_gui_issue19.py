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
DATA = REPO.parent / "shared" / "data" / "real"


def run_case(case, tmp_path, timeout=240, extra_env=None):
    if not (shutil.which("freecad") and shutil.which("xvfb-run")):
        pytest.skip("freecad or xvfb-run not installed")
    if not (WB / "asbuilt" / "_native.abi3.so").exists():
        pytest.skip("native module not built: run freecad_workbench/install.sh")
    out = tmp_path / "out"
    cwd = tmp_path / "cwd"  # FreeCAD's working directory: nothing may land here
    out.mkdir()
    cwd.mkdir()
    env = dict(os.environ)
    env.update(
        ASBUILT_GUI_OUT=str(out),
        ASBUILT_GUI_CASE=case,
        ASBUILT_GUI_WB=str(WB),
        ASBUILT_GUI_DATA=str(DATA),
        QTWEBENGINE_CHROMIUM_FLAGS="--no-sandbox",
        QT_QPA_PLATFORM="xcb",
        PYTHONPATH=str(WB),
    )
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
