//! The global smooth deformation field d(x).
use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, UnitSphere};
use serde::{Deserialize, Serialize};

use crate::params::DeformationParams;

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

/// `d(x) = Σ_k c_k sin(ω_k · x + φ_k)` (mm), recorded in `truth.json` so any consumer can
/// re-evaluate it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DeformationField {
    /// The sine terms.
    pub terms: Vec<SineTerm>,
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
        DeformationField { terms }
    }

    /// d(x) (mm).
    pub fn value(&self, x: &Point3<f64>) -> f64 {
        self.terms
            .iter()
            .map(|t| t.coefficient * (Vector3::from(t.omega).dot(&x.coords) + t.phase).sin())
            .sum()
    }

    /// Largest possible |d| (sum of |c_k|).
    pub fn bound(&self) -> f64 {
        self.terms.iter().map(|t| t.coefficient.abs()).sum()
    }
}
