"""Issue 26, items 5 and 6, from Python: `read_shape_info` hung on a BREP whose table count is
larger than the file, and read the first half of hammer.iges as a valid 23-face model. Now both
raise `asbuilt.OcctError` naming the file and what is wrong.

Each call runs in a child interpreter with a timeout, so that a hang fails the test instead of
hanging the suite.
"""
import json
import subprocess
import sys

import Part

from conftest import FREECAD_LIB, WB, data_file

CHILD = f"""
import json, sys
sys.path.insert(0, {str(WB)!r}); sys.path.append({FREECAD_LIB!r})
import FreeCAD
import asbuilt
try:
    if sys.argv[1] == "file":
        out = {{"ok": asbuilt.read_shape_info(sys.argv[2])}}
    else:
        out = {{"ok": asbuilt.check_brep(open(sys.argv[2]).read())["info"]}}
except Exception as e:
    out = {{"error": type(e).__name__, "message": str(e), "is_asbuilt": isinstance(e, asbuilt.AsBuiltError)}}
print(json.dumps(out))
"""


def call(kind, path, timeout=20):
    try:
        p = subprocess.run(
            [sys.executable, "-c", CHILD, kind, str(path)], capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        raise AssertionError(f"asbuilt ({kind}) on {path} still running after {timeout} s") from None
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_inflated_brep_count_raises_instead_of_hanging(tmp_path):
    brep = Part.read(str(data_file("step", "screw.step"))).exportBrepToString()
    line = next(l for l in brep.splitlines() if l.startswith("Curve2ds "))
    bad = tmp_path / "screw_inflated.brep"
    bad.write_text(brep.replace(line, "Curve2ds 92000000000", 1))
    for kind in ("file", "string"):
        r = call(kind, bad)
        assert r.get("error") == "OcctError" and r["is_asbuilt"], r
        assert "`Curve2ds`" in r["message"] and "92000000000" in r["message"], r
    assert "screw_inflated.brep" in call("file", bad)["message"]
    good = tmp_path / "screw.brep"
    good.write_text(brep)
    assert call("file", good)["ok"]["faces"] == 10


def test_half_an_iges_raises_naming_the_missing_terminate(tmp_path):
    data = data_file("iges", "hammer.iges").read_bytes()
    half = tmp_path / "hammer_half.iges"
    half.write_bytes(data[: len(data) // 2])
    r = call("file", half)
    assert r.get("error") == "OcctError", r
    assert "hammer_half.iges: truncated IGES: the Terminate section is missing" in r["message"], r
    assert call("file", data_file("iges", "hammer.iges"))["ok"]["faces"] == 45
