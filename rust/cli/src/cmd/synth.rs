//! `asbuilt synth CASE --seed N --out DIR`: writes a synthetic test case (design part, scans of
//! a deformed copy from several stations, per-point truth) into a folder.
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_synth::{generate, CaseParams};

/// Arguments of `asbuilt synth`.
#[derive(clap::Args)]
pub struct SynthArgs {
    /// Preset case: machined, nozzle or inlet.
    pub case: String,
    /// Seed of every random draw (same seed, same files).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created if missing; existing case files are replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// JSON file with parameters: a full or partial `CaseParams`, merged field by field over
    /// the preset (see `--print-params` for the complete set).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Point spacing on the surfaces (mm).
    #[arg(long)]
    pub spacing: Option<f64>,
    /// Number of scanner stations.
    #[arg(long)]
    pub stations: Option<usize>,
    /// Noise σ along the normal (mm).
    #[arg(long)]
    pub noise: Option<f64>,
    /// Largest deformation |d| (mm).
    #[arg(long)]
    pub amplitude: Option<f64>,
    /// Keep every front-facing point (no ray casting).
    #[arg(long)]
    pub no_occlusion: bool,
    /// Print the effective parameters as JSON and exit.
    #[arg(long)]
    pub print_params: bool,
}

/// Generates the case and prints its `truth.json` summary as JSON.
pub fn run(args: &SynthArgs) -> super::CmdResult {
    let mut case = match &args.params {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
            let mut base = serde_json::to_value(CaseParams::preset(&args.case)?)?;
            merge(&mut base, serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?);
            serde_json::from_value::<CaseParams>(base).map_err(|e| format!("{}: {e}", p.display()))?
        }
        None => CaseParams::preset(&args.case)?,
    };
    if let Some(v) = args.spacing {
        case.scan.spacing = v;
    }
    if let Some(v) = args.stations {
        case.scan.stations = v;
    }
    if let Some(v) = args.noise {
        case.scan.noise_sigma = v;
    }
    if let Some(v) = args.amplitude {
        case.deformation.amplitude = v;
    }
    if args.no_occlusion {
        case.scan.occlusion = false;
    }
    if args.print_params {
        println!("{}", serde_json::to_string_pretty(&case)?);
        return Ok(ExitCode::SUCCESS);
    }
    let synth = generate(&case, args.seed)?;
    synth.write(&args.out)?;
    let truth = synth.truth_json();
    let out = serde_json::json!({
        "out": args.out,
        "case": truth["case"],
        "seed": truth["seed"],
        "summary": truth["summary"],
        "stations": truth["stations"].as_array().map(|a| a.len()),
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(ExitCode::SUCCESS)
}

/// Deep merge of JSON objects: `patch` fields replace or recurse into `base`.
fn merge(base: &mut serde_json::Value, patch: serde_json::Value) {
    match (base, patch) {
        (serde_json::Value::Object(b), serde_json::Value::Object(p)) => {
            for (k, v) in p {
                merge(b.entry(k).or_insert(serde_json::Value::Null), v);
            }
        }
        (b, p) => *b = p,
    }
}
