//! Issue 26, items 5 and 6, end to end: `info`, `inspect` and `roundtrip` hung on a BREP with
//! an inflated table count and ran on half an IGES file as if it were the whole part. Now each
//! refuses them within seconds, exit 2, naming the file and what is wrong.
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use asbuilt_occt::Shape;

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt-cli-issue26-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Runs `asbuilt args`, killed after `secs` (the hang would otherwise hang the suite);
/// returns the exit code and stderr.
fn asbuilt_within(secs: u64, args: &[&str]) -> (Option<i32>, String) {
    let mut child =
        Command::new(BIN).args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("run asbuilt");
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            let out = child.wait_with_output().unwrap();
            return (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned());
        }
        if t0.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("asbuilt {args:?}: still running after {secs} s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The cases: a screw BREP with `Curve2ds 92000000000`, and the first half of hammer.iges.
fn broken_designs() -> [(PathBuf, &'static [&'static str]); 2] {
    let brep = Shape::read(real("step/screw.step")).unwrap().to_brep_string().unwrap();
    let line = brep.lines().find(|l| l.starts_with("Curve2ds ")).unwrap().to_string();
    let inflated = tmp("screw_inflated.brep");
    std::fs::write(&inflated, brep.replacen(&line, "Curve2ds 92000000000", 1)).unwrap();
    let hammer = std::fs::read(real("iges/hammer.iges")).unwrap();
    let half = tmp("hammer_half.iges");
    std::fs::write(&half, &hammer[..hammer.len() / 2]).unwrap();
    [
        (inflated, &["screw_inflated.brep", "`Curve2ds`", "92000000000"]),
        (half, &["hammer_half.iges: truncated IGES: the Terminate section is missing"]),
    ]
}

#[test]
fn info_inspect_and_roundtrip_refuse_broken_brep_and_iges() {
    let scan = tmp("scan.xyz");
    std::fs::write(&scan, (0..50).map(|i| format!("{} {} 0\n", i % 7, i / 7)).collect::<String>()).unwrap();
    for (design, expected) in broken_designs() {
        let d = design.to_str().unwrap();
        let out = tmp("out.brep");
        let _ = std::fs::remove_file(&out);
        for args in [
            vec!["info", d],
            vec!["inspect", "--design", d, "--scan", scan.to_str().unwrap()],
            vec!["roundtrip", d, out.to_str().unwrap()],
        ] {
            let (code, stderr) = asbuilt_within(20, &args);
            assert_eq!(code, Some(2), "{args:?}: {stderr}");
            for part in expected {
                assert!(stderr.contains(part), "{args:?}: `{part}` missing from: {stderr}");
            }
        }
        assert!(!out.exists(), "roundtrip wrote an output for {d}");
    }
    let _ = std::fs::remove_dir_all(scan.parent().unwrap());
}
