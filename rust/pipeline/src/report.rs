//! The report folder of an inspection ([`asbuilt_core::report::write_report`]): HTML, JSON,
//! CSV, PLY and pictures of the job's design and the inspection's deviations.
use std::path::Path;

use asbuilt_core::report::{write_report, Provenance, ReportFiles, ReportInput, ReportParams};

use crate::{Inspection, Job, Result};

impl Job<'_> {
    /// Writes the report folder `dir` of `inspection` (made by this job) under `title`, with
    /// `provenance` (input files hashed, parameters).
    ///
    /// # Errors
    /// The writer's errors (naming the file), an existing report without
    /// `params.overwrite`.
    pub fn write_report(
        &self,
        dir: &Path,
        inspection: &Inspection,
        title: String,
        provenance: Provenance,
        params: &ReportParams,
    ) -> Result<ReportFiles> {
        let input = ReportInput {
            title,
            design: self.design(),
            points: &inspection.points,
            deviations: &inspection.deviations,
            stats: &inspection.stats,
            scale: inspection.scale,
            sections: &inspection.sections,
            provenance,
        };
        Ok(write_report(dir, &input, params)?)
    }
}
