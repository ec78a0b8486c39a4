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
