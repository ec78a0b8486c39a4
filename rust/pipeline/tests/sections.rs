//! Sections through the bridge on a block with rounded vertical edges, whose cross-section
//! is known in closed form (area L·W − (4 − π)r², centroid on the axis), with a scan offset
//! outwards by a known δ (area A + P·δ + πδ²).
use asbuilt_core::section::{planes_along_axis, SectionParams};
use asbuilt_occt::modeling::{make_machined, MachinedSpec};
use asbuilt_pipeline::sections;
use nalgebra::Point3;

/// Points on the rounded rectangle (half sizes `a`, `b`, corner radius `r`) offset by `d`.
fn offset_outline(a: f64, b: f64, r: f64, d: f64, z: f64, step: f64) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    let corners = [(a - r, b - r, 0.0), (-(a - r), b - r, 90.0), (-(a - r), -(b - r), 180.0), (a - r, -(b - r), 270.0)];
    for &(cx, cy, start) in &corners {
        let n = ((std::f64::consts::FRAC_PI_2 * (r + d)) / step).ceil() as usize;
        for i in 0..=n {
            let t = (start + 90.0 * i as f64 / n as f64).to_radians();
            pts.push(Point3::new(cx + (r + d) * t.cos(), cy + (r + d) * t.sin(), z));
        }
    }
    let line = |p0: (f64, f64), p1: (f64, f64), pts: &mut Vec<Point3<f64>>| {
        let len = ((p1.0 - p0.0) as f64).hypot(p1.1 - p0.1);
        let n = (len / step).ceil() as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            pts.push(Point3::new(p0.0 + (p1.0 - p0.0) * t, p0.1 + (p1.1 - p0.1) * t, z));
        }
    };
    line((a + d, -(b - r)), (a + d, b - r), &mut pts);
    line((-(a + d), -(b - r)), (-(a + d), b - r), &mut pts);
    line((-(a - r), b + d), (a - r, b + d), &mut pts);
    line((-(a - r), -(b + d)), (a - r, -(b + d)), &mut pts);
    pts
}

#[test]
fn block_sections_have_the_known_area_centroid_and_offset() {
    let (l, w, h, r, d) = (80.0, 50.0, 30.0, 6.0, 0.15);
    let spec = MachinedSpec {
        length: l,
        width: w,
        height: h,
        corner_radius: r,
        step_length: 0.0,
        step_depth: 0.0,
        holes: vec![],
        chamfer: 0.0,
    };
    let shape = make_machined(&spec).unwrap();
    let mut scan = Vec::new();
    for k in 0..=60 {
        scan.extend(offset_outline(l / 2.0, w / 2.0, r, d, k as f64 * 0.5, 0.1));
    }
    let planes = planes_along_axis([0.0, 0.0, 5.0], [0.0, 0.0, 1.0], 10.0, 3);
    let params = SectionParams { slab: 0.3, bin: 1.0, max_offset: 2.0 };
    let s = sections(&shape, &scan, &planes, &params, 1e-4).unwrap();
    let pi = std::f64::consts::PI;
    let area = l * w - (4.0 - pi) * r * r;
    let perimeter = 2.0 * (l + w) - (8.0 - 2.0 * pi) * r;
    let area_offset = area + perimeter * d + pi * d * d;
    for p in &s {
        let da = p.design_area.expect("closed design profile");
        assert!((da.area - area).abs() < 1e-4 * area, "design area {} vs {area}", da.area);
        assert!(da.centroid[0].abs() < 1e-6 && da.centroid[1].abs() < 1e-6, "{:?}", da.centroid);
        assert!((da.centroid[2] - p.plane.origin[2]).abs() < 1e-9);
        assert!(p.samples.iter().all(|smp| (smp.offset - d).abs() < 5e-3), "offsets");
        let aa = p.as_built_area.expect("fully covered");
        assert!((aa.area - area_offset).abs() < 1e-3 * area, "as-built area {} vs {area_offset}", aa.area);
    }
}
