//! Regression (found by `cargo fuzz run las`, issue 3, artifact crash-b3f171cd…): corrupt bytes
//! inside the arithmetic-coded point data of a LAZ file make `laz`'s decoder fail its
//! `debug_assert!(sym < (1 << 16))` (a decoded symbol out of range). Compressed data has no
//! checksum, so this cannot be checked before decoding; the reader catches the decoder's panic
//! and returns a parse error naming the file and the point the decoder failed on (found by
//! decoding again one point at a time; it notices the damage some points after the corrupt
//! byte). Without debug assertions (release builds) `laz` does not panic and decodes garbage
//! instead, so the error is asserted only where they are on (tests, fuzzing).
mod common;

use std::path::PathBuf;

use asbuilt_core::io::{read_cloud, ReadParams};
use common::{assert_err, tmp_dir};

/// Byte of simple.laz's first (only) chunk of compressed points that is zeroed.
const CORRUPT_BYTE: usize = 2251;

#[test]
fn corrupt_compressed_points_are_an_error_naming_the_point() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/las/simple.laz");
    let mut data = std::fs::read(src).unwrap();
    // The byte lies in the point data (u32 offset at byte 96), after the 8-byte chunk-table offset.
    let offset = u32::from_le_bytes(data[96..100].try_into().unwrap()) as usize;
    assert!(CORRUPT_BYTE > offset + 8);
    data[CORRUPT_BYTE] = 0;
    let dir = tmp_dir("corrupt_points");
    let f = dir.join("corrupt.laz");
    std::fs::write(&f, &data).unwrap();
    let r = read_cloud(&f, &ReadParams::default());
    if cfg!(debug_assertions) {
        let err = r.unwrap_err();
        assert!(err.to_string().contains("LAZ decoder failed on corrupt compressed point data"), "{err}");
        // The decoder goes on with garbage for a while before the assertion catches it.
        assert_err(&f, err, "point 672");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
