//! Ground-truth generator shared by the clean_* and local_* tests (deterministic, no deps):
//! jittered-grid samples of planes, cylinders and spheres with their true normals, Gaussian
//! noise, and the three outlier kinds of issue 5.
#![allow(dead_code)]
use asbuilt_core::local::SpatialIndex;
use nalgebra::{Point3, Vector3};

/// SplitMix64: tiny, seeded, the same stream on every platform.
pub struct Rng(u64);
impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
    /// Standard normal (Box–Muller).
    pub fn gauss(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
    pub fn gauss3(&mut self) -> Vector3<f64> {
        Vector3::new(self.gauss(), self.gauss(), self.gauss())
    }
}

/// A true surface.
#[derive(Clone, Debug)]
pub enum Shape {
    /// Rectangle `origin + a u + b v`, a in [0, lu], b in [0, lv]; normal u × v.
    Plane { origin: Point3<f64>, u: Vector3<f64>, v: Vector3<f64>, lu: f64, lv: f64 },
    /// Side of a cylinder of axis +z through `base`, z in [0, h]; outward normal.
    Cylinder { base: Point3<f64>, r: f64, h: f64 },
    /// Sphere; outward normal; points with z - c.z > `cut` are left out (a hole), if given.
    Sphere { c: Point3<f64>, r: f64, cut: Option<f64> },
}

impl Shape {
    /// Jittered-grid samples at spacing `s` (jitter ±0.25 s): (point, outward unit normal).
    pub fn sample(&self, s: f64, rng: &mut Rng) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let mut out = Vec::new();
        match self {
            Shape::Plane { origin, u, v, lu, lv } => {
                let n = u.cross(v).normalize();
                let (nu, nv) = ((lu / s).round() as usize, (lv / s).round() as usize);
                for i in 0..=nu {
                    for j in 0..=nv {
                        let a = ((i as f64 + rng.range(-0.25, 0.25)) * s).clamp(0.0, *lu);
                        let b = ((j as f64 + rng.range(-0.25, 0.25)) * s).clamp(0.0, *lv);
                        out.push((origin + a * *u + b * *v, n));
                    }
                }
            }
            Shape::Cylinder { base, r, h } => {
                let na = (2.0 * std::f64::consts::PI * r / s).round() as usize;
                let nz = (h / s).round() as usize;
                for i in 0..na {
                    for j in 0..=nz {
                        let t = (i as f64 + rng.range(-0.25, 0.25)) / na as f64 * 2.0 * std::f64::consts::PI;
                        let z = ((j as f64 + rng.range(-0.25, 0.25)) * s).clamp(0.0, *h);
                        let n = Vector3::new(t.cos(), t.sin(), 0.0);
                        out.push((base + *r * n + Vector3::new(0.0, 0.0, z), n));
                    }
                }
            }
            Shape::Sphere { c, r, cut } => {
                // Fibonacci sphere: near-uniform spacing s.
                let count = (4.0 * std::f64::consts::PI * r * r / (s * s)).round() as usize;
                let ga = std::f64::consts::PI * (3.0 - 5f64.sqrt());
                for i in 0..count {
                    let z = 1.0 - 2.0 * (i as f64 + 0.5) / count as f64;
                    let rr = (1.0 - z * z).sqrt();
                    let t = ga * i as f64 + rng.range(-0.1, 0.1);
                    let n = Vector3::new(rr * t.cos(), rr * t.sin(), z).normalize();
                    if cut.is_some_and(|cz| *r * n.z > cz) {
                        continue;
                    }
                    out.push((c + *r * n, n));
                }
            }
        }
        out
    }

    /// Distance from `p` to the (unbounded) surface.
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        match self {
            Shape::Plane { origin, u, v, .. } => (p - origin).dot(&u.cross(v).normalize()).abs(),
            Shape::Cylinder { base, r, .. } => ((p.x - base.x).hypot(p.y - base.y) - r).abs(),
            Shape::Sphere { c, r, .. } => ((p - c).norm() - r).abs(),
        }
    }
}

/// A scan with truth: per point its shape (usize::MAX for an outlier), its true normal, the
/// outlier kind (0 inlier, 1 far, 2 near-surface, 3 cluster).
pub struct Scan {
    pub points: Vec<Point3<f64>>,
    pub normals: Vec<Vector3<f64>>,
    pub shape: Vec<usize>,
    pub kind: Vec<u8>,
    pub shapes: Vec<Shape>,
}

impl Scan {
    /// Samples every shape at spacing `s` with isotropic Gaussian noise `sigma` (mm).
    pub fn new(shapes: Vec<Shape>, s: f64, sigma: f64, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let mut scan = Scan { points: vec![], normals: vec![], shape: vec![], kind: vec![], shapes: shapes.clone() };
        for (k, sh) in shapes.iter().enumerate() {
            for (p, n) in sh.sample(s, &mut rng) {
                scan.points.push(p + sigma * rng.gauss3());
                scan.normals.push(n);
                scan.shape.push(k);
                scan.kind.push(0);
            }
        }
        scan
    }

    /// The test scene: a 100 × 100 plate, a cylinder R 40 h 100 and a sphere R 30 (separate parts).
    pub fn scene(s: f64, sigma: f64, seed: u64) -> Self {
        Scan::new(
            vec![
                Shape::Plane {
                    origin: Point3::new(-50.0, -50.0, -80.0),
                    u: Vector3::x(),
                    v: Vector3::y(),
                    lu: 100.0,
                    lv: 100.0,
                },
                Shape::Cylinder { base: Point3::new(0.0, 0.0, 0.0), r: 40.0, h: 100.0 },
                Shape::Sphere { c: Point3::new(150.0, 0.0, 50.0), r: 30.0, cut: None },
            ],
            s,
            sigma,
            seed,
        )
    }

    pub fn inliers(&self) -> usize {
        self.kind.iter().filter(|&&k| k == 0).count()
    }

    /// Adds `fraction` × inliers outliers, a third of each kind: far and scattered (>= 5 mm from
    /// every inlier), near-surface (1–5 mm along the true normal), dense clusters of 30 points
    /// (σ 0.5 mm) 10–100 mm off the surface along the outward normal, >= 8 mm from every inlier.
    pub fn add_outliers(&mut self, fraction: f64, seed: u64) {
        let mut rng = Rng::new(seed);
        let n_in = self.inliers();
        let index = SpatialIndex::new(&self.points).unwrap();
        let total = (fraction * n_in as f64).round() as usize;
        let per = total / 3;
        let (mut lo, mut hi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
        for p in &self.points {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        lo -= Vector3::repeat(50.0);
        hi += Vector3::repeat(50.0);
        let clear = |p: &Point3<f64>, d: f64| index.nearest_n(p, 1).first().is_none_or(|x| x.1.sqrt() >= d);
        let mut far = 0;
        while far < per {
            let p = Point3::new(rng.range(lo.x, hi.x), rng.range(lo.y, hi.y), rng.range(lo.z, hi.z));
            if clear(&p, 5.0) {
                self.push_outlier(p, 1);
                far += 1;
            }
        }
        for _ in 0..per {
            let i = (rng.next_u64() % n_in as u64) as usize;
            let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
            let p = self.points[i] + sign * rng.range(1.0, 5.0) * self.normals[i];
            self.push_outlier(p, 2);
        }
        let mut placed = 0;
        while placed + 30 <= per {
            let i = (rng.next_u64() % n_in as u64) as usize;
            let c = self.points[i] + rng.range(10.0, 100.0) * self.normals[i];
            if !clear(&c, 10.0) {
                continue;
            }
            let blob: Vec<_> = (0..30).map(|_| c + 0.5 * rng.gauss3()).collect();
            if blob.iter().all(|p| clear(p, 8.0)) {
                for p in blob {
                    self.push_outlier(p, 3);
                }
                placed += 30;
            }
        }
    }

    fn push_outlier(&mut self, p: Point3<f64>, kind: u8) {
        self.points.push(p);
        self.normals.push(Vector3::zeros());
        self.shape.push(usize::MAX);
        self.kind.push(kind);
    }

    /// Distance of `p` to the true surface of shape `k`.
    pub fn distance(&self, k: usize, p: &Point3<f64>) -> f64 {
        self.shapes[k].distance(p)
    }
}

/// Angle (degrees) between two directions, sign ignored.
pub fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a.dot(b).abs() / (a.norm() * b.norm())).min(1.0).acos().to_degrees()
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        0.0
    } else {
        v[v.len() / 2]
    }
}
