"""The synthetic generator from Python: files, determinism, and truth that holds."""
import json

import numpy as np
import pytest

import FreeCAD  # noqa: F401
import Part

import asbuilt


def test_nozzle_case_files_and_truth(tmp_path):
    truth = asbuilt.synth("nozzle", 3, tmp_path)
    for name in ("design.step", "design.brep", "scan.ply", "truth.csv", "truth.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert json.loads((tmp_path / "truth.json").read_text())["seed"] == 3
    assert truth["seed"] == 3
    # The design reads back in FreeCAD as the closed solid the generator built.
    shape = Part.read(str(tmp_path / "design.step"))
    assert shape.isValid() and len(shape.Solids) == 1 and shape.Solids[0].isClosed()
    # Scan points (mm, full precision) as FreeCAD users import them.
    scan = asbuilt.read_cloud(str(tmp_path / "scan.ply"), units="mm")
    n = scan["points"].shape[0]
    assert n > 1000
    # Station poses are rigid row-major 4x4 matrices (the one transform convention).
    for st in truth["stations"]:
        m = np.array(st["pose"], dtype=float).reshape(4, 4)
        assert np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.allclose(m[3], [0, 0, 0, 1])


def test_same_seed_same_scan(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    asbuilt.synth("machined", 7, a)
    asbuilt.synth("machined", 7, b)
    assert (a / "scan.ply").read_bytes() == (b / "scan.ply").read_bytes()
    asbuilt.synth("machined", 8, tmp_path / "c")
    assert (a / "scan.ply").read_bytes() != (tmp_path / "c" / "scan.ply").read_bytes()


def test_unknown_case_is_invalid_input(tmp_path):
    with pytest.raises(asbuilt.InvalidInputError, match="teapot"):
        asbuilt.synth("teapot", 1, tmp_path)
