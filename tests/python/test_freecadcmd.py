"""The module and the workbench load inside `freecadcmd` (FreeCAD's own interpreter).

`freecadcmd script.py` exits 0 even when the script raises, so the script writes a marker file
with its results only when everything worked, and the test reads the marker.
"""
import json
import shutil
import subprocess
import textwrap

import pytest

from conftest import REPO, WB

SCRIPT = textwrap.dedent(
    """
    import json, sys, traceback
    sys.path.insert(0, {wb!r})
    out = {{}}
    try:
        import FreeCAD, Part
        import asbuilt
        from asbuilt_fc.objects import rebuild, scan
        doc = FreeCAD.newDocument("cmd")
        box = doc.addObject("Part::Box", "Box")
        doc.recompute()
        r = rebuild.make_rebuild(box)
        out["faces"] = len(r.Shape.Faces)
        out["valid"] = r.Shape.isValid()
        out["version"] = asbuilt.__version__
        out["module"] = asbuilt._native.__file__
        try:
            asbuilt.roundtrip_brep("not a brep")
        except asbuilt.AsBuiltError as e:
            out["error"] = type(e).__name__
        out["ok"] = True
    except BaseException:
        out["traceback"] = traceback.format_exc()
    with open({marker!r}, "w") as f:
        json.dump(out, f)
    """
)


def test_module_loads_in_freecadcmd(tmp_path):
    exe = shutil.which("freecadcmd") or shutil.which("FreeCADCmd")
    if exe is None:
        pytest.skip("freecadcmd not installed")
    marker = tmp_path / "marker.json"
    script = tmp_path / "probe.py"
    script.write_text(SCRIPT.format(wb=str(WB), marker=str(marker)))
    proc = subprocess.run([exe, str(script)], capture_output=True, text=True, timeout=120, cwd=str(REPO))
    assert marker.exists(), f"no marker: freecadcmd said\n{proc.stdout}\n{proc.stderr}"
    out = json.loads(marker.read_text())
    assert out.get("ok"), out.get("traceback")
    assert out["faces"] == 6 and out["valid"]
    assert out["module"].startswith(str(WB))
    assert out["error"] in ("OcctError", "AsBuiltError", "InvalidInputError")
