"""Hostile inputs through the Python API inside FreeCAD's Python (issue 26): no writer replaces
its input, an inspection that measured too little says "no data", a voxel that would exhaust
memory and a section plane that misses the part are an error and an empty section, never the
end of the process."""
import os
import time

import numpy as np
import pytest

import FreeCAD  # noqa: F401  (FreeCAD's OCCT loaded first, as in the GUI)
import Part

import asbuilt


def _plane_cloud(n=40):
    g = np.linspace(0.5, 9.5, n)
    x, y = np.meshgrid(g, g)
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 30.0)])  # on the box's top


def test_write_cloud_never_replaces_the_file_it_read(tmp_path):
    src = tmp_path / "scan.ply"
    asbuilt.write_cloud(src, _plane_cloud())
    before = src.read_bytes()
    (tmp_path / "link.ply").symlink_to(src)
    os.link(src, tmp_path / "hard.ply")
    c = asbuilt.read_cloud(src)
    for target in [src, tmp_path / "link.ply", tmp_path / "hard.ply", tmp_path / "sub" / ".." / "scan.ply"]:
        (tmp_path / "sub").mkdir(exist_ok=True)
        with pytest.raises(OSError, match="an input of this run"):
            asbuilt.write_cloud(target, c, overwrite=True)
    # An explicit list of inputs is guarded the same way, for clouds passed as arrays.
    with pytest.raises(OSError, match="an input of this run"):
        asbuilt.write_cloud(tmp_path / "hard.ply", c["points"], overwrite=True, inputs=[src])
    assert src.read_bytes() == before


def test_an_inspection_that_measured_nothing_is_no_data():
    box = Part.makeBox(10, 20, 30)
    far = _plane_cloud() + [0.0, 0.0, 1000.0]  # a scan in the wrong place (unregistered, wrong unit)
    r = asbuilt.inspect(box, far, tol=1000)
    assert r["summary"]["verdict"] == "no_data" and not r["summary"]["pass"]
    assert r["summary"]["measured_share"] == 0.0
    # Measured, the same cloud passes; the verdict is not "no data" by default.
    r = asbuilt.inspect(box, _plane_cloud(), tol=0.01)
    assert r["summary"]["verdict"] == "pass" and r["summary"]["pass"]
    # Half of it measured is below the required share given.
    half = np.vstack([_plane_cloud(), far])
    r = asbuilt.inspect(box, half, tol=0.01, min_measured=0.9)
    assert r["summary"]["verdict"] == "no_data"


def test_a_voxel_too_small_for_the_design_is_refused_at_once():
    box = Part.makeBox(10, 20, 30)
    t = time.monotonic()
    with pytest.raises(asbuilt.InvalidInputError, match="voxel"):
        asbuilt.register(box, _plane_cloud(), voxel=1e-6)
    assert time.monotonic() - t < 20


def test_a_section_plane_that_misses_the_part_is_empty():
    box = Part.makeBox(10, 20, 30)
    out = asbuilt.sections(box, _plane_cloud(), [((0, 0, 200), (0, 0, 1)), ((0, 0, 15), (0, 0, 1))])
    assert len(out) == 2
    assert out[0]["points_used"] == 0
    with pytest.raises(asbuilt.InvalidInputError, match="count"):
        asbuilt.sections(box, _plane_cloud(), {"axis": (0, 0, 1), "step": 1.0, "count": 10 ** 8})


def test_coincident_points_clean_quickly():
    pts = np.vstack([_plane_cloud(100), np.zeros((3000, 3))])
    t = time.monotonic()
    r = asbuilt.clean_cloud(pts)
    assert time.monotonic() - t < 10
    assert not r["keep"][-3000:].any() and r["keep"][:10000].all()
