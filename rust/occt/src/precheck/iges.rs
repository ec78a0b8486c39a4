//! IGES: a file cut short is refused before OCCT reads what is left as a smaller model.
//!
//! Fixed-format IGES (5.3, §2.1) is a sequence of 80-column records; column 73 names the
//! section (`S`tart, `G`lobal, `D`irectory entry, `P`arameter data, `T`erminate) and columns
//! 74–80 number the records of each section from 1. The single Terminate record gives the
//! number of S, G, D and P records (fields `S0000001G0000004D0001302P0011517`). OCCT 7.6 reads a
//! file without its end as a valid model of whatever entities are complete (the first half of
//! `hammer.iges`: 23 of 45 faces), so the check is: a Terminate record exists, and each section
//! has at least the records it declares. Lenient where real files differ: blank lines, CR LF,
//! records without line breaks, longer lines, more records than declared and unreadable count
//! fields pass; compressed (`C`) and binary (`B`) IGES are left to OCCT.
//!
//! This file depends on `std` only: the fuzz targets in `rust/occt/fuzz` include it as is.
use std::fmt;

/// Column (0-based) of the section letter.
const SECTION_COLUMN: usize = 72;

/// The name of an IGES section letter.
fn section_name(letter: u8) -> &'static str {
    match letter {
        b'S' => "Start",
        b'G' => "Global",
        b'D' => "Directory Entry",
        b'P' => "Parameter Data",
        b'T' => "Terminate",
        _ => "unknown",
    }
}

/// Why an IGES file is refused before OCCT reads it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum IgesPrecheckError {
    /// No Terminate record: the file ends early.
    MissingTerminate {
        /// Section letter of the last complete record (`S`, `G`, `D` or `P`).
        last_section: char,
        /// Records of that section in the file.
        last_section_records: usize,
        /// Complete directory entries (two D records each).
        directory_entries: usize,
        /// Parameter data lines the directory entries point to (the largest pointer + line
        /// count - 1), when the directory reads.
        parameter_lines_expected: Option<u64>,
        /// Columns of a last record cut short (fewer than 73).
        cut_record_columns: Option<usize>,
    },
    /// The Terminate record declares more records of a section than the file holds.
    CountShort {
        /// The section letter.
        section: char,
        /// The count the Terminate record gives.
        declared: u64,
        /// Records of that section in the file.
        found: usize,
    },
}

impl fmt::Display for IgesPrecheckError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IgesPrecheckError::MissingTerminate {
                last_section,
                last_section_records,
                directory_entries,
                parameter_lines_expected,
                cut_record_columns,
            } => {
                write!(f, "truncated IGES: the Terminate section is missing")?;
                let name = section_name(*last_section as u8);
                match (*last_section, parameter_lines_expected) {
                    ('P', Some(p)) => write!(
                        f,
                        " (parameter data lines 1-{last_section_records} of the {p} its {directory_entries} directory entries point to)"
                    )?,
                    ('P', None) | ('D', _) => {
                        write!(f, " (the file ends in the {name} section after record {last_section_records}")?;
                        write!(f, "; {directory_entries} complete directory entries)")?
                    }
                    _ => write!(f, " (the file ends in the {name} section after record {last_section_records})")?,
                }
                if let Some(c) = cut_record_columns {
                    write!(f, "; its last record is cut at column {c} of 80")?;
                }
                Ok(())
            }
            IgesPrecheckError::CountShort { section, declared, found } => write!(
                f,
                "truncated IGES: the Terminate record declares {declared} {} records, the file has {found}",
                section_name(*section as u8)
            ),
        }
    }
}

impl std::error::Error for IgesPrecheckError {}

/// The records of `data`: its lines without `\r`, or 80-byte slices of a file without line
/// breaks. Blank lines are skipped.
fn records(data: &[u8]) -> Vec<&[u8]> {
    let has_newline = data.contains(&b'\n');
    let raw: Vec<&[u8]> = if has_newline || data.len() <= 80 {
        data.split(|&b| b == b'\n').map(|l| l.strip_suffix(b"\r").unwrap_or(l)).collect()
    } else {
        data.chunks(80).collect()
    };
    raw.into_iter().filter(|l| l.iter().any(|b| !b.is_ascii_whitespace())).collect()
}

/// An integer field of `record` (columns `from..to`, 0-based), blanks ignored.
fn field(record: &[u8], from: usize, to: usize) -> Option<u64> {
    let f = record.get(from..to.min(record.len()))?;
    let s = std::str::from_utf8(f).ok()?.trim();
    if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) || s.len() > 18 {
        return None;
    }
    s.parse().ok()
}

/// The counts a Terminate record declares: each of `S G D P` followed by its 7-digit count,
/// at columns 1, 9, 17 and 25 (0-based 0, 8, 16, 24) as written; `None` where unreadable.
fn terminate_counts(record: &[u8]) -> [(char, Option<u64>); 4] {
    let mut out = [('S', None), ('G', None), ('D', None), ('P', None)];
    for (i, (letter, count)) in out.iter_mut().enumerate() {
        if record.get(8 * i) == Some(&(*letter as u8)) {
            *count = field(record, 8 * i + 1, 8 * i + 8);
        }
    }
    out
}

/// Checks that a fixed-format IGES file is complete: it has a Terminate record, and no section
/// has fewer records than the Terminate record declares.
///
/// Data that does not look like fixed-format IGES (no `S` in column 73 of its first record)
/// passes: OCCT then refuses it with its own message. O(n), one pass over the records.
///
/// # Errors
/// [`IgesPrecheckError::MissingTerminate`] for a file that ends before its Terminate record,
/// [`IgesPrecheckError::CountShort`] for a section shorter than declared.
///
/// # Examples
/// ```
/// use asbuilt_occt::precheck::check_iges_complete;
/// let rec = |text: &str, s: char, n: u32| format!("{text:<72}{s}{n:7}\n");
/// let whole = [rec("", 'S', 1), rec("1H,,1H;;", 'G', 1), rec("S      1G      1D      0P      0", 'T', 1)].concat();
/// assert!(check_iges_complete(whole.as_bytes()).is_ok());
/// let cut = [rec("", 'S', 1), rec("1H,,1H;;", 'G', 1)].concat();
/// let e = check_iges_complete(cut.as_bytes()).unwrap_err().to_string();
/// assert!(e.starts_with("truncated IGES: the Terminate section is missing"), "{e}");
/// ```
pub fn check_iges_complete(data: &[u8]) -> Result<(), IgesPrecheckError> {
    let recs = records(data);
    let Some(first) = recs.first() else { return Ok(()) };
    if first.get(SECTION_COLUMN) != Some(&b'S') {
        return Ok(());
    }
    let (mut s, mut g, mut d, mut p) = (0usize, 0usize, 0usize, 0usize);
    let mut last = b'S';
    let mut terminate: Option<&[u8]> = None;
    let mut pending_de: Option<&[u8]> = None;
    let mut parameter_lines_expected: Option<u64> = Some(0);
    let mut cut_record_columns = None;
    for (i, rec) in recs.iter().copied().enumerate() {
        let Some(&letter) = rec.get(SECTION_COLUMN) else {
            if i + 1 == recs.len() {
                cut_record_columns = Some(rec.len());
            }
            continue;
        };
        match letter.to_ascii_uppercase() {
            b'S' => s += 1,
            b'G' => g += 1,
            b'D' => {
                d += 1;
                match pending_de.take() {
                    None => pending_de = Some(rec),
                    Some(first_half) => {
                        // DE field 2 (parameter pointer), record 1; field 14 (line count), record 2.
                        let end = field(first_half, 8, 16)
                            .zip(field(rec, 24, 32))
                            .map(|(ptr, n)| (ptr + n).saturating_sub(1));
                        parameter_lines_expected = parameter_lines_expected.zip(end).map(|(a, b)| a.max(b));
                    }
                }
            }
            b'P' => p += 1,
            b'T' => {
                terminate = Some(rec);
                last = b'T';
                continue;
            }
            _ => continue,
        }
        last = letter.to_ascii_uppercase();
    }
    let Some(t) = terminate else {
        let last_section_records = match last {
            b'S' => s,
            b'G' => g,
            b'D' => d,
            _ => p,
        };
        return Err(IgesPrecheckError::MissingTerminate {
            last_section: last as char,
            last_section_records,
            directory_entries: d / 2,
            parameter_lines_expected: parameter_lines_expected.filter(|_| d >= 2),
            cut_record_columns,
        });
    };
    for ((section, declared), found) in terminate_counts(t).into_iter().zip([s, g, d, p]) {
        if let Some(declared) = declared {
            if (found as u64) < declared {
                return Err(IgesPrecheckError::CountShort { section, declared, found });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(text: &str, s: char, n: usize) -> String {
        format!("{text:<72}{s}{n:7}\n")
    }

    /// A small file: S, G, two DE entries (P lines 1-2 and 3), P and T.
    fn file(with_t: bool, declared_p: usize) -> String {
        let mut out = rec("a start line", 'S', 1) + &rec("1H,,1H;;", 'G', 1);
        out += &rec("     116       1       0       0       0               0        00000000", 'D', 1);
        out += &rec("     116       0       0       2       0                                ", 'D', 2);
        out += &rec("     116       3       0       0       0               0        00000000", 'D', 3);
        out += &rec("     116       0       0       1       0                                ", 'D', 4);
        out += &rec("116,0.,0.,", 'P', 1);
        out += &rec("0.;", 'P', 2);
        out += &rec("116,1.,1.,1.;", 'P', 3);
        if with_t {
            out += &rec(&format!("S      1G      1D      4P{declared_p:7}"), 'T', 1);
        }
        out
    }

    #[test]
    fn complete_files_pass_in_every_layout() {
        let f = file(true, 3);
        assert_eq!(check_iges_complete(f.as_bytes()), Ok(()));
        assert_eq!(check_iges_complete(f.replace('\n', "\r\n").as_bytes()), Ok(()));
        assert_eq!(check_iges_complete(f.replace('\n', "").as_bytes()), Ok(()));
        assert_eq!(check_iges_complete((f.clone() + "\n\n  \n").as_bytes()), Ok(()));
        // More records than declared is not a truncation.
        assert_eq!(check_iges_complete(file(true, 2).as_bytes()), Ok(()));
        // Not IGES (or not fixed-format IGES): left to OCCT.
        assert_eq!(check_iges_complete(b"garbage"), Ok(()));
        assert_eq!(check_iges_complete(b""), Ok(()));
    }

    #[test]
    fn a_missing_terminate_names_what_is_missing() {
        let f = file(false, 3);
        let cut = &f[..f.len() - 81];
        let e = check_iges_complete(cut.as_bytes()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "truncated IGES: the Terminate section is missing (parameter data lines 1-2 of the 3 its 2 directory entries point to)"
        );
        let e = check_iges_complete(&f.as_bytes()[..f.len() - 30]).unwrap_err().to_string();
        assert!(
            e.ends_with(
                "lines 1-2 of the 3 its 2 directory entries point to); its last record is cut at column 51 of 80"
            ),
            "{e}"
        );
        let in_de = &f[..81 * 3];
        let e = check_iges_complete(in_de.as_bytes()).unwrap_err().to_string();
        assert_eq!(
            e,
            "truncated IGES: the Terminate section is missing (the file ends in the Directory Entry section after record 1; 0 complete directory entries)"
        );
    }

    #[test]
    fn a_section_shorter_than_declared_is_refused() {
        let e = check_iges_complete(file(true, 40).as_bytes()).unwrap_err();
        assert_eq!(e, IgesPrecheckError::CountShort { section: 'P', declared: 40, found: 3 });
        assert_eq!(
            e.to_string(),
            "truncated IGES: the Terminate record declares 40 Parameter Data records, the file has 3"
        );
    }
}
