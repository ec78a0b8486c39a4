//! Hostile and broken inputs on the CLI (issue 26): no run replaces one of its inputs, whatever
//! the flags and by whatever name; an inspection that measured (almost) nothing says "no data"
//! (exit 3), never "pass"; sizes that would exhaust memory or time are refused up front; a
//! failed registration writes no cloud; a closed pipe ends the process quietly.
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run asbuilt")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt_cli_hostile_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A machined part scanned without deformation (noise 0.02 mm), and its scan → design pose.
fn synth(dir: &Path) -> PathBuf {
    let out = run(&["synth", "machined", "--out", dir.to_str().unwrap(), "--amplitude", "0", "--noise", "0.02", "--spacing", "1.5"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let pose = dir.join("pose.json");
    std::fs::write(&pose, t["scan_pose"].to_string()).unwrap();
    pose
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs `args`, which must be refused (exit 2) as writing over an input, leaving `guarded` as it was.
fn assert_refused(args: &[&str], guarded: &Path) {
    let before = std::fs::read(guarded).unwrap();
    let o = run(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    assert!(stderr(&o).contains("an input of this run"), "{args:?}: {}", stderr(&o));
    assert_eq!(std::fs::read(guarded).unwrap(), before, "{args:?} changed {}", guarded.display());
}

#[test]
fn no_writer_replaces_an_input_by_any_name() {
    let d = tmp_dir("inputs");
    let pose = synth(&d);
    let (design, scan) = (d.join("design.step"), d.join("scan.ply"));
    let hard = d.join("hard.ply");
    std::fs::hard_link(&scan, &hard).unwrap();
    let link = d.join("link.ply");
    std::os::unix::fs::symlink(&scan, &link).unwrap();
    let dotdot = d.join("sub").join("..").join("scan.ply");
    std::fs::create_dir_all(d.join("sub")).unwrap();
    let (ds, ss, ps) = (s(&design), s(&scan), s(&pose));

    for out in [&hard, &link, &dotdot] {
        assert_refused(&["register", "--design", ds, "--scan", ss, "--pose", ps, "--out", s(out), "--overwrite"], &scan);
    }
    let other = d.join("aligned.ply");
    assert_refused(
        &["register", "--design", ds, "--scan", ss, "--pose", ps, "--out", s(&other), "--report", ss, "--overwrite"],
        &scan,
    );
    assert_refused(&["rebuild", "--design", ds, "--scan", ss, "--pose", ps, "--out", ds, "--overwrite"], &design);
    assert_refused(&["clean", ss, s(&link), "--overwrite"], &scan);
    assert_refused(&["convert", ss, s(&hard), "--overwrite"], &scan);

    // A scan read from an earlier report's own files.
    let r = d.join("R");
    let o = run(&["inspect", "--design", ds, "--scan", ss, "--pose", ps, "--report", s(&r)]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    for inner in ["deviation.ply", "points.csv"] {
        let input = r.join(inner);
        assert_refused(&["inspect", "--design", ds, "--scan", s(&input), "--report", s(&r), "--overwrite"], &input);
    }
    assert!(!other.exists(), "a refused run wrote its output");
}

#[test]
fn an_inspection_that_measured_too_little_is_no_data_not_pass() {
    let d = tmp_dir("nodata");
    let pose = synth(&d);
    let design = d.join("design.step");
    let ds = s(&design);
    let verdict = |o: &Output| -> String {
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", stderr(o)));
        j["verdict"].as_str().unwrap().to_string()
    };

    // All NaN: nothing measured.
    let nan = d.join("nan.xyz");
    std::fs::write(&nan, "nan nan nan\nnan 1 2\n").unwrap();
    let o = run(&["inspect", "--design", ds, "--scan", s(&nan), "--units", "mm", "--tol", "1000"]);
    assert_eq!((o.status.code(), verdict(&o).as_str()), (Some(3), "no_data"), "{}", stderr(&o));

    // The scan in metres read as millimetres' worth of metres: every point far beyond the design.
    let xyz = d.join("scan.xyz");
    let o = run(&["convert", s(&d.join("scan.ply")), s(&xyz)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["inspect", "--design", ds, "--scan", s(&xyz), "--pose", s(&pose), "--units", "m", "--tol", "1000"]);
    assert_eq!((o.status.code(), verdict(&o).as_str()), (Some(3), "no_data"), "{}", stderr(&o));
    assert!(stderr(&o).contains("no data"), "{}", stderr(&o));

    // The same scan in millimetres with its pose passes a loose tolerance: the verdict is not
    // "no data" by default.
    let o = run(&["inspect", "--design", ds, "--scan", s(&xyz), "--pose", s(&pose), "--units", "mm", "--tol", "1000"]);
    assert_eq!((o.status.code(), verdict(&o).as_str()), (Some(0), "pass"), "{}", stderr(&o));
    // Asking that all of it be measured (the outliers are not) is no data again.
    let o = run(&["inspect", "--design", ds, "--scan", s(&xyz), "--pose", s(&pose), "--units", "mm", "--tol", "1000", "--min-measured", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
}

#[test]
fn sizes_that_would_exhaust_memory_or_time_are_refused_at_once() {
    let d = tmp_dir("sizes");
    let pose = synth(&d);
    let (design, scan) = (d.join("design.step"), d.join("scan.ply"));
    let (ds, ss) = (s(&design), s(&scan));

    let t = Instant::now();
    let o = run(&["register", "--design", ds, "--scan", ss, "--voxel", "1e-6"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("voxel") && stderr(&o).contains("at least"), "{}", stderr(&o));
    assert!(t.elapsed() < Duration::from_secs(20), "{:?}", t.elapsed());

    let o = run(&["inspect", "--design", ds, "--scan", ss, "--section-axis", "0,0,1", "--section-count", "100000000"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--section-count"), "{}", stderr(&o));

    // A radius that makes every point every other's neighbour (was 11 s and 1.3 GB on this
    // 13k-point scan, n² in general) and a grid mesh far finer than the points (ran for minutes).
    let t = Instant::now();
    let o = run(&["clean", ss, s(&d.join("c.ply")), "--radius", "1e9"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("radius") && stderr(&o).contains("neighbours"), "{}", stderr(&o));
    let o = run(&["rebuild", "--design", ds, "--scan", ss, "--pose", s(&pose), "--out", s(&d.join("m.step")), "--mesh", "1e-6"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("mesh") && stderr(&o).contains("spacing"), "{}", stderr(&o));
    assert!(t.elapsed() < Duration::from_secs(20), "{:?}", t.elapsed());

    for (flag, value) in [("--tol", "-1"), ("--units", "")] {
        let o = run(&["inspect", "--design", ds, "--scan", ss, "--pose", s(&pose), flag, value]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value:?}: {}", stderr(&o));
    }
}

#[test]
fn a_section_plane_that_misses_the_part_gives_an_empty_section() {
    let d = tmp_dir("section");
    let pose = synth(&d);
    let o = run(&[
        "inspect", "--design", s(&d.join("design.step")), "--scan", s(&d.join("scan.ply")), "--pose", s(&pose),
        "--section-axis", "0,0,1", "--section-origin", "0,0,5000", "--section-count", "2",
    ]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{:?}: {}", o.status, stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let sections = j["sections"].as_array().unwrap();
    assert_eq!(sections.len(), 2);
    assert!(sections.iter().all(|s| s["points_used"] == 0), "{sections:?}");
}

#[test]
fn a_failed_registration_writes_no_cloud() {
    let d = tmp_dir("failed");
    synth(&d);
    // A plane of points: nothing on the part to register.
    let plane = d.join("plane.xyz");
    let text: String = (0..2500).map(|i| format!("{} {} 0\n", (i % 50) as f64 * 2.0 + 3000.0, (i / 50) as f64 * 2.0)).collect();
    std::fs::write(&plane, text).unwrap();
    let out = d.join("aligned.ply");
    let o = run(&["register", "--design", s(&d.join("design.step")), "--scan", s(&plane), "--units", "mm", "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(!out.exists(), "a failed registration wrote {}", out.display());
    assert!(out.with_extension("register.json").exists(), "the failure's summary is kept");
}

#[test]
fn a_closed_pipe_ends_the_output_quietly() {
    let d = tmp_dir("pipe");
    synth(&d);
    let mut child = Command::new(BIN)
        .args(["info", "--json", s(&d.join("scan.ply"))])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader (`head`) is gone before the first line
    let o = child.wait_with_output().unwrap();
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
}

#[test]
fn roundtrip_keeps_an_existing_output_without_overwrite() {
    let d = tmp_dir("roundtrip");
    synth(&d);
    let out = d.join("copy.brep");
    std::fs::write(&out, "keep me").unwrap();
    let o = run(&["roundtrip", s(&d.join("design.step")), s(&out)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me");
    let o = run(&["roundtrip", s(&d.join("design.step")), s(&out), "--overwrite"]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    assert_ne!(std::fs::read_to_string(&out).unwrap_or_default(), "keep me");
}

#[test]
fn coincident_points_are_quick_to_clean_and_refused_by_rebuild() {
    let d = tmp_dir("coincident");
    let pose = synth(&d);
    let same = d.join("same.xyz");
    std::fs::write(&same, "1 2 3\n".repeat(4000)).unwrap();
    let t = Instant::now();
    let o = run(&["clean", s(&same), s(&d.join("kept.ply")), "--units", "mm"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(t.elapsed() < Duration::from_secs(10), "clean of 4000 identical points: {:?}", t.elapsed());
    let t = Instant::now();
    let o = run(&["rebuild", "--design", s(&d.join("design.step")), "--scan", s(&same), "--units", "mm", "--pose", s(&pose), "--out", s(&d.join("rb.step"))]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("coincide"), "{}", stderr(&o));
    assert!(t.elapsed() < Duration::from_secs(10), "rebuild's refusal: {:?}", t.elapsed());
}

#[test]
fn a_report_that_cannot_be_written_whole_leaves_the_folder_as_it_was() {
    // A disk that fills up: files beyond 100 KiB fail (RLIMIT_FSIZE, SIGXFSZ ignored, as a full
    // disk fails a write with ENOSPC).
    let d = tmp_dir("fulldisk");
    let pose = synth(&d);
    let (design, scan, r) = (d.join("design.step"), d.join("scan.ply"), d.join("R"));
    let inspect = |extra: &str| {
        let cmd = format!(
            "ulimit -f 100; trap '' XFSZ; exec '{BIN}' inspect --design '{}' --scan '{}' --pose '{}' --report '{}' {extra}",
            s(&design), s(&scan), s(&pose), s(&r)
        );
        Command::new("sh").args(["-c", &cmd]).output().unwrap()
    };
    let o = inspect("");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("File too large"), "the error names the cause: {}", stderr(&o));
    let left: Vec<_> = walk(&r);
    assert!(left.is_empty(), "a failed report left {left:?}");

    // Over an existing report, the old one stays whole.
    let o = run(&["inspect", "--design", s(&design), "--scan", s(&scan), "--pose", s(&pose), "--report", s(&r)]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    let before: Vec<_> = walk(&r).into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect();
    let o = inspect("--overwrite --tol 0.5");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let after: Vec<_> = walk(&r).into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect();
    assert!(before == after, "the previous report changed");
}

/// The files under `dir`, sorted.
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

#[test]
fn a_faithful_copy_of_an_invalid_shape_is_not_a_success() {
    let d = tmp_dir("invalid");
    synth(&d);
    // The design with one vertex moved 3 mm off its edges: BRepCheck calls it invalid.
    let text = std::fs::read_to_string(d.join("design.brep")).unwrap();
    let ve = text.find("\nVe\n").unwrap() + 4;
    let line = ve + text[ve..].find('\n').unwrap() + 1;
    let end = line + text[line..].find('\n').unwrap();
    let moved: Vec<String> = text[line..end].split_whitespace().map(|c| (c.parse::<f64>().unwrap() + 3.0).to_string()).collect();
    let bad = d.join("bad.brep");
    std::fs::write(&bad, format!("{}{}{}", &text[..line], moved.join(" "), &text[end..])).unwrap();
    let o = run(&["info", s(&bad)]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["check"]["valid"], false, "the test shape must be invalid");
    let o = run(&["roundtrip", s(&bad), s(&d.join("copy.brep"))]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a valid shape"), "{}", stderr(&o));
}

#[test]
fn info_and_convert_agree_on_unknown_extensions_and_no_unit_is_invented() {
    let d = tmp_dir("extensions");
    let foo = d.join("points.foo");
    std::fs::write(&foo, "1 2 3\n4 5 6\n7 8 9\n").unwrap();
    let (info, convert) = (run(&["info", s(&foo)]), run(&["convert", s(&foo), s(&d.join("out.ply"))]));
    assert_eq!(info.status.code(), Some(2));
    assert_eq!(stderr(&info), stderr(&convert), "both read it the same way (was: info tried it as CAD)");
    let xyz = d.join("points.xyz");
    std::fs::write(&xyz, "1 2 3\n4 5 6\n7 8 9\n").unwrap();
    let ply = d.join("points.ply");
    let o = run(&["convert", s(&xyz), s(&ply)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["units"], "unknown", "a unit the input does not state is not recorded as fact");
    let o = run(&["info", "--json", s(&ply)]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["units"], "unknown", "{j}");
}

#[test]
fn messages_name_what_is_wrong_with_the_data_not_a_parameter_never_set() {
    let d = tmp_dir("messages");
    synth(&d);
    // Two points 1e200 mm apart: their spacing overflows; no "radius = inf" the user never set.
    let far = d.join("far.xyz");
    std::fs::write(&far, "0 0 0\n1e200 0 0\n").unwrap();
    let o = run(&["clean", s(&far), s(&d.join("far.ply")), "--units", "mm"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("too far apart") && !stderr(&o).contains("radius"), "{}", stderr(&o));
    // 2000 points in a 0.1 mm cube against a 100 mm part: not "needs at least 21 points, got 1".
    let tiny = d.join("tiny.xyz");
    let text: String = (0..2000).map(|i| format!("{} {} {}\n", (i % 13) as f64 * 0.007, (i % 7) as f64 * 0.013, (i % 11) as f64 * 0.009)).collect();
    std::fs::write(&tiny, text).unwrap();
    let o = run(&["register", "--design", s(&d.join("design.step")), "--scan", s(&tiny), "--units", "mm"]);
    assert!(!stderr(&o).contains("got 1"), "{}", stderr(&o));
    assert_eq!(o.status.code(), Some(3), "a failed registration, with its reason: {}", stderr(&o));
}
