//! `asbuilt info` and `asbuilt convert` on the real point clouds: counts as plain numbers,
//! stations, exit codes, and a multi-station E57 written and read back.
use std::path::PathBuf;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

fn real(rel: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel);
    p.to_string_lossy().into_owned()
}

fn asbuilt(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run asbuilt")
}

fn stdout(out: &Output) -> String {
    assert!(out.status.success(), "exit {:?}, stderr: {}", out.status, String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout.clone()).unwrap()
}

#[test]
fn info_prints_counts_and_stations_as_plain_numbers() {
    let text = stdout(&asbuilt(&["info", &real("e57/pumpAVisualReferenceImage.e57")]));
    assert!(text.lines().any(|l| l == "records   155201"), "{text}");
    assert!(text.lines().any(|l| l == "stations  1"), "{text}");
    let station = text.lines().find(|l| l.ends_with("pumpA")).expect("a station line");
    assert_eq!(station.split_whitespace().nth(1), Some("155201"), "{station}");
    assert!(text.contains("fields    x y z red green blue intensity row column"), "{text}");

    let two = stdout(&asbuilt(&["info", &real("e57/PDAL_A_B.e57")]));
    let counts: Vec<&str> =
        two.lines().filter(|l| l.contains(" - Cloud")).map(|l| l.split_whitespace().nth(1).unwrap()).collect();
    assert_eq!(counts, ["2", "4"], "{two}");

    let j: serde_json::Value =
        serde_json::from_str(&stdout(&asbuilt(&["info", "--json", "--units", "ft", &real("las/simple.las")]))).unwrap();
    assert_eq!(j["points"], 1065);
    assert_eq!(j["units"], "ft");
    let min_x = j["bounds_mm"]["min"][0].as_f64().unwrap();
    assert!((min_x / 304.8 - 635_619.85).abs() < 1e-3, "min x {min_x} mm");
}

#[test]
fn info_and_convert_fail_with_exit_2_naming_the_file() {
    let dir = std::env::temp_dir().join(format!("asbuilt_cli_io_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("junk.e57");
    std::fs::write(&bad, b"ASTM-E57 but nothing else").unwrap();
    for args in [vec!["info", bad.to_str().unwrap()], vec!["convert", bad.to_str().unwrap(), "out.ply"]] {
        let out = asbuilt(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("junk.e57"), "{args:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn convert_writes_a_multi_station_e57() {
    let dir = std::env::temp_dir().join(format!("asbuilt_cli_io_e57_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("ab.e57");
    stdout(&asbuilt(&["convert", &real("e57/PDAL_A_moved_B.e57"), out.to_str().unwrap()]));
    let a: serde_json::Value =
        serde_json::from_str(&stdout(&asbuilt(&["info", "--json", &real("e57/PDAL_A_moved_B.e57")]))).unwrap();
    let b: serde_json::Value = serde_json::from_str(&stdout(&asbuilt(&["info", "--json", out.to_str().unwrap()]))).unwrap();
    for key in ["points", "fields", "bounds_mm", "units"] {
        assert_eq!(a[key], b[key], "{key}");
    }
    let names = |v: &serde_json::Value| v["stations"].as_array().unwrap().iter().map(|s| s["name"].clone()).collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b));
    // Never over an existing file without --overwrite.
    let again = asbuilt(&["convert", &real("e57/PDAL_A_moved_B.e57"), out.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}
