//! The deformation field d(x): a global smooth part (sine terms) and localised bumps and dents
//! (gaussians centred on the part's faces or edges).
use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, UnitSphere};
use serde::{Deserialize, Serialize};

use asbuilt_core::design::{Design, DesignFace};

use crate::params::DeformationParams;

/// A point of `face`'s tessellation, uniform by area (None without one).
fn point_on_face(face: &DesignFace, rng: &mut impl Rng) -> Option<Point3<f64>> {
    let m = face.mesh.as_ref()?;
    let area = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| i as usize);
        0.5 * (m.vertices[b] - m.vertices[a]).cross(&(m.vertices[c] - m.vertices[a])).norm()
    };
    let total: f64 = m.triangles.iter().map(area).sum();
    let mut pick = rng.random_range(0.0..total.max(f64::MIN_POSITIVE));
    let t = m.triangles.iter().find(|t| {
        pick -= area(t);
        pick <= 0.0
    })?;
    let (mut r, mut s) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
    if r + s > 1.0 {
        (r, s) = (1.0 - r, 1.0 - s);
    }
    let [a, b, c] = t.map(|i| m.vertices[i as usize]);
    Some(a + (b - a) * r + (c - a) * s)
}

/// One term `c sin(ω · x + φ)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SineTerm {
    /// Coefficient (mm); the coefficients of a field sum to its amplitude.
    pub coefficient: f64,
    /// Wave vector ω (rad/mm).
    pub omega: [f64; 3],
    /// Phase φ (rad).
    pub phase: f64,
}

/// One bump (amplitude > 0) or dent (< 0): `a exp(-|x - c|² / 2 w²)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bump {
    /// Centre c, on the design (mm).
    pub centre: [f64; 3],
    /// Peak a (mm).
    pub amplitude: f64,
    /// Gaussian width w (mm).
    pub width: f64,
}

/// `d(x) = Σ_k c_k sin(ω_k · x + φ_k) + Σ_i a_i exp(-|x - c_i|² / 2 w_i²)` (mm), recorded in
/// `truth.json` so any consumer can re-evaluate it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DeformationField {
    /// The sine terms.
    pub terms: Vec<SineTerm>,
    /// The bumps and dents.
    #[serde(default)]
    pub bumps: Vec<Bump>,
}

impl DeformationField {
    /// A random field for `params`; the shortest wavelength is half of `diagonal` when
    /// `params.wavelength` is 0.
    pub fn random(params: &DeformationParams, diagonal: f64, rng: &mut impl Rng) -> Self {
        if params.amplitude == 0.0 {
            return DeformationField::default();
        }
        let lambda = if params.wavelength > 0.0 { params.wavelength } else { 0.5 * diagonal.max(1.0) };
        let raw: Vec<f64> = (0..params.terms).map(|_| rng.random_range(0.5..1.0)).collect();
        let sum: f64 = raw.iter().sum();
        let terms = raw
            .iter()
            .map(|c| {
                let dir: [f64; 3] = UnitSphere.sample(rng);
                let l = lambda * rng.random_range(1.0..2.0);
                let k = std::f64::consts::TAU / l;
                SineTerm {
                    coefficient: params.amplitude * c / sum,
                    omega: [dir[0] * k, dir[1] * k, dir[2] * k],
                    phase: rng.random_range(0.0..std::f64::consts::TAU),
                }
            })
            .collect();
        DeformationField { terms, bumps: Vec::new() }
    }

    /// Adds `params.bumps` bumps and dents, centred on points of `design` spread by area (a
    /// share `params.bump_on_edges` of them on its edges, across the faces an edge joins), of
    /// width a share of the size (√area) of the face they are on (of the larger face at an
    /// edge) and random sign. By area: a bump a share of a 3 mm countersink wide is narrower
    /// than any scan resolves; the large faces are where parts bulge and dent.
    pub fn add_bumps(&mut self, params: &DeformationParams, design: &Design, rng: &mut impl Rng) {
        let areas: Vec<f64> = design.faces.iter().map(|f| f.mesh_area()).collect();
        let total: f64 = areas.iter().sum();
        let edges: Vec<usize> = (0..design.edges.len())
            .filter(|&e| {
                let d = &design.edges[e];
                d.curve.is_some() && !d.degenerate && d.faces.len() == 2 && d.faces[0] != d.faces[1]
            })
            .collect();
        if !(total > 0.0) {
            return;
        }
        for _ in 0..params.bumps {
            let on_edge = !edges.is_empty() && rng.random_range(0.0..1.0) < params.bump_on_edges;
            let (centre, face) = if on_edge {
                // Edges by the area of the faces they join, as the faces are.
                let weight = |e: usize| design.edges[e].faces.iter().map(|&f| areas[f]).fold(0.0, f64::max);
                let sum: f64 = edges.iter().map(|&e| weight(e)).sum();
                let mut pick = rng.random_range(0.0..sum.max(f64::MIN_POSITIVE));
                let e = *edges.iter().find(|&&e| {
                    pick -= weight(e);
                    pick <= 0.0
                }).unwrap_or(&edges[edges.len() - 1]);
                let e = &design.edges[e];
                let [a, b] = e.range;
                let c = e.curve.as_ref().map(|c| c.point(rng.random_range(a..=b)));
                let f = if areas[e.faces[0]] >= areas[e.faces[1]] { e.faces[0] } else { e.faces[1] };
                (c, f)
            } else {
                let mut pick = rng.random_range(0.0..total);
                let f = (0..areas.len()).find(|&f| {
                    pick -= areas[f];
                    pick <= 0.0
                }).unwrap_or(areas.len() - 1);
                (point_on_face(&design.faces[f], rng), f)
            };
            let Some(centre) = centre else { continue };
            let [w0, w1] = params.bump_width;
            let [a0, a1] = params.bump_amplitude;
            let width = areas[face].sqrt() * if w1 > w0 { rng.random_range(w0..w1) } else { w0 };
            let size = if a1 > a0 { rng.random_range(a0..a1) } else { a0 };
            let sign = if rng.random_range(0.0..1.0) < 0.5 { -1.0 } else { 1.0 };
            self.bumps.push(Bump { centre: [centre.x, centre.y, centre.z], amplitude: sign * size, width });
        }
    }

    /// d(x) (mm).
    pub fn value(&self, x: &Point3<f64>) -> f64 {
        let waves: f64 = self
            .terms
            .iter()
            .map(|t| t.coefficient * (Vector3::from(t.omega).dot(&x.coords) + t.phase).sin())
            .sum();
        let bumps: f64 = self
            .bumps
            .iter()
            .map(|b| b.amplitude * (-(x - Point3::from(b.centre)).norm_squared() / (2.0 * b.width * b.width)).exp())
            .sum();
        waves + bumps
    }

    /// Largest possible |d| (sum of |c_k| and |a_i|).
    pub fn bound(&self) -> f64 {
        self.terms.iter().map(|t| t.coefficient.abs()).sum::<f64>() + self.bumps.iter().map(|b| b.amplitude.abs()).sum::<f64>()
    }
}
