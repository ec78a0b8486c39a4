"""The Python API (`asbuilt`, wrapping `asbuilt._native`) on real files, inside FreeCAD's python."""
import threading
import time

import numpy as np
import pytest

import FreeCAD  # noqa: F401  (FreeCAD's OCCT loaded first, as in the GUI)
import Part

import asbuilt
from conftest import data_file, mesh_volume


def test_exception_hierarchy():
    assert issubclass(asbuilt.AsBuiltError, Exception)
    for cls in (asbuilt.InvalidInputError, asbuilt.OcctError, asbuilt.CancelledError):
        assert issubclass(cls, asbuilt.AsBuiltError)
    assert asbuilt.__version__


def test_read_ascii_ply_bunny(bunny_ply):
    c = asbuilt.read_cloud(bunny_ply, units="m")
    pts = c["points"]
    assert pts.shape == (40256, 3) and pts.dtype == np.float64
    assert c["units"] == "m" and c["shift"] == (0.0, 0.0, 0.0)
    assert c["normals"] is None and c["colors"] is None
    # The bunny is about 150 mm across (metres in the file).
    extent = pts.max(axis=0) - pts.min(axis=0)
    assert 100 < extent.max() < 250, extent
    assert c["stations"][0]["name"] == "bun000" and c["stations"][0]["stop"] == 40256
    assert c["stations"][0]["pose"].shape == (4, 4)


def test_read_binary_ply_pawn(pawn_ply):
    c = asbuilt.read_cloud(pawn_ply, units="mm")
    assert c["points"].shape == (204162, 3)
    assert np.isfinite(c["points"]).all()
    assert not any("unit" in w for w in c["warnings"])


def test_unknown_units_warn(bunny_ply):
    c = asbuilt.read_cloud(bunny_ply)
    assert c["units"] == "unknown"
    assert any("unit" in w for w in c["warnings"])


def test_write_read_roundtrip_is_bit_exact(tmp_path, pawn_ply):
    c = asbuilt.read_cloud(pawn_ply, units="mm")
    rng = np.random.default_rng(7)
    n = len(c["points"])
    colors = rng.integers(0, 256, size=(n, 3), dtype=np.uint8)
    scal = rng.normal(size=n)
    out = tmp_path / "copy.ply"
    asbuilt.write_cloud(out, c["points"] + 0.1234567890123, colors=colors, scalars={"dev": scal})
    back = asbuilt.read_cloud(out, units="mm")
    assert np.array_equal(back["points"], c["points"] + 0.1234567890123)
    assert np.array_equal(back["colors"], colors)
    assert np.array_equal(back["scalars"]["dev"], scal)
    with pytest.raises(OSError):
        asbuilt.write_cloud(out, c["points"])  # exists, no overwrite
    asbuilt.write_cloud(out, c["points"], overwrite=True)


def test_e57_stations_round_trip(tmp_path):
    src = data_file("e57", "PDAL_A_moved_B.e57")
    c = asbuilt.read_cloud(str(src))
    assert [(s["name"], s["stop"] - s["start"]) for s in c["stations"]] == [("B2 - Cloud", 2), ("A4 - Cloud", 4)]
    for name in ("back.e57", "back.ply"):
        out = tmp_path / name
        asbuilt.write_cloud(str(out), c, units="m")
        b = asbuilt.read_cloud(str(out))
        assert b["units"] == "m"
        assert [(s["name"], s["start"], s["stop"]) for s in b["stations"]] == \
            [(s["name"], s["start"], s["stop"]) for s in c["stations"]]
        for sa, sb in zip(c["stations"], b["stations"]):
            assert np.allclose(sa["pose"], sb["pose"], rtol=0, atol=1e-9)
        assert np.array_equal(b["points"], c["points"]), name
        assert np.array_equal(b["colors"], c["colors"]) and np.array_equal(b["intensity"], c["intensity"])
    with pytest.raises(asbuilt.InvalidInputError, match="station `s`: pose has 3 numbers"):
        asbuilt.write_cloud(str(tmp_path / "bad.e57"), c["points"],
                            stations=[{"name": "s", "start": 0, "stop": 6, "pose": [1, 2, 3]}])


def test_text_formats(tmp_path):
    pts = np.array([[1.5, 2.0, 3.25], [4.0, 5.0, 6.0], [7.0, 8.5, 9.0]])
    for ext in (".xyz", ".csv", ".txt", ".asc"):
        p = tmp_path / f"c{ext}"
        asbuilt.write_cloud(p, pts)
        back = asbuilt.read_cloud(p, units="mm")
        assert np.array_equal(back["points"], pts), ext
    p = tmp_path / "hand.csv"
    p.write_text("x,y,z,intensity\n1,2,3,0.5\n4,5,6,0.25\n")
    c = asbuilt.read_cloud(p, units="mm")
    assert c["points"].tolist() == [[1, 2, 3], [4, 5, 6]]
    assert c["intensity"].tolist() == [0.5, 0.25]


def test_global_shift(tmp_path):
    pts = np.array([[5.0e8 + 0.125, 3.0e8, 10.0], [5.0e8 + 1.0, 3.0e8 + 2.0, 11.0]])
    p = tmp_path / "utm.ply"
    asbuilt.write_cloud(p, pts)
    c = asbuilt.read_cloud(p, units="mm")
    sx, sy, sz = c["shift"]
    assert sx != 0 and sy != 0
    assert np.array_equal(c["points"] + np.array(c["shift"]), pts)
    off = asbuilt.read_cloud(p, units="mm", global_shift="off")
    assert off["shift"] == (0.0, 0.0, 0.0)


def test_cloud_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        asbuilt.read_cloud(tmp_path / "missing.ply")
    with pytest.raises(OSError):
        asbuilt.read_cloud(tmp_path)  # a directory
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\nzz\n")
    with pytest.raises(asbuilt.InvalidInputError, match="bad.ply"):
        asbuilt.read_cloud(bad)
    trunc = tmp_path / "trunc.ply"
    trunc.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\n"
        b"property float y\nproperty float z\nend_header\n" + b"\0" * 100
    )
    with pytest.raises(asbuilt.InvalidInputError):
        asbuilt.read_cloud(trunc)
    with pytest.raises(asbuilt.InvalidInputError, match="units"):
        asbuilt.read_cloud(bad, units="furlong")
    with pytest.raises(asbuilt.InvalidInputError):
        asbuilt.write_cloud(tmp_path / "x.ply", np.zeros((3, 2)))


def test_shape_info_matches_freecad(screw_step):
    info = asbuilt.read_shape_info(screw_step)
    shape = Part.read(str(screw_step))
    assert info["faces"] == len(shape.Faces) == 10
    assert info["solids"] == len(shape.Solids)


def test_shape_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        asbuilt.read_shape_info(tmp_path / "missing.step")
    with pytest.raises(OSError):
        asbuilt.read_shape_info(tmp_path)
    junk = tmp_path / "junk.step"
    junk.write_text("this is not STEP\n")
    with pytest.raises(asbuilt.AsBuiltError):
        asbuilt.read_shape_info(junk)
    # FreeCAD 0.20 reads this AP242 file as a null shape: an error, never a crash.
    p = data_file("step", "bug29241.stp")
    try:
        info = asbuilt.read_shape_info(p)
    except asbuilt.AsBuiltError:
        pass
    else:
        assert info["faces"] > 0


def test_check_and_roundtrip_screw(screw_step):
    shape = Part.read(str(screw_step))
    brep = shape.exportBrepToString()
    chk = asbuilt.check_brep(brep)
    assert chk["valid"] and chk["info"]["faces"] == 10
    out, report = asbuilt.roundtrip_brep(brep)
    assert report["faces_in"] == 10 and report["faces_out"] == 10
    rebuilt = Part.Shape()
    rebuilt.importBrepFromString(out)
    assert len(rebuilt.Faces) == 10 and rebuilt.isValid()
    assert mesh_volume(rebuilt) == pytest.approx(mesh_volume(shape), rel=1e-4)
    assert report["valid"] and report["closed"]
    summary = asbuilt.design_summary(brep)
    assert [f["id"] for f in summary["faces"]] == list(range(10))
    assert summary["faces"][0]["name"] == "Face1"
    assert {f["kind"] for f in summary["faces"]} <= {
        "plane", "cylinder", "cone", "sphere", "torus", "b_spline", "bspline", "other"}


def test_brep_errors(screw_step):
    brep = Part.read(str(screw_step)).exportBrepToString()
    with pytest.raises(asbuilt.AsBuiltError):
        asbuilt.roundtrip_brep(brep[: len(brep) // 2])  # truncated
    with pytest.raises(asbuilt.InvalidInputError):
        asbuilt.roundtrip_brep("")
    with pytest.raises(asbuilt.AsBuiltError):
        asbuilt.check_brep("garbage")
    with pytest.raises(asbuilt.InvalidInputError, match="sew_tolerance"):
        asbuilt.roundtrip_brep(brep, sew_tolerance=-1.0)
    with pytest.raises(asbuilt.InvalidInputError):
        asbuilt.roundtrip_brep(12)


def test_cancel(screw_step):
    brep = Part.read(str(screw_step)).exportBrepToString()
    p = asbuilt.Progress()
    p.cancel()
    with pytest.raises(asbuilt.CancelledError):
        asbuilt.roundtrip_brep(brep, progress=p)
    p2 = asbuilt.Progress()
    asbuilt.roundtrip_brep(brep, progress=p2)
    assert p2.fraction() == 1.0 and not p2.is_cancelled()


def test_gil_released_while_reading(pawn_ply):
    """Another Python thread keeps running while a native call works."""
    ticks = []
    done = threading.Event()

    def ticker():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=ticker)
    t.start()
    try:
        t0 = time.perf_counter()
        for _ in range(3):
            asbuilt.read_cloud(pawn_ply, units="mm")
        t1 = time.perf_counter()
    finally:
        done.set()
        t.join()
    inside = [x for x in ticks if t0 < x < t1]
    # With the GIL held for the whole call the ticker would stall; allow for a slow machine.
    assert len(inside) >= max(3, int((t1 - t0) / 0.001 / 20)), (len(inside), t1 - t0)


def test_panic_becomes_asbuilt_error():
    """A Rust panic must not reach Python as PanicException (a BaseException)."""
    with pytest.raises(asbuilt.AsBuiltError, match="internal: test panic"):
        asbuilt._native._test_panic()
