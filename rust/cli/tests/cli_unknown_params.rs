//! Issue 21: a mistyped key in a parameter JSON is an error naming it, not a silent default.
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

/// `join-stations --params PARAMS` on two copies of `a`: exit code and stderr.
fn join_with(params: &str, a: &std::path::Path, out: &std::path::Path) -> (Option<i32>, String) {
    let o = Command::new(BIN).args(["join-stations", "--params", params, "--out"]).arg(out).args([a, a]).output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn a_mistyped_parameter_key_is_named() {
    let dir = std::env::temp_dir().join(format!("asbuilt-unknown-params-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let a = dir.join("a.xyz");
    std::fs::write(&a, "0 0 0\n1 0 0\n0 1 0\n").unwrap();
    let (code, err) = join_with(r#"{"min_overlapp": 0.05}"#, &a, &dir.join("out.ply"));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("unknown field `min_overlapp`") && err.contains("min_overlap"), "{err}");
    assert!(!dir.join("out.ply").exists());
    // Nested structs too.
    let (code, err) = join_with(r#"{"icp": {"max_distanse": 3}}"#, &a, &dir.join("out.ply"));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("unknown field `max_distanse`"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
