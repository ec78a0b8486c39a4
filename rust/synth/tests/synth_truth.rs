//! The generator's contracts: valid closed designs, determinism (seed, thread count, bytes),
//! exact per-point truth, outlier fractions, station poses, targets and the written files.
use std::path::PathBuf;

use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_synth::{generate, CaseParams, PointKind, SynthCase};

/// A case cheap enough for debug-mode tests.
fn quick(name: &str) -> CaseParams {
    let mut c = CaseParams::preset(name).unwrap();
    c.scan.spacing = match name {
        "machined" => 3.0,
        _ => 6.0,
    };
    c.scan.stations = 3;
    c
}

fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt_synth_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn every_design_is_a_valid_closed_solid() {
    for name in asbuilt_synth::PRESETS {
        let case = CaseParams::preset(name).unwrap();
        let shape = asbuilt_synth::design::build_design(&case.design).unwrap();
        let check = shape.check().unwrap();
        assert!(check.valid, "{name}: {:?}", check.messages);
        assert_eq!((check.solids, check.closed_solids, check.free_edges), (1, 1, 0), "{name}");
        let info = shape.info().unwrap();
        let faces = match *name {
            "machined" => 20,
            "nozzle" => 4,
            _ => 6,
        };
        assert_eq!(info.faces, faces, "{name}: {info:?}");
    }
}

/// Every surface point satisfies p = S(u, v) + d n exactly, with S and n re-evaluated from the
/// exported NURBS at the recorded (u, v); measured = p + noise n; targets lie on their spheres.
fn check_truth(c: &SynthCase) {
    let scan = &c.scan;
    let mut surface = 0;
    for st in &scan.stations {
        let t = &st.truth;
        assert_eq!(t.len(), st.points.len());
        for i in 0..t.len() {
            match t.kind[i] {
                PointKind::Surface => {
                    surface += 1;
                    let f = &c.design.faces[t.face[i] as usize];
                    let [u, v] = t.uv[i];
                    let s = f.surface.point(u, v);
                    let n = f.surface.normal(u, v).unwrap().into_inner() * if f.reversed { -1.0 } else { 1.0 };
                    assert!((t.normal[i] - n).norm() < 1e-12);
                    assert!((t.distance[i] - scan.field.value(&s)).abs() < 1e-12);
                    let off = t.clean[i] - s;
                    // Parallel to the normal with length d.
                    assert!((off - n * t.distance[i]).norm() < 1e-9, "face {} point {i}: {off:?}", f.id);
                    assert!(off.cross(&n).norm() < 1e-9);
                    assert!((t.measured[i] - t.clean[i] - n * t.noise[i]).norm() < 1e-9);
                    // Seen from the scanner's side of the face.
                    assert!(n.dot(&(st.origin - s)) > 0.0);
                }
                PointKind::Target => {
                    let tg = &scan.targets[t.target[i] as usize];
                    let r = (t.clean[i] - nalgebra::Point3::from(tg.centre)).norm();
                    assert!((r - tg.radius).abs() < 1e-9);
                }
                PointKind::NearOutlier => {
                    let f = &c.design.faces[t.face[i] as usize];
                    let s = f.surface.point(t.uv[i][0], t.uv[i][1]);
                    let h = t.distance[i] - scan.field.value(&s);
                    assert!(h.abs() >= c.params.scan.near_outlier_offset[0] - 1e-12);
                    assert!((t.clean[i] - s - t.normal[i] * t.distance[i]).norm() < 1e-9);
                }
                PointKind::FarOutlier | PointKind::ClusterOutlier => {
                    assert!(t.distance[i].is_nan() && t.face[i] == -1);
                }
            }
        }
    }
    assert!(surface > 1000, "{surface} surface points");
}

/// Counts of each outlier kind are round(f N) of the station's N points.
fn check_fractions(c: &SynthCase) {
    let sp = &c.params.scan;
    for st in &c.scan.stations {
        let n = st.truth.len() as f64;
        for (kind, f) in [
            (PointKind::FarOutlier, sp.far_outlier_fraction),
            (PointKind::NearOutlier, sp.near_outlier_fraction),
            (PointKind::ClusterOutlier, sp.cluster_outlier_fraction),
        ] {
            let got = st.truth.count(kind) as f64;
            assert!((got - f * n).abs() <= 1.5, "{}: {kind:?} {got} of {n}, want {f}", st.name);
            assert!(got > 0.0, "{}: no {kind:?}", st.name);
        }
    }
}

/// pose maps station points onto the design-frame points; pose = scan_pose · pose_in_scan;
/// the pose's translation is the scanner origin.
fn check_poses(c: &SynthCase) {
    for st in &c.scan.stations {
        assert!(((c.scan.scan_pose * st.pose_in_scan).to_homogeneous() - st.pose.to_homogeneous()).abs().max() < 1e-12);
        assert!((st.pose.translation.vector - st.origin.coords).norm() < 1e-9);
        for (q, p) in st.points.iter().zip(&st.truth.measured) {
            assert!((st.pose * q - p).norm() < 1e-9);
        }
    }
}

#[test]
fn nozzle_truth_fractions_and_poses() {
    let c = generate(&quick("nozzle"), 11).unwrap();
    check_truth(&c);
    check_fractions(&c);
    check_poses(&c);
}

#[test]
fn inlet_truth_fractions_and_poses() {
    let c = generate(&quick("inlet"), 12).unwrap();
    check_truth(&c);
    check_fractions(&c);
    check_poses(&c);
}

#[test]
fn machined_truth_fractions_poses_and_occlusion() {
    let c = generate(&quick("machined"), 13).unwrap();
    check_truth(&c);
    check_fractions(&c);
    check_poses(&c);
    // The bottom face (z = 0, normal -z) is hidden from stations above the part.
    for st in &c.scan.stations {
        assert!(st.origin.z > 30.0);
        for i in 0..st.truth.len() {
            if st.truth.kind[i] == PointKind::Surface {
                assert!(st.truth.normal[i].z > -0.5, "{}: point {i} on a downward face", st.name);
            }
        }
    }
    // The blind-hole bottoms are seen only from inside the hole's view cone: with occlusion off
    // there are strictly more points.
    let mut open = quick("machined");
    open.scan.occlusion = false;
    let o = generate(&open, 13).unwrap();
    let count = |c: &SynthCase| c.scan.stations.iter().map(|s| s.truth.count(PointKind::Surface)).sum::<usize>();
    assert!(count(&o) > count(&c), "{} vs {}", count(&o), count(&c));
}

#[test]
fn same_seed_same_bytes_other_seed_differs_thread_count_irrelevant() {
    let case = quick("inlet");
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let a = generate(&case, 5).unwrap();
    let b = generate(&case, 5).unwrap();
    // OCCT stays on this thread; the simulation runs in pools of 1 and 2 threads.
    // Debug output compares bit for bit (NaN included, which `==` would not).
    let bits = |s: &asbuilt_synth::ScanSim| format!("{s:?}");
    assert!(bits(&one.install(|| asbuilt_synth::simulate(&a.design, &case, 5)).unwrap()) == bits(&a.scan));
    assert!(bits(&two.install(|| asbuilt_synth::simulate(&a.design, &case, 5)).unwrap()) == bits(&a.scan));
    assert!(bits(&b.scan) == bits(&a.scan));
    let (da, db) = (tmp_dir("a"), tmp_dir("b"));
    a.write(&da).unwrap();
    b.write(&db).unwrap();
    let mut files: Vec<String> = std::fs::read_dir(&da)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    files.sort();
    for f in ["design.brep", "design.step", "scan.ply", "station_00.ply", "truth.csv", "truth.json"] {
        assert!(files.iter().any(|x| x == f), "{f} missing in {files:?}");
    }
    for f in &files {
        let (x, y) = (std::fs::read(da.join(f)).unwrap(), std::fs::read(db.join(f)).unwrap());
        if f.ends_with(".step") {
            // OCCT's STEP writer stamps the write time in the header and numbers products with
            // a process-wide counter ("Open CASCADE STEP translator 7.6 N"); all else must agree.
            let body = |v: &[u8]| {
                let text = String::from_utf8_lossy(v).into_owned();
                let data = text.split("DATA;").nth(1).unwrap_or("").to_owned();
                data.lines()
                    .map(|l| match l.find("STEP translator") {
                        Some(k) => l[..k].to_owned(),
                        None => l.to_owned(),
                    })
                    .collect::<Vec<_>>()
            };
            assert!(body(&x) == body(&y), "{f} differs beyond its header and product counter");
        } else {
            assert!(x == y, "{f} differs between two runs with the same seed");
        }
    }
    let c = generate(&case, 6).unwrap();
    assert_ne!(a.scan.stations[0].points, c.scan.stations[0].points);
    assert_ne!(a.scan.field, c.scan.field);
    let _ = std::fs::remove_dir_all(&da);
    let _ = std::fs::remove_dir_all(&db);
}

#[test]
fn written_files_hold_the_points_exactly() {
    let c = generate(&quick("nozzle"), 3).unwrap();
    let dir = tmp_dir("files");
    c.write(&dir).unwrap();
    let st = &c.scan.stations[1];
    let loaded = read_cloud(dir.join(format!("{}.ply", st.name)), &ReadParams::default()).unwrap();
    assert_eq!(loaded.cloud.points, st.points);
    let kind = &loaded.cloud.scalars.iter().find(|(n, _)| n == "kind").unwrap().1;
    assert_eq!(kind.len(), st.points.len());
    assert!(kind.iter().zip(&st.truth.kind).all(|(&k, t)| k == f64::from(t.code())));
    let all = read_cloud(dir.join("scan.ply"), &ReadParams::default()).unwrap();
    assert_eq!(all.cloud.len(), c.scan.stations.iter().map(|s| s.points.len()).sum::<usize>());
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    assert_eq!(json["seed"], 3);
    assert_eq!(json["stations"].as_array().unwrap().len(), c.scan.stations.len());
    let pose: Vec<f64> = serde_json::from_value(json["stations"][1]["pose"].clone()).unwrap();
    let iso = asbuilt_core::transform::from_row_major(&pose.try_into().unwrap()).unwrap();
    assert!((iso * st.points[0] - st.truth.measured[0]).norm() < 1e-9);
    let csv = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + all.cloud.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_parameters_name_themselves() {
    let mut c = quick("nozzle");
    c.scan.spacing = -1.0;
    let e = generate(&c, 1).err().unwrap().to_string();
    assert!(e.contains("scan.spacing"), "{e}");
    let mut c = quick("nozzle");
    c.scan.far_outlier_fraction = 0.4;
    c.scan.cluster_outlier_fraction = 0.4;
    let e = generate(&c, 1).err().unwrap().to_string();
    assert!(e.contains("outlier_fraction"), "{e}");
    assert!(CaseParams::preset("teapot").unwrap_err().to_string().contains("teapot"));
}

/// The deformed CAD is one valid solid whose faces pass through the noise-free scan points:
/// S'(u, v) = S + d n at the recorded (u, v) up to the reported fit error.
#[test]
fn deformed_cad_follows_the_truth() {
    for name in ["nozzle", "inlet"] {
        let c = generate(&quick(name), 21).unwrap();
        let rep = c.deformed.as_ref().unwrap();
        assert!(rep.valid && rep.failures.is_empty(), "{name}: {rep:?}");
        let shape = c.deformed_shape.as_ref().unwrap();
        let check = shape.check().unwrap();
        assert_eq!((check.solids, check.closed_solids), (1, 1), "{name}: {check:?}");
        let fit = rep.fit_error.iter().copied().fold(0.0, f64::max);
        assert!(fit < 0.05, "{name}: fit error {fit}");
        let dd = c.deformed_design.as_ref().unwrap();
        let mut worst: f64 = 0.0;
        for st in &c.scan.stations {
            let t = &st.truth;
            for i in (0..t.len()).filter(|&i| t.kind[i] == PointKind::Surface) {
                let f = &dd.faces[t.face[i] as usize];
                worst = worst.max((f.surface.point(t.uv[i][0], t.uv[i][1]) - t.clean[i]).norm());
            }
        }
        assert!(worst <= 2.0 * fit + 1e-9, "{name}: {worst} vs fit {fit}");
        let dir = tmp_dir(&format!("deformed_{name}"));
        c.write(&dir).unwrap();
        let back = asbuilt_occt::Shape::read(dir.join("deformed.step")).unwrap();
        assert_eq!(back.info().unwrap().faces, c.design.faces.len() as u32);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Blobs of cluster outliers (issue 20 item 4): `cluster_points` per blob, each blob's σ drawn
/// in `cluster_sigma` and its points spread by it, labelled per point (`PointTruth::blob`),
/// centres at least 0.95 × their offset from the part with `cluster_clearance`; one σ in JSON
/// still reads as [σ, σ].
#[test]
fn blobs_have_their_size_spread_labels_and_clearance() {
    let mut c = quick("nozzle");
    c.scan.cluster_points = 300;
    c.scan.clusters_per_station = 2;
    c.scan.cluster_sigma = [3.0, 15.0];
    c.scan.cluster_offset = [10.0, 100.0];
    c.scan.cluster_clearance = true;
    let s = generate(&c, 5).unwrap();
    let mut sigmas = Vec::new();
    for st in &s.scan.stations {
        assert_eq!(st.blobs.len(), 2, "{}", st.name);
        assert_eq!(st.truth.count(PointKind::ClusterOutlier), 600, "{}", st.name);
        for (b, blob) in st.blobs.iter().enumerate() {
            let pts: Vec<_> = (0..st.truth.len()).filter(|&i| st.truth.blob[i] == b as i32).map(|i| st.truth.clean[i]).collect();
            assert_eq!((pts.len(), blob.points), (300, 300));
            assert!((3.0..=15.0).contains(&blob.sigma), "{blob:?}");
            assert!(blob.clearance >= 0.95 * blob.offset && (10.0..=100.0).contains(&blob.offset), "{blob:?}");
            let c = nalgebra::Point3::from(blob.centre);
            let rms = (pts.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / (3.0 * pts.len() as f64)).sqrt();
            assert!((rms / blob.sigma - 1.0).abs() < 0.15, "spread {rms} for σ {}", blob.sigma);
            sigmas.push(blob.sigma);
        }
        assert!(st.truth.blob.iter().zip(&st.truth.kind).all(|(&b, &k)| (b >= 0) == (k == PointKind::ClusterOutlier)));
    }
    assert!(sigmas.iter().any(|&x| x != sigmas[0]), "each blob draws its own σ: {sigmas:?}");
    let json = s.truth_json();
    assert_eq!(json["stations"][0]["blobs"].as_array().unwrap().len(), 2);
    let one: CaseParams = serde_json::from_str(r#"{"scan": {"cluster_sigma": 4.0}}"#).unwrap();
    assert_eq!(one.scan.cluster_sigma, [4.0, 4.0]);
    let mut bad = quick("nozzle");
    bad.scan.cluster_sigma = [5.0, 3.0];
    assert!(generate(&bad, 1).err().unwrap().to_string().contains("scan.cluster_sigma"));
}
