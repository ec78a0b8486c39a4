//! `asbuilt info FILE`
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_occt::Shape;

/// Arguments of `asbuilt info`.
#[derive(clap::Args)]
pub struct InfoArgs {
    /// STEP, IGES or BREP file.
    pub input: PathBuf,
}

/// Prints `{info, check}` as JSON.
pub fn run(args: &InfoArgs) -> super::CmdResult {
    let shape = Shape::read(&args.input)?;
    let out = serde_json::json!({ "file": args.input, "info": shape.info()?, "check": shape.check()? });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(ExitCode::SUCCESS)
}
