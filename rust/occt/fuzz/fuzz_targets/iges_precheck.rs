//! Fuzzes `check_iges_complete`: it never panics, refuses only files without a Terminate
//! record or with a section shorter than declared, and passes every fixed-format file that has one
//! and is as long as it declares.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../../src/precheck/iges.rs"]
#[allow(dead_code)]
mod iges;

use iges::{check_iges_complete, IgesPrecheckError};

fuzz_target!(|data: &[u8]| {
    // The naive view: does any line (or 80-byte record) carry a `T` in column 73?
    let has_newline = data.contains(&b'\n');
    let mut recs: Vec<&[u8]> =
        if has_newline || data.len() <= 80 { data.split(|&b| b == b'\n').collect() } else { data.chunks(80).collect() };
    recs.retain(|l| l.iter().any(|b| !b.is_ascii_whitespace()));
    let has_t = recs.iter().any(|r| r.get(72).map(u8::to_ascii_uppercase) == Some(b'T'));
    match check_iges_complete(data) {
        Ok(()) => {}
        Err(e) => {
            assert!(e.to_string().starts_with("truncated IGES: "));
            match e {
                IgesPrecheckError::MissingTerminate { directory_entries, .. } => {
                    assert!(!has_t, "a Terminate record is there");
                    assert!(directory_entries <= recs.len() / 2);
                }
                IgesPrecheckError::CountShort { declared, found, .. } => {
                    assert!(has_t && (found as u64) < declared);
                }
            }
        }
    }
});
