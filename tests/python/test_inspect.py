"""asbuilt.inspect: exact deviations against a box whose truth is known, the real pawn pair,
the report folder, and errors."""
import json

import numpy as np
import pytest

import FreeCAD  # noqa: F401  (FreeCAD's OCCT loaded first, as in the GUI)
import Part

import asbuilt
from conftest import data_file


def test_box_deviations_are_exact_and_faces_are_freecads():
    box = Part.makeBox(10, 20, 30)  # Face6 is the top, z = 30
    pts = np.array([[5, 10, 30.05], [5, 10, 29.92], [5, 10, 30.3], [11, 10, 15], [50, 50, 50.0]])
    r = asbuilt.inspect(box, pts, tol=0.1, max_distance=5)
    d = r["distance"]
    assert np.allclose(d[:4], [0.05, -0.08, 0.3, 1.0], rtol=0, atol=1e-9)
    assert np.isnan(d[4]) and r["face"][4] == -1 and r["location"][4] == 0
    top = [i for i, f in enumerate(box.Faces) if abs(f.CenterOfMass.z - 30) < 1e-9][0]
    assert list(r["face"][:3]) == [top] * 3
    assert np.allclose(r["foot"][0], [5, 10, 30], atol=1e-9)
    assert list(r["within"]) == [True, True, False, False, False]
    s = r["summary"]
    assert s["overall"]["count"] == 4 and s["no_data"] == 1 and s["overall"]["within"] == 2
    assert not s["pass"]
    assert r["colors"].shape == (5, 3) and r["colors"].dtype == np.uint8
    assert list(r["colors"][4]) == [160, 160, 160]  # no data is grey
    assert r["colors"][0].tolist() == r["colors"][1].tolist()  # both inside the green band
    # Asymmetric and per-face tolerances; the normal and axis modes.
    r = asbuilt.inspect(box, pts[:3], tol=(0.5, 0.05), face_tolerances={f"Face{top + 1}": (0.4, 0.2)},
                        min_face_points=1)
    assert r["summary"]["pass"]
    r = asbuilt.inspect(box, pts[:4], mode="axis", axis=(0, 0, -2))
    assert np.allclose(r["distance"], [-0.05, 0.08, -0.3, 0.0], atol=1e-9)


def test_pawn_scan_sits_0_22_mm_proud(tmp_path):
    step = data_file("scanner_sim_pawn", "PawnTargetv6.step")
    ply = data_file("scanner_sim_pawn", "pawn_ring.ply")
    g = json.loads(data_file("scanner_sim_pawn", "pawn_geometry.json").read_text())
    u, _, vt = np.linalg.svd(np.array(g["obj_rotation"]))
    rot = u @ vt
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = -1000.0 * rot @ np.array(g["obj_translation"])
    r = asbuilt.inspect(str(step), str(ply), tol=0.5, pose=pose, units="mm", report=tmp_path / "rep")
    d = r["distance"]
    assert len(d) == 204162 and not np.isnan(d).any()
    med = np.median(d)
    assert abs(med - 0.22) < 0.02, med
    assert abs(1.4826 * np.median(np.abs(d - med)) - 0.08) < 0.03
    assert r["summary"]["pass"] and r["within"].all()
    files = r["report"]
    for key in ("html", "json", "csv", "ply"):
        assert (tmp_path / "rep" / files[key].split("/")[-1]).is_file(), key
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert summary["verdict"] == "pass" and summary["points"] == 204162
    roles = [i["role"] for i in summary["provenance"]["inputs"]]
    assert roles == ["design", "scan"]


def test_inspect_errors(tmp_path):
    box = Part.makeBox(1, 1, 1)
    pts = np.zeros((3, 3))
    with pytest.raises(asbuilt.InvalidInputError, match="mode"):
        asbuilt.inspect(box, pts, mode="sideways")
    with pytest.raises(asbuilt.InvalidInputError, match="axis"):
        asbuilt.inspect(box, pts, mode="axis")
    with pytest.raises(asbuilt.InvalidInputError, match="face number"):
        asbuilt.inspect(box, pts, face_tolerances={0: 0.1})
    with pytest.raises(asbuilt.InvalidInputError, match="pose"):
        asbuilt.inspect(box, pts, pose=np.diag([2.0, 1, 1, 1]))
    with pytest.raises(asbuilt.InvalidInputError, match="scale"):
        asbuilt.inspect(box, pts, tol=0.1, range=(-0.05, 0.05))
    with pytest.raises(asbuilt.InvalidInputError, match=r"shape \(N, 3\)"):
        asbuilt.inspect(box, np.zeros((3, 2)))
    with pytest.raises(OSError):
        asbuilt.inspect(tmp_path / "missing.step", pts)


def test_modeling_error_both_ways():
    box = Part.makeBox(10, 10, 10)
    g = np.mgrid[0:10:201j, 0:10:201j].reshape(2, -1).T  # 0.05 mm grid over the top face
    pts = np.column_stack([g, np.full(len(g), 10.2)])
    m = asbuilt.modeling_error(box, pts, max_distance=1.0, sample_spacing=0.5)
    assert abs(m["scan_to_model"]["max"] - 0.2) < 1e-9 and m["scan_to_model"]["count"] == len(pts)
    # Top-face nodes lie under the grid; the side faces' top rows are 0.2 mm off too; the rest
    # of the box is not covered.
    assert 0.2 - 1e-9 < m["model_to_scan"]["max"] < 1.0
    covered = [f for f in m["faces"] if f["matched"]]
    assert 1 <= len(covered) <= 5
    with pytest.raises(asbuilt.InvalidInputError, match="mesh_deflection"):
        asbuilt.modeling_error(box, pts, sample_spacing=0)


def test_sections_of_a_cylinder(tmp_path):
    cyl = Part.makeCylinder(10, 30)
    t = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    rings = [np.column_stack([10.1 * np.cos(t), 10.1 * np.sin(t), np.full_like(t, z)]) for z in np.arange(0, 30.01, 0.5)]
    pts = np.vstack(rings)
    r = asbuilt.inspect(cyl, pts, tol=0.2, sections={"axis": (0, 0, 1), "origin": (0, 0, 5), "step": 10, "count": 2},
                        section_slab=0.3, section_bin=0.5, report=tmp_path / "rep")
    secs = r["sections"]
    assert len(secs) == 2 and secs[1]["plane"]["origin"] == [0.0, 0.0, 15.0]
    for s in secs:
        assert abs(s["design_area"]["area"] - np.pi * 100) < 0.01 * np.pi
        assert abs(s["as_built_area"]["area"] - np.pi * 10.1 ** 2) < 0.01 * np.pi
        offs = [x["offset"] for x in s["samples"]]
        assert np.allclose(offs, 0.1, atol=2e-3)
    html = (tmp_path / "rep" / "report.html").read_text()
    assert "<h2>Sections</h2>" in html and "red deviation" in html
    with pytest.raises(asbuilt.InvalidInputError, match="count"):
        asbuilt.inspect(cyl, pts, sections={"axis": (0, 0, 1), "count": 0})
