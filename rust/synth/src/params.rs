//! Parameters of a synthetic case: the design part, its deformation and the scan simulation.
//!
//! Every struct has documented defaults (millimetres, degrees where named `_deg`) and serde
//! support, so one JSON drives a case: `CaseParams::preset("nozzle")` then override fields.
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// A whole case: which part, how it is deformed, how it is scanned.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CaseParams {
    /// Case name, written into `truth.json` (a preset name by default).
    pub name: String,
    /// The design part.
    pub design: DesignParams,
    /// The smooth deformation of the as-built part.
    pub deformation: DeformationParams,
    /// The scan simulation.
    pub scan: ScanParams,
    /// The deformed part as CAD (`deformed.step`).
    pub deformed_cad: crate::deformed::DeformedCadParams,
}

impl Default for CaseParams {
    fn default() -> Self {
        CaseParams::preset("machined").unwrap_or_else(|_| unreachable!("machined is a preset"))
    }
}

/// Names accepted by [`CaseParams::preset`].
pub const PRESETS: &[&str] = &["machined", "nozzle", "inlet"];

impl CaseParams {
    /// The preset case `name` (`machined`, `nozzle`, `inlet`) with its default parameters.
    ///
    /// # Errors
    /// [`Error::UnknownCase`] for any other name.
    pub fn preset(name: &str) -> Result<Self> {
        let (design, elevations) = match name {
            "machined" => (DesignParams::Machined(MachinedParams::default()), vec![40.0, 20.0]),
            "nozzle" => (DesignParams::Nozzle(NozzleParams::default()), vec![45.0, -45.0]),
            "inlet" => (DesignParams::Inlet(InletParams::default()), vec![45.0, -45.0]),
            other => return Err(Error::UnknownCase(other.to_string())),
        };
        Ok(CaseParams {
            name: name.to_string(),
            design,
            deformation: DeformationParams::default(),
            scan: ScanParams { elevations_deg: elevations, ..ScanParams::default() },
            deformed_cad: crate::deformed::DeformedCadParams::default(),
        })
    }

    /// Checks every field; the error names the parameter.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for the first invalid field.
    pub fn validate(&self) -> Result<()> {
        match &self.design {
            DesignParams::Machined(p) => p.validate()?,
            DesignParams::Nozzle(p) => p.validate()?,
            DesignParams::Inlet(p) => p.validate()?,
        }
        self.deformation.validate()?;
        self.deformed_cad.validate()?;
        self.scan.validate()
    }
}

/// Which part to build, with its dimensions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DesignParams {
    /// A machined block: planes, a step, through and blind holes, fillets, chamfers.
    Machined(MachinedParams),
    /// A convergent–divergent nozzle: a revolved B-spline profile with wall thickness.
    Nozzle(NozzleParams),
    /// A pump inlet channel: a loft from a rectangle to a circle.
    Inlet(InletParams),
}

/// A hole drilled into the top face of the machined block.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hole {
    /// Centre x (mm, block frame: the block is centred on the z axis, bottom at z = 0).
    pub x: f64,
    /// Centre y (mm).
    pub y: f64,
    /// Diameter (mm).
    pub diameter: f64,
    /// Depth from the top face (mm); 0 = through hole.
    pub depth: f64,
}

/// The machined block. Frame: centred on the z axis, bottom face at z = 0, top at `height`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MachinedParams {
    /// Size along x (mm). Default 120.
    pub length: f64,
    /// Size along y (mm). Default 80.
    pub width: f64,
    /// Size along z (mm). Default 30.
    pub height: f64,
    /// Fillet radius of the four vertical block edges (mm; 0 = none). Default 8.
    pub corner_radius: f64,
    /// Step milled along the +x end over the full width: its length along x (mm; 0 = none).
    /// Default 25.
    pub step_length: f64,
    /// Depth of that step from the top (mm). Default 10.
    pub step_depth: f64,
    /// Holes from the top face. Default: two through holes Ø10, blind holes Ø12×18 and Ø6×10.
    pub holes: Vec<Hole>,
    /// Chamfer (equal distances, mm) on the top edge of every through hole (0 = none). Default 1.5.
    pub chamfer: f64,
}

impl Default for MachinedParams {
    fn default() -> Self {
        MachinedParams {
            length: 120.0,
            width: 80.0,
            height: 30.0,
            corner_radius: 8.0,
            step_length: 25.0,
            step_depth: 10.0,
            holes: vec![
                Hole { x: -35.0, y: -20.0, diameter: 10.0, depth: 0.0 },
                Hole { x: -35.0, y: 20.0, diameter: 10.0, depth: 0.0 },
                Hole { x: 5.0, y: 0.0, diameter: 12.0, depth: 18.0 },
                Hole { x: 20.0, y: 25.0, diameter: 6.0, depth: 10.0 },
            ],
            chamfer: 1.5,
        }
    }
}

impl MachinedParams {
    fn validate(&self) -> Result<()> {
        positive("design.length", self.length)?;
        positive("design.width", self.width)?;
        positive("design.height", self.height)?;
        let half_min = 0.5 * self.length.min(self.width);
        in_range("design.corner_radius", self.corner_radius, 0.0, half_min * 0.9)?;
        in_range("design.step_length", self.step_length, 0.0, self.length * 0.8)?;
        if self.step_length > 0.0 {
            in_range("design.step_depth", self.step_depth, 1e-3, self.height * 0.9)?;
        }
        for h in &self.holes {
            if !(h.diameter > 0.0 && h.depth >= 0.0 && h.depth < self.height && h.x.is_finite() && h.y.is_finite()) {
                return Err(Error::param(
                    "design.holes",
                    h,
                    "diameter > 0 and 0 <= depth < height (0 = through) at finite x, y",
                ));
            }
        }
        in_range("design.chamfer", self.chamfer, 0.0, self.height * 0.5)
    }
}

/// The nozzle: inner wall r(z) = a smooth convergent–divergent profile through the inlet,
/// throat and exit radii, revolved about the z axis; outer wall at r(z) + `wall`; flat annular
/// ends at z = 0 and z = `length`. A closed solid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NozzleParams {
    /// Axial length (mm). Default 200.
    pub length: f64,
    /// Inner radius at z = 0 (mm). Default 50.
    pub inlet_radius: f64,
    /// Inner radius at the throat (mm). Default 22.
    pub throat_radius: f64,
    /// Throat position as a fraction of the length. Default 0.35.
    pub throat_position: f64,
    /// Inner radius at z = length (mm). Default 45.
    pub exit_radius: f64,
    /// Radial wall thickness (mm). Default 4.
    pub wall: f64,
}

impl Default for NozzleParams {
    fn default() -> Self {
        NozzleParams {
            length: 200.0,
            inlet_radius: 50.0,
            throat_radius: 22.0,
            throat_position: 0.35,
            exit_radius: 45.0,
            wall: 4.0,
        }
    }
}

impl NozzleParams {
    fn validate(&self) -> Result<()> {
        positive("design.length", self.length)?;
        positive("design.throat_radius", self.throat_radius)?;
        if self.inlet_radius < self.throat_radius {
            return Err(Error::param("design.inlet_radius", self.inlet_radius, ">= throat_radius"));
        }
        if self.exit_radius < self.throat_radius {
            return Err(Error::param("design.exit_radius", self.exit_radius, ">= throat_radius"));
        }
        in_range("design.throat_position", self.throat_position, 0.1, 0.9)?;
        positive("design.wall", self.wall)
    }
}

/// The inlet channel: a closed solid lofted (BRepOffsetAPI_ThruSections, smooth) from a
/// `rect_width` × `rect_height` rectangle at z = 0 through a blended middle section to a
/// circle of `circle_radius` at z = `length`, centred at y = `circle_offset_y`. The walls are
/// four B-spline faces; the two ends are planes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct InletParams {
    /// Rectangle size along x (mm). Default 200.
    pub rect_width: f64,
    /// Rectangle size along y (mm). Default 120.
    pub rect_height: f64,
    /// Circle radius (mm). Default 50.
    pub circle_radius: f64,
    /// Distance between the two end sections (mm). Default 250.
    pub length: f64,
    /// Offset of the circle centre along y (mm). Default 20.
    pub circle_offset_y: f64,
    /// Middle section at z = length/2: rectangle·(1−b) + circle·b. Default 0.7 (0.5 ≈ ruled).
    pub middle_blend: f64,
}

impl Default for InletParams {
    fn default() -> Self {
        InletParams {
            rect_width: 200.0,
            rect_height: 120.0,
            circle_radius: 50.0,
            length: 250.0,
            circle_offset_y: 20.0,
            middle_blend: 0.7,
        }
    }
}

impl InletParams {
    fn validate(&self) -> Result<()> {
        positive("design.rect_width", self.rect_width)?;
        positive("design.rect_height", self.rect_height)?;
        positive("design.circle_radius", self.circle_radius)?;
        positive("design.length", self.length)?;
        finite("design.circle_offset_y", self.circle_offset_y)?;
        in_range("design.middle_blend", self.middle_blend, 0.05, 0.95)
    }
}

/// The as-built deformation: one smooth global field d(x) (mm), applied along the outward
/// normal of every face: `p = S(u, v) + d(S(u, v)) n(u, v)`.
///
/// `d(x) = amplitude · Σ_k c_k sin(ω_k · x + φ_k)` with `Σ c_k = 1`, `|ω_k| = 2π / λ_k` and
/// `λ_k` uniform in `[wavelength, 2 wavelength]`, so `|d| <= amplitude` and the field bends far
/// less than the parts' smallest radii: at the defaults (0.5 mm, wavelengths >= half the
/// bounding-box diagonal, e.g. 73 mm for the machined block) the field's second derivative is
/// below 0.004 /mm, against 3 mm+ feature radii.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DeformationParams {
    /// Largest |d| (mm). Default 0.5. 0 gives an undeformed copy.
    pub amplitude: f64,
    /// Shortest wavelength (mm); 0 = half the design's bounding-box diagonal. Default 0.
    pub wavelength: f64,
    /// Number of sine terms. Default 4.
    pub terms: usize,
    /// Localised bumps and dents added to the field (gaussians on the part's faces or edges,
    /// spread by area). Default 0.
    pub bumps: usize,
    /// Their peak |d| (mm), uniform in [lo, hi]; half are dents. Default [0.1, 0.5].
    pub bump_amplitude: [f64; 2],
    /// Their gaussian width as a share of their face's size (√area), uniform in [lo, hi].
    /// Default [0.05, 0.3].
    pub bump_width: [f64; 2],
    /// Share of the bumps centred on a design edge, across the faces it joins (the width then
    /// a share of the larger face's size). Default 0.
    pub bump_on_edges: f64,
}

impl Default for DeformationParams {
    fn default() -> Self {
        DeformationParams {
            amplitude: 0.5,
            wavelength: 0.0,
            terms: 4,
            bumps: 0,
            bump_amplitude: [0.1, 0.5],
            bump_width: [0.05, 0.3],
            bump_on_edges: 0.0,
        }
    }
}

impl DeformationParams {
    fn validate(&self) -> Result<()> {
        in_range("deformation.amplitude", self.amplitude, 0.0, 1e3)?;
        in_range("deformation.wavelength", self.wavelength, 0.0, f64::MAX)?;
        if self.terms == 0 || self.terms > 64 {
            return Err(Error::param("deformation.terms", self.terms, "1..=64"));
        }
        if self.bumps > 10_000 {
            return Err(Error::param("deformation.bumps", self.bumps, "0..=10000"));
        }
        range_pair("deformation.bump_amplitude", self.bump_amplitude)?;
        in_range("deformation.bump_amplitude", self.bump_amplitude[1], 0.0, 1e3)?;
        range_pair("deformation.bump_width", self.bump_width)?;
        if !(self.bump_width[0] > 0.0 && self.bump_width[1] <= 10.0) {
            return Err(Error::param("deformation.bump_width", format!("{:?}", self.bump_width), "shares in (0, 10]"));
        }
        in_range("deformation.bump_on_edges", self.bump_on_edges, 0.0, 1.0)
    }
}

/// The scan simulation: sampling, noise, outliers, visibility, stations, targets and pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ScanParams {
    /// Mean point spacing on the surfaces (mm): a face of area A gets about A / spacing²
    /// candidate points per station before visibility. Default 2.
    pub spacing: f64,
    /// Gaussian noise σ along the normal (mm). Default 0.05.
    pub noise_sigma: f64,
    /// Number of scanner stations (ignored when `origins` is given). Default 4.
    pub stations: usize,
    /// Explicit scanner origins in the design frame (mm); empty = placed automatically on a
    /// circle around the part (see `station_distance`, `elevations_deg`).
    pub origins: Vec<[f64; 3]>,
    /// Distance of automatic origins from the bounding-box centre (mm); 0 = 1.2 × diagonal.
    pub station_distance: f64,
    /// Elevation above the xy plane of automatic origins (degrees), cycled over the stations.
    pub elevations_deg: Vec<f64>,
    /// Points seen at a larger angle between the outward normal and the direction to the
    /// scanner (degrees) are dropped. Default 80.
    pub max_incidence_deg: f64,
    /// Ray-cast every point against the design tessellation and the targets (true) or keep the
    /// front-facing test only (false). Default true.
    pub occlusion: bool,
    /// Far outliers scattered uniformly in the bounding box grown by 25 % of its diagonal, as a
    /// fraction of each station's final point count. Default 0.005.
    pub far_outlier_fraction: f64,
    /// Near-surface outliers: a visible surface point moved along its normal by ±U(range), as a
    /// fraction of each station's final point count. Default 0.005.
    pub near_outlier_fraction: f64,
    /// Offset range of near-surface outliers (mm). Default [1, 3].
    pub near_outlier_offset: [f64; 2],
    /// Clustered outliers: dense Gaussian blobs in front of visible surface points, as a
    /// fraction of each station's final point count. Default 0.01.
    pub cluster_outlier_fraction: f64,
    /// Blobs per station. Default 2.
    pub clusters_per_station: usize,
    /// Distance of a blob centre from the surface along the normal (mm). Default [10, 100].
    pub cluster_offset: [f64; 2],
    /// σ of the points of a blob (mm): each blob draws its own, uniform in [lo, hi] (a single
    /// number in JSON is [σ, σ]). Default [3, 3].
    #[serde(deserialize_with = "number_or_range")]
    pub cluster_sigma: [f64; 2],
    /// Points per blob; 0 (default): `cluster_outlier_fraction` of the station's points shared
    /// by its blobs. When set, the blobs are added on top of the other points and
    /// `cluster_outlier_fraction` is not used.
    pub cluster_points: usize,
    /// Draw a blob again (up to 100 times) while its centre is nearer the design than 0.95 ×
    /// its offset (a normal across a bore or a concave part meets the part again), so that
    /// the offset is the blob's distance from the part. Default false (the offset is along
    /// the normal only).
    pub cluster_clearance: bool,
    /// Number of sphere targets (ignored when `target_centres` is given). Default 4.
    pub targets: usize,
    /// Explicit target centres in the design frame (mm); empty = a ring around the part.
    pub target_centres: Vec<[f64; 3]>,
    /// Target sphere radius (mm); 0 = 5 % of the bounding-box diagonal, at least 5. Default 0.
    pub target_radius: f64,
    /// Largest rotation angle of the random overall scan pose (degrees). Default 15.
    pub pose_rotation_deg: f64,
    /// Largest translation (per axis) of the random overall scan pose (mm). Default 40.
    pub pose_translation: f64,
    /// Explicit overall pose (row-major 4x4, scan frame → design frame); replaces the random one.
    pub pose: Option<[f64; 16]>,
    /// Linear deflection of the design tessellation used for sampling and occlusion (mm).
    /// Default 0.1.
    pub mesh_deflection: f64,
    /// Angular deflection of that tessellation (rad). Default 0.3.
    pub mesh_angle: f64,
}

impl Default for ScanParams {
    fn default() -> Self {
        ScanParams {
            spacing: 2.0,
            noise_sigma: 0.05,
            stations: 4,
            origins: Vec::new(),
            station_distance: 0.0,
            elevations_deg: vec![35.0, -25.0],
            max_incidence_deg: 80.0,
            occlusion: true,
            far_outlier_fraction: 0.005,
            near_outlier_fraction: 0.005,
            near_outlier_offset: [1.0, 3.0],
            cluster_outlier_fraction: 0.01,
            clusters_per_station: 2,
            cluster_offset: [10.0, 100.0],
            cluster_sigma: [3.0, 3.0],
            cluster_points: 0,
            cluster_clearance: false,
            targets: 4,
            target_centres: Vec::new(),
            target_radius: 0.0,
            pose_rotation_deg: 15.0,
            pose_translation: 40.0,
            pose: None,
            mesh_deflection: 0.1,
            mesh_angle: 0.3,
        }
    }
}

impl ScanParams {
    fn validate(&self) -> Result<()> {
        in_range("scan.spacing", self.spacing, 1e-3, 1e6)?;
        in_range("scan.noise_sigma", self.noise_sigma, 0.0, 1e3)?;
        if self.origins.is_empty() && (self.stations == 0 || self.stations > 1000) {
            return Err(Error::param("scan.stations", self.stations, "1..=1000 (or explicit origins)"));
        }
        if self.origins.iter().flatten().any(|x| !x.is_finite()) {
            return Err(Error::param("scan.origins", &self.origins, "finite coordinates"));
        }
        in_range("scan.station_distance", self.station_distance, 0.0, 1e9)?;
        if self.origins.is_empty() && (self.elevations_deg.is_empty() || self.elevations_deg.iter().any(|e| !(e.abs() < 90.0))) {
            return Err(Error::param("scan.elevations_deg", &self.elevations_deg, "one or more angles in (-90, 90)"));
        }
        in_range("scan.max_incidence_deg", self.max_incidence_deg, 1.0, 89.9)?;
        in_range("scan.far_outlier_fraction", self.far_outlier_fraction, 0.0, 0.5)?;
        in_range("scan.near_outlier_fraction", self.near_outlier_fraction, 0.0, 0.5)?;
        in_range("scan.cluster_outlier_fraction", self.cluster_outlier_fraction, 0.0, 0.5)?;
        let total = self.far_outlier_fraction + self.near_outlier_fraction + self.cluster_outlier_fraction;
        if total > 0.5 {
            return Err(Error::param("scan.*_outlier_fraction", total, "a sum of at most 0.5"));
        }
        range_pair("scan.near_outlier_offset", self.near_outlier_offset)?;
        range_pair("scan.cluster_offset", self.cluster_offset)?;
        if (self.cluster_outlier_fraction > 0.0 || self.cluster_points > 0) && self.clusters_per_station == 0 {
            return Err(Error::param("scan.clusters_per_station", 0, ">= 1 when cluster_outlier_fraction or cluster_points > 0"));
        }
        range_pair("scan.cluster_sigma", self.cluster_sigma)?;
        in_range("scan.cluster_sigma", self.cluster_sigma[1], 0.0, 1e6)?;
        if self.cluster_points > 10_000_000 {
            return Err(Error::param("scan.cluster_points", self.cluster_points, "at most 1e7 points a blob"));
        }
        if self.target_centres.iter().flatten().any(|x| !x.is_finite()) {
            return Err(Error::param("scan.target_centres", &self.target_centres, "finite coordinates"));
        }
        in_range("scan.target_radius", self.target_radius, 0.0, 1e6)?;
        in_range("scan.pose_rotation_deg", self.pose_rotation_deg, 0.0, 180.0)?;
        in_range("scan.pose_translation", self.pose_translation, 0.0, 1e9)?;
        if let Some(m) = &self.pose {
            asbuilt_core::transform::from_row_major(m)?;
        }
        in_range("scan.mesh_deflection", self.mesh_deflection, 1e-4, 100.0)?;
        in_range("scan.mesh_angle", self.mesh_angle, 0.01, 1.5)
    }
}

/// A σ given as one number (both ends) or as [lo, hi].
fn number_or_range<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<[f64; 2], D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Given {
        One(f64),
        Two([f64; 2]),
    }
    Ok(match Given::deserialize(d)? {
        Given::One(v) => [v, v],
        Given::Two(r) => r,
    })
}

fn finite(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::param(name, v, "a finite number"))
    }
}

fn positive(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::param(name, v, "a finite number > 0"))
    }
}

fn in_range(name: &'static str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Error::param(name, v, format!("a number in [{lo}, {hi}]")))
    }
}

fn range_pair(name: &'static str, r: [f64; 2]) -> Result<()> {
    if r[0].is_finite() && r[1].is_finite() && 0.0 <= r[0] && r[0] <= r[1] {
        Ok(())
    } else {
        Err(Error::param(name, r, "[lo, hi] with 0 <= lo <= hi"))
    }
}
