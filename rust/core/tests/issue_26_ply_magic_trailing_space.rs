//! Regression (issue 26, item 8): a PLY whose magic line has trailing whitespace (`ply ` in
//! PDAL's `simple_text.ply`, which PDAL and plyfile read) was refused as "not a PLY file". The
//! magic line may now end in spaces, tabs or `\r`; anything else after `ply` is still refused.
mod common;

use asbuilt_core::io::{read_cloud, ReadParams};
use common::tmp_dir;

#[test]
fn magic_line_with_trailing_whitespace_is_accepted() {
    let dir = tmp_dir("magic");
    let body = "format ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z \nend_header\n-1 0 0\n 0 1 0\n 1 0 0 \n";
    for magic in ["ply ", "ply\t", "ply  \r", "ply \r"] {
        let f = dir.join("trailing.ply");
        std::fs::write(&f, format!("{magic}\n{body}")).unwrap();
        let l = read_cloud(&f, &ReadParams::default()).unwrap_or_else(|e| panic!("{magic:?}: {e}"));
        assert_eq!(l.cloud.len(), 3, "{magic:?}");
        assert_eq!(l.cloud.points[1].y, 1.0);
    }
    for bad in ["plyx", "ply x", " ply"] {
        let f = dir.join("bad.ply");
        std::fs::write(&f, format!("{bad}\n{body}")).unwrap();
        let e = read_cloud(&f, &ReadParams::default()).unwrap_err();
        assert!(e.to_string().contains("not a PLY file"), "{bad:?}: {e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
