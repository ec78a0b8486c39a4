//! A filter stack run in order on the survivors of the previous filters.
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::components::{remove_small_clusters, remove_small_clusters_among, ClusterParams};
use super::crop::{crop, remove_non_finite, CropParams};
use super::duplicates::{remove_duplicates, DuplicateParams};
use super::floating::{remove_floating_clusters, FloatingParams};
use super::residual::{remove_surface_outliers, ResidualParams};
use super::selection::{Reason, Selection};
use super::statistical::{remove_radius_outliers, remove_statistical_outliers, RadiusParams, StatisticalParams};
use super::voxel::{downsample_voxel, VoxelMode, VoxelParams};
use crate::local::{NeighbourParams, Neighbourhoods};
use crate::{Error, Progress, Result};

/// One step of a [`CleanParams`] stack.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "filter")]
pub enum Filter {
    /// [`crop`].
    Crop(CropParams),
    /// [`remove_duplicates`].
    Duplicates(DuplicateParams),
    /// [`remove_statistical_outliers`].
    Statistical(StatisticalParams),
    /// [`remove_radius_outliers`] at the stack's radius.
    Radius(RadiusParams),
    /// [`remove_small_clusters`] linking at the stack's radius.
    Clusters(ClusterParams),
    /// [`remove_surface_outliers`].
    SurfaceResidual(ResidualParams),
    /// [`remove_floating_clusters`].
    Floating(FloatingParams),
    /// [`downsample_voxel`], keeping the nearest-to-centroid point of each voxel.
    Voxel(VoxelParams),
}

impl Filter {
    fn k(&self) -> usize {
        match self {
            Filter::Statistical(p) => p.k,
            Filter::SurfaceResidual(p) => p.k,
            Filter::Floating(p) => p.k,
            _ => 0,
        }
    }
    fn needs_radius(&self) -> bool {
        matches!(self, Filter::Radius(_) | Filter::Clusters(_))
    }
    /// The reason of the points this step removes.
    fn reason(&self) -> Reason {
        match self {
            Filter::Crop(_) => Reason::Cropped,
            Filter::Duplicates(_) => Reason::Duplicate,
            Filter::Voxel(_) => Reason::Voxel,
            Filter::Statistical(_) => Reason::Statistical,
            Filter::Radius(_) => Reason::Radius,
            Filter::Clusters(_) => Reason::SmallCluster,
            Filter::SurfaceResidual(_) => Reason::SurfaceResidual,
            Filter::Floating(_) => Reason::FloatingCluster,
        }
    }
    /// True for a step that keeps one point per place (so one of a group of coincident points).
    fn thins(&self) -> bool {
        matches!(self, Filter::Duplicates(_) | Filter::Voxel(_))
    }
}

/// Parameters of [`clean`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CleanParams {
    /// Radius (mm) of the radius and cluster filters; `None` (default): `radius_factor` × the
    /// point spacing measured on the (finite) input (the 90th percentile of the
    /// nearest-neighbour distances).
    pub radius: Option<f64>,
    /// Multiple of the spacing used when `radius` is `None`. Default 3.
    pub radius_factor: f64,
    /// Filters, run in order on the survivors of the previous ones. Default: floating
    /// clusters (volumetric blobs off the surface), small clusters (far, isolated and drifting
    /// clusters, and what the blobs leave), then the surface residual (near-surface outliers).
    pub steps: Vec<Filter>,
}

impl Default for CleanParams {
    fn default() -> Self {
        CleanParams {
            radius: None,
            radius_factor: 3.0,
            steps: vec![
                Filter::Floating(FloatingParams::default()),
                Filter::Clusters(ClusterParams::default()),
                Filter::SurfaceResidual(ResidualParams::default()),
            ],
        }
    }
}

impl CleanParams {
    /// Checks the parameters, including every step's.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `radius`, `radius_factor` or the bad step parameter.
    pub fn validate(&self) -> Result<()> {
        if let Some(r) = self.radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::param("radius", r, "a finite radius > 0 mm"));
            }
        }
        if !(self.radius_factor.is_finite() && self.radius_factor > 0.0) {
            return Err(Error::param("radius_factor", self.radius_factor, "a finite number > 0"));
        }
        for s in &self.steps {
            match s {
                Filter::Crop(p) => p.validate()?,
                Filter::Duplicates(p) => p.validate()?,
                Filter::Statistical(p) => p.validate()?,
                Filter::Radius(_) => {}
                Filter::Clusters(p) => p.validate()?,
                Filter::SurfaceResidual(p) => p.validate()?,
                Filter::Floating(p) => p.validate()?,
                Filter::Voxel(p) => p.validate()?,
            }
        }
        Ok(())
    }
}

/// The point spacing the default radius of the radius and cluster filters is a multiple of: the
/// 90th percentile of the nearest-neighbour distances among the distinct points (0 for fewer
/// than two).
///
/// Not the median: where stations overlap the points are several times denser than where one
/// station sees the part, and a radius from the median cut the sparse parts into small clusters
/// (a quarter of the generator's four-station machined scan went).
///
/// # Errors
/// [`crate::Error::InvalidInput`] for non-finite points; [`crate::Error::Cancelled`].
pub fn radius_spacing(points: &[Point3<f64>], progress: &Progress) -> Result<f64> {
    // Of the distinct points: duplicates are no spacing (and a pile of them cost n² here).
    let (unique, _) = coincident_groups(points, &(0..points.len()).collect::<Vec<_>>());
    let distinct: Vec<Point3<f64>> = unique.iter().map(|&i| points[i]).collect();
    spacing_of_distinct(&distinct, progress)
}

/// [`radius_spacing`] of points known to be distinct.
fn spacing_of_distinct(points: &[Point3<f64>], progress: &Progress) -> Result<f64> {
    let nb1 = Neighbourhoods::build(points, &NeighbourParams { k: 1, radius: None }, progress)?;
    let mut d: Vec<f64> =
        (0..points.len()).filter_map(|i| nb1.knn(i).first().map(|&j| (points[j as usize] - points[i]).norm())).collect();
    if d.is_empty() {
        return Ok(0.0);
    }
    let q = (d.len() - 1) * 9 / 10;
    Ok(*d.select_nth_unstable_by(q, f64::total_cmp).1)
}

/// Runs the filter stack: non-finite points go first, then each step on the survivors of the
/// previous ones. The result covers the input points, with the reason of the step that removed each.
///
/// Neighbourhoods are built once per survivor set and shared by consecutive steps.
///
/// ```
/// use asbuilt_core::clean::{clean, CleanParams, Reason};
/// use nalgebra::Point3;
/// let mut pts: Vec<_> = (0..400).map(|i| Point3::new((i % 20) as f64, (i / 20) as f64, 0.0)).collect();
/// pts.push(Point3::new(10.0, 10.0, 30.0)); // far and isolated
/// pts.push(Point3::new(10.0, 10.0, 1.5)); // near the surface
/// let sel = clean(&pts, &CleanParams::default(), &asbuilt_core::Progress::new()).unwrap();
/// assert_eq!(sel.reasons[400], Some(Reason::SmallCluster));
/// assert_eq!(sel.reasons[401], Some(Reason::SurfaceResidual));
/// assert_eq!(sel.kept_count(), 400);
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`CleanParams::validate`]; [`Error::Cancelled`].
pub fn clean(points: &[Point3<f64>], params: &CleanParams, progress: &Progress) -> Result<Selection> {
    clean_with_spacing(points, params, None, progress)
}

/// [`clean`] with the spacing of `points` already measured by [`radius_spacing`] (on the finite
/// points), so that a caller that reports it does not build the whole cloud's nearest
/// neighbours twice. The spacing is only used when a radius-based step has no radius.
///
/// # Errors
/// As [`clean`].
pub fn clean_with_spacing(
    points: &[Point3<f64>],
    params: &CleanParams,
    spacing: Option<f64>,
    progress: &Progress,
) -> Result<Selection> {
    params.validate()?;
    let mut sel = remove_non_finite(points);
    // Coincident points are judged once, as one point, and share its verdict: a pile of them (a
    // scanner's "no return" at the origin) made every neighbour list hold the whole pile, all
    // at distance 0 (3000 such points in a 20k-point scan took 46 s, against 0.16 s without).
    let finite = sel.kept();
    let (unique, group) = coincident_groups(points, &finite);
    let sub: Vec<Point3<f64>> = unique.iter().map(|&i| points[i]).collect();
    let judged = run_steps(&sub, params, spacing, progress)?;
    // The first of a group takes the verdict; the others too, unless a step that keeps one
    // point per place (duplicates, voxel) came before the one that removed the first.
    let step_of = |r: Reason| params.steps.iter().position(|s| s.reason() == r).unwrap_or(usize::MAX);
    let thinning = params.steps.iter().position(Filter::thins);
    for (&i, &g) in finite.iter().zip(&group) {
        let verdict = judged.reasons[g];
        sel.reasons[i] = match thinning {
            Some(t) if unique[g] != i && verdict.is_none_or(|r| step_of(r) > t) => Some(params.steps[t].reason()),
            _ => verdict,
        };
    }
    Ok(sel)
}

/// The distinct points among `points[idx]` (the first index of each, in input order) and, for
/// each of `idx`, the position of its point among them. Sorting makes it O(n log n).
fn coincident_groups(points: &[Point3<f64>], idx: &[usize]) -> (Vec<usize>, Vec<usize>) {
    // -0.0 and 0.0 are the same coordinate: adding 0.0 turns the one into the other.
    let bits = |i: usize| points[i].coords.map(|c| (c + 0.0).to_bits());
    let mut order: Vec<usize> = (0..idx.len()).collect();
    order.sort_unstable_by_key(|&k| (<[u64; 3]>::from(bits(idx[k])), k));
    let mut first = vec![0; idx.len()]; // position in `idx` of each one's group's first
    for w in 0..order.len() {
        let k = order[w];
        first[k] = if w > 0 && bits(idx[order[w - 1]]) == bits(idx[k]) { first[order[w - 1]] } else { k };
    }
    let mut unique = Vec::new();
    let mut position = vec![usize::MAX; idx.len()];
    let group = (0..idx.len())
        .map(|k| {
            let f = first[k];
            if position[f] == usize::MAX {
                position[f] = unique.len();
                unique.push(idx[f]);
            }
            position[f]
        })
        .collect();
    (unique, group)
}

/// Most neighbours a point may have on average in the radius lists: far past any filter's use
/// (the default radius gives about 30), and what a radius of 1e9 mm reaches first (every point
/// the neighbour of every other: 1.3 GB for 13k points).
const MAX_MEAN_NEIGHBOURS: f64 = 1000.0;
/// Most neighbour pairs in all (about 8 bytes each in the lists: 8 GB).
const MAX_RADIUS_PAIRS: f64 = 1e9;

/// Refuses a radius so large that the radius lists would not fit in memory, from the
/// neighbour counts of up to 64 points spread over the input.
fn check_radius_pairs(points: &[Point3<f64>], radius: f64) -> Result<()> {
    let n = points.len();
    if n < 2 {
        return Ok(());
    }
    let samples = n.min(64);
    let r2 = radius * radius;
    let within: usize = (0..samples)
        .map(|s| points[s * n / samples])
        .map(|q| points.iter().filter(|p| (*p - q).norm_squared() <= r2).count())
        .sum();
    let mean = within as f64 / samples as f64;
    let pairs = mean * n as f64;
    if mean > MAX_MEAN_NEIGHBOURS.min(n as f64 - 1.0).max(64.0) || pairs > MAX_RADIUS_PAIRS {
        return Err(Error::param(
            "radius",
            format!("{radius} mm"),
            format!(
                "a radius that gives each point fewer neighbours: at this one each of the {n} points has about {mean:.0} ({pairs:.1e} pairs; at most {MAX_MEAN_NEIGHBOURS:.0} a point and {MAX_RADIUS_PAIRS:.0e} in all)"
            ),
        ));
    }
    Ok(())
}

/// The steps of the stack on distinct finite `points`, each on the survivors of the previous ones.
fn run_steps(points: &[Point3<f64>], params: &CleanParams, spacing: Option<f64>, progress: &Progress) -> Result<Selection> {
    let mut sel = Selection::keep_all(points.len());
    let k = params.steps.iter().map(Filter::k).max().unwrap_or(0).max(1);
    let any_radius = params.steps.iter().any(Filter::needs_radius);
    let mut radius = params.radius;
    if any_radius && radius.is_none() {
        // Spacing measured once, on the distinct input, before any filter.
        let s = match spacing {
            Some(s) => s,
            None => spacing_of_distinct(points, progress)?,
        };
        if !(params.radius_factor * s).is_finite() {
            // Not "radius = inf": the user set no radius; the points are what is wrong.
            return Err(Error::input(
                "cloud",
                format!("its points are too far apart to measure a spacing ({s} mm): coordinates beyond about 1e150 mm overflow"),
            ));
        }
        radius = Some(if s > 0.0 { params.radius_factor * s } else { f64::MIN_POSITIVE });
    }
    let np = NeighbourParams { k, radius: radius.filter(|_| any_radius) };
    if let Some(r) = np.radius {
        check_radius_pairs(points, r)?;
    }
    // The neighbourhoods and the input indices they were built over.
    let mut cache: Option<(Vec<usize>, Neighbourhoods)> = None;
    for (si, step) in params.steps.iter().enumerate() {
        let kept = sel.kept();
        let sub: Vec<Point3<f64>> = kept.iter().map(|&i| points[i]).collect();
        if let (Filter::Clusters(p), Some((built, nb))) = (step, &cache) {
            // The radius graph of the survivors is the cached graph restricted to them: no
            // new search (this is what lets the floating-cluster step run first for free).
            if built.len() != kept.len() {
                let mut alive = vec![false; built.len()];
                let mut at = 0;
                for (slot, &i) in built.iter().enumerate() {
                    if at < kept.len() && kept[at] == i {
                        alive[slot] = true;
                        at += 1;
                    }
                }
                let judged = remove_small_clusters_among(nb, &alive, p)?;
                let s = Selection { reasons: (0..built.len()).filter(|&slot| alive[slot]).map(|slot| judged.reasons[slot]).collect() };
                let changed = s.kept_count() != s.len();
                sel.compose(&s);
                if changed {
                    cache = None;
                }
                continue;
            }
        }
        let nb = if step.k() > 0 || step.needs_radius() {
            if !matches!(&cache, Some((c, _)) if c.len() == kept.len()) {
                cache = Some((kept.clone(), Neighbourhoods::build(&sub, &np, progress)?));
            }
            cache.as_ref().map(|c| &c.1)
        } else {
            None
        };
        let s = match (step, nb) {
            (Filter::Crop(p), _) => crop(&sub, p, progress)?,
            (Filter::Duplicates(p), _) => remove_duplicates(&sub, p, progress)?,
            (Filter::Voxel(p), _) => downsample_voxel(&sub, &VoxelParams { mode: VoxelMode::NearestToCentroid, ..p.clone() }, progress)?.selection,
            (Filter::Statistical(p), Some(nb)) => remove_statistical_outliers(&sub, nb, p, progress)?,
            (Filter::Radius(p), Some(nb)) => remove_radius_outliers(&sub, nb, p)?,
            (Filter::Clusters(p), Some(nb)) => remove_small_clusters(&sub, nb, p)?,
            (Filter::SurfaceResidual(p), Some(nb)) => remove_surface_outliers(&sub, nb, p, progress)?,
            (Filter::Floating(p), Some(nb)) => remove_floating_clusters(&sub, nb, p, progress)?,
            _ => Selection::keep_all(sub.len()),
        };
        let changed = s.kept_count() != s.len();
        sel.compose(&s);
        // Only a cluster step can judge survivors on neighbourhoods of more points.
        if changed && !matches!(params.steps.get(si + 1), Some(Filter::Clusters(_))) {
            cache = None;
        }
    }
    Ok(sel)
}
