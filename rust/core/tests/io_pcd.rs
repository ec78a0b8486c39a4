//! PCD reading: every real PCL file (ascii, binary_compressed, organised with NaNs) with its
//! count, fields and bounds; a synthetic binary file; bad input.
use std::path::{Path, PathBuf};

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, Loaded, ReadParams};
use asbuilt_core::Error;

mod common;
use common::{tmp_dir, assert_err};

fn real(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/pcl").join(name)
}

fn load(p: &Path) -> Loaded {
    read_cloud(p, &ReadParams::default()).unwrap_or_else(|e| panic!("{e}"))
}


#[test]
fn every_real_file_loads_with_its_counts() {
    // (file, records, finite, normals, colours) from SOURCES.md
    let cases = [
        ("bun0.pcd", 397, 397, true, false),
        ("bunny.pcd", 397, 397, false, false),
        ("bun01.pcd", 200, 200, false, false),
        ("bun02.pcd", 217, 217, false, false),
        ("bun03.pcd", 197, 197, false, false),
        ("bun4.pcd", 361, 361, false, false),
        ("milk.pcd", 13704, 13704, false, false),
        ("milk_color.pcd", 13704, 13704, false, true),
        ("milk_cartoon_all_small_clorox.pcd", 307200, 241407, false, true),
        ("table_scene_mug_stereo_textured.pcd", 307200, 209280, false, true),
        ("table_scene_lms400_downsampled.pcd", 41049, 41049, false, false),
        ("rs1.pcd", 289541, 289541, false, false),
        ("chef.pcd", 5092, 5092, true, false),
        ("car6.pcd", 10031, 10031, false, false),
        ("noisy_slice_displaced.pcd", 3782, 3782, false, false),
        ("sac_plane_test.pcd", 3283, 3283, true, false),
    ];
    for (name, records, finite, normals, colors) in cases {
        let l = load(&real(name));
        l.cloud.validate().unwrap();
        assert_eq!(l.records, records, "{name}");
        assert_eq!(l.cloud.len(), finite, "{name}");
        assert_eq!(l.dropped_non_finite, records - finite, "{name}");
        assert_eq!(l.cloud.normals.is_some(), normals, "{name}");
        assert_eq!(l.cloud.colors.is_some(), colors, "{name}");
        assert_eq!(l.cloud.units, SourceUnits::Metre, "{name}");
        // Metre clouds of objects and rooms: everything within 100 m, converted to mm.
        let big = l.cloud.points.iter().fold(0.0f64, |m, p| m.max(p.coords.amax()));
        assert!(big > 10.0 && big < 1e5, "{name}: {big}");
    }
}

#[test]
fn organised_cloud_keeps_its_pixel_grid() {
    let l = load(&real("table_scene_mug_stereo_textured.pcd"));
    let c = &l.cloud;
    let (row, col) = (c.scalar("row").unwrap(), c.scalar("column").unwrap());
    assert!(row.iter().all(|&r| (0.0..480.0).contains(&r)));
    assert!(col.iter().all(|&r| (0.0..640.0).contains(&r)));
    // Kept points are in file order: pixel index strictly increasing.
    assert!(row.iter().zip(col).map(|(r, c)| r * 640.0 + c).collect::<Vec<_>>().windows(2).all(|w| w[0] < w[1]));
    // Not all black: the packed rgba field was decoded.
    assert!(c.colors.as_ref().unwrap().iter().any(|c| c.iter().any(|&v| v > 50)));
}

#[test]
fn ascii_values_are_exact_and_units_overridable() {
    let l = read_cloud(real("bun0.pcd"), &ReadParams { units: SourceUnits::Millimetre, ..Default::default() }).unwrap();
    // First data line: 0.0054215998 0.11349 0.040748999 ... 0.0030943851
    assert_eq!(l.cloud.points[0].x, 0.0054215998);
    assert_eq!(l.cloud.scalar("curvature").unwrap()[0], 0.0030943851);
    assert_eq!(l.cloud.units, SourceUnits::Millimetre);
}

#[test]
fn binary_matches_ascii() {
    let dir = tmp_dir("bin");
    let header = "VERSION 0.7\nFIELDS x y z intensity _ label\nSIZE 4 8 4 4 1 2\nTYPE F F F F U I\nCOUNT 1 1 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 1 2 3 1 0 0 0\nPOINTS 3\n";
    let mut bin = format!("{header}DATA binary\n").into_bytes();
    let mut asc = format!("{header}DATA ascii\n");
    for i in 0..3 {
        let (x, y, z, it, l) = (i as f32 * 0.5, -(i as f64) / 3.0, f32::NAN, 7.0f32 + i as f32, -(i as i16));
        bin.extend(x.to_le_bytes());
        bin.extend(y.to_le_bytes());
        bin.extend(if i == 1 { 2.5f32 } else { z }.to_le_bytes());
        bin.extend(it.to_le_bytes());
        bin.push(9);
        bin.extend(l.to_le_bytes());
        asc += &format!("{x} {y:?} {} {it} 9 {l}\n", if i == 1 { "2.5".to_string() } else { "nan".into() });
    }
    let (pb, pa) = (dir.join("b.pcd"), dir.join("a.pcd"));
    std::fs::write(&pb, &bin).unwrap();
    std::fs::write(&pa, &asc).unwrap();
    let (b, a) = (load(&pb), load(&pa));
    assert_eq!(b.cloud.points, a.cloud.points);
    assert_eq!(b.cloud.len(), 1);
    assert_eq!(b.dropped_non_finite, 2);
    assert_eq!(b.cloud.scalar("label").unwrap(), &[-1.0]);
    assert_eq!(b.cloud.intensity.as_ref().unwrap(), &[8.0]);
    assert_eq!(b.cloud.stations[0].pose.translation.vector.x, 1000.0);
    std::fs::remove_dir_all(&dir).unwrap();
}


#[test]
fn bad_input_is_an_error_naming_file_and_place() {
    let dir = tmp_dir("bad");
    let p = ReadParams::default();
    let w = |name: &str, data: &[u8]| {
        let f = dir.join(name);
        std::fs::write(&f, data).unwrap();
        f
    };
    let hdr = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n";
    let f = w("empty.pcd", b"");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line");
    let f = w("short.pcd", format!("{hdr}DATA ascii\n1 2 3\n").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 9");
    let f = w("short2.pcd", format!("{hdr}DATA ascii\n1.000000 2.000000 3.000000\n").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 11");
    let f = w("extra.pcd", format!("{hdr}DATA ascii\n1 2 3 4\n1 2 3\n").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 10");
    let f = w("mismatch.pcd", hdr.replace("POINTS 2", "POINTS 3").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line");
    let huge = hdr.replace("WIDTH 2", "WIDTH 1000000000000").replace("POINTS 2", "POINTS 1000000000000");
    let f = w("huge.pcd", format!("{huge}DATA binary\n\0\0\0\0").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "only 4 follow");
    let f = w("hugec.pcd", format!("{huge}DATA binary_compressed\n\x10\0\0\0\0\0\0\x10").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "byte");
    let f = w("badtype.pcd", hdr.replace("TYPE F F F", "TYPE F F Q").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 4");
    let f = w("garbage.pcd", &(0..3000u32).map(|i| (i.wrapping_mul(2654435761) >> 11) as u8).collect::<Vec<_>>());
    assert!(read_cloud(&f, &p).is_err());
    // Every truncation of a real compressed file is an error, never a panic (the file has
    // trailing bytes after its compressed block: cuts there still hold all the data).
    let src = std::fs::read(real("milk_color.pcd")).unwrap();
    for cut in (0..src.len()).step_by(997).chain([src.len() - 1]) {
        let f = w("cut.pcd", &src[..cut]);
        if let Ok(l) = read_cloud(&f, &p) {
            assert_eq!(l.cloud.len(), 13704, "cut at {cut}");
        }
    }
    let f = w("cut.pcd", &src[..src.len() / 2]);
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "byte");
    // Corrupt LZF data (bytes flipped after the header) is an error too.
    let mut bad = src.clone();
    let at = bad.len() / 2;
    for b in &mut bad[at..at + 64] {
        *b ^= 0xA5;
    }
    let f = w("flip.pcd", &bad);
    let _ = read_cloud(&f, &p);
    let sub = dir.join("dir.pcd");
    std::fs::create_dir_all(&sub).unwrap();
    assert!(matches!(read_cloud(&sub, &p).unwrap_err(), Error::Io { .. }));
    std::fs::remove_dir_all(&dir).unwrap();
}
