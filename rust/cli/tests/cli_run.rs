//! Issue 21 item 2: `asbuilt run JOB.toml` runs a whole chain from one file. `asbuilt demo`
//! writes the job file it runs (`job.toml`), and `asbuilt run` on that file reproduces the
//! demo's report figures exactly (everything in the report's `summary.json` but the
//! provenance, which records paths and the time) on one design export. `--print-defaults`
//! writes a complete file that reads back; an unknown key, at any depth, is an error naming it.
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

/// `v` without its wall times (`seconds` at any depth).
fn without_seconds(mut v: serde_json::Value) -> serde_json::Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("seconds");
        for x in o.values_mut() {
            *x = without_seconds(x.take());
        }
    }
    v
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

#[test]
fn run_on_the_demo_job_reproduces_the_demo_report() {
    let dir = std::env::temp_dir().join(format!("asbuilt_cli_run_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (demo, again) = (dir.join("demo"), dir.join("again"));
    let o = Command::new(BIN).args(["demo", "--out"]).arg(&demo).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(BIN).arg("run").arg(demo.join("job.toml")).arg("--out").arg(&again).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut a = json(&demo.join("report/summary.json"));
    let mut b = json(&again.join("report/summary.json"));
    for r in [&mut a, &mut b] {
        r.as_object_mut().unwrap().remove("provenance");
    }
    assert_eq!(a, b, "the report's figures");
    let (d, r) = (json(&demo.join("summary.json")), json(&again.join("summary.json")));
    assert_eq!(d["registration"]["matrix"], r["pose"]);
    assert_eq!(d["deviation"]["rms_mm"], r["deviation"]["rms_mm"]);
    for k in ["faces", "edges", "max_gap_mm", "max_tangent_jump_deg", "modeling_error", "faithful"] {
        assert_eq!(without_seconds(d["as_built"][k].clone()), without_seconds(r["as_built"][k].clone()), "{k}");
    }
    assert_eq!(r["counts"]["design_exports"], 1, "{}", r["counts"]);
    assert_eq!(r["counts"]["models_built"], 1, "{}", r["counts"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn defaults_read_back_and_unknown_keys_are_named() {
    let o = Command::new(BIN).args(["run", "--print-defaults"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    for table in ["[job]", "[clean]", "[register]", "[inspect]", "[rebuild]", "[report]"] {
        assert!(text.contains(table), "{table} in\n{text}");
    }
    let dir = std::env::temp_dir().join(format!("asbuilt_cli_run_keys_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        let o = Command::new(BIN).arg("run").arg(&p).output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    // The defaults parse (they then fail on the missing design file, naming it).
    let (code, err) = run("defaults.toml", &text);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("design.step"), "{err}");
    // A top-level typo, a typo in a table that takes unknown keys silently elsewhere, a JSON file.
    let (code, err) = run("top.toml", &format!("desing = \"d.step\"\n{text}"));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("desing"), "{err}");
    let nested = text.replacen("[rebuild]\n", "[rebuild]\nmesh_deflecton = 0.1\n", 1);
    let (code, err) = run("nested.toml", &nested);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("rebuild.mesh_deflecton"), "{err}");
    let (code, err) = run("typo.json", r#"{"inspect": {"deviation": {"max_distnce": 3}}}"#);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("max_distnce"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
