//! One module per verb.
pub mod clean;
pub mod convert;
pub mod demo;
pub mod info;
pub mod inspect;
pub mod join;
pub mod rebuild;
pub mod register;
pub mod roundtrip;
pub mod run;
pub mod synth;

/// Error type of the verbs: anything displayable, printed once by `main`.
pub type CmdResult = Result<std::process::ExitCode, Box<dyn std::error::Error>>;

/// The scan → design pose in a JSON file (4x4 row-major, rows, or `{"matrix": ...}`), as
/// `inspect --pose` and `register --pose` take it.
pub fn read_pose_file(p: &std::path::Path) -> Result<[f64; 16], String> {
    let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
    asbuilt_core::transform::pose_from_json(&v).map_err(|e| format!("{}: {e}", p.display()))
}

/// 0-based face id of FreeCAD's `Face3` or `3` (FreeCAD counts faces from 1): the one parser
/// of face names of every verb (`FaceFace3`, `Face0` and `x` are refused, naming the text).
pub fn face_id(s: &str) -> Result<usize, String> {
    let t = s.trim();
    match t.strip_prefix("Face").unwrap_or(t).parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n - 1),
        _ => Err(format!("`{s}`: expected a face as FreeCAD names it (`Face3` or `3`; FreeCAD counts from 1)")),
    }
}

/// Refuses, before any work, every output that is one of the run's inputs by any name
/// (symlinks, `..`, hard links), whatever `--overwrite` says: a run never replaces what it read.
pub fn refuse_inputs<'a>(
    outputs: impl IntoIterator<Item = &'a std::path::Path>,
    inputs: &[&std::path::Path],
) -> Result<(), String> {
    outputs.into_iter().try_for_each(|o| asbuilt_core::io::refuse_input(o, inputs).map_err(|e| e.to_string()))
}

/// The files a report folder `dir` would hold (`--report DIR`), for [`refuse_inputs`].
pub fn report_files(dir: &std::path::Path, csv: bool) -> Vec<std::path::PathBuf> {
    let params = asbuilt_core::report::ReportParams { csv, ..Default::default() };
    asbuilt_core::report::ReportFiles::in_dir(dir, &params).all().into_iter().map(std::path::Path::to_path_buf).collect()
}

/// A `--max-distance` value: a distance in mm, or `auto` (None) for the band measured from
/// the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaxDistance(pub Option<f64>);

/// Parses `auto` or a distance > 0 (mm) for [`MaxDistance`].
pub fn parse_max_distance(s: &str) -> Result<MaxDistance, String> {
    if s.trim().eq_ignore_ascii_case("auto") {
        return Ok(MaxDistance(None));
    }
    match s.trim().parse::<f64>() {
        Ok(m) if m > 0.0 => Ok(MaxDistance(Some(m))),
        _ => Err(format!("expected `auto` or a distance > 0 in mm, got `{s}`")),
    }
}

/// What a measured distance band took and what coherent surface it left out, for the user
/// (None for a band given as `--max-distance`).
pub fn band_note(b: &asbuilt_core::segment::DistanceBand) -> Option<String> {
    if !b.from_data {
        return None;
    }
    let mut s = format!(
        "distance band measured from the data: {:+.3} to {:+.3} mm from the design (noise sigma {:.3} mm; {} of {} points on faces agree with their neighbours)",
        b.lo, b.hi, b.noise, b.coherent, b.on_faces
    );
    if let Some(p) = b.left_out.first() {
        s += &format!(
            "; {} coherent points lie outside it, in patches, the largest {} points {:.0} mm across at {:+.1} to {:+.1} mm over Face{} (real surface, or not the design's: a target, clutter)",
            b.coherent_outside,
            p.points,
            p.extent,
            p.distance[0],
            p.distance[1],
            p.face + 1
        );
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::face_id;

    #[test]
    fn one_face_name_parser() {
        assert_eq!(face_id("Face3"), Ok(2));
        assert_eq!(face_id(" 7 "), Ok(6));
        for bad in ["FaceFace3", "Face0", "0", "x", "", "Face-1", "face3"] {
            assert!(face_id(bad).is_err(), "{bad}");
        }
    }
}
