"""Compute normals in FreeCAD (``asbuilt_fc.objects.normals``), headless: unit normals that
agree with the true normals of a synthetic plane and sphere, oriented towards each station's
scanner when the scan has scanner poses, stored in the scan's cloud file (one undo step,
points untouched) and kept through save + reload and through Clean scan."""
import numpy as np
import pytest

import FreeCAD

import asbuilt
from asbuilt_fc.objects import clean, normals, scan
from test_clean import sphere

SHIFT = np.array([4.0e6, 2.0e6, 100.0])


def _angles(n, truth):
    """Angle (degrees) between each normal and its true normal, sign ignored."""
    c = np.abs(np.sum(n * truth, axis=1)) / np.linalg.norm(n, axis=1) / np.linalg.norm(truth, axis=1)
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


def tilted_plane(seed=3, sigma=0.03):
    """A 50 x 50 grid at 1 mm in the plane through the origin with normal (1, 2, 6)/|.|,
    noise sigma along the normal (0.03 x spacing); returns (points, true unit normal)."""
    rng = np.random.default_rng(seed)
    nrm = np.array([1.0, 2.0, 6.0])
    nrm /= np.linalg.norm(nrm)
    u = np.cross(nrm, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(nrm, u)
    g = np.stack(np.meshgrid(np.arange(50.0), np.arange(50.0)), -1).reshape(-1, 2)
    pts = g[:, :1] * u + g[:, 1:] * v + rng.normal(0.0, sigma, (len(g), 1)) * nrm
    return pts, nrm


def _scan(doc, tmp_path, pts, name, stations=None, shift=SHIFT):
    path = tmp_path / f"{name}.ply"
    asbuilt.write_cloud(path, pts + shift, stations=stations)
    return scan.make_scan(str(path), doc, units="mm")


def test_plane_normals_are_unit_true_and_consistent(doc, tmp_path):
    pts, truth = tilted_plane()
    s = _scan(doc, tmp_path, pts, "plane")
    before = scan.load_cloud(s)
    assert before["normals"] is None
    normals.make_normals(s)
    c = scan.load_cloud(s)
    n = c["normals"]
    assert n.shape == pts.shape and n.dtype == np.float64
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    ang = _angles(n, np.broadcast_to(truth, n.shape))
    assert np.median(ang) < 1.0, np.median(ang)
    assert np.percentile(ang, 95) < 3.0
    d = n @ truth
    assert (d > 0).all() or (d < 0).all()  # one side over the whole plane
    # The points (and the global shift) are untouched, bit for bit.
    assert np.array_equal(c["points"], before["points"]) and c["shift"] == before["shift"]
    assert s.NormalsK == 20 and s.NormalsOrientation == "consistent" and normals.has_normals(s)
    assert s.PointCount == len(pts) and s.isValid()


def test_sphere_normals_match_the_radial_direction(doc, tmp_path):
    pts, truth = sphere(4000, 20.0)
    s = _scan(doc, tmp_path, pts, "sphere")
    normals.make_normals(s, k=20)
    n = scan.load_cloud(s)["normals"]
    ang = _angles(n, truth)
    assert np.median(ang) < 1.0, np.median(ang)
    d = np.sum(n * truth, axis=1)
    assert (d > 0).all() or (d < 0).all()  # consistent over the closed surface


def test_stations_with_poses_orient_towards_their_scanner(doc, tmp_path):
    pts, truth = tilted_plane(sigma=0.02)
    half = len(pts) // 2
    above = (pts.mean(axis=0) + 80.0 * truth + SHIFT).tolist()
    below = (pts.mean(axis=0) - 80.0 * truth + SHIFT).tolist()

    def pose(o):
        m = np.eye(4)
        m[:3, 3] = o
        return m

    stations = [{"name": "up", "start": 0, "stop": half, "pose": pose(above)},
                {"name": "down", "start": half, "stop": len(pts), "pose": pose(below)}]
    s = _scan(doc, tmp_path, pts, "two", stations=stations)  # survey coordinates: shifted on import
    cloud = scan.load_cloud(s)
    assert len(normals.stations_with_poses(cloud)) == 2
    normals.make_normals(s)
    assert s.NormalsOrientation == "stations"
    n = scan.load_cloud(s)["normals"]
    assert (n[:half] @ truth > 0.9).all()   # facing the scanner above
    assert (n[half:] @ truth < -0.9).all()  # facing the scanner below
    assert np.median(_angles(n, np.broadcast_to(truth, n.shape))) < 1.0
    # A plain file's single identity station gives no scanner position.
    plain = _scan(doc, tmp_path, pts, "plain")
    assert normals.stations_with_poses(scan.load_cloud(plain)) == []
    with pytest.raises(asbuilt.InvalidInputError, match="no scanner poses"):
        normals.make_normals(plain, orientation="stations")


def test_normals_are_one_undo_step(doc, tmp_path):
    pts, _ = tilted_plane()
    s = _scan(doc, tmp_path, pts, "plane")
    names, undo = sorted(o.Name for o in doc.Objects), doc.UndoCount
    normals.make_normals(s)
    assert doc.UndoCount == undo + 1 and doc.UndoNames[0] == "AsBuilt: compute normals"
    assert sorted(o.Name for o in doc.Objects) == names  # stored in place: no new object
    n = scan.load_cloud(s)["normals"]
    doc.undo()
    assert scan.load_cloud(s)["normals"] is None
    doc.redo()
    assert np.array_equal(scan.load_cloud(s)["normals"], n)


def test_normals_survive_save_reload_and_clean(doc, tmp_path):
    pts, truth = tilted_plane()
    pts = np.vstack([pts, [[10.0, 10.0, 60.0]]])  # one far outlier for Clean to remove
    s = _scan(doc, tmp_path, pts, "plane")
    normals.make_normals(s)
    ref = scan.load_cloud(s)
    name = s.Name
    path = str(tmp_path / "normals.FCStd")
    doc.saveAs(path)
    FreeCAD.closeDocument(doc.Name)
    d2 = FreeCAD.openDocument(path)
    try:
        o = d2.getObject(name)
        c = scan.load_cloud(o)
        assert np.array_equal(c["normals"], ref["normals"])
        assert np.array_equal(c["points"], ref["points"])
        assert o.NormalsK == 20 and o.NormalsOrientation == "consistent"
        d2.recompute()
        assert o.isValid()
        # Clean keeps the stored normals of the kept points.
        cl = clean.make_clean(o)
        keep = asbuilt.clean_cloud(c["points"])["keep"]
        assert not keep[-1] and cl.PointCount == keep.sum()
        assert np.array_equal(scan.load_cloud(cl)["normals"], c["normals"][keep])
    finally:
        FreeCAD.closeDocument(d2.Name)


def test_normals_errors_leave_the_document_unchanged(doc, tmp_path):
    pts, _ = tilted_plane()
    s = _scan(doc, tmp_path, pts, "plane")
    names, undo = sorted(o.Name for o in doc.Objects), doc.UndoCount
    with pytest.raises(asbuilt.InvalidInputError, match="not an AsBuilt scan"):
        normals.make_normals(s.Display)
    with pytest.raises(asbuilt.InvalidInputError, match=r"\bk\b"):
        normals.make_normals(s, k=1)
    p = asbuilt.Progress()
    p.cancel()
    with pytest.raises(asbuilt.CancelledError):
        normals.make_normals(s, progress=p)
    assert sorted(o.Name for o in doc.Objects) == names and doc.UndoCount == undo
    assert scan.load_cloud(s)["normals"] is None and not normals.has_normals(s)
