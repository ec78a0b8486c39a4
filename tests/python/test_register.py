"""asbuilt.refine_pose: ICP on the exact faces of a box from a known small offset; locked
degrees of freedom; errors."""
import numpy as np
import pytest

import FreeCAD  # noqa: F401  (FreeCAD's OCCT loaded first, as in the GUI)
import Part

import asbuilt


def box_points(rng, n_per_face=400, noise=0.01):
    """Points on the six faces of a 40 x 30 x 20 box at the origin, noise along the normals."""
    size = np.array([40.0, 30.0, 20.0])
    out = []
    for axis in range(3):
        for side in (0.0, 1.0):
            p = rng.random((n_per_face, 3)) * size
            p[:, axis] = side * size[axis] + rng.normal(0, noise, n_per_face)
            out.append(p)
    return np.vstack(out)


def pose(angle_deg, axis, t):
    a = np.radians(angle_deg)
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * kx @ kx
    m[:3, 3] = t
    return m


def apply(m, p):
    return p @ m[:3, :3].T + m[:3, 3]


def test_box_pose_is_recovered():
    rng = np.random.default_rng(4)
    design_pts = box_points(rng)
    truth = pose(1.5, (1, 2, 3), (0.6, -0.4, 0.3))
    scan = apply(np.linalg.inv(truth), design_pts)
    r = asbuilt.refine_pose(Part.makeBox(40, 30, 20), scan)
    assert r["converged"]
    assert r["pose"].shape == (4, 4)
    err = apply(r["pose"], scan) - design_pts
    assert np.abs(err).max() < 0.005, np.abs(err).max()
    assert 0.007 < r["rms"] < 0.013
    assert r["overlap"] > 0.99
    assert len(r["face_residuals"]) == 6 and len(r["iterations"]) >= 2


def test_locked_translation_stays_and_bad_input_is_an_error():
    rng = np.random.default_rng(5)
    design_pts = box_points(rng, noise=0.0)
    truth = pose(0.0, (0, 0, 1), (0.5, 0.2, 0.4))
    scan = apply(np.linalg.inv(truth), design_pts)
    r = asbuilt.refine_pose(Part.makeBox(40, 30, 20), scan, lock=("tz",))
    assert r["converged"]
    # Rotations turn about the scan's centroid: locking tz keeps its z (the top and bottom
    # faces keep their 0.4 mm) while x and y are recovered.
    c = scan.mean(axis=0)
    moved = apply(r["pose"], c[None, :])[0] - c
    assert abs(moved[2]) < 1e-9
    assert np.allclose(moved[:2], [0.5, 0.2], atol=1e-3)
    with pytest.raises(asbuilt.InvalidInputError, match="lock"):
        asbuilt.refine_pose(Part.makeBox(40, 30, 20), scan, lock=("qq",))
    with pytest.raises(asbuilt.InvalidInputError, match="initial pose"):
        asbuilt.refine_pose(Part.makeBox(40, 30, 20), scan, pose=pose(0, (0, 0, 1), (500, 0, 0)))


def test_pose_from_picked_pairs_then_refine():
    rng = np.random.default_rng(6)
    design_pts = box_points(rng)
    truth = pose(25.0, (0, 1, 1), (30.0, -12.0, 5.0))  # far beyond ICP's reach alone
    scan = apply(np.linalg.inv(truth), design_pts)
    picked_design = np.array([[0, 0, 0], [40, 0, 0], [0, 30, 0], [40, 30, 20.0]])
    picked_scan = apply(np.linalg.inv(truth), picked_design) + [[0.2, 0, 0], [0, -0.2, 0], [0, 0, 0.1], [0, 0, 0]]
    start, res = asbuilt.pose_from_pairs(picked_scan, picked_design)
    assert start.shape == (4, 4) and res.shape == (4,) and res.max() > 0.05
    r = asbuilt.refine_pose(Part.makeBox(40, 30, 20), scan, pose=start)
    assert r["converged"]
    assert np.abs(apply(r["pose"], scan) - design_pts).max() < 0.005
    with pytest.raises(asbuilt.InvalidInputError, match="at least 3"):
        asbuilt.pose_from_pairs(picked_scan[:2], picked_design[:2])


def holed_box_points(rng, n=12000, noise=0.01):
    """Points on a 60 x 40 x 20 box with a through hole of radius 5 at (15, 10): one hole breaks
    every symmetry of the box."""
    size = np.array([60.0, 40.0, 20.0])
    area = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    out = []
    for axis in range(3):
        for side in (0.0, 1.0):
            p = rng.random((int(n * area[axis] / (2 * area.sum())), 3)) * size
            p[:, axis] = side * size[axis] + rng.normal(0, noise, len(p))
            if axis == 2:
                p = p[np.hypot(p[:, 0] - 15, p[:, 1] - 10) > 5]
            out.append(p)
    a = rng.random(600) * 2 * np.pi
    r = 5 + rng.normal(0, noise, 600)
    out.append(np.c_[15 + r * np.cos(a), 10 + r * np.sin(a), rng.random(600) * 20])
    return np.vstack(out)


def holed_box():
    return Part.makeBox(60, 40, 20).cut(Part.makeCylinder(5, 20, FreeCAD.Vector(15, 10, 0)))


def test_register_needs_no_initial_pose_and_says_when_it_is_unsure():
    rng = np.random.default_rng(8)
    design_pts = holed_box_points(rng)
    truth = pose(130.0, (1, -2, 0.5), (40.0, -25.0, 60.0))
    scan = apply(np.linalg.inv(truth), design_pts)
    r = asbuilt.register(holed_box(), scan)
    assert r["verdict"] == "success", r["reason"]
    err = apply(r["pose"], scan) - design_pts
    assert np.abs(err).max() < 0.005, np.abs(err).max()
    assert r["score"] > 0.99 and 0.007 < r["rms"] < 0.013
    assert r["weak"] == []
    # The plain box is symmetric: the 180 degree turns fit as well, and the result says so.
    plain = box_points(rng)
    r = asbuilt.register(Part.makeBox(40, 30, 20), apply(np.linalg.inv(truth), plain))
    assert r["verdict"] == "ambiguous", r["reason"]
    assert "symmetric" in r["reason"]
    assert any(a["fit"] > 0.95 * r["fit"] for a in r["alternatives"])
    for a in r["alternatives"]:
        assert a["pose"].shape == (4, 4)
    # A cylinder leaves its spin free: ambiguous, with the rotation about its axis reported.
    t = rng.random(4000) * 2 * np.pi
    cyl = np.c_[10 * np.cos(t), 10 * np.sin(t), rng.random(4000) * 50]
    r = asbuilt.register(Part.makeCylinder(10, 50), cyl, pose=np.eye(4))
    assert r["verdict"] == "ambiguous", r["reason"]
    spin = [w for w in r["weak"] if w["axis_point"] is not None]
    assert spin and abs(abs(spin[0]["direction"][2]) - 1) < 1e-6, r["weak"]
    # Nothing like the design: failed, not an error.
    junk = rng.random((3000, 3)) * 500
    r = asbuilt.register(holed_box(), junk)
    assert r["verdict"] == "failed", r["reason"]
    with pytest.raises(asbuilt.InvalidInputError, match="pose"):
        asbuilt.register(holed_box(), scan, pose=np.eye(3))


def test_segment_puts_points_on_their_faces_and_leaves_the_edges_out():
    rng = np.random.default_rng(12)
    pts = holed_box_points(rng, n=20000, noise=0.005)
    r = asbuilt.segment(holed_box(), pts)
    face = r["face"]
    assert face.shape == (len(pts),) and face.dtype == np.int32
    # Far from every edge (2 mm inside the top face, off the hole), points are on the top face.
    top = (pts[:, 2] > 19.9) & (pts[:, 0] > 2) & (pts[:, 0] < 58) & (pts[:, 1] > 2) & (pts[:, 1] < 38) \
        & (np.hypot(pts[:, 0] - 15, pts[:, 1] - 10) > 7)
    ids, counts = np.unique(face[top], return_counts=True)
    assert counts.max() > 0.99 * top.sum(), (ids, counts)
    # Near an edge: left out, and said why.
    edge = np.abs(pts[:, 2] - 20) < 0.02
    edge &= (np.abs(pts[:, 0] - 60) < 0.1 * r["edge_band"])
    assert edge.sum() > 0 and (face[edge] == -1).all()
    assert {r["unassigned"][i] for i in np.flatnonzero(edge)} == {"edge_band"}
    assert len(r["faces"]) == len(holed_box().Faces)
    assert all(0 <= f["covered"] <= 1 for f in r["faces"])
    with pytest.raises(asbuilt.InvalidInputError, match="max_distance"):
        asbuilt.segment(holed_box(), pts, max_distance=-1)
