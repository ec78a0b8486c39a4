//! Design parts for the synthetic test data (`asbuilt-synth`), built with OCCT in
//! `cpp/modeling.cpp`: a machined block, a nozzle and an inlet channel. Each builder checks its
//! result with `BRepCheck_Analyzer` (and that every shell is closed) and fails otherwise.

#[cxx::bridge(namespace = "asbuilt")]
pub(crate) mod ffi {
    /// The machined block; see [`super::MachinedSpec`].
    #[derive(Clone, Debug, Default)]
    struct MachinedSpec {
        length: f64,
        width: f64,
        height: f64,
        corner_radius: f64,
        step_length: f64,
        step_depth: f64,
        /// (x, y, diameter, depth) per hole; depth <= 0: through.
        holes: Vec<f64>,
        chamfer: f64,
    }

    /// The nozzle; see [`super::NozzleSpec`].
    #[derive(Clone, Debug, Default)]
    struct NozzleSpec {
        length: f64,
        inlet_radius: f64,
        throat_radius: f64,
        throat_position: f64,
        exit_radius: f64,
        wall: f64,
    }

    /// The inlet channel; see [`super::InletSpec`].
    #[derive(Clone, Debug, Default)]
    struct InletSpec {
        rect_width: f64,
        rect_height: f64,
        circle_radius: f64,
        length: f64,
        circle_offset_y: f64,
        middle_blend: f64,
    }

    unsafe extern "C++" {
        include!("modeling.h");
        include!("asbuilt_occt.h");

        type Shape = crate::ffi::ffi::Shape;

        fn make_machined(spec: &MachinedSpec) -> Result<UniquePtr<Shape>>;
        fn make_nozzle(spec: &NozzleSpec) -> Result<UniquePtr<Shape>>;
        fn make_inlet(spec: &InletSpec) -> Result<UniquePtr<Shape>>;
    }
}

use crate::{OcctError, Result, Shape};

/// A hole from the top face of the machined block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoleSpec {
    /// Centre x (mm).
    pub x: f64,
    /// Centre y (mm).
    pub y: f64,
    /// Diameter (mm).
    pub diameter: f64,
    /// Depth from the top (mm); 0 = through.
    pub depth: f64,
}

/// A block centred on the z axis with its bottom at z = 0: four vertical edges filleted, a step
/// milled across the +x end, holes drilled from the top, the top edges of through holes
/// chamfered. Lengths in mm; 0 disables a feature.
#[derive(Clone, Debug, PartialEq)]
pub struct MachinedSpec {
    /// Size along x.
    pub length: f64,
    /// Size along y.
    pub width: f64,
    /// Size along z.
    pub height: f64,
    /// Fillet radius of the vertical edges (BRepFilletAPI_MakeFillet).
    pub corner_radius: f64,
    /// Length along x of the step at the +x end.
    pub step_length: f64,
    /// Depth of the step from the top.
    pub step_depth: f64,
    /// Holes (cylinder cuts).
    pub holes: Vec<HoleSpec>,
    /// Equal-distance chamfer on through-hole top edges (BRepFilletAPI_MakeChamfer).
    pub chamfer: f64,
}

/// A convergent–divergent nozzle about the z axis from z = 0 to `length`: the inner wall is a
/// cubic B-spline through a C1 cosine profile (inlet → throat → exit radius), the outer wall
/// the same profile + `wall`, revolved 360° (BRepPrimAPI_MakeRevol) into a closed solid with
/// flat annular ends.
#[derive(Clone, Debug, PartialEq)]
pub struct NozzleSpec {
    /// Axial length (mm).
    pub length: f64,
    /// Inner radius at z = 0.
    pub inlet_radius: f64,
    /// Smallest inner radius.
    pub throat_radius: f64,
    /// Throat z as a fraction of the length (0, 1).
    pub throat_position: f64,
    /// Inner radius at z = length.
    pub exit_radius: f64,
    /// Radial wall thickness.
    pub wall: f64,
}

/// A closed solid lofted (BRepOffsetAPI_ThruSections, smooth) from a rectangle at z = 0
/// through a blended middle section at z = length/2 to a circle at z = length centred at
/// (0, `circle_offset_y`).
#[derive(Clone, Debug, PartialEq)]
pub struct InletSpec {
    /// Rectangle size along x.
    pub rect_width: f64,
    /// Rectangle size along y.
    pub rect_height: f64,
    /// Circle radius.
    pub circle_radius: f64,
    /// Distance between the end sections.
    pub length: f64,
    /// Circle centre offset along y.
    pub circle_offset_y: f64,
    /// Middle section = rectangle · (1 − b) + circle · b, in (0, 1).
    pub middle_blend: f64,
}

/// Builds the machined block (see [`MachinedSpec`]).
///
/// # Errors
/// An [`OcctError`] naming the failed feature (fillet, cut, chamfer) or the OCCT exception, or
/// saying that the result is not one valid closed solid.
pub fn make_machined(spec: &MachinedSpec) -> Result<Shape> {
    let s = ffi::MachinedSpec {
        length: spec.length,
        width: spec.width,
        height: spec.height,
        corner_radius: spec.corner_radius,
        step_length: spec.step_length,
        step_depth: spec.step_depth,
        holes: spec.holes.iter().flat_map(|h| [h.x, h.y, h.diameter, h.depth]).collect(),
        chamfer: spec.chamfer,
    };
    ffi::make_machined(&s).map(Shape::from_ptr).map_err(|e| OcctError::from_cxx("make_machined", e))
}

/// Builds the nozzle (see [`NozzleSpec`]).
///
/// # Errors
/// An [`OcctError`] for invalid dimensions, a failed interpolation or revolution, or a result
/// that is not one valid closed solid.
pub fn make_nozzle(spec: &NozzleSpec) -> Result<Shape> {
    let s = ffi::NozzleSpec {
        length: spec.length,
        inlet_radius: spec.inlet_radius,
        throat_radius: spec.throat_radius,
        throat_position: spec.throat_position,
        exit_radius: spec.exit_radius,
        wall: spec.wall,
    };
    ffi::make_nozzle(&s).map(Shape::from_ptr).map_err(|e| OcctError::from_cxx("make_nozzle", e))
}

/// Builds the inlet channel (see [`InletSpec`]).
///
/// # Errors
/// An [`OcctError`] for invalid dimensions, a failed loft, or a result that is not one valid
/// closed solid.
pub fn make_inlet(spec: &InletSpec) -> Result<Shape> {
    let s = ffi::InletSpec {
        rect_width: spec.rect_width,
        rect_height: spec.rect_height,
        circle_radius: spec.circle_radius,
        length: spec.length,
        circle_offset_y: spec.circle_offset_y,
        middle_blend: spec.middle_blend,
    };
    ffi::make_inlet(&s).map(Shape::from_ptr).map_err(|e| OcctError::from_cxx("make_inlet", e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_dimensions_are_errors_naming_the_builder() {
        let e = make_nozzle(&NozzleSpec {
            length: 100.0,
            inlet_radius: 10.0,
            throat_radius: 20.0,
            throat_position: 0.5,
            exit_radius: 30.0,
            wall: 2.0,
        })
        .err()
        .expect("inlet < throat must fail");
        assert!(e.to_string().contains("make_nozzle"), "{e}");
    }
}
