//! Regression (issue 26, item 8): PDAL writes PCD files with upper-case field names
//! (`FIELDS X Y Z Intensity ...`, its `autzen-utm.pcd` and `utm17_*.pcd`), which PDAL reads back
//! and AsBuilt refused ("fields must include exactly one `x`"). Field roles now ignore case;
//! the other fields keep their names as written.
mod common;

use asbuilt_core::io::{read_cloud, ReadParams};
use common::tmp_dir;

#[test]
fn upper_case_field_names_are_accepted() {
    let dir = tmp_dir("upper");
    let f = dir.join("upper.pcd");
    let text = "VERSION 0.7\nFIELDS X Y Z Intensity Normal_X NORMAL_Y normal_z RGB Classification\n\
                SIZE 4 4 4 4 4 4 4 4 4\nTYPE F F F F F F F U U\nCOUNT 1 1 1 1 1 1 1 1 1\n\
                WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n\
                1 2 3 7 0 0 1 16711680 2\n4 5 6 8 1 0 0 65280 5\n";
    std::fs::write(&f, text).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.cloud.len(), 2);
    let p = l.cloud.points[1].coords + l.cloud.global_shift;
    assert_eq!([p.x, p.y, p.z], [4000.0, 5000.0, 6000.0]); // metres (PCL convention) to mm
    assert_eq!(l.cloud.intensity.as_deref(), Some(&[7.0f32, 8.0][..]));
    assert_eq!(l.cloud.normals.as_ref().map(|n| n[1].x), Some(1.0));
    assert_eq!(l.cloud.colors.as_deref(), Some(&[[255u8, 0, 0], [0, 255, 0]][..]));
    assert_eq!(l.cloud.scalar("Classification"), Some(&[2.0, 5.0][..]));
    std::fs::remove_dir_all(&dir).unwrap();
}
