//! Fuzzes `check_brep_counts`: it never panics, and what it reports is consistent with the
//! bytes it was given (a count it calls too large is too large for the bytes after it).
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../../src/precheck/brep.rs"]
#[allow(dead_code)]
mod brep;

use brep::{check_brep_counts, BrepPrecheckError, BREP_MAX_WORD, BREP_TABLES};

fuzz_target!(|data: &[u8]| {
    let lines = data.iter().filter(|&&b| b == b'\n').count() + 1;
    match check_brep_counts(data) {
        Ok(()) => {}
        Err(e) => {
            assert!(!e.to_string().is_empty());
            match e {
                BrepPrecheckError::CountTooLarge { section, count, line, remaining, min_entry_bytes } => {
                    assert!(BREP_TABLES.iter().any(|&(name, w)| name == section && 2 * w == min_entry_bytes));
                    assert!(remaining < data.len() && (1..=lines).contains(&line));
                    // The count really is too large: at least one entry more than fits.
                    let digits: String = count.chars().filter(|c| c.is_ascii_digit()).collect();
                    if digits.len() < 30 {
                        let n: u128 = digits.parse().unwrap();
                        assert!(
                            n * min_entry_bytes as u128 > remaining as u128,
                            "{n} x {min_entry_bytes} <= {remaining}"
                        );
                    }
                }
                BrepPrecheckError::EntryTooLarge { section, line, remaining, needed, .. } => {
                    assert!(BREP_TABLES.iter().any(|&(name, _)| name == section));
                    assert!(needed > remaining as u128 && remaining < data.len() && (1..=lines).contains(&line));
                }
                BrepPrecheckError::TableCut { section, line, entry, entries, found } => {
                    assert!(["Polygon3D", "PolygonOnTriangulations", "Triangulations"].contains(&section));
                    assert!((1..=entries).contains(&entry) && (1..=lines).contains(&line));
                    if let Some((word, at)) = found {
                        assert!(!word.is_empty() && (line..=lines).contains(&at));
                    }
                }
                BrepPrecheckError::WordTooLong { line, len } => {
                    assert!(len > BREP_MAX_WORD && len <= data.len() && (1..=lines).contains(&line));
                }
            }
        }
    }
});
