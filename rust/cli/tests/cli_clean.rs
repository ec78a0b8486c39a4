//! `asbuilt clean` end to end: exit codes, the JSON summary and the written cloud, on a
//! synthetic plane with known outliers, on a real laser scan, and on a thin wall seen from two
//! stations (mean shift with `--orientation stations`).
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt_cli_clean_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn asbuilt(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run asbuilt")
}

fn summary(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "exit {:?}, stderr: {}", out.status, String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

/// 50 × 50 grid, 1 mm spacing, with a deterministic ±0.02 mm wobble in z; then 10 far outliers
/// (30..75 mm above, each alone) and 10 near-surface outliers (1.5 mm above the plane, inside it).
/// Returns the XYZ path; points 0..2500 are the surface, 2500..2510 far, 2510..2520 near.
fn synthetic(dir: &Path) -> PathBuf {
    let mut s = String::new();
    let mut state: u64 = 12345;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    for i in 0..2500 {
        s += &format!("{} {} {}\n", (i % 50) as f64, (i / 50) as f64, 0.02 * rnd());
    }
    for j in 0..10 {
        s += &format!("{} {} {}\n", 5.0 + 4.0 * j as f64, 25.0, 30.0 + 5.0 * j as f64);
    }
    for j in 0..10 {
        s += &format!("{} {} {}\n", 5.5 + 4.0 * j as f64, 10.5, 1.5);
    }
    let p = dir.join("plane.xyz");
    std::fs::write(&p, s).unwrap();
    p
}

fn lines(p: &Path) -> usize {
    std::fs::read_to_string(p).unwrap().lines().filter(|l| !l.trim().is_empty()).count()
}

#[test]
fn default_stack_removes_the_planted_outliers_only() {
    let d = tmp_dir("default");
    let input = synthetic(&d);
    let output = d.join("clean.xyz");
    let j = summary(&asbuilt(&["clean", input.to_str().unwrap(), output.to_str().unwrap(), "--units", "mm"]));
    assert_eq!(j["points"], 2520);
    assert_eq!(j["kept"], 2500);
    assert_eq!(j["removed_total"], 20);
    assert_eq!(j["removed"]["small_cluster"], 10, "{j}");
    assert_eq!(j["removed"]["surface_residual"], 10, "{j}");
    assert_eq!(j["removed"]["statistical"], 0);
    let spacing = j["spacing_mm"].as_f64().unwrap();
    assert!((spacing - 1.0).abs() < 0.01, "spacing {spacing}");
    // Default radius = 3 × spacing.
    assert!((j["radius_mm"].as_f64().unwrap() - 3.0 * spacing).abs() < 1e-12);
    assert_eq!(j["normals"], false);
    assert!(j["seconds"]["total"].as_f64().unwrap() >= j["seconds"]["clean"].as_f64().unwrap());
    // The kept points are the surface points, unchanged and in order.
    let src: Vec<String> = std::fs::read_to_string(&input).unwrap().lines().take(2500).map(String::from).collect();
    let out = std::fs::read_to_string(&output).unwrap();
    let parse = |l: &str| -> Vec<f64> { l.split([' ', ',', '\t']).filter(|t| !t.is_empty()).map(|t| t.parse().unwrap()).collect() };
    let kept: Vec<Vec<f64>> = out.lines().filter(|l| !l.trim().is_empty() && !l.starts_with(|c: char| c.is_alphabetic() || c == '/' || c == '#')).map(parse).collect();
    assert_eq!(kept.len(), 2500);
    for (a, b) in src.iter().map(|l| parse(l)).zip(&kept) {
        assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9 && (a[2] - b[2]).abs() < 1e-9, "{a:?} vs {b:?}");
    }
}

#[test]
fn statistical_3_sigma_on_the_table_scene_flags_about_1_7_percent() {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/pcl/table_scene_lms400_downsampled.pcd");
    if !input.exists() {
        eprintln!("skipped: {} not found", input.display());
        return;
    }
    let d = tmp_dir("table");
    let output = d.join("table.ply");
    let j = summary(&asbuilt(&[
        "clean", input.to_str().unwrap(), output.to_str().unwrap(), "--units", "m", "--k", "20", "--std-ratio", "3",
    ]));
    assert_eq!(j["points"], 41049);
    let removed = j["removed"]["statistical"].as_u64().unwrap();
    let frac = removed as f64 / 41049.0;
    assert!((0.015..0.019).contains(&frac), "SOR 3σ flagged {removed} ({:.2} %)", 100.0 * frac);
    assert_eq!(removed, 714);
    assert_eq!(j["kept"].as_u64().unwrap() + removed, 41049);
    assert_eq!(j["removed_total"].as_u64().unwrap(), removed);
    assert_eq!(j["radius_mm"], serde_json::Value::Null);
    // 1 cm voxel grid in metres: spacing in mm, near 6 mm (diagonal neighbours inside voxels).
    let s = j["spacing_mm"].as_f64().unwrap();
    assert!((4.0..11.0).contains(&s), "spacing {s} mm");
    assert_eq!(j["units"], "m");
    let head = std::fs::read(&output).unwrap();
    let head = String::from_utf8_lossy(&head[..400.min(head.len())]).to_string();
    assert!(head.contains("element vertex 40335"), "{head}");
}

#[test]
fn options_normals_mean_shift_voxel_and_params_json() {
    let d = tmp_dir("options");
    let input = synthetic(&d);
    let inp = input.to_str().unwrap();
    // Voxel 2 mm on a 1 mm grid: one point per 2×2 cell (+ each outlier alone in its voxel).
    let out = d.join("vox.ply");
    let j = summary(&asbuilt(&["clean", inp, out.to_str().unwrap(), "--voxel", "2", "--normals"]));
    assert_eq!(j["params"]["steps"][0]["filter"], "voxel");
    assert_eq!(j["params"]["steps"][0]["mode"], "nearest_to_centroid");
    let kept = j["kept"].as_u64().unwrap();
    assert!((625..=625 + 20).contains(&kept), "kept {kept}");
    assert_eq!(j["removed"]["voxel"].as_u64().unwrap(), 2520 - kept);
    assert_eq!(j["normals"], true);
    let bytes = std::fs::read(&out).unwrap();
    let head = String::from_utf8_lossy(&bytes[..300]).to_string();
    assert!(head.contains("nx") && head.contains("nz"), "{head}");

    // Radius filter R,MIN at 1.5 mm, 4: the 20 outliers have no neighbour within 1.5 mm (the
    // near ones sit 1.66 mm from the grid), the 4 grid corners only 3; every other point 4+.
    let j = summary(&asbuilt(&["clean", inp, d.join("rad.xyz").to_str().unwrap(), "--radius", "1.5,4"]));
    assert_eq!(j["removed"]["radius"], 24, "{j}");
    let j = summary(&asbuilt(&["clean", inp, d.join("rad3.xyz").to_str().unwrap(), "--radius", "1.5,3"]));
    assert_eq!(j["removed"]["radius"], 20, "{j}");
    assert_eq!(j["radius_mm"], 1.5);

    // Mean shift moves points only along the normal: less than the 0.02 mm wobble, on a plane.
    let j = summary(&asbuilt(&["clean", inp, d.join("ms.xyz").to_str().unwrap(), "--mean-shift"]));
    assert_eq!(j["kept"], 2500);
    let m = j["mean_shift"]["max_shift_mm"].as_f64().unwrap();
    assert!(m > 0.0 && m < 0.05, "max shift {m}");
    // The feature cap (default 1 σ) is reported; a plane has no sharp feature worth the name.
    let cap = j["mean_shift"]["feature_cap_mm"].as_f64().unwrap();
    assert!(cap > 0.0 && cap < 0.05, "feature cap {cap}");
    assert!(j["mean_shift"]["feature_points"].as_u64().unwrap() < 25, "{j}");
    let j = summary(&asbuilt(&["clean", inp, d.join("msf.xyz").to_str().unwrap(), "--mean-shift", "--feature-cap", "2"]));
    let cap2 = j["mean_shift"]["feature_cap_mm"].as_f64().unwrap();
    assert!((cap2 / cap - 2.0).abs() < 1e-9, "feature cap {cap} then {cap2}");
    let j = summary(&asbuilt(&["clean", inp, d.join("msn.xyz").to_str().unwrap(), "--mean-shift", "--no-feature-cap"]));
    assert_eq!(j["mean_shift"]["feature_cap_mm"], serde_json::Value::Null);
    assert_eq!(j["mean_shift"]["feature_points"], 0);

    // --params, inline and as a file.
    let cfg = r#"{"steps":[{"filter":"statistical","k":10,"std_ratio":2.0}]}"#;
    let j1 = summary(&asbuilt(&["clean", inp, d.join("p1.xyz").to_str().unwrap(), "--params", cfg]));
    let cfg_path = d.join("cfg.json");
    std::fs::write(&cfg_path, cfg).unwrap();
    let j2 = summary(&asbuilt(&["clean", inp, d.join("p2.xyz").to_str().unwrap(), "--params", cfg_path.to_str().unwrap()]));
    assert_eq!(j1["removed"], j2["removed"]);
    assert_eq!(j1["params"]["steps"][0]["k"], 10);
    assert!(j1["removed"]["statistical"].as_u64().unwrap() >= 10, "{j1}");
}

#[test]
fn errors_exit_2_with_a_message_and_leave_files_alone() {
    let d = tmp_dir("errors");
    let input = synthetic(&d);
    let inp = input.to_str().unwrap();
    let out = d.join("o.xyz");
    let o = out.to_str().unwrap();
    let step = d.join("o.step");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["clean", "/nonexistent/x.ply", o], "x.ply"),
        (vec!["clean", inp, o, "--radius", "abc"], "--radius"),
        (vec!["clean", inp, o, "--radius=-1"], "--radius"),
        (vec!["clean", inp, o, "--params", "{not json"], "--params"),
        (vec!["clean", inp, o, "--k", "0"], "k"),
        (vec!["clean", inp, o, "--voxel", "0"], "size"),
        (vec!["clean", inp, o, "--normals", "--orientation", "sideways"], "--orientation"),
        (vec!["clean", inp, o, "--mean-shift", "--feature-cap", "0"], "--feature-cap"),
        (vec!["clean", inp, step.to_str().unwrap()], "format"),
    ];
    for (args, needle) in cases {
        let r = asbuilt(&args);
        assert_eq!(r.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(needle), "{args:?}: stderr {err}");
        assert!(r.stdout.is_empty(), "{args:?}: no summary on failure");
        assert!(!out.exists(), "{args:?} wrote output");
    }
    // Output exists: refused without --overwrite (exit 2, file untouched), replaced with it.
    std::fs::write(&out, "keep me\n").unwrap();
    let r = asbuilt(&["clean", inp, o]);
    assert_eq!(r.status.code(), Some(2));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me\n");
    summary(&asbuilt(&["clean", inp, o, "--overwrite"]));
    assert_eq!(lines(&out), 2500);
    // The input itself is never replaced, even with --overwrite.
    let before = std::fs::read(&input).unwrap();
    let r = asbuilt(&["clean", inp, inp, "--overwrite"]);
    assert_eq!(r.status.code(), Some(2));
    assert_eq!(std::fs::read(&input).unwrap(), before);
}

/// A 3 mm wall (z = 0 and z = −3), each side from its own station (scanner poses in the PLY),
/// noise σ 0.75 mm: `--orientation stations` keeps the two sides apart in the mean shift.
#[test]
fn mean_shift_with_stations_keeps_a_thin_wall_apart() {
    use asbuilt_core::cloud::{PointCloud, Station};
    use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};
    use nalgebra::{Isometry3, Point3, Vector3};
    let d = tmp_dir("wall");
    let mut state: u64 = 99;
    let mut gauss = || {
        // Sum of 12 uniforms − 6: about a standard normal, deterministic.
        (0..12)
            .map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64
            })
            .sum::<f64>()
            - 6.0
    };
    let mut pts = Vec::new();
    for z in [0.0, -3.0] {
        for i in 0..1600 {
            let p = Point3::new((i % 40) as f64, (i / 40) as f64, z);
            pts.push(p + 0.75 * Vector3::new(gauss(), gauss(), gauss()));
        }
    }
    let mut cloud = PointCloud::new(pts);
    let at = |z: f64| Isometry3::translation(20.0, 20.0, z);
    cloud.stations = vec![Station { pose: at(60.0), ..Station::new("top", 0..1600) }, Station { pose: at(-63.0), ..Station::new("bottom", 1600..3200) }];
    let input = d.join("wall.ply");
    write_cloud(&input, &cloud, &WriteParams::default()).unwrap();
    let rms = |path: &Path| {
        let c = read_cloud(path, &ReadParams::default()).unwrap().cloud;
        let inner: Vec<(usize, &Point3<f64>)> =
            c.points.iter().enumerate().filter(|(_, p)| (5.0..35.0).contains(&p.x) && (5.0..35.0).contains(&p.y)).collect();
        let e: f64 = inner.iter().map(|&(i, p)| (p.z - if i < 1600 { 0.0 } else { -3.0 }).powi(2)).sum();
        (e / inner.len() as f64).sqrt()
    };
    let run = |name: &str, orientation: &str| {
        let out = d.join(name);
        let args = ["clean", input.to_str().unwrap(), out.to_str().unwrap(), "--params", r#"{"steps":[]}"#, "--mean-shift", "--orientation", orientation];
        summary(&asbuilt(&args));
        rms(&out)
    };
    let (before, mixed, apart) = (rms(&input), run("mixed.ply", "consistent"), run("apart.ply", "stations"));
    eprintln!("thin wall through the CLI: RMS {before:.3} → {mixed:.3} (consistent) / {apart:.3} mm (stations)");
    assert!(apart < 0.8 * mixed && apart < 0.7 * before, "{before} {mixed} {apart}");
}

/// The synthetic plane with a dense blob of 400 points (σ 2 mm) 20 mm above it, appended.
fn plane_and_blob(dir: &Path) -> PathBuf {
    let mut s = std::fs::read_to_string(synthetic(dir)).unwrap();
    let mut state: u64 = 777;
    let mut u = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..400 {
        let mut g = || 2.0 * (u() + u() + u() - 1.5) * 2.0;
        s += &format!("{} {} {}\n", 25.0 + g(), 25.0 + g(), 20.0 + g());
    }
    let p = dir.join("plane_blob.xyz");
    std::fs::write(&p, s).unwrap();
    p
}

/// Issue 20 item 4: the default stack takes a floating blob (too big for a small cluster here);
/// `--no-floating` keeps it; `--floating MIN` sets the step's size and puts it before the
/// steps the options give.
#[test]
fn floating_clusters_default_off_and_size() {
    let d = tmp_dir("floating");
    let input = plane_and_blob(&d);
    let out = d.join("clean.xyz");
    let (i, o) = (input.to_str().unwrap(), out.to_str().unwrap());
    let j = summary(&asbuilt(&["clean", i, o, "--units", "mm", "--overwrite"]));
    let steps: Vec<&str> = j["params"]["steps"].as_array().unwrap().iter().map(|s| s["filter"].as_str().unwrap()).collect();
    assert_eq!(steps, ["floating", "clusters", "surface_residual"]);
    let floating = j["removed"]["floating_cluster"].as_u64().unwrap();
    assert!(floating >= 380, "{j}");
    assert!(j["kept"].as_u64().unwrap() >= 2490, "{j}");
    let j = summary(&asbuilt(&["clean", i, o, "--units", "mm", "--overwrite", "--no-floating"]));
    assert_eq!(j["removed"]["floating_cluster"], 0, "{j}");
    assert!(j["kept"].as_u64().unwrap() > 2700, "the blob stays: {j}");
    let j = summary(&asbuilt(&["clean", i, o, "--units", "mm", "--overwrite", "--floating", "1000"]));
    assert_eq!(j["removed"]["floating_cluster"], 0, "fewer enclosed points than 1000: {j}");
    let j = summary(&asbuilt(&["clean", i, o, "--units", "mm", "--overwrite", "--floating", "30", "--radius", "3"]));
    let steps: Vec<&str> = j["params"]["steps"].as_array().unwrap().iter().map(|s| s["filter"].as_str().unwrap()).collect();
    assert_eq!(steps, ["floating", "radius"]);
    assert_eq!(j["params"]["steps"][0]["min_points"], 30);
    let bad = asbuilt(&["clean", i, o, "--floating", "30", "--no-floating"]);
    assert_eq!(bad.status.code(), Some(2));
}
