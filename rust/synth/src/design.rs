//! The design parts, built by the OCCT modeling bridge (`asbuilt_occt::modeling`).
use asbuilt_occt::modeling::{self, HoleSpec, InletSpec, MachinedSpec, NozzleSpec};
use asbuilt_occt::Shape;

use crate::params::DesignParams;
use crate::{Error, Result};

/// Builds the part described by `params` as one valid closed solid (checked in C++ with
/// `BRepCheck_Analyzer`; every shell closed).
///
/// # Errors
/// [`Error::Occt`] naming the builder when OCCT fails or the result is not a valid closed solid.
pub fn build_design(params: &DesignParams) -> Result<Shape> {
    let occt = |op: &'static str| move |e: asbuilt_occt::OcctError| Error::Occt { op, message: e.message };
    match params {
        DesignParams::Machined(p) => modeling::make_machined(&MachinedSpec {
            length: p.length,
            width: p.width,
            height: p.height,
            corner_radius: p.corner_radius,
            step_length: p.step_length,
            step_depth: p.step_depth,
            holes: p.holes.iter().map(|h| HoleSpec { x: h.x, y: h.y, diameter: h.diameter, depth: h.depth }).collect(),
            chamfer: p.chamfer,
        })
        .map_err(occt("make_machined")),
        DesignParams::Nozzle(p) => modeling::make_nozzle(&NozzleSpec {
            length: p.length,
            inlet_radius: p.inlet_radius,
            throat_radius: p.throat_radius,
            throat_position: p.throat_position,
            exit_radius: p.exit_radius,
            wall: p.wall,
        })
        .map_err(occt("make_nozzle")),
        DesignParams::Inlet(p) => modeling::make_inlet(&InletSpec {
            rect_width: p.rect_width,
            rect_height: p.rect_height,
            circle_radius: p.circle_radius,
            length: p.length,
            circle_offset_y: p.circle_offset_y,
            middle_blend: p.middle_blend,
        })
        .map_err(occt("make_inlet")),
    }
}
