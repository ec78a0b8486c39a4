//! Regression (issue 26, item 8): a text cloud that starts with a UTF-8 byte-order mark (as
//! Windows editors save it) was refused: the BOM glued to the first number made the first line
//! look like a header, and the cloud failed with `Scalar("\u{feff}1")`. The BOM is now skipped.
mod common;

use asbuilt_core::io::{read_cloud, ReadParams};
use common::tmp_dir;

#[test]
fn leading_byte_order_mark_is_skipped() {
    let dir = tmp_dir("bom");
    let f = dir.join("bom.xyz");
    std::fs::write(&f, "\u{feff}1 2 3\n4 5 6\n").unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.cloud.len(), 2);
    assert_eq!(l.cloud.points[0].coords.as_slice(), &[1.0, 2.0, 3.0]);
    // With a header line, the first name is `x`, not `\u{feff}x`.
    let f = dir.join("bom.csv");
    std::fs::write(&f, "\u{feff}x,y,z,intensity\n1,2,3,9\n4,5,6,8\n").unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.cloud.len(), 2);
    assert_eq!(l.cloud.intensity.as_deref(), Some(&[9.0f32, 8.0][..]));
    std::fs::remove_dir_all(&dir).unwrap();
}
