//! Issue 26, items 5 and 6: a BREP whose table count is larger than the file made OCCT loop
//! for hours (every command hung); the first half of `hammer.iges` read as a valid model with
//! 23 of its 45 faces. Now both are refused before OCCT reads them, with an error naming the
//! file and what is wrong, and real files still read.
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use asbuilt_occt::precheck::{check_brep_counts, check_iges_complete};
use asbuilt_occt::Shape;

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt-issue26-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Runs `f` on its own thread and gives up after `secs`: the hang this guards against would
/// otherwise hang the suite (the thread is left to the end of the test process).
fn within<T: Send + 'static>(secs: u64, what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(Duration::from_secs(secs)).unwrap_or_else(|_| panic!("{what}: still running after {secs} s"))
}

/// The screw as OCCT BREP text, with its `Curve2ds` count replaced by `count`.
fn screw_brep_with_curve2ds(count: &str) -> (String, String) {
    let brep = Shape::read(real("step/screw.step")).unwrap().to_brep_string().unwrap();
    let line = brep.lines().find(|l| l.starts_with("Curve2ds ")).expect("a Curve2ds table").to_string();
    let inflated = brep.replacen(&line, &format!("Curve2ds {count}"), 1);
    assert_ne!(inflated, brep);
    (brep, inflated)
}

#[test]
fn inflated_brep_count_is_refused_naming_file_table_and_count() {
    let (brep, inflated) = screw_brep_with_curve2ds("92000000000");
    let p = tmp("screw_inflated.brep");
    std::fs::write(&p, &inflated).unwrap();
    let q = p.clone();
    let e = within(20, "Shape::read of an inflated BREP", move || Shape::read(&q).map(|s| s.info().unwrap().faces));
    let e = e.expect_err("an inflated count must be refused").to_string();
    for part in [p.to_str().unwrap(), "Curve2ds", "92000000000"] {
        assert!(e.contains(part), "`{part}` missing from: {e}");
    }
    let e = within(20, "Shape::from_brep_string of an inflated BREP", move || {
        Shape::from_brep_string(&inflated).map(|s| s.info().unwrap().faces)
    });
    let e = e.expect_err("an inflated count must be refused").to_string();
    assert!(e.starts_with("read BREP string: corrupt BREP: table `Curve2ds`"), "{e}");
    assert!(e.contains("declares 92000000000 entries"), "{e}");

    // The file OCCT wrote passes the check and reads back whole.
    assert_eq!(check_brep_counts(brep.as_bytes()), Ok(()));
    let whole = tmp("screw.brep");
    std::fs::write(&whole, &brep).unwrap();
    assert_eq!(Shape::read(&whole).unwrap().info().unwrap().faces, 10);
}

#[test]
fn every_brep_table_count_is_checked_in_a_real_file() {
    let brep = Shape::read(real("iges/hammer.iges")).unwrap().to_brep_string().unwrap();
    assert_eq!(check_brep_counts(brep.as_bytes()), Ok(()));
    let len = brep.len();
    for table in [
        "Locations",
        "Curve2ds",
        "Curves",
        "Polygon3D",
        "PolygonOnTriangulations",
        "Surfaces",
        "Triangulations",
        "TShapes",
    ] {
        let line = brep.lines().find(|l| l.split_whitespace().next() == Some(table));
        let line = line.unwrap_or_else(|| panic!("no {table} table"));
        // A count one file-length larger than what the file can hold.
        let bad = brep.replacen(&format!("\n{line}\n"), &format!("\n{table} {len}\n"), 1);
        assert_ne!(bad, brep);
        let e = check_brep_counts(bad.as_bytes()).expect_err(table).to_string();
        assert!(e.contains(&format!("`{table}`")) && e.contains(&format!("declares {len} entries")), "{e}");
    }
}

fn first_half(src: &Path, name: &str) -> PathBuf {
    let data = std::fs::read(src).unwrap();
    let p = tmp(name);
    std::fs::write(&p, &data[..data.len() / 2]).unwrap();
    p
}

#[test]
fn half_an_iges_is_refused_naming_the_missing_terminate() {
    asbuilt_occt::catch_occt_signals().unwrap();
    let p = first_half(&real("iges/hammer.iges"), "hammer_half.iges");
    let e = Shape::read(&p).map(|s| s.info().unwrap().faces);
    let e = e.expect_err("half of hammer.iges must not read as a model").to_string();
    assert!(e.contains("hammer_half.iges: truncated IGES: the Terminate section is missing"), "{e}");
    // hammer.iges has 1302 DE records (651 entries) pointing to 11517 parameter lines.
    assert!(e.contains("of the 11517 its 651 directory entries point to"), "{e}");

    let p = first_half(&real("iges/bearing.iges"), "bearing_half.iges");
    let e = Shape::read(&p).map(|s| s.info().unwrap().faces).expect_err("half of bearing.iges").to_string();
    assert!(e.contains("bearing_half.iges: truncated IGES: the Terminate section is missing"), "{e}");

    // A file cut in the middle whose Terminate record survives: the counts say what is missing.
    let data = std::fs::read_to_string(real("iges/hammer.iges")).unwrap();
    let lines: Vec<&str> = data.lines().collect();
    let spliced = [&lines[..5000], &lines[lines.len() - 1..]].concat().join("\n");
    let p = tmp("hammer_spliced.iges");
    std::fs::write(&p, spliced).unwrap();
    let e = Shape::read(&p).map(|s| s.info().unwrap().faces).expect_err("a spliced IGES").to_string();
    assert!(e.contains("the Terminate record declares 11517 Parameter Data records, the file has 3693"), "{e}");
}

#[test]
fn complete_iges_files_still_read() {
    for (file, faces) in [("iges/hammer.iges", 45), ("iges/bearing.iges", 0)] {
        let data = std::fs::read(real(file)).unwrap();
        assert_eq!(check_iges_complete(&data), Ok(()), "{file}");
        let n = Shape::read(real(file)).unwrap().info().unwrap().faces;
        assert!(n > 0 && (faces == 0 || n == faces), "{file}: {n} faces");
        // CR LF line ends and a trailing blank line pass too.
        let crlf = String::from_utf8(data).unwrap().replace('\n', "\r\n") + "\r\n";
        assert_eq!(check_iges_complete(crlf.as_bytes()), Ok(()), "{file} with CR LF");
    }
    // What OCCT itself writes.
    let p = tmp("screw.iges");
    Shape::read(real("step/screw.step")).unwrap().write(&p).unwrap();
    assert_eq!(check_iges_complete(&std::fs::read(&p).unwrap()), Ok(()));
    assert_eq!(Shape::read(&p).unwrap().info().unwrap().faces, 10);
}

/// The screw as BREP (V3, from the bridge, or V1, FreeCAD's) with one polygon, one polygon on
/// triangulation and one triangulation added to its tables (referenced by no shape).
fn screw_with_meshes(v1: bool, nodes: &str) -> String {
    let mut brep = Shape::read(real("step/screw.step")).unwrap().to_brep_string().unwrap();
    if v1 {
        brep = brep.replace("CASCADE Topology V3, (c) Open Cascade", "CASCADE Topology V1, (c) Matra-Datavision");
    }
    let normals = if v1 { "" } else { " 1" };
    let normal_values = if v1 { "" } else { "0 0 1 0 0 1 0 0 1\n" };
    let tri =
        format!("Triangulations 1\n{nodes} 1 1{normals} 0.1\n0 0 0 1 0 0 0 1 0\n0 0 1 0 0 1\n1 2 3\n{normal_values}");
    let out = brep
        .replacen("\nPolygon3D 0\n", "\nPolygon3D 1\n2 1\n0.1\n0 0 0 1 0 0\n0 1\n", 1)
        .replacen("\nPolygonOnTriangulations 0\n", "\nPolygonOnTriangulations 1\n2 1 2 \np 0.1 1 0 1\n", 1)
        .replacen("\nTriangulations 0\n", &format!("\n{tri}"), 1);
    for added in ["\nPolygon3D 1\n", "\nPolygonOnTriangulations 1\n", "\nTriangulations 1\n"] {
        assert!(out.contains(added), "{added}");
    }
    out
}

#[test]
fn polygon_and_triangulation_tables_are_walked_as_occt_reads_them() {
    for v1 in [false, true] {
        // OCCT reads the added entries as the walk does: the shape after them still reads.
        let brep = screw_with_meshes(v1, "3");
        assert_eq!(check_brep_counts(brep.as_bytes()), Ok(()), "v1 {v1}");
        assert_eq!(Shape::from_brep_string(&brep).unwrap().info().unwrap().faces, 10, "v1 {v1}");
        // Two billion nodes in a 100-byte triangulation (one 48 GB allocation in OCCT; the
        // polygon on it, 2e9 node indices, took 47 s and 7.8 GB under an 8 GB cap before
        // failing): refused before OCCT reads.
        let big = screw_with_meshes(v1, "2000000000");
        let e = within(20, "an inflated triangulation", move || Shape::from_brep_string(&big).map(|_| ()));
        let e = e.expect_err("two billion nodes").to_string();
        assert!(
            e.contains("entry 1 of table `Triangulations`") && e.contains("2000000000 nodes and 1 triangles"),
            "{e}"
        );
        let big = screw_with_meshes(v1, "3").replacen("\n2 1 2 \np", "\n2000000000 1 2 \np", 1);
        let e = within(20, "an inflated polygon", move || Shape::from_brep_string(&big).map(|_| ()));
        let e = e.expect_err("two billion polygon nodes").to_string();
        assert!(e.contains("entry 1 of table `PolygonOnTriangulations`") && e.contains("2000000000 nodes"), "{e}");
    }
    // A B-spline curve of the screw with 2e8 poles (OCCT: 13.4 s and 4.7 GB before failing).
    let brep = Shape::read(real("step/screw.step")).unwrap().to_brep_string().unwrap();
    let line = brep.lines().skip_while(|l| !l.starts_with("Curves ")).find(|l| l.starts_with("7 ")).unwrap();
    let mut words: Vec<&str> = line.split_whitespace().collect();
    words[4] = "200000000";
    let big = brep.replacen(line, &words.join(" "), 1);
    let e = within(20, "an inflated B-spline", move || Shape::from_brep_string(&big).map(|_| ()));
    let e = e.expect_err("2e8 poles").to_string();
    assert!(e.contains("of table `Curves`") && e.contains("declares 200000000 poles"), "{e}");
}

/// The real designs as BREP, V3 as the bridge writes them and V1 as FreeCAD does (header only:
/// the geometry tables are the same).
fn real_breps() -> Vec<(String, String)> {
    let mut files: Vec<PathBuf> = ["step", "scanner_sim_pawn", "iges"]
        .iter()
        .flat_map(|d| std::fs::read_dir(real(d)).unwrap().map(|e| e.unwrap().path()))
        .filter(|p| asbuilt_occt::CadFormat::from_path(p).is_ok())
        .collect();
    files.sort();
    files
        .into_iter()
        .filter_map(|p| {
            Some((p.file_name()?.to_string_lossy().into_owned(), Shape::read(&p).ok()?.to_brep_string().ok()?))
        })
        .collect()
}

#[test]
fn every_b_spline_of_every_real_design_is_walked_in_step() {
    asbuilt_occt::catch_occt_signals().unwrap();
    let breps = real_breps();
    assert!(breps.len() >= 12, "{} real designs", breps.len());
    let mut inflated = 0;
    for (name, brep) in &breps {
        assert_eq!(check_brep_counts(brep.as_bytes()), Ok(()), "{name}");
        // The last B-spline entry of each geometry table, its pole count made 10^9: refused
        // only if the walk reached it in step with OCCT's layout through every entry before.
        let lines: Vec<&str> = brep.lines().collect();
        for (table, code, pole_field) in [("Curve2ds", "7", 4), ("Curves", "7", 4), ("Surfaces", "9", 7)] {
            let start = lines.iter().position(|l| l.split_whitespace().next() == Some(table)).unwrap();
            let end = start
                + 1
                + lines[start + 1..].iter().position(|l| l.starts_with(|c: char| c.is_ascii_alphabetic())).unwrap();
            let Some(i) = (start + 1..end).rev().find(|&i| lines[i].split_whitespace().next() == Some(code)) else {
                continue;
            };
            let mut words: Vec<&str> = lines[i].split_whitespace().collect();
            words[pole_field] = "1000000000";
            let mut bad = lines.clone();
            let edited = words.join(" ");
            bad[i] = &edited;
            let e = check_brep_counts(bad.join("\n").as_bytes()).expect_err(&format!("{name} {table} line {}", i + 1));
            let e = e.to_string();
            assert!(e.contains(&format!("of table `{table}`")) && e.contains("declares 1000000000"), "{name}: {e}");
            inflated += 1;
        }
    }
    eprintln!("{} real designs, {inflated} geometry tables with a B-spline walked to their last one", breps.len());
    assert!(inflated >= 20, "only {inflated} tables with a B-spline");
}
