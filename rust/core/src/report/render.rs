//! Headless pictures of a deviation map: the design's tessellation in shaded grey with the
//! coloured points on it, orthographic, from the standard views. A small z-buffer rasteriser:
//! no GPU, no display, same pixels on every machine.
use nalgebra::{Point3, Vector3};

use crate::design::Design;

/// A camera direction: the view looks along `dir`, with `up` upwards in the picture.
#[derive(Clone, Copy, Debug)]
pub struct View {
    /// Name used in file names and captions.
    pub name: &'static str,
    /// Viewing direction (from the eye into the scene).
    pub dir: [f64; 3],
    /// Up direction (need not be orthogonal to `dir`).
    pub up: [f64; 3],
}

/// Top, front, right and isometric, as CAD programs name them (Z up).
pub const STANDARD_VIEWS: [View; 4] = [
    View { name: "iso", dir: [-1.0, 1.0, -1.0], up: [0.0, 0.0, 1.0] },
    View { name: "top", dir: [0.0, 0.0, -1.0], up: [0.0, 1.0, 0.0] },
    View { name: "front", dir: [0.0, 1.0, 0.0], up: [0.0, 0.0, 1.0] },
    View { name: "right", dir: [-1.0, 0.0, 0.0], up: [0.0, 0.0, 1.0] },
];

/// An RGB picture.
#[derive(Clone, Debug)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major RGB bytes, top row first.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The picture as PNG bytes.
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            // Writing to a Vec cannot fail; the header matches the buffer by construction.
            let mut w = enc.write_header().expect("PNG header into memory");
            w.write_image_data(&self.rgb).expect("PNG data into memory");
        }
        out
    }
}

/// A rendered view and the projection that made it, to place call-outs.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The picture.
    pub image: Image,
    view: Frame,
}

impl Rendered {
    /// Pixel position (x right, y down) of a design-frame point.
    pub fn pixel(&self, p: &Point3<f64>) -> [f64; 2] {
        self.view.pixel(p)
    }
}

#[derive(Clone, Copy, Debug)]
struct Frame {
    right: Vector3<f64>,
    up: Vector3<f64>,
    dir: Vector3<f64>,
    centre: Point3<f64>,
    scale: f64,
    width: usize,
    height: usize,
}

impl Frame {
    fn new(view: &View, lo: Point3<f64>, hi: Point3<f64>, width: usize, height: usize) -> Frame {
        let dir = Vector3::from(view.dir).normalize();
        let mut up = Vector3::from(view.up);
        up -= dir * up.dot(&dir);
        let up = if up.norm() > 1e-9 { up.normalize() } else { dir.cross(&Vector3::x()).normalize() };
        let right = dir.cross(&up);
        let centre = nalgebra::center(&lo, &hi);
        // Extent of the box's corners on the picture plane, with a margin.
        let (mut w, mut h) = (1e-9f64, 1e-9f64);
        for i in 0..8 {
            let c = Point3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let v = c - centre;
            w = w.max(v.dot(&right).abs());
            h = h.max(v.dot(&up).abs());
        }
        let scale = 0.45 * (width as f64 / w).min(height as f64 / h);
        Frame { right, up, dir, centre, scale, width, height }
    }

    fn pixel(&self, p: &Point3<f64>) -> [f64; 2] {
        let v = p - self.centre;
        [self.width as f64 * 0.5 + v.dot(&self.right) * self.scale, self.height as f64 * 0.5 - v.dot(&self.up) * self.scale]
    }

    fn depth(&self, p: &Point3<f64>) -> f64 {
        (p - self.centre).dot(&self.dir)
    }
}

/// Renders `design` (its tessellated faces) and `points` coloured by `colors` from `view`.
///
/// Points are drawn over the surface they lie on: a point hidden by the surface by less than
/// `depth_slack` (mm) still shows, so points slightly inside the material are not lost.
pub fn render(
    design: &Design,
    points: &[Point3<f64>],
    colors: &[[u8; 3]],
    view: &View,
    width: usize,
    height: usize,
    depth_slack: f64,
) -> Rendered {
    let (lo, hi) = scene_bounds(design, points);
    let f = Frame::new(view, lo, hi, width, height);
    let mut rgb = vec![255u8; width * height * 3];
    let mut zbuf = vec![f64::INFINITY; width * height];
    for face in &design.faces {
        let Some(mesh) = &face.mesh else { continue };
        for t in &mesh.triangles {
            let v = t.map(|i| mesh.vertices[i as usize]);
            let n = (v[1] - v[0]).cross(&(v[2] - v[0]));
            let shade = if n.norm() > 0.0 { n.normalize().dot(&f.dir).abs() } else { 0.0 };
            let g = (110.0 + 120.0 * shade) as u8;
            fill_triangle(&f, &v, [g, g, g.saturating_add(6)], &mut rgb, &mut zbuf);
        }
    }
    let r: i64 = if points.len() > 300_000 { 0 } else { 1 };
    let mut pbuf = vec![f64::INFINITY; width * height];
    for (p, c) in points.iter().zip(colors) {
        let [x, y] = f.pixel(p);
        let d = f.depth(p);
        let (cx, cy) = (x.floor() as i64, y.floor() as i64);
        for yy in cy - r..=cy + r {
            for xx in cx - r..=cx + r {
                if xx < 0 || yy < 0 || xx >= width as i64 || yy >= height as i64 {
                    continue;
                }
                let k = yy as usize * width + xx as usize;
                if d <= zbuf[k] + depth_slack && d < pbuf[k] {
                    pbuf[k] = d;
                    rgb[3 * k..3 * k + 3].copy_from_slice(c);
                }
            }
        }
    }
    Rendered { image: Image { width, height, rgb }, view: f }
}

fn scene_bounds(design: &Design, points: &[Point3<f64>]) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    let mut add = |p: &Point3<f64>| {
        if p.iter().all(|c| c.is_finite()) {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
    };
    for face in &design.faces {
        if let Some(m) = &face.mesh {
            m.vertices.iter().for_each(&mut add);
        }
    }
    points.iter().for_each(&mut add);
    if !lo.x.is_finite() {
        return (Point3::origin(), Point3::new(1.0, 1.0, 1.0));
    }
    (lo, hi)
}

fn fill_triangle(f: &Frame, v: &[Point3<f64>; 3], color: [u8; 3], rgb: &mut [u8], zbuf: &mut [f64]) {
    let p = v.map(|q| f.pixel(&q));
    let z = v.map(|q| f.depth(&q));
    let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
    if area.abs() < 1e-12 {
        return;
    }
    let xmin = p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
    let ymin = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
    let xmax = (p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max).ceil() as i64).min(f.width as i64 - 1);
    let ymax = (p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).ceil() as i64).min(f.height as i64 - 1);
    if xmax < 0 || ymax < 0 {
        return;
    }
    for y in ymin..=ymax as usize {
        for x in xmin..=xmax as usize {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let w0 = ((p[1][0] - px) * (p[2][1] - py) - (p[2][0] - px) * (p[1][1] - py)) / area;
            let w1 = ((p[2][0] - px) * (p[0][1] - py) - (p[0][0] - px) * (p[2][1] - py)) / area;
            let w2 = 1.0 - w0 - w1;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            let d = w0 * z[0] + w1 * z[1] + w2 * z[2];
            let k = y * f.width + x;
            if d < zbuf[k] {
                zbuf[k] = d;
                rgb[3 * k..3 * k + 3].copy_from_slice(&color);
            }
        }
    }
}
