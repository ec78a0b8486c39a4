//! Samples of a trimmed face by area on its exact surface, without a tessellation: a grid on
//! the face's parameters whose cells are at most one sample spacing across in 3-D, one jittered
//! candidate per cell, kept with probability (cell area) / spacing² and when it lies inside the
//! trim loops. The samples are uniform by area (stratified), about area / spacing² of them, and
//! the same for any thread count (the jitter is a hash of face, row and column). The cell's
//! area comes from the area element |S_u × S_v| probed on a 32 x 32 grid and interpolated
//! bilinearly (it varies with the base shape, smoothly), so a rejected candidate costs no
//! evaluation and a kept one a single point of the surface.
use nalgebra::Point3;

use super::raster::TrimRaster;
use crate::design::DesignFace;
use crate::deviation::trim::TrimRegion;

/// Probe grid per direction (cell centres) for a face's area and derivative bounds.
const PROBE: usize = 32;
/// Margin on the probed derivative bounds (they are maxima over the probe points only).
const SAFETY: f64 = 1.15;
/// Grid cells per face at most, whatever its parameterisation.
const MAX_CELLS: usize = 1 << 26;

/// What the probe measured of one face.
#[derive(Clone, Debug)]
pub(crate) struct FaceProbe {
    /// Parameter box sampled: the trim loops' box within the surface's bounds.
    bounds: [f64; 4],
    /// Trimmed area estimate (mm²).
    pub area: f64,
    /// Largest |S_u| on each probe row (v).
    du_rows: Vec<f64>,
    /// |S_u × S_v| at the probe points, row-major (v rows of u).
    density: Vec<f64>,
    /// Largest |S_v| over the face.
    dv_max: f64,
}

impl FaceProbe {
    /// Probes `face` on a [`PROBE`]² grid of cell centres over its trimmed parameter box.
    pub(crate) fn new(face: &DesignFace, trim: &TrimRegion, inside: &TrimRaster) -> FaceProbe {
        let mut b = face.uv_bounds;
        let chords = trim.chords();
        if !chords.is_empty() {
            let mut t = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
            for c in chords.iter().flatten() {
                t = [t[0].min(c[0]), t[1].max(c[0]), t[2].min(c[1]), t[3].max(c[1])];
            }
            b = [b[0].max(t[0]), b[1].min(t[1]), b[2].max(t[2]), b[3].min(t[3])];
        }
        let empty = FaceProbe { bounds: b, area: 0.0, du_rows: vec![0.0; PROBE], density: Vec::new(), dv_max: 0.0 };
        if !(b[1] > b[0] && b[3] > b[2] && b.iter().all(|x| x.is_finite())) {
            return empty;
        }
        let (hu, hv) = ((b[1] - b[0]) / PROBE as f64, (b[3] - b[2]) / PROBE as f64);
        let mut area = 0.0;
        let mut du_rows = vec![0.0f64; PROBE];
        let mut density = vec![0.0f64; PROBE * PROBE];
        let mut dv_max = 0.0f64;
        for (j, row) in du_rows.iter_mut().enumerate() {
            let v = b[2] + (j as f64 + 0.5) * hv;
            for i in 0..PROBE {
                let u = b[0] + (i as f64 + 0.5) * hu;
                let d = face.surface.derivatives(u, v);
                let (su, sv) = (d.du, d.dv);
                *row = row.max(su.norm());
                dv_max = dv_max.max(sv.norm());
                let a = su.cross(&sv).norm();
                density[j * PROBE + i] = a;
                if inside.contains([u, v]) {
                    area += a * hu * hv;
                }
            }
        }
        FaceProbe { bounds: b, area, du_rows, density, dv_max }
    }

    /// The sampling grid of this face at `spacing` (mm).
    pub(crate) fn grid(&self, spacing: f64) -> FaceGrid {
        let b = self.bounds;
        let (lu, lv) = (b[1] - b[0], b[3] - b[2]);
        if self.area <= 0.0 || !(spacing > 0.0) {
            return FaceGrid { bounds: b, rows: Vec::new(), dv: 0.0, spacing, density: Vec::new() };
        }
        let nv = ((lv * self.dv_max * SAFETY / spacing).ceil() as usize).max(1);
        let dv = lv / nv as f64;
        // Each row's cells follow the largest |S_u| of the probe rows it overlaps and their
        // neighbours (a surface of revolution: the radius at that height).
        let mut rows: Vec<usize> = (0..nv)
            .map(|j| {
                let (a, c) = (b[2] + j as f64 * dv, b[2] + (j + 1) as f64 * dv);
                let k0 = (((a - b[2]) / lv * PROBE as f64).floor() as isize - 1).max(0) as usize;
                let k1 = ((((c - b[2]) / lv * PROBE as f64).ceil() as usize) + 1).min(PROBE);
                let du = self.du_rows[k0.min(PROBE - 1)..k1.max(k0 + 1).min(PROBE)].iter().copied().fold(0.0, f64::max);
                ((lu * du * SAFETY / spacing).ceil() as usize).max(1)
            })
            .collect();
        // A parameterisation far from uniform (a pole, a collapsed side) would ask for far more
        // cells than samples: coarser cells then, kept with probability 1 where their area
        // exceeds a spacing² (under-sampled there).
        let cells: usize = rows.iter().sum();
        if cells > MAX_CELLS {
            let k = cells as f64 / MAX_CELLS as f64;
            rows.iter_mut().for_each(|n| *n = ((*n as f64 / k).ceil() as usize).max(1));
        }
        FaceGrid { bounds: b, rows, dv, spacing, density: self.density.clone() }
    }
}

/// The sampling grid of one face.
#[derive(Clone, Debug)]
pub(crate) struct FaceGrid {
    bounds: [f64; 4],
    /// Cells in u of each row (v).
    rows: Vec<usize>,
    dv: f64,
    spacing: f64,
    /// The probe's area element.
    density: Vec<f64>,
}

impl FaceGrid {
    /// Rows (v) of the grid.
    pub(crate) fn row_count(&self) -> usize {
        self.rows.len()
    }

    /// Cells in rows `rows`.
    pub(crate) fn cells(&self, rows: std::ops::Range<usize>) -> usize {
        self.rows[rows].iter().sum()
    }

    /// Calls `visit(point, uv)` for each sample of rows `rows`, in row then column order.
    pub(crate) fn for_each(
        &self,
        face: &DesignFace,
        inside: &TrimRaster,
        seed: u64,
        rows: std::ops::Range<usize>,
        mut visit: impl FnMut(Point3<f64>, [f64; 2]),
    ) {
        let b = self.bounds;
        let s2 = self.spacing * self.spacing;
        let (lu, lv) = (b[1] - b[0], b[3] - b[2]);
        for j in rows {
            let nu = self.rows[j];
            let du = lu / nu as f64;
            for i in 0..nu {
                let mut h = splitmix(seed ^ ((j as u64) << 32 | i as u64));
                let mut next = || {
                    h = splitmix(h);
                    (h >> 11) as f64 / (1u64 << 53) as f64
                };
                let uv = [b[0] + (i as f64 + next()) * du, b[2] + (j as f64 + next()) * self.dv];
                let area = self.density_at((uv[0] - b[0]) / lu, (uv[1] - b[2]) / lv) * du * self.dv;
                if next() * s2 < area && inside.contains(uv) {
                    visit(face.surface.point(uv[0], uv[1]), uv);
                }
            }
        }
    }

    /// The probed area element at relative parameters (x, y) in [0, 1]², bilinear between the
    /// probe points (constant beyond the outer ones).
    fn density_at(&self, x: f64, y: f64) -> f64 {
        let n = PROBE as f64;
        let (fx, fy) = ((x * n - 0.5).clamp(0.0, n - 1.0), (y * n - 0.5).clamp(0.0, n - 1.0));
        let (i, j) = ((fx as usize).min(PROBE - 2), (fy as usize).min(PROBE - 2));
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let d = |i: usize, j: usize| self.density[j * PROBE + i];
        (1.0 - ty) * ((1.0 - tx) * d(i, j) + tx * d(i + 1, j)) + ty * ((1.0 - tx) * d(i, j + 1) + tx * d(i + 1, j + 1))
    }
}

/// SplitMix64: a well-mixed hash of `x`.
pub(crate) fn splitmix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
