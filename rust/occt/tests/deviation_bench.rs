//! Speed of the deviation engine (ignored; run in release):
//! `cargo test --release -p asbuilt-occt --test deviation_bench -- --ignored --nocapture`.
//! Prints one JSON line per design: build time, points/s on ~1M scan-like points (surface
//! samples offset by up to ±0.3 mm, 1% far outliers), and the mix of foot locations.
//! `ASBUILT_BENCH_STEP` adds a STEP file (e.g. the synthetic machined part's design.step);
//! `ASBUILT_BENCH_POINTS` overrides the point count.
use std::path::PathBuf;
use std::time::Instant;

use asbuilt_core::deviation::{measure, DeviationModel, DeviationParams, EngineParams, Location};
use asbuilt_occt::{export_design, ExportOptions, Shape};
use nalgebra::Point3;

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

fn bench(path: PathBuf, n: usize) {
    let shape = Shape::read(&path).unwrap();
    let t0 = Instant::now();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    let export_s = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let model = DeviationModel::new(&d, &EngineParams::default()).unwrap();
    let build_s = t0.elapsed().as_secs_f64();
    // Area-weighted surface samples.
    let mut tris = Vec::new();
    let mut cum = Vec::new();
    let mut area = 0.0;
    for f in &d.faces {
        let m = f.mesh.as_ref().unwrap();
        for t in &m.triangles {
            let p = t.map(|k| m.vertices[k as usize]);
            area += 0.5 * (p[1] - p[0]).cross(&(p[2] - p[0])).norm();
            cum.push(area);
            tris.push(p);
        }
    }
    let mut s = 0x9e3779b97f4a7c15u64;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let pts: Vec<Point3<f64>> = (0..n)
        .map(|k| {
            let a = rnd() * area;
            let i = cum.partition_point(|c| *c < a).min(tris.len() - 1);
            let t = tris[i];
            let (mut b1, mut b2) = (rnd(), rnd());
            if b1 + b2 > 1.0 {
                (b1, b2) = (1.0 - b1, 1.0 - b2);
            }
            let q = t[0] + (t[1] - t[0]) * b1 + (t[2] - t[0]) * b2;
            let nrm = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
            let off = if k % 100 == 0 { 3.0 + 20.0 * rnd() } else { 0.6 * rnd() - 0.3 };
            q + nrm * off
        })
        .collect();
    let params = DeviationParams::default();
    let t0 = Instant::now();
    let r = measure(&model, &pts, &params, &Default::default()).unwrap();
    let query_s = t0.elapsed().as_secs_f64();
    let mut locs = [0usize; 4];
    for l in &r.location {
        match l {
            Some(Location::Face) => locs[0] += 1,
            Some(Location::Edge(_)) => locs[1] += 1,
            Some(Location::Vertex(_)) => locs[2] += 1,
            None => locs[3] += 1,
        }
    }
    println!(
        "{}",
        serde_json::json!({
            "bench": "deviation",
            "design": path.file_name().unwrap().to_string_lossy(),
            "faces": d.faces.len(),
            "triangles": model.triangle_count(),
            "mesh_deflection_mm": 0.05,
            "threads": std::thread::available_parallelism().map(|x| x.get()).unwrap_or(1),
            "points": n,
            "export_s": export_s,
            "model_build_s": build_s,
            "query_s": query_s,
            "points_per_s": n as f64 / query_s,
            "us_per_point_per_thread": query_s * 1e6 / n as f64 * std::thread::available_parallelism().map(|x| x.get() as f64).unwrap_or(1.0),
            "feet": {"face": locs[0], "edge": locs[1], "vertex": locs[2], "no_data": locs[3]},
            "result_bytes_per_point": std::mem::size_of::<f64>() + 4 + 24 + 16 + std::mem::size_of::<Option<Location>>(),
        })
    );
}

#[test]
#[ignore]
fn deviation_speed() {
    let n = std::env::var("ASBUILT_BENCH_POINTS").ok().and_then(|s| s.parse().ok()).unwrap_or(1_000_000);
    bench(real("step/screw.step"), n);
    if let Ok(p) = std::env::var("ASBUILT_BENCH_STEP") {
        bench(PathBuf::from(p), n);
    }
}
