//! Coarse registration: the scan's pose on the design with no initial guess (seed 001 §3.2,
//! eq. 5–9), by FPFH descriptors matched between scan and design samples and RANSAC.
//!
//! 1. The design's exact faces are sampled uniformly by area ([`DesignSamples`], once per
//!    design), the scan is voxel-downsampled to the same density; both get normals (the
//!    design's exact outward ones; PCA with consistent orientation on the scan) and FPFH.
//! 2. Correspondences: each feature point of the scan (seed 001 eq. 5: σ_i below the mean) to
//!    the design sample of nearest descriptor, and each design feature point to its scan
//!    sample. The scan's normals have a consistent but unknown sign, so this is done twice,
//!    once with the mirrored descriptors ([`super::fpfh::mirrored`]).
//! 3. RANSAC: three correspondences whose pairwise distances agree within
//!    [`CoarseParams::edge_similarity`] and whose normals agree after the pose, Kabsch (eq. 6–9),
//!    scored by the correspondences within [`CoarseParams::inlier_distance`]; the best
//!    hypotheses are rescored on every downsampled scan point and returned distinct, best first.
//!
//! Fixed seeds and fixed chunks: the same input gives the same hypotheses on any thread count.
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::fpfh::{distance2, fpfh, mirrored, Fpfh};
use super::pairs::pose_from_pairs;
use crate::clean::{downsample_voxel, VoxelMode, VoxelParams};
use crate::design::Design;
use crate::local::{
    estimate_normals, feature_degree, ConsistentParams, FeatureParams, NeighbourParams, Neighbourhoods, NormalParams,
    Orientation, SpatialIndex,
};
use crate::{Error, Progress, Result};

/// Parameters of coarse registration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoarseParams {
    /// Voxel edge of the matched samples (mm); 0 = the design's bounding-box diagonal / 50.
    /// Default 0.
    pub voxel: f64,
    /// Neighbours of the PCA normals. Default 20.
    pub normal_k: usize,
    /// FPFH radius, in voxels. Default 5.
    pub feature_radius: f64,
    /// FPFH neighbours at most. Default 100.
    pub max_nn: usize,
    /// Match feature points only (seed 001 eq. 5); false matches every sample. Default true.
    pub feature_points_only: bool,
    /// RANSAC iterations per normal sign. Default 160 000 (at 40 000, 1 in 20 random poses of a
    /// 1M-point scan of the machined part ended in a local optimum that the second RANSAC had
    /// to mend, slowly, or could not).
    pub iterations: usize,
    /// Least ratio of matching pairwise distances in a sample (0.9: within 10 %). Default 0.9.
    pub edge_similarity: f64,
    /// Largest angle between matched normals after the pose (degrees). Default 35.
    pub normal_angle_deg: f64,
    /// A correspondence or a sample is an inlier within this distance, in voxels. Default 1.5.
    pub inlier_distance: f64,
    /// Distinct hypotheses returned. Default 8.
    pub hypotheses: usize,
    /// Seed of the RANSAC draws. Default 1.
    pub seed: u64,
}

impl Default for CoarseParams {
    fn default() -> Self {
        CoarseParams {
            voxel: 0.0,
            normal_k: 20,
            feature_radius: 5.0,
            max_nn: 100,
            feature_points_only: true,
            iterations: 160_000,
            edge_similarity: 0.9,
            normal_angle_deg: 35.0,
            inlier_distance: 1.5,
            hypotheses: 8,
            seed: 1,
        }
    }
}

impl CoarseParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let pos = Error::positive;
        if !(self.voxel.is_finite() && self.voxel >= 0.0) {
            return Err(Error::param("voxel", self.voxel, "a finite edge >= 0 mm (0 = automatic)"));
        }
        if self.normal_k < 3 {
            return Err(Error::param("normal_k", self.normal_k, ">= 3"));
        }
        pos("feature_radius", self.feature_radius)?;
        if self.max_nn < 3 {
            return Err(Error::param("max_nn", self.max_nn, ">= 3"));
        }
        if self.iterations == 0 {
            return Err(Error::param("iterations", 0, ">= 1"));
        }
        if !(self.edge_similarity > 0.0 && self.edge_similarity < 1.0) {
            return Err(Error::param("edge_similarity", self.edge_similarity, "a ratio in (0, 1)"));
        }
        if !(self.normal_angle_deg > 0.0 && self.normal_angle_deg <= 180.0) {
            return Err(Error::param("normal_angle_deg", self.normal_angle_deg, "an angle in (0, 180]"));
        }
        pos("inlier_distance", self.inlier_distance)?;
        if self.hypotheses == 0 {
            return Err(Error::param("hypotheses", 0, ">= 1"));
        }
        Ok(())
    }
}

/// Oriented samples with descriptors: the design's, or a scan's.
#[derive(Debug)]
pub struct Samples {
    /// Positions (mm).
    pub points: Vec<Point3<f64>>,
    /// Unit normals.
    pub normals: Vec<Vector3<f64>>,
    /// FPFH per sample.
    pub descriptors: Vec<Fpfh>,
    /// Indices of the feature points (seed 001 eq. 5).
    pub features: Vec<u32>,
    index: SpatialIndex,
}

impl Samples {
    fn new(
        points: Vec<Point3<f64>>,
        normals: Vec<Vector3<f64>>,
        voxel: f64,
        params: &CoarseParams,
        progress: &Progress,
    ) -> Result<Self> {
        let index = SpatialIndex::new(&points)?;
        let descriptors = fpfh(&points, &normals, params.feature_radius * voxel, params.max_nn, &progress.child())?;
        let features = if params.feature_points_only && points.len() > params.normal_k {
            let nb = Neighbourhoods::build(&points, &NeighbourParams { k: params.normal_k, radius: None }, &progress.child())?;
            feature_degree(&normals, &nb, &FeatureParams { k: params.normal_k }, &progress.child())?.features
        } else {
            (0..points.len() as u32).collect()
        };
        Ok(Samples { points, normals, descriptors, features, index })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there is no sample.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// The design side of coarse registration, built once per design and reused for every scan.
#[derive(Debug)]
pub struct DesignSamples {
    /// The samples, on the exact faces with outward normals.
    pub samples: Samples,
    /// Voxel edge (mm) the samples and the scans are brought to.
    pub voxel: f64,
    /// Diagonal of the design's bounding box (mm).
    pub diagonal: f64,
    params: CoarseParams,
}

/// Most samples the design's faces may take before downsampling (48 bytes each: 384 MB).
const MAX_DESIGN_SAMPLES: f64 = 8e6;

/// Refuses a voxel so small for the design that its samples would not fit in memory (a
/// voxel of 1e-6 mm asked for 10^16 of them), naming the smallest voxel that fits.
fn check_sample_count(design: &Design, voxel: f64, density: f64, diagonal: f64) -> Result<()> {
    let area: f64 = design.faces.iter().map(|f| f.mesh_area()).sum();
    if area * density > MAX_DESIGN_SAMPLES {
        let smallest = (4.0 * area / MAX_DESIGN_SAMPLES).sqrt();
        return Err(Error::param(
            "voxel",
            voxel,
            format!(
                "at least {smallest:.3} mm for this design ({area:.0} mm² of faces would take {:.1e} samples, at most {MAX_DESIGN_SAMPLES:.0e}); the default is its diagonal / 50 = {:.3} mm",
                area * density,
                diagonal / 50.0
            ),
        ));
    }
    Ok(())
}

impl DesignSamples {
    /// Samples the faces of `design` (their tessellations mapped onto the exact surfaces).
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for bad parameters; [`Error::InvalidInput`] when no face has a
    /// tessellation or too few samples come out; [`Error::Cancelled`].
    pub fn new(design: &Design, params: &CoarseParams, progress: &Progress) -> Result<Self> {
        params.validate()?;
        let diagonal = design_diagonal(design)?;
        let voxel = if params.voxel > 0.0 { params.voxel } else { diagonal / 50.0 };
        // Four samples per voxel face area before downsampling, so every voxel on a face gets one.
        let density = 4.0 / (voxel * voxel);
        check_sample_count(design, voxel, density, diagonal)?;
        progress.start(design.faces.len() as u64);
        let raw: Vec<Vec<(Point3<f64>, Vector3<f64>)>> = design
            .faces
            .par_iter()
            .map(|f| {
                progress.check()?;
                let out = f.sample_by_area(density, params.seed);
                progress.advance(1);
                Ok(out)
            })
            .collect::<Result<_>>()?;
        let (points, normals): (Vec<_>, Vec<_>) = raw.into_iter().flatten().unzip();
        if points.len() < 16 {
            return Err(Error::input("design", format!("only {} samples on its faces", points.len())));
        }
        // Nearest-to-centroid keeps each sample on the surface with its exact normal (a centroid
        // would average the two walls of a wall thinner than a voxel).
        let vox =
            downsample_voxel(&points, &VoxelParams { size: voxel, mode: VoxelMode::NearestToCentroid }, progress)?;
        let keep: Vec<usize> = vox.representatives.iter().map(|&i| i as usize).collect();
        let points: Vec<Point3<f64>> = keep.iter().map(|&i| points[i]).collect();
        // The descriptors compare PCA normals on both sides: the scan's are PCA normals, which
        // round sharp edges over a neighbourhood, and exact ones would not match them there.
        // The exact normals give the sign.
        let mut pca = pca_normals(&points, params.normal_k, Orientation::None, progress)?;
        for (n, &i) in pca.iter_mut().zip(&keep) {
            if n.dot(&normals[i]) < 0.0 {
                *n = -*n;
            }
        }
        let samples = Samples::new(points, pca, voxel, params, progress)?;
        Ok(DesignSamples { samples, voxel, diagonal, params: params.clone() })
    }

    /// The parameters the samples were built with.
    pub fn params(&self) -> &CoarseParams {
        &self.params
    }

    /// Samples of a scan (mm, any frame) at this design's voxel: centroids with consistently
    /// oriented PCA normals, voxels holding under a tenth of the median count left out.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when fewer than `normal_k` + 1 voxels are occupied, or
    /// [`Error::InvalidInput`] for non-finite points; [`Error::Cancelled`].
    pub fn scan_samples(&self, points: &[Point3<f64>], progress: &Progress) -> Result<Samples> {
        let p = &self.params;
        let vox = downsample_voxel(points, &VoxelParams { size: self.voxel, mode: VoxelMode::Centroid }, progress)?;
        // A dense scan fills its surface voxels with many points; scattered outliers, which grow
        // with the point count, occupy voxels of their own with one or two (at 1M points they
        // outnumbered the surface voxels). Voxels under a tenth of the typical count go, typical
        // being that of the voxel the median point lies in (the plain median voxel would be an
        // outlier's).
        let mut counts: Vec<u32> = vox.counts.clone();
        counts.sort_unstable_by(|a, b| b.cmp(a));
        let half = counts.iter().map(|&c| c as u64).sum::<u64>().div_ceil(2);
        let mut acc = 0u64;
        let typical = counts.iter().find(|&&c| {
            acc += c as u64;
            acc >= half
        });
        let min_count = typical.map_or(1, |&c| (c / 10).max(1));
        let pts: Vec<Point3<f64>> =
            vox.points.iter().zip(&vox.counts).filter(|(_, &c)| c >= min_count).map(|(p, _)| *p).collect();
        if pts.len() <= p.normal_k {
            // Say what is counted: voxels, not the scan's points (2000 points reported as "got 1").
            return Err(Error::input(
                "scan",
                format!(
                    "its {} points fill {} voxel(s) of {:.3} mm, and coarse registration needs at least {}: is the scan much smaller than the design (its unit), or only a few points of it?",
                    points.len(),
                    pts.len(),
                    self.voxel,
                    p.normal_k + 1
                ),
            ));
        }
        let normals = pca_normals(&pts, p.normal_k, Orientation::Consistent(ConsistentParams::default()), progress)?;
        Samples::new(pts, normals, self.voxel, p, progress)
    }
}

/// PCA normals of `points` from their `k` nearest neighbours.
fn pca_normals(
    points: &[Point3<f64>],
    k: usize,
    orientation: Orientation,
    progress: &Progress,
) -> Result<Vec<Vector3<f64>>> {
    let nb = Neighbourhoods::build(points, &NeighbourParams { k, radius: None }, progress)?;
    Ok(estimate_normals(points, &nb, &NormalParams { k, orientation, ..Default::default() }, progress)?.normals)
}

/// A pose hypothesis of [`coarse`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Hypothesis {
    /// Scan frame → design frame.
    pub pose: Isometry3<f64>,
    /// Share of the scan samples within the inlier distance of a design sample.
    pub fitness: f64,
    /// Correspondences within the inlier distance.
    pub inliers: usize,
    /// Whether the scan's normals were taken flipped (they point into the part).
    pub flipped: bool,
}

/// A correspondence: scan sample, design sample.
type Match = (u32, u32);

/// Nearest descriptor of each `query` sample among `pool`'s (brute force: both sides hold a few
/// thousand samples).
fn nearest_descriptors(query: &[Fpfh], pool: &[Fpfh]) -> Vec<u32> {
    query
        .par_iter()
        .map(|q| {
            let mut best = (f32::INFINITY, 0u32);
            for (j, d) in pool.iter().enumerate() {
                let e = distance2(q, d);
                if e < best.0 {
                    best = (e, j as u32);
                }
            }
            best.1
        })
        .collect()
}

fn correspondences(scan: &Samples, design: &Samples, flipped: bool) -> Vec<Match> {
    let scan_desc: Vec<Fpfh> =
        if flipped { scan.descriptors.iter().map(mirrored).collect() } else { scan.descriptors.clone() };
    let sk: Vec<Fpfh> = scan.features.iter().map(|&i| scan_desc[i as usize]).collect();
    let dk: Vec<Fpfh> = design.features.iter().map(|&i| design.descriptors[i as usize]).collect();
    let mut out: Vec<Match> =
        nearest_descriptors(&sk, &design.descriptors).into_iter().zip(&scan.features).map(|(d, &s)| (s, d)).collect();
    out.extend(nearest_descriptors(&dk, &scan_desc).into_iter().zip(&design.features).map(|(s, &d)| (s, d)));
    out.sort_unstable();
    out.dedup();
    out
}

/// Iterations per parallel chunk (fixed, for thread-count-independent results).
const RANSAC_CHUNK: usize = 1000;

/// Scan frame → design frame hypotheses for `points` (mm), best first; see the module doc.
///
/// # Errors
/// [`Error::TooFewPoints`] for a scan with too few occupied voxels; [`Error::InvalidInput`]
/// for non-finite points or when no consistent sample was found; [`Error::Cancelled`].
pub fn coarse(design: &DesignSamples, points: &[Point3<f64>], progress: &Progress) -> Result<Vec<Hypothesis>> {
    let scan = design.scan_samples(points, progress)?;
    coarse_samples(design, &scan, progress)
}

/// [`coarse`] on scan samples already built ([`DesignSamples::scan_samples`]).
///
/// # Errors
/// As [`coarse`].
pub fn coarse_samples(design: &DesignSamples, scan: &Samples, progress: &Progress) -> Result<Vec<Hypothesis>> {
    coarse_samples_with(design, &design.params, scan, progress)
}

/// [`coarse_samples`] with RANSAC settings `p` other than the design samples' own (the
/// descriptors stay those of `design.params`).
pub(crate) fn coarse_samples_with(
    design: &DesignSamples,
    p: &CoarseParams,
    scan: &Samples,
    progress: &Progress,
) -> Result<Vec<Hypothesis>> {
    let d = &design.samples;
    let thr = p.inlier_distance * design.voxel;
    let min_edge = 2.0 * design.voxel;
    let cos_max = p.normal_angle_deg.to_radians().cos();
    let chunks = p.iterations.div_ceil(RANSAC_CHUNK);
    progress.start(2 * chunks as u64);
    let mut found: Vec<Hypothesis> = Vec::new();
    for flipped in [false, true] {
        let m = correspondences(scan, d, flipped);
        if m.len() < 3 {
            continue;
        }
        let sign = if flipped { -1.0 } else { 1.0 };
        let count_inliers = |pose: &Isometry3<f64>| {
            m.iter()
                .filter(|&&(s, t)| (pose * scan.points[s as usize] - d.points[t as usize]).norm_squared() < thr * thr)
                .count()
        };
        let per_chunk: Vec<Vec<(usize, Isometry3<f64>)>> = (0..chunks)
            .into_par_iter()
            .map(|c| {
                progress.check()?;
                let mut rng = ChaCha8Rng::seed_from_u64(
                    p.seed ^ ((c as u64) << 1 | flipped as u64).wrapping_mul(0xD1B5_4A32_D192_ED03),
                );
                let mut best: Vec<(usize, Isometry3<f64>)> = Vec::new();
                for _ in 0..RANSAC_CHUNK {
                    let pick = [0; 3].map(|_| m[rng.random_range(0..m.len())]);
                    let (s, t) = (pick.map(|x| scan.points[x.0 as usize]), pick.map(|x| d.points[x.1 as usize]));
                    let consistent = (0..3).all(|k| {
                        let (a, b) = ((s[k] - s[(k + 1) % 3]).norm(), (t[k] - t[(k + 1) % 3]).norm());
                        a > min_edge && b > min_edge && a.min(b) > p.edge_similarity * a.max(b)
                    });
                    if !consistent {
                        continue;
                    }
                    let Ok((pose, _)) = pose_from_pairs(&s, &t) else { continue };
                    let normals_agree = pick.iter().all(|&(a, b)| {
                        (pose.rotation * scan.normals[a as usize] * sign).dot(&d.normals[b as usize]) > cos_max
                    });
                    if !normals_agree {
                        continue;
                    }
                    let n = count_inliers(&pose);
                    if n >= 3 {
                        best.push((n, pose));
                        if best.len() > 4 * p.hypotheses {
                            best.sort_by(|a, b| b.0.cmp(&a.0));
                            best.truncate(2 * p.hypotheses);
                        }
                    }
                }
                progress.advance(1);
                Ok(best)
            })
            .collect::<Result<_>>()?;
        let mut all: Vec<(usize, Isometry3<f64>)> = per_chunk.into_iter().flatten().collect();
        all.sort_by(|a, b| b.0.cmp(&a.0));
        all.truncate(8 * p.hypotheses);
        found.extend(
            all.into_par_iter()
                .map(|(inliers, pose)| Hypothesis { fitness: fitness(scan, d, &pose, thr), pose, inliers, flipped })
                .collect::<Vec<_>>(),
        );
    }
    if found.is_empty() {
        return Err(Error::input(
            "coarse registration",
            "no three correspondences between scan and design agree: the scan may not show this design",
        ));
    }
    found.sort_by(|a, b| b.fitness.total_cmp(&a.fitness).then(b.inliers.cmp(&a.inliers)));
    let centre = centroid(&scan.points);
    let mut out: Vec<Hypothesis> = Vec::new();
    for h in found {
        if out.len() == p.hypotheses {
            break;
        }
        if out.iter().all(|o| distinct(&o.pose, &h.pose, &centre, design.voxel)) {
            out.push(h);
        }
    }
    Ok(out)
}

/// Share of the scan samples within `thr` of a design sample after `pose`.
fn fitness(scan: &Samples, design: &Samples, pose: &Isometry3<f64>, thr: f64) -> f64 {
    let near = scan
        .points
        .iter()
        .filter(|p| design.index.nearest_n(&(pose * *p), 1).first().is_some_and(|&(_, d2)| d2 <= thr * thr))
        .count();
    near as f64 / scan.points.len().max(1) as f64
}

/// Diagonal of the bounding box of the design's tessellation (mm).
pub(crate) fn design_diagonal(design: &Design) -> Result<f64> {
    let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
    for v in design.faces.iter().filter_map(|f| f.mesh.as_ref()).flat_map(|m| &m.vertices) {
        lo = lo.inf(&v.coords);
        hi = hi.sup(&v.coords);
    }
    let diagonal = (hi - lo).norm();
    if diagonal.is_finite() && diagonal > 0.0 {
        Ok(diagonal)
    } else {
        Err(Error::input("design", "no face has a tessellation to sample for registration"))
    }
}

pub(crate) fn centroid(p: &[Point3<f64>]) -> Point3<f64> {
    Point3::from(p.iter().map(|p| p.coords).sum::<Vector3<f64>>() / p.len().max(1) as f64)
}

/// Two poses differ by more than 2° or move `centre` more than `length` apart.
pub(crate) fn distinct(a: &Isometry3<f64>, b: &Isometry3<f64>, centre: &Point3<f64>, length: f64) -> bool {
    (a.rotation.inverse() * b.rotation).angle() > 2f64.to_radians() || (a * centre - b * centre).norm() > length
}
