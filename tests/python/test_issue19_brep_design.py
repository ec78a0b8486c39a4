"""Issue 19 item 4: the real pawn rebuilt with the design handed over as BREP text (what the
workbench does: asbuilt.read_shape_brep, or a FreeCAD Part shape) came out invalid, with 4.96 mm
gaps on the seams of its two small cones (Edge6, Edge31: they end at the cones' apex), while
the same design as the STEP file gave a valid model (max gap 0.00046 mm). The BREP text rounds
the apex differently, and the foot of each seam's last sample went 8e10 rad around the cone.
Every form of the design now gives the same model."""
import json

import numpy as np
import pytest

import FreeCAD  # noqa: F401  (FreeCAD's OCCT loaded first, as in the GUI)
import Part

import asbuilt
from conftest import data_file

SEAMS = (5, 30)  # Edge6 and Edge31, 0-based as the report names them


@pytest.fixture(scope="module")
def pawn():
    step = data_file("scanner_sim_pawn", "PawnTargetv6.step")
    ply = data_file("scanner_sim_pawn", "pawn_ring.ply")
    g = json.loads(data_file("scanner_sim_pawn", "pawn_geometry.json").read_text())
    u, _, vt = np.linalg.svd(np.array(g["obj_rotation"]))
    rot = u @ vt
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = -1000.0 * rot @ np.array(g["obj_translation"])
    return step, ply, pose


def seam_gaps(report):
    return [next(e["gap"] for e in report["edges"] if e["edge"] == k) for k in SEAMS]


def test_whole_pawn_from_brep_text_is_valid(pawn):
    step, ply, pose = pawn
    brep = asbuilt.read_shape_brep(step)
    r = asbuilt.rebuild(brep, str(ply), pose=pose, units="mm")["report"]
    assert r["check"]["valid"] and r["faithful"], r["check"]
    assert r["output"]["faces"] == r["design"]["faces"] == 46
    assert r["max_gap"] <= 1e-3, r["max_gap"]
    assert max(seam_gaps(r)) <= 1e-6, seam_gaps(r)


def test_step_brep_text_and_freecad_brep_give_the_same_cones(pawn, tmp_path):
    # asbuilt.rebuild hands every design to the core as BREP text (a STEP path through
    # read_shape_brep): this compares our STEP reader with FreeCAD's and its saved BREP; the
    # STEP file read directly is compared in rust/cli/tests/issue_19_brep_design_seam.rs.
    step, ply, pose = pawn
    saved = tmp_path / "pawn_freecad.brep"
    shape = Part.read(str(step))
    shape.exportBrep(str(saved))
    designs = {"STEP path": str(step), "BREP text": asbuilt.read_shape_brep(step), "FreeCAD BREP": str(saved),
               "Part shape": shape}
    reports = {name: asbuilt.rebuild(d, str(ply), pose=pose, units="mm", faces=["Face3", "Face13"],
                                     modeling_error=False)["report"]
               for name, d in designs.items()}
    for name, r in reports.items():
        assert r["check"]["valid"] and r["faithful"], (name, r["check"])
        assert r["max_gap"] <= 1e-3, (name, r["max_gap"])
    ref = seam_gaps(reports["STEP path"])
    assert max(ref) <= 1e-6, ref
    for name, r in reports.items():
        assert np.allclose(seam_gaps(r), ref, rtol=0, atol=1e-9), (name, seam_gaps(r), ref)
