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
