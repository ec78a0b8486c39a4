//! Regression (found by `cargo fuzz run las`, issue 3): a LAZ file whose chunk table claims
//! 2^32 − 1 chunks made the `laz` crate allocate ~37 GB up front and abort the process. Now the
//! reader checks the count against the file length first and returns a parse error naming
//! the file and the byte of the count.
use std::path::PathBuf;

use asbuilt_core::io::{read_cloud, ReadParams};

#[test]
fn huge_chunk_count_is_an_error_not_an_abort() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/las/simple.laz");
    let mut data = std::fs::read(src).unwrap();
    // Offset to point data (u32 at byte 96); the point data starts with the chunk table offset.
    let offset = u32::from_le_bytes(data[96..100].try_into().unwrap()) as usize;
    let table = i64::from_le_bytes(data[offset..offset + 8].try_into().unwrap()) as usize;
    data[table + 4..table + 8].copy_from_slice(&u32::MAX.to_le_bytes());
    let dir = std::env::temp_dir().join(format!("asbuilt_issue3_laz_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("chunks.laz");
    std::fs::write(&f, &data).unwrap();
    let err = read_cloud(&f, &ReadParams::default()).unwrap_err().to_string();
    assert!(err.contains("chunks.laz") && err.contains(&format!("byte {}", table + 4)), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
