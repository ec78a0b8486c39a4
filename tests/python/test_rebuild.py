"""asbuilt.rebuild: the as-built model of the generator's machined block (20 faces, 46 edges,
deformed by up to 0.5 mm, scanned from 4 stations at 2 mm spacing with noise sigma 0.05 mm, 13k
points with targets and outliers, in the scan frame with the truth pose): faithful to the
design's topology, valid, closed, faces in the design's order, close to the true deformed
surface where the faces are fitted from their own data; the modeling error both ways; per-point
faces agreeing with the truth; the B-spline degree (u, v) as asked; a subset of the faces gives
a model of those faces alone; bad input raises InvalidInputError naming the parameter."""
import math

import numpy as np
import pytest

import FreeCAD  # noqa: F401  (FreeCAD's OCCT loaded first, as in the GUI)
import Part

import asbuilt
from conftest import REBUILD_CASE as PARAMS, REBUILD_SIGMA as SIGMA


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    d = tmp_path_factory.mktemp("machined")
    truth = asbuilt.synth("machined", 7, d, PARAMS)
    pose = np.asarray(truth["scan_pose"], dtype=np.float64).reshape(4, 4)
    cloud = asbuilt.read_cloud(str(d / "scan.ply"), units="mm")
    design = Part.Shape()
    design.read(str(d / "design.brep"))
    rows = np.genfromtxt(d / "truth.csv", delimiter=",", names=True)
    return {"dir": d, "pose": pose, "cloud": cloud, "design": design, "truth": rows}


@pytest.fixture(scope="module")
def built(case):
    # The design as a STEP path, the scan as its file: the way a user calls it.
    return asbuilt.rebuild(str(case["dir"] / "design.step"), str(case["dir"] / "scan.ply"), pose=case["pose"],
                           units="mm", mesh="2x")


def test_model_is_faithful_valid_and_closed(case, built):
    rep, design = built["report"], case["design"]
    assert rep["faithful"] and rep["check"]["valid"], rep["check"]["messages"] + rep["failures"]
    assert rep["design"]["faces"] == rep["output"]["faces"] == len(design.Faces) == 20
    assert rep["design"]["edges"] == rep["output"]["edges"] == len(design.Edges) == 46
    assert rep["output"]["solids"] == rep["check"]["closed_solids"] == 1 and rep["check"]["free_edges"] == 0
    # The BREP reads back in FreeCAD as a valid closed solid with the design's faces, in the
    # design's face order (FaceN of the model lies over FaceN of the design).
    model = Part.Shape()
    model.importBrepFromString(built["brep"])
    assert model.isValid() and len(model.Solids) == 1 and model.Solids[0].isClosed()
    assert len(model.Faces) == len(design.Faces) and len(model.Edges) == len(design.Edges)
    centres = np.array([tuple(f.CenterOfMass) for f in design.Faces])
    for i, f in enumerate(model.Faces):
        dist = np.linalg.norm(centres - np.array(tuple(f.CenterOfMass)), axis=1)
        assert dist.argmin() == i and dist[i] < 1.0, (i, dist.argmin(), dist[i])
        # Its area moves by the deformation (< 0.5 mm) along its boundary, no more: the narrow
        # chamfers change by up to a fifth, the large faces by a few tenths of a percent.
        assert abs(f.Area - design.Faces[i].Area) < 0.6 * design.Faces[i].Length, i
    # Adjacent faces meet: the largest gap is well under the noise, and tangent edges stay
    # tangent. (Measured: 0.015 mm = 0.3 sigma, 0.06 deg.)
    assert 0 <= rep["max_gap"] < 0.5 * SIGMA, rep["max_gap"]
    assert rep["max_gap"] == max(e["gap"] for e in rep["edges"]) and len(rep["edges"]) == 46
    assert 0 <= rep["max_tangent_jump_deg"] < 1.0
    assert any(e["normal_jump_deg"] is not None for e in rep["edges"])


def test_faces_fit_the_true_surface_and_points_get_their_true_face(case, built):
    rep, face, truth = built["report"], built["face"], case["truth"]
    n = len(case["cloud"]["points"])
    assert face.shape == (n,) and face.dtype == np.int64 and rep["points"] == n
    assert face.min() >= -1 and face.max() < 20
    assert rep["assigned"] == int((face >= 0).sum()) > 0.7 * n
    surface = truth["kind"] == 0
    ok = (face >= 0) & surface
    assert (face[ok] == truth["face"][ok]).mean() > 0.99
    assert ((face >= 0) & ~surface).sum() < 0.001 * n  # targets and outliers stay out
    faces = sorted(rep["faces"], key=lambda f: f["face"])
    assert [f["face"] for f in faces] == list(range(20))
    for f in faces:
        # A face's fit uses its assigned points whose foot is inside it, less the fit's own
        # outliers: a few fewer than ``face`` gives it.
        n_face = int((face == f["face"]).sum())
        assert 0 <= f["covered"] <= 1 and 0.99 * n_face <= f["points"] <= n_face
        if f["points"] == 0:
            assert f["flag"] and "too little data" in f["flag"]
        else:
            assert 0.5 * SIGMA < f["residual_rms"] < 2 * SIGMA <= f["residual_max"] + SIGMA
        assert f["surface_error"] <= 1e-4 + 1e-9
    # Against the truth: the noise-free deformed surface points, measured to the model. On the
    # faces fitted from their own data (not flagged) the model is well inside the noise
    # (measured: 0.011 mm over them, 0.010-0.020 mm per face).
    clean = np.c_[truth["clean_x"], truth["clean_y"], truth["clean_z"]][surface]
    d = asbuilt.inspect(built["brep"], clean, max_distance=2.0)["distance"]
    tf = truth["face"][surface]
    fitted = [f["face"] for f in faces if not f["flag"]]
    assert len(fitted) >= 3
    sel = np.isin(tf, fitted) & np.isfinite(d)
    assert math.sqrt(np.mean(d[sel] ** 2)) < 0.3 * SIGMA
    for k in fitted:
        s = (tf == k) & np.isfinite(d)
        assert math.sqrt(np.mean(d[s] ** 2)) < 0.5 * SIGMA, k


def test_modeling_error_both_ways(built):
    me = built["report"]["modeling_error"]
    assert me is not None
    m2s, s2m = me["model_to_scan"], me["scan_to_model"]
    # Model samples to the nearest scan point: bounded by the band the segmentation took
    # (measured from the data: about 0.65 mm here, where a fixed 1 mm was), and at 2 mm spacing
    # about a third of the spacing on average; at least 25 samples a face.
    band = built["report"]["band"]
    reach = max(band["hi"], -band["lo"])
    assert m2s["count"] >= 25 * 20 and 0 < m2s["mean"] <= m2s["max"] <= reach + 1e-9, (m2s, reach)
    # Scan points to the model: about the noise.
    assert s2m["count"] > 0.8 * built["report"]["points"]
    assert 0.6 * SIGMA < s2m["rms"] < 1.5 * SIGMA and s2m["p95"] < 3 * SIGMA
    assert len(me["faces"]) == 20
    assert set(built["report"]["seconds"]) >= {"segment", "surfaces", "build", "modeling error"}


def test_mesh_in_mm_or_spacings(case, built):
    spacing = built["report"]["spacing"]
    assert built["report"]["mesh"] == pytest.approx(2 * spacing)
    r = asbuilt.rebuild(case["design"], case["cloud"], pose=case["pose"], mesh=1.5, modeling_error=False)
    assert r["report"]["mesh"] == pytest.approx(1.5) and r["report"]["faithful"]
    assert r["report"]["modeling_error"] is None
    r = asbuilt.rebuild(case["design"].exportBrepToString(), case["cloud"], pose=case["pose"], mesh="1.5x",
                        modeling_error=False)
    assert r["report"]["mesh"] == pytest.approx(1.5 * r["report"]["spacing"]) and r["report"]["faithful"]


def _centre_ids(model, design):
    """For each model face, the design face whose centre of mass is nearest, and how near."""
    centres = np.array([tuple(f.CenterOfMass) for f in design.Faces])
    out = []
    for f in model.Faces:
        dist = np.linalg.norm(centres - np.array(tuple(f.CenterOfMass)), axis=1)
        out.append((int(dist.argmin()), float(dist.min())))
    return out


def test_degree_of_the_faces_and_per_face_overrides(case):
    # Face3 of degree 6 on a 1 mm grid, Face1 on a grid of one point spacing: the others as the run.
    overrides = {"Face3": {"mesh": 1.0, "degree": 6}, 0: {"mesh": "1x"}}
    r = asbuilt.rebuild(case["design"], case["cloud"], pose=case["pose"], degree=(4, 5), overrides=overrides,
                        modeling_error=False)
    rep = r["report"]
    assert rep["faithful"] and rep["output"]["faces"] == 20
    want = [[4, 5]] * 20
    want[2] = [6, 6]
    assert [f["degree"] for f in rep["faces"]] == want
    meshes = [f["mesh"] for f in rep["faces"]]
    assert meshes[2] == pytest.approx(1.0) and meshes[0] == pytest.approx(rep["spacing"])
    assert all(m == pytest.approx(rep["mesh"]) for i, m in enumerate(meshes) if i not in (0, 2))
    assert rep["mesh"] == pytest.approx(2 * rep["spacing"])
    model = Part.Shape()
    model.importBrepFromString(r["brep"])
    degrees = [(f.Surface.UDegree, f.Surface.VDegree) for f in model.Faces]
    assert degrees[2] == (6, 6) and set(degrees[:2] + degrees[3:]) == {(4, 5)}


def test_a_subset_of_the_faces(case):
    design = case["design"]
    # Ids and FreeCAD names mix; one int is the degree both ways.
    r = asbuilt.rebuild(design, case["cloud"], pose=case["pose"], faces=[0, "Face2"], degree=5)
    rep = r["report"]
    assert rep["output"]["faces"] == 2 and rep["faithful"] and rep["check"]["valid"], rep["failures"]
    assert [f["face"] for f in rep["faces"]] == [0, 1]
    assert [f["degree"] for f in rep["faces"]] == [[5, 5]] * 2
    # The design's counts stay the whole design's; an open shell of the two faces, on the edges
    # they use, named by their ids in the whole design.
    assert rep["design"]["faces"] == 20 and rep["output"]["solids"] == 0
    used = {i for i, e in enumerate(design.Edges) if any(e.isSame(g) for g in design.Faces[0].Edges + design.Faces[1].Edges)}
    assert sorted(e["edge"] for e in rep["edges"]) == sorted(used) and rep["output"]["edges"] == len(used)
    model = Part.Shape()
    model.importBrepFromString(r["brep"])
    assert model.isValid() and len(model.Faces) == 2
    assert [i for i, _ in _centre_ids(model, design)] == [0, 1] and all(d < 1.0 for _, d in _centre_ids(model, design))
    assert {(f.Surface.UDegree, f.Surface.VDegree) for f in model.Faces} == {(5, 5)}
    # The scan is still segmented by every face: most points go to faces left out (not fitted).
    assert (r["face"] > 1).sum() > 0.5 * len(r["face"]) and r["face"].max() < 20
    assert len(rep["modeling_error"]["faces"]) == 2
    # One string of names, in any order, each once.
    r2 = asbuilt.rebuild(design, case["cloud"], pose=case["pose"], faces="Face5, Face2,Face5", modeling_error=False)
    assert [f["face"] for f in r2["report"]["faces"]] == [1, 4] and r2["report"]["faithful"]
    assert [f["degree"] for f in r2["report"]["faces"]] == [[3, 3]] * 2


def test_bad_input_names_the_parameter(case):
    design, cloud, pose = case["design"], case["cloud"], case["pose"]
    for kwargs, name in [({"mesh": "-2x"}, "mesh"), ({"mesh": "fine"}, "mesh"), ({"mesh": 0}, "mesh"),
                         ({"mesh": True}, "mesh"), ({"max_distance": -1}, "max_distance"),
                         ({"points_per_control": 0}, "points_per_control"), ({"fairing": -1.0}, "fairing"),
                         ({"surface_tolerance": float("nan")}, "surface_tolerance"), ({"pose": np.eye(3)}, "pose"),
                         ({"degree": 1}, "degree"), ({"degree": 10}, "degree"), ({"degree": "x"}, "degree"),
                         ({"degree": (3, 1)}, "degree"), ({"degree": (3, 3, 3)}, "degree"), ({"degree": 3.5}, "degree"),
                         ({"faces": ["Side3"]}, "faces"), ({"faces": [-1]}, "faces"), ({"faces": "Face0"}, "faces"),
                         ({"faces": [1.5]}, "faces"), ({"faces": [True]}, "faces"), ({"faces": [20]}, "faces"),
                         ({"overrides": [1]}, "overrides"), ({"overrides": {"Side3": {}}}, "overrides"),
                         ({"overrides": {0: {"mesh": "fine"}}}, r"overrides\[0\]: mesh"),
                         ({"overrides": {0: {"degree": 12}}}, r"overrides\[0\]: degree"),
                         ({"overrides": {0: {"mseh": 1.0}}}, "unknown setting"), ({"overrides": {0: 2}}, "overrides"),
                         ({"overrides": {25: {"mesh": 1.0}}}, "overrides.*face 25 is not in the design"),
                         ({"overrides": {"Face3": {"mesh": 1.0}}, "faces": [0]}, "overrides.*not among the faces")]:
        with pytest.raises(asbuilt.InvalidInputError, match=name):
            asbuilt.rebuild(design, cloud, **dict({"pose": pose}, **kwargs))
    with pytest.raises(asbuilt.InvalidInputError, match="scan"):
        asbuilt.rebuild(design, np.zeros((10, 2)))
    with pytest.raises(asbuilt.InvalidInputError, match="design"):
        asbuilt.rebuild(42, cloud["points"])
    # A scan that is not on the design (not registered) has no model: an error, not the design.
    far = pose.copy()
    far[0, 3] += 500.0
    with pytest.raises(asbuilt.InvalidInputError, match="registered"):
        asbuilt.rebuild(design, cloud, pose=far, modeling_error=False)
    progress = asbuilt.Progress()
    progress.cancel()
    with pytest.raises(asbuilt.CancelledError):
        asbuilt.rebuild(design, cloud, pose=pose, progress=progress)


def test_band_is_measured_and_reported(case, built):
    """Issue 20 item 1: the segmentation's band comes from the data by default and is reported
    (the case is deformed by up to 0.5 mm with sigma 0.05 mm: the band brackets the deformation
    plus a few sigma, and the measured noise is sigma's); a number sets it instead; 'auto' and
    None are the same; a bad one is named."""
    b = built["report"]["band"]
    assert b["from_data"] and -0.5 - 8 * SIGMA <= b["lo"] < 0 < b["hi"] <= 0.5 + 8 * SIGMA, b
    assert abs(b["noise"] - SIGMA) < 0.3 * SIGMA, b["noise"]
    seg = asbuilt.segment(str(case["dir"] / "design.step"), case["cloud"], pose=case["pose"], max_distance=0.3)
    assert seg["band"] == {**seg["band"], "lo": -0.3, "hi": 0.3, "from_data": False}
    assert "beyond_band" not in seg["unassigned"]
    auto = asbuilt.segment(str(case["dir"] / "design.step"), case["cloud"], pose=case["pose"], max_distance="auto")
    # (The rebuild's segmentation runs on 20 neighbours, segment's on 10: the same band to a
    # fraction of sigma.)
    assert auto["band"]["lo"] == pytest.approx(b["lo"], abs=0.5 * SIGMA), (auto["band"], b)
    assert auto["band"]["hi"] == pytest.approx(b["hi"], abs=0.5 * SIGMA), (auto["band"], b)
    with pytest.raises(asbuilt.InvalidInputError, match="max_distance"):
        asbuilt.rebuild(str(case["dir"] / "design.step"), case["cloud"], pose=case["pose"], max_distance=-1)


def test_inspection_band_from_the_data(case):
    """max_distance='auto' in an inspection: the "no data" distance follows the part (a fixed
    0.2 mm loses the bulges of this 0.5 mm deformation; the measured band loses none of the
    surface points) and the band is returned."""
    surface = case["truth"]["kind"] == 0
    fixed = asbuilt.inspect(case["design"], case["cloud"], pose=case["pose"], max_distance=0.2)
    auto = asbuilt.inspect(case["design"], case["cloud"], pose=case["pose"], max_distance="auto")
    measured = lambda r: np.isfinite(r["distance"][surface]).mean()  # noqa: E731
    assert fixed["band"] is None and measured(fixed) < 0.9, measured(fixed)
    assert auto["band"]["from_data"] and measured(auto) >= 0.999, measured(auto)
