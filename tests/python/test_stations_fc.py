"""Join stations in a headless document: three AsBuilt scans of the generator's inlet channel
(one station each, in its own scanner frame, noise 0.05 mm, 6 sphere targets of 12 mm) are
joined into the first one's frame by setting their display Placements, in one undo step; the
run is recorded on every scan and survives save and reload; without targets the join fails
and the document is left as it was."""
import json

import numpy as np
import pytest

import FreeCAD

import asbuilt
from asbuilt_fc.objects import deviation, scan, stations

SIGMA = 0.05
RADIUS = 12.0


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    d = tmp_path_factory.mktemp("inlet_fc")
    params = {
        "name": "inlet", "design": {"kind": "inlet"},
        "deformation": {"amplitude": 0.0}, "deformed_cad": {"enabled": False},
        "scan": {"noise_sigma": SIGMA, "stations": 3, "spacing": 2.5, "elevations_deg": [45.0, -45.0],
                 "target_radius": RADIUS, "targets": 0,
                 "target_centres": [[190, 30, 40], [-170, 90, 80], [20, -190, 150], [-60, 180, 210],
                                    [150, -120, 230], [-180, -100, 20]]},
    }
    truth = asbuilt.synth("inlet", 11, d, params)
    files = [str(d / f"station_{k:02d}.ply") for k in range(3)]
    poses = [np.array(s["pose"], dtype=float).reshape(4, 4) for s in truth["stations"]]
    return files, poses


def _placements(scans):
    return [np.array(s.Display.Placement.toMatrix().A).reshape(4, 4) for s in scans]


def test_join_sets_the_placements_in_one_undo_step(doc, case, tmp_path):
    files, truth = case
    scans = [scan.make_scan(f, doc, units="mm") for f in files]
    doc.recompute()
    before = _placements(scans)
    r = stations.join_stations(scans, target_radius=RADIUS)
    assert r["success"] and r["started_from"] == "targets"
    # Relative to the first scan (which stays put), every scan lands where the truth puts it.
    p = [deviation.scan_pose(s) for s in scans]
    np.testing.assert_allclose(_placements(scans)[0], before[0], atol=0)
    for k in (1, 2):
        pts = asbuilt.read_cloud(files[k], units="mm")["points"]
        est = truth[0] @ np.linalg.inv(p[0]) @ p[k]
        d = np.linalg.norm((pts @ est[:3, :3].T + est[:3, 3]) - (pts @ truth[k][:3, :3].T + truth[k][:3, 3]), axis=1)
        assert d.max() <= 0.5 * SIGMA, (k, d.max())
    rec = json.loads(scans[1].StationJoin)
    assert rec["verdict"]["status"] == "success" and rec["station"] == 1 and rec["scans"] == [s.Name for s in scans]
    assert rec["targets"] and all(t["residual"] < SIGMA for t in rec["targets"])
    # One undo step puts every scan back.
    doc.undo()
    for a, b in zip(_placements(scans), before):
        np.testing.assert_allclose(a, b, atol=1e-12)
    doc.redo()
    assert not np.allclose(_placements(scans)[1], before[1], atol=1e-6)
    # The record survives save and reload.
    path = str(tmp_path / "joined.FCStd")
    doc.saveAs(path)
    name1, placement1 = scans[1].Name, _placements(scans)[1]
    FreeCAD.closeDocument(doc.Name)
    d2 = FreeCAD.openDocument(path)
    try:
        s1 = d2.getObject(name1)
        assert json.loads(s1.StationJoin)["verdict"]["status"] == "success"
        # FreeCAD writes a Placement with fewer digits than a double holds (0.4 µm measured here);
        # the pose itself is kept in full in StationJoin.
        np.testing.assert_allclose(_placements([s1])[0], placement1, atol=1e-3)
        np.testing.assert_allclose(np.reshape(json.loads(s1.StationJoin)["pose"], (4, 4)), deviation.scan_pose(s1), atol=1e-3)
    finally:
        FreeCAD.closeDocument(d2.Name)


def test_without_targets_the_join_fails_and_nothing_changes(doc, case):
    files, _ = case
    scans = [scan.make_scan(f, doc, units="mm") for f in files]
    doc.recompute()
    before = _placements(scans)
    undo = doc.UndoCount
    with pytest.raises(asbuilt.AsBuiltError, match="targets missing"):
        stations.join_stations(scans)
    for a, b in zip(_placements(scans), before):
        np.testing.assert_allclose(a, b, atol=0)
    assert doc.UndoCount == undo and all("StationJoin" not in s.PropertiesList for s in scans)
    with pytest.raises(asbuilt.InvalidInputError, match="at least 2"):
        stations.join_stations(scans[:1], target_radius=RADIUS)
