//! `report.html`: one self-contained page (pictures as data URIs, charts as inline SVG).
use std::fmt::Write as _;

use base64::Engine as _;

use super::{ReportInput, WorstDetail};
use crate::deviation::{Summary, Tolerance, Verdict};
use crate::design::SurfaceKind;

/// A rendered view with the pixel positions of the call-outs (worst points, in rank order).
pub(super) struct ViewPicture {
    pub name: &'static str,
    pub png: Vec<u8>,
    pub callouts: Vec<[f64; 2]>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn mm(v: f64) -> String {
    if v.is_finite() { format!("{v:+.4}") } else { "–".into() }
}

fn rgb(c: [u8; 3]) -> String {
    format!("rgb({},{},{})", c[0], c[1], c[2])
}

fn tol(t: &Tolerance) -> String {
    if t.upper == t.lower { format!("±{}", t.upper) } else { format!("+{} / −{}", t.upper, t.lower) }
}

fn kind_name(k: &SurfaceKind) -> String {
    match k {
        SurfaceKind::Plane { .. } => "plane".into(),
        SurfaceKind::Cylinder { .. } => "cylinder".into(),
        SurfaceKind::Cone { .. } => "cone".into(),
        SurfaceKind::Sphere { .. } => "sphere".into(),
        SurfaceKind::Torus { .. } => "torus".into(),
        SurfaceKind::BSpline => "B-spline".into(),
        SurfaceKind::Other { occt_type } => occt_type.trim_start_matches("Geom_").to_string(),
    }
}

fn summary_row(label: &str, s: &Summary) -> String {
    format!(
        "<tr><th>{}</th><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.2} %</td></tr>",
        esc(label),
        s.count,
        mm(s.min),
        mm(s.max),
        mm(s.mean),
        mm(s.rms),
        mm(s.std),
        mm(s.p5),
        mm(s.p50),
        mm(s.p95),
        100.0 * s.within_share
    )
}

const STYLE: &str = "body{font:14px/1.4 system-ui,sans-serif;margin:24px;color:#222;max-width:1400px}
h1{margin:0 0 4px}h2{margin-top:28px;border-bottom:1px solid #ccc}
.verdict{display:inline-block;padding:6px 18px;border-radius:6px;color:#fff;font-weight:bold;font-size:22px}
.pass{background:#2a9d3a}.fail{background:#c62828}.nodata{background:#757575}
table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ddd;padding:3px 8px;text-align:right}
th{background:#f4f4f4}tr.failrow td{background:#fdecea}tr.nodata td{color:#999}
.views{display:flex;flex-wrap:wrap;gap:12px}.views figure{margin:0}figcaption{text-align:center;color:#555}
code{font-size:12px}";

/// The page.
pub(super) fn page(input: &ReportInput<'_>, worst: &[WorstDetail], views: &[ViewPicture]) -> String {
    let s = input.stats;
    let mut h = String::with_capacity(1 << 20);
    let verdict = match s.verdict {
        Verdict::Pass => "PASS",
        Verdict::Fail => "FAIL",
        Verdict::NoData => "NO DATA",
    };
    let _ = write!(
        h,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{} — deviation report</title><style>{STYLE}</style></head><body>",
        esc(&input.title)
    );
    let _ = write!(
        h,
        "<h1>{}</h1><p>Deviation of the scan from the exact design surfaces. <span class=\"verdict {}\">{verdict}</span></p>",
        esc(&input.title),
        match s.verdict {
            Verdict::Pass => "pass",
            Verdict::Fail => "fail",
            Verdict::NoData => "nodata",
        }
    );
    let faces_failed = s.faces.iter().filter(|f| f.verdict == Verdict::Fail).count();
    let _ = write!(
        h,
        "<p>{} of {} points measured ({} without data within the search distance); {:.2} % within tolerance; {} of {} faces fail.</p>",
        s.overall.count,
        input.points.len(),
        s.no_data,
        100.0 * s.overall.within_share,
        faces_failed,
        s.faces.len()
    );
    h += "<table><tr><th></th><th>points</th><th>min</th><th>max</th><th>mean</th><th>RMS</th><th>std</th><th>P5</th><th>P50</th><th>P95</th><th>within</th></tr>";
    h += &summary_row("all (mm)", &s.overall);
    h += "</table>";

    h += "<h2>Colour map</h2><div style=\"display:flex;gap:16px;align-items:flex-start\"><div class=\"views\">";
    for v in views {
        let b64 = base64::engine::general_purpose::STANDARD.encode(&v.png);
        let (w, hh) = (input_size(&v.png).0, input_size(&v.png).1);
        let _ = write!(
            h,
            "<figure><svg width=\"{}\" height=\"{}\" viewBox=\"0 0 {w} {hh}\" xmlns=\"http://www.w3.org/2000/svg\"><image width=\"{w}\" height=\"{hh}\" href=\"data:image/png;base64,{b64}\"/>",
            w / 2,
            hh / 2
        );
        for (k, p) in v.callouts.iter().enumerate() {
            let _ = write!(
                h,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"9\" fill=\"none\" stroke=\"#000\" stroke-width=\"2\"/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"20\" font-weight=\"bold\">{}</text>",
                p[0],
                p[1],
                p[0] + 11.0,
                p[1] - 8.0,
                k + 1
            );
        }
        let _ = write!(h, "</svg><figcaption>{}</figcaption></figure>", v.name);
    }
    h += "</div>";
    // Not shrunk by the views beside it (the flex row cut its bounds off).
    h += "<div style=\"flex:none\">";
    h += &legend_svg(input);
    h += "</div></div>";

    h += "<h2>Histogram</h2>";
    h += &histogram_svg(input);

    h += "<h2>Worst points</h2><table><tr><th>#</th><th>point index</th><th>deviation (mm)</th><th>face</th><th>x</th><th>y</th><th>z</th></tr>";
    for w in worst {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>Face{}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3}</td></tr>",
            w.rank,
            w.index,
            mm(w.deviation),
            w.face + 1,
            w.point[0],
            w.point[1],
            w.point[2]
        );
    }
    h += "</table>";

    if !input.sections.is_empty() {
        h += &sections_html(input.sections);
    }

    h += "<h2>Faces</h2><p>Face numbers as FreeCAD shows them (<code>Face1</code> … ).</p><table><tr><th>face</th><th>type</th><th>tolerance</th><th>points</th><th>min</th><th>max</th><th>mean</th><th>RMS</th><th>std</th><th>P5</th><th>P50</th><th>P95</th><th>within</th><th>verdict</th></tr>";
    for f in &s.faces {
        let kind = input.design.faces.get(f.face).map(|d| kind_name(&d.kind)).unwrap_or_default();
        let class = match f.verdict {
            Verdict::NoData => "nodata",
            Verdict::Pass => "",
            Verdict::Fail => "failrow",
        };
        let m = &f.summary;
        let _ = write!(
            h,
            "<tr class=\"{class}\"><td>Face{}</td><td>{kind}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            f.face + 1,
            tol(&f.tolerance),
            m.count,
            mm(m.min),
            mm(m.max),
            mm(m.mean),
            mm(m.rms),
            mm(m.std),
            mm(m.p5),
            mm(m.p50),
            mm(m.p95),
            if m.count > 0 { format!("{:.2} %", 100.0 * m.within_share) } else { "–".into() },
            match f.verdict {
                Verdict::NoData if m.count == 0 => "no points",
                Verdict::NoData => "no data",
                Verdict::Pass => "pass",
                Verdict::Fail => "FAIL",
            }
        );
    }
    h += "</table>";

    let p = &input.provenance;
    h += "<h2>Provenance</h2><table><tr><th>role</th><th>file</th><th>bytes</th><th>SHA-256</th></tr>";
    for f in &p.inputs {
        let _ = write!(
            h,
            "<tr><td>{}</td><td style=\"text-align:left\">{}</td><td>{}</td><td><code>{}</code></td></tr>",
            esc(&f.role),
            esc(&f.path.display().to_string()),
            f.bytes,
            f.sha256
        );
    }
    let _ = write!(
        h,
        "</table><p>{} — report made {}.</p><h3>Parameters</h3><pre>{}</pre>",
        esc(&p.software),
        esc(&p.created),
        esc(&serde_json::to_string_pretty(&p.parameters).unwrap_or_default())
    );
    h += "</body></html>\n";
    h
}

/// Width and height from a PNG's IHDR.
fn input_size(png: &[u8]) -> (u32, u32) {
    if png.len() < 24 {
        return (1, 1);
    }
    let be = |a: usize| u32::from_be_bytes([png[a], png[a + 1], png[a + 2], png[a + 3]]);
    (be(16), be(20))
}

fn legend_svg(input: &ReportInput<'_>) -> String {
    let entries = input.scale.legend();
    let row = 22.0;
    let labels: Vec<String> = entries.iter().map(|e| format!("{} … {}", mm(e.lo), mm(e.hi))).collect();
    // Sized to its content: the bands, then the "no data" swatch (row - 6 high) below them;
    // a fixed 190 x 22(n+1)+10 box cut the widest bounds and the "no data" row off.
    let hgt = 20.0 + row * entries.len() as f64 + 4.0 + (row - 6.0) + 4.0;
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0).max(14);
    let width = 34.0 + 7.5 * chars as f64 + 8.0;
    let mut s = format!("<svg width=\"{width}\" height=\"{hgt}\" xmlns=\"http://www.w3.org/2000/svg\" font-size=\"12\">");
    let _ = write!(s, "<text x=\"0\" y=\"14\" font-weight=\"bold\">deviation (mm)</text>");
    for (k, (e, label)) in entries.iter().zip(&labels).rev().enumerate() {
        let y = 20.0 + k as f64 * row;
        let _ = write!(
            s,
            "<rect x=\"0\" y=\"{y}\" width=\"28\" height=\"{row}\" fill=\"{}\"/><text x=\"34\" y=\"{}\">{label}</text>",
            rgb(e.color),
            y + 15.0,
        );
    }
    let y = 20.0 + entries.len() as f64 * row + 4.0;
    let _ = write!(
        s,
        "<rect x=\"0\" y=\"{y}\" width=\"28\" height=\"{}\" fill=\"{}\"/><text x=\"34\" y=\"{}\">no data</text></svg>",
        row - 6.0,
        rgb(super::NO_DATA),
        y + 12.0
    );
    s
}

fn histogram_svg(input: &ReportInput<'_>) -> String {
    let hist = &input.stats.histogram;
    let (w, h, pad) = (900.0, 260.0, 40.0);
    let mut s = format!("<svg width=\"{w}\" height=\"{h}\" xmlns=\"http://www.w3.org/2000/svg\" font-size=\"12\">");
    let (Some(&lo), Some(&hi)) = (hist.edges.first(), hist.edges.last()) else {
        return s + "<text x=\"10\" y=\"20\">no measured points</text></svg>";
    };
    let top = hist.counts.iter().copied().max().unwrap_or(1).max(1) as f64;
    let span = (hi - lo).max(1e-12);
    let x = |v: f64| pad + (v - lo) / span * (w - 2.0 * pad);
    for (k, &c) in hist.counts.iter().enumerate() {
        let (a, b) = (hist.edges[k], hist.edges[k + 1]);
        let bh = c as f64 / top * (h - 2.0 * pad);
        let _ = write!(
            s,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{bh:.1}\" fill=\"{}\" stroke=\"#555\" stroke-width=\"0.5\"/>",
            x(a),
            h - pad - bh,
            (x(b) - x(a)).max(0.5),
            rgb(input.scale.color(0.5 * (a + b)))
        );
    }
    let t = input.stats.faces.first().map(|f| f.tolerance).unwrap_or_default();
    for v in [-t.lower, t.upper] {
        if v >= lo && v <= hi {
            let _ = write!(
                s,
                "<line x1=\"{0:.1}\" x2=\"{0:.1}\" y1=\"{1}\" y2=\"{2}\" stroke=\"#000\" stroke-dasharray=\"4 3\"/>",
                x(v),
                pad - 10.0,
                h - pad
            );
        }
    }
    let _ = write!(
        s,
        "<line x1=\"{pad}\" x2=\"{}\" y1=\"{}\" y2=\"{}\" stroke=\"#000\"/><text x=\"{pad}\" y=\"{}\">{}</text><text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text><text x=\"{}\" y=\"{}\" text-anchor=\"middle\">deviation (mm); dashed: tolerance; tallest bar {} points; {} below and {} above the range</text></svg>",
        w - pad,
        h - pad,
        h - pad,
        h - pad + 16.0,
        mm(lo),
        w - pad,
        h - pad + 16.0,
        mm(hi),
        w / 2.0,
        h - 6.0,
        top,
        hist.underflow,
        hist.overflow
    );
    s
}

/// The sections: one plot per plane (design black, as-built blue, deviation whiskers red and
/// magnified) and a table of areas and centroids.
fn sections_html(sections: &[crate::section::SectionProfile]) -> String {
    use nalgebra::{Point3, Vector3};
    let mut h = String::from("<h2>Sections</h2><table><tr><th>#</th><th>origin</th><th>normal</th><th>scan points</th><th>design area (mm²)</th><th>as-built area (mm²)</th><th>Δ area</th><th>centroid shift (mm)</th><th>mean deviation</th><th>min</th><th>max</th></tr>");
    for (k, sec) in sections.iter().enumerate() {
        let offs: Vec<f64> = sec.samples.iter().map(|s| s.offset).filter(|e| e.is_finite()).collect();
        let (mean, lo, hi) = if offs.is_empty() {
            (f64::NAN, f64::NAN, f64::NAN)
        } else {
            (
                offs.iter().sum::<f64>() / offs.len() as f64,
                offs.iter().copied().fold(f64::INFINITY, f64::min),
                offs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            )
        };
        let v3 = |a: [f64; 3]| format!("{:.3}, {:.3}, {:.3}", a[0], a[1], a[2]);
        let (da, aa) = (sec.design_area, sec.as_built_area);
        let darea = da.map_or("–".into(), |a| format!("{:.3}", a.area));
        let aarea = aa.map_or("–".into(), |a| format!("{:.3}", a.area));
        let (delta, shift) = match (da, aa) {
            (Some(d), Some(a)) => (
                format!("{:+.3} %", 100.0 * (a.area - d.area) / d.area),
                format!("{:.4}", (Point3::from(a.centroid) - Point3::from(d.centroid)).norm()),
            ),
            _ => ("–".into(), "–".into()),
        };
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{darea}</td><td>{aarea}</td><td>{delta}</td><td>{shift}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            k + 1,
            v3(sec.plane.origin),
            v3(sec.plane.normal),
            sec.points_used,
            mm(mean),
            mm(lo),
            mm(hi)
        );
    }
    h += "</table><div class=\"views\">";
    for (k, sec) in sections.iter().enumerate() {
        let n = Vector3::from(sec.plane.normal).normalize();
        let a = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let u = n.cross(&a).normalize();
        let v = n.cross(&u);
        let o = Point3::from(sec.plane.origin);
        let flat = |p: &Point3<f64>| ((p - o).dot(&u), (p - o).dot(&v));
        let pts: Vec<(f64, f64)> = sec.design.iter().flat_map(|w| w.points.iter().map(flat)).collect();
        if pts.is_empty() {
            continue;
        }
        let (x0, x1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (y0, y1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let ext = (x1 - x0).max(y1 - y0).max(1e-9);
        let worst = sec.samples.iter().map(|s| s.offset.abs()).filter(|e| e.is_finite()).fold(0.0, f64::max);
        // Whiskers magnified so the largest is 8 % of the profile's extent.
        let mag = if worst > 0.0 { (0.08 * ext / worst).max(1.0).round() } else { 1.0 };
        let (wpx, pad) = (420.0, 20.0);
        let sc = (wpx - 2.0 * pad) / (ext * 1.25);
        let cx = 0.5 * (x0 + x1);
        let cy = 0.5 * (y0 + y1);
        let px = |p: (f64, f64)| (wpx / 2.0 + (p.0 - cx) * sc, wpx / 2.0 - (p.1 - cy) * sc);
        let _ = write!(h, "<figure><svg width=\"{wpx}\" height=\"{wpx}\" xmlns=\"http://www.w3.org/2000/svg\" font-size=\"12\">");
        let path = |pl: &crate::section::Polyline, color: &str, width: f64| {
            let mut d = String::new();
            for (i, p) in pl.points.iter().enumerate() {
                let (x, y) = px(flat(p));
                let _ = write!(d, "{}{x:.2},{y:.2} ", if i == 0 { "M" } else { "L" });
            }
            if pl.closed {
                d.push('Z');
            }
            format!("<path d=\"{d}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"{width}\"/>")
        };
        for w in &sec.design {
            h += &path(w, "#000", 1.2);
        }
        for s in &sec.samples {
            if !s.offset.is_finite() {
                continue;
            }
            let f = Point3::from(s.design);
            let tip = f + Vector3::from(s.normal) * (s.offset * mag);
            let ((xa, ya), (xb, yb)) = (px(flat(&f)), px(flat(&tip)));
            let _ = write!(h, "<line x1=\"{xa:.2}\" y1=\"{ya:.2}\" x2=\"{xb:.2}\" y2=\"{yb:.2}\" stroke=\"#c62828\" stroke-width=\"0.8\"/>");
        }
        for w in &sec.as_built {
            h += &path(w, "#1565c0", 1.0);
        }
        let _ = write!(
            h,
            "<text x=\"6\" y=\"14\">section {}: black design, blue as-built, red deviation ×{mag}</text></svg><figcaption>section {}</figcaption></figure>",
            k + 1,
            k + 1
        );
    }
    h += "</div>";
    h
}
