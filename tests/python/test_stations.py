"""asbuilt.detect_spheres / asbuilt.join_stations: the generator's inlet channel from 3 stations
(each in its own scanner frame, noise 0.05 mm, 6 sphere targets of 12 mm) joined from no pose;
without targets the join fails and says so; bad input raises InvalidInputError."""
import numpy as np
import pytest

import FreeCAD  # noqa: F401  (FreeCAD's OCCT loaded first, as in the GUI)

import asbuilt

SIGMA = 0.05
RADIUS = 12.0
CENTRES = [[190, 30, 40], [-170, 90, 80], [20, -190, 150], [-60, 180, 210], [150, -120, 230], [-180, -100, 20]]


@pytest.fixture(scope="module")
def inlet(tmp_path_factory):
    d = tmp_path_factory.mktemp("inlet")
    params = {
        "name": "inlet",
        "design": {"kind": "inlet"},
        "deformation": {"amplitude": 0.0},
        "deformed_cad": {"enabled": False},
        "scan": {"noise_sigma": SIGMA, "stations": 3, "spacing": 2.5, "elevations_deg": [45.0, -45.0],
                 "target_radius": RADIUS, "targets": 0, "target_centres": CENTRES},
    }
    truth = asbuilt.synth("inlet", 11, d, params)
    stations = [asbuilt.read_cloud(str(d / f"station_{k:02d}.ply"), units="mm")["points"] for k in range(3)]
    poses = [np.array(s["pose"], dtype=float).reshape(4, 4) for s in truth["stations"]]
    return stations, poses


def apply(m, p):
    return p @ m[:3, :3].T + m[:3, 3]


def test_spheres_are_the_targets(inlet):
    stations, poses = inlet
    found = asbuilt.detect_spheres(stations[0], RADIUS)
    assert len(found) >= 3
    for s in found:
        c = apply(poses[0], s["centre"][None, :])[0]
        assert np.min(np.linalg.norm(np.asarray(CENTRES, float) - c, axis=1)) < 0.8 * SIGMA, s
        assert abs(s["rms"] - SIGMA) < 0.3 * SIGMA and s["cap_deg"] > 30
    with pytest.raises(asbuilt.InvalidInputError, match="radius"):
        asbuilt.detect_spheres(stations[0], 0.0)
    with pytest.raises(asbuilt.InvalidInputError, match="min_points"):
        asbuilt.detect_spheres(stations[0], RADIUS, options={"min_points": 2})


def test_three_stations_join_within_half_sigma(inlet):
    stations, poses = inlet
    progress = asbuilt.Progress()
    r = asbuilt.join_stations(stations, target_radius=RADIUS, progress=progress)
    assert r["success"], r["verdict"]
    assert [s["start"] for s in r["stations"]] == ["pinned", "targets", "targets"]
    est = r["poses"]
    np.testing.assert_allclose(est[0], np.eye(4), atol=0)
    for k in (1, 2):
        moved = poses[0] @ np.linalg.inv(est[0]) @ est[k]
        d = np.linalg.norm(apply(moved, stations[k]) - apply(poses[k], stations[k]), axis=1).max()
        assert d <= 0.5 * SIGMA, (k, d)
    assert len(r["targets"]) >= 6 and all(t["residual"] < SIGMA for t in r["targets"])
    assert any(e["icp"] is not None and e["used"] for e in r["edges"])


def test_without_targets_the_join_fails(inlet):
    stations, _ = inlet
    r = asbuilt.join_stations(stations)
    assert not r["success"]
    assert "targets missing" in r["verdict"]["reason"]
    with pytest.raises(asbuilt.InvalidInputError, match="1 initial poses for 3 stations"):
        asbuilt.join_stations(stations, poses=[np.eye(4)], target_radius=RADIUS)
    with pytest.raises(asbuilt.InvalidInputError, match="min_overlap"):
        asbuilt.join_stations(stations, target_radius=RADIUS, params={"min_overlap": 0})
    with pytest.raises(asbuilt.InvalidInputError, match="stations\\[1\\]"):
        asbuilt.join_stations([stations[0], np.zeros((4, 2))], target_radius=RADIUS)


def test_two_bunny_views_join_from_their_geometry():
    """Two Stanford bunny views 34° apart (metres, read as mm), no targets and no poses: the
    geometry-only start (coarse=True) and ICP recover bun.conf's relative pose to 0.2° / 0.5 mm
    (largest point displacement); without it the join fails."""
    from conftest import data_file

    views = [asbuilt.read_cloud(str(data_file("stanford_bunny", f)), units="m", global_shift="off")["points"]
             for f in ("bun000.ply", "bun045.ply")]
    r = asbuilt.join_stations(views, coarse=True)
    assert r["success"], r["verdict"]
    assert [s["start"] for s in r["stations"]] == ["pinned", "coarse"]
    # bun.conf: bun045 = R(q)ᵀ p + t with q = (0.00548449, -0.294635, -0.0038555, 0.955586) (x, y, z, w).
    x, y, z, w = 0.00548449, -0.294635, -0.0038555, 0.955586
    rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                   [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                   [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    truth = np.eye(4)
    truth[:3, :3] = rq.T
    truth[:3, 3] = [-52.0211, -0.383981, -10.9223]
    est = r["poses"][1]
    d = np.linalg.norm((views[1] @ est[:3, :3].T + est[:3, 3]) - (views[1] @ truth[:3, :3].T + truth[:3, 3]), axis=1)
    angle = np.degrees(np.arccos(np.clip((np.trace(est[:3, :3].T @ truth[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 0.2 and d.max() < 0.5, (angle, d.max())
    assert not asbuilt.join_stations(views)["success"]
