"""Headless FreeCAD as a library: Debian's /usr/bin/python3 with FreeCAD's lib on sys.path.

The repo's workbench folder goes first on sys.path, so `asbuilt` and `asbuilt_fc` come from
this checkout (not from whatever the user Mod folder links to). Real data is read from
``<repo>/../shared/data/real``.
"""
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
WB = REPO / "freecad_workbench" / "AsBuilt"
DATA = REPO.parent / "shared" / "data" / "real"
FREECAD_LIB = "/usr/lib/freecad-python3/lib"

# The rebuild tests' case (test_rebuild.py, test_rebuild_fc.py): the generator's machined block
# at 2 mm spacing, noise sigma 0.05 mm, no deformed CAD.
REBUILD_SIGMA = 0.05
REBUILD_CASE = {
    "name": "machined",
    "design": {"kind": "machined"},
    "deformed_cad": {"enabled": False},
    "scan": {"spacing": 2.0, "noise_sigma": REBUILD_SIGMA},
}

sys.path.insert(0, str(WB))
if FREECAD_LIB not in sys.path:
    sys.path.append(FREECAD_LIB)

import FreeCAD  # noqa: E402

if not (WB / "asbuilt" / "_native.abi3.so").exists():
    raise pytest.UsageError(
        f"{WB / 'asbuilt' / '_native.abi3.so'} is missing: run freecad_workbench/install.sh first"
    )


def data_file(*parts):
    """Path of a real data file; skips the test when the shared data is not there."""
    p = DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"real data not found: {p}")
    return p


def mesh_volume(shape, deflection=0.002):
    """Volume of a fine tessellation. ``Shape.Volume`` integrates B-spline faces too coarsely
    (FreeCAD's own ``toNurbs()`` of the screw changes it by 0.8 %), so compare meshes."""
    import Mesh

    return Mesh.Mesh(shape.tessellate(deflection)).Volume


@pytest.fixture
def doc():
    """A fresh document with undo enabled (headless documents start with UndoMode 0)."""
    d = FreeCAD.newDocument("AsBuiltTest")
    d.UndoMode = 1
    name = d.Name
    yield d
    if name in FreeCAD.listDocuments():
        FreeCAD.closeDocument(name)


@pytest.fixture(scope="session")
def screw_step():
    return data_file("step", "screw.step")


@pytest.fixture(scope="session")
def bunny_ply():
    return data_file("stanford_bunny", "bun000.ply")


@pytest.fixture(scope="session")
def pawn_ply():
    return data_file("scanner_sim_pawn", "pawn_ring.ply")


def pytest_report_header(config):
    return [f"FreeCAD {'.'.join(FreeCAD.Version()[:3])}, workbench {WB}, data {DATA}"]
