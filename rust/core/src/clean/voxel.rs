//! Voxel downsampling: one representative per occupied voxel.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::selection::{Reason, Selection};
use crate::cloud::PointCloud;
use crate::{Error, Progress, Result};

/// What stands for a voxel's points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VoxelMode {
    /// The centroid of the voxel's points (a new position; attributes averaged).
    #[default]
    Centroid,
    /// The input point nearest to the centroid (coordinates and attributes unchanged).
    NearestToCentroid,
}

/// Parameters of [`downsample_voxel`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VoxelParams {
    /// Voxel edge, mm. Default 1.0.
    pub size: f64,
    /// Representative. Default [`VoxelMode::Centroid`].
    pub mode: VoxelMode,
}

impl Default for VoxelParams {
    fn default() -> Self {
        VoxelParams { size: 1.0, mode: VoxelMode::Centroid }
    }
}

impl VoxelParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for a size that is not finite and > 0.
    pub fn validate(&self) -> Result<()> {
        if !(self.size.is_finite() && self.size > 0.0) {
            return Err(Error::param("size", self.size, "a finite voxel edge > 0 mm"));
        }
        Ok(())
    }
}

/// Result of [`downsample_voxel`]: voxels ordered by their integer key (x, then y, then z).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Voxels {
    /// Keeps the nearest-to-centroid point of each voxel; the others are [`Reason::Voxel`],
    /// non-finite points [`Reason::NonFinite`].
    pub selection: Selection,
    /// Per voxel: the input point nearest to the centroid (ties: lowest index).
    pub representatives: Vec<u32>,
    /// Per voxel: the representative position of the chosen [`VoxelMode`] (centroid, or the
    /// representative's coordinates).
    pub points: Vec<Point3<f64>>,
    /// Per input point: its voxel, `u32::MAX` for a non-finite point.
    pub voxel_of: Vec<u32>,
    /// Per voxel: how many input points it holds.
    pub counts: Vec<u32>,
}

impl Voxels {
    /// The downsampled cloud: the representatives with their attributes; in centroid mode the
    /// positions are the centroids and normals (renormalised), colours, intensity and scalars
    /// are voxel means.
    ///
    /// # Panics
    /// If `cloud` is not the cloud the voxels were computed on (shorter than `voxel_of`).
    pub fn to_cloud(&self, cloud: &PointCloud, mode: VoxelMode) -> PointCloud {
        let idx: Vec<usize> = self.representatives.iter().map(|&i| i as usize).collect();
        let mut out = cloud.select(&idx);
        if mode == VoxelMode::NearestToCentroid {
            return out;
        }
        out.points.clone_from(&self.points);
        let m = self.counts.len();
        let members = |f: &mut dyn FnMut(usize, usize)| {
            for (i, &v) in self.voxel_of.iter().enumerate() {
                if v != u32::MAX {
                    f(v as usize, i);
                }
            }
        };
        if let (Some(src), Some(dst)) = (&cloud.normals, out.normals.as_mut()) {
            let mut acc = vec![Vector3::zeros(); m];
            members(&mut |v, i| {
                let s = if acc[v].dot(&src[i]) < 0.0 { -1.0 } else { 1.0 };
                acc[v] += s * src[i];
            });
            for (d, a) in dst.iter_mut().zip(acc) {
                let l = a.norm();
                if l > 0.0 {
                    *d = a / l;
                }
            }
        }
        if let (Some(src), Some(dst)) = (&cloud.colors, out.colors.as_mut()) {
            let mut acc = vec![[0.0f64; 3]; m];
            members(&mut |v, i| (0..3).for_each(|c| acc[v][c] += src[i][c] as f64));
            for ((d, a), &cnt) in dst.iter_mut().zip(acc).zip(&self.counts) {
                *d = a.map(|x| (x / cnt as f64).round().clamp(0.0, 255.0) as u8);
            }
        }
        if let (Some(src), Some(dst)) = (&cloud.intensity, out.intensity.as_mut()) {
            let mut acc = vec![0.0f64; m];
            members(&mut |v, i| acc[v] += src[i] as f64);
            for ((d, a), &cnt) in dst.iter_mut().zip(acc).zip(&self.counts) {
                *d = (a / cnt as f64) as f32;
            }
        }
        for ((_, src), (_, dst)) in cloud.scalars.iter().zip(out.scalars.iter_mut()) {
            let mut acc = vec![0.0f64; m];
            members(&mut |v, i| acc[v] += src[i]);
            for ((d, a), &cnt) in dst.iter_mut().zip(acc).zip(&self.counts) {
                *d = a / cnt as f64;
            }
        }
        out
    }
}

/// Voxel downsampling on a grid of edge `size` anchored at the cloud's lower bounding-box corner.
///
/// ```
/// use asbuilt_core::clean::{downsample_voxel, VoxelParams};
/// use nalgebra::Point3;
/// let pts: Vec<_> = (0..10).map(|i| Point3::new(0.25 * i as f64, 0.0, 0.0)).collect();
/// let v = downsample_voxel(&pts, &VoxelParams::default(), &asbuilt_core::Progress::new()).unwrap();
/// assert_eq!(v.points.len(), 3);
/// assert!((v.points[0].x - 0.375).abs() < 1e-12);
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`VoxelParams::validate`], or named `size` when the grid would
/// need more than 2^40 voxels per axis; [`Error::Cancelled`].
pub fn downsample_voxel(points: &[Point3<f64>], params: &VoxelParams, progress: &Progress) -> Result<Voxels> {
    params.validate()?;
    progress.start(points.len() as u64);
    let finite = |p: &Point3<f64>| p.coords.iter().all(|c| c.is_finite());
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in points.iter().filter(|p| finite(p)) {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    let extent = (hi - lo).max();
    if extent.is_finite() && extent / params.size > (1u64 << 40) as f64 {
        return Err(Error::param(
            "size",
            params.size,
            format!("a voxel edge >= {} mm for this cloud's extent", extent / (1u64 << 40) as f64),
        ));
    }
    let key = |p: &Point3<f64>| {
        let q = (p.coords - lo) / params.size;
        [q.x.floor() as i64, q.y.floor() as i64, q.z.floor() as i64]
    };
    let (order, starts) = voxel_order(points, &key, extent / params.size, progress)?;
    let mut voxel_of = vec![u32::MAX; points.len()];
    let mut reasons = vec![Some(Reason::NonFinite); points.len()];
    let (mut reps, mut out_pts, mut counts) = (Vec::new(), Vec::new(), Vec::new());
    for w in starts.windows(2) {
        let (s, e) = (w[0] as usize, w[1] as usize);
        let v = reps.len() as u32;
        let mut c = Vector3::zeros();
        for &i in &order[s..e] {
            c += points[i as usize].coords;
        }
        c /= (e - s) as f64;
        let mut best = (f64::INFINITY, u32::MAX);
        for &i in &order[s..e] {
            let d = (points[i as usize].coords - c).norm_squared();
            if d < best.0 || (d == best.0 && i < best.1) {
                best = (d, i);
            }
            voxel_of[i as usize] = v;
            reasons[i as usize] = Some(Reason::Voxel);
        }
        reasons[best.1 as usize] = None;
        reps.push(best.1);
        out_pts.push(match params.mode {
            VoxelMode::Centroid => Point3::from(c),
            VoxelMode::NearestToCentroid => points[best.1 as usize],
        });
        counts.push((e - s) as u32);
    }
    progress.advance(points.len() as u64);
    Ok(Voxels { selection: Selection { reasons }, representatives: reps, points: out_pts, voxel_of, counts })
}

/// Indices of the finite points sorted by voxel key (x, then y, then z), then index, and the
/// start of each voxel's run in them (then their count).
///
/// When every key fits in 21 bits per axis, key and index are packed into one integer (x, y,
/// z, index from the high bits down: the same order) and sorted in parallel.
fn voxel_order(
    points: &[Point3<f64>],
    key: &(impl Fn(&Point3<f64>) -> [i64; 3] + Sync),
    cells: f64,
    progress: &Progress,
) -> Result<(Vec<u32>, Vec<u32>)> {
    use rayon::prelude::*;
    let finite = |p: &Point3<f64>| p.coords.iter().all(|c| c.is_finite());
    let runs = |same: &dyn Fn(usize) -> bool, n: usize| -> Vec<u32> {
        let mut starts: Vec<u32> = (0..n).filter(|&e| e == 0 || !same(e)).map(|e| e as u32).collect();
        starts.push(n as u32);
        starts
    };
    const BITS: u32 = 21;
    if !(cells < ((1u64 << BITS) - 2) as f64) {
        let mut order: Vec<([i64; 3], u32)> =
            (0..points.len()).filter(|&i| finite(&points[i])).map(|i| (key(&points[i]), i as u32)).collect();
        progress.check()?;
        order.sort_unstable();
        let starts = runs(&|e| order[e].0 == order[e - 1].0, order.len());
        return Ok((order.iter().map(|x| x.1).collect(), starts));
    }
    let mask = (1i64 << BITS) - 1;
    let pack = |k: [i64; 3]| -> u128 {
        let c = |v: i64| v.clamp(0, mask) as u128;
        (c(k[0]) << (2 * BITS + 32)) | (c(k[1]) << (BITS + 32)) | (c(k[2]) << 32)
    };
    let mut packed: Vec<u128> = points
        .par_iter()
        .enumerate()
        .with_min_len(4096)
        .filter(|(_, p)| finite(p))
        .map(|(i, p)| pack(key(p)) | i as u128)
        .collect();
    progress.check()?;
    packed.par_sort_unstable();
    let starts = runs(&|e| packed[e] >> 32 == packed[e - 1] >> 32, packed.len());
    Ok((packed.iter().map(|&v| v as u32).collect(), starts))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_and_generic_orders_agree() {
        let mut s = 5u64;
        let mut u = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pts: Vec<Point3<f64>> = (0..20000).map(|_| Point3::new(30.0 * u(), 20.0 * u(), 3.0 * u())).collect();
        pts[7] = Point3::new(f64::NAN, 0.0, 0.0);
        pts.extend_from_slice(&pts[100..200].to_vec());
        let key =
            |p: &Point3<f64>| [(p.x / 0.7).floor() as i64, (p.y / 0.7).floor() as i64, (p.z / 0.7).floor() as i64];
        let p = Progress::new();
        let packed = voxel_order(&pts, &key, 60.0, &p).unwrap();
        let generic = voxel_order(&pts, &key, f64::INFINITY, &p).unwrap();
        assert_eq!(packed, generic);
        assert_eq!(packed.0.len(), pts.len() - 1);
    }
}
