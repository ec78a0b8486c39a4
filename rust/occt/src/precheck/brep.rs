//! BREP text: every table count is checked against the bytes that follow it.
//!
//! OCCT's reader (`BRepTools_ShapeSet`, 7.6) reads a table as `Curve2ds 92` and then loops 92
//! times whatever the stream holds. A count larger than the file (one corrupt word:
//! `Curve2ds 92000000000`, which `int` extraction saturates to 2^31 - 1) makes it loop for
//! hours on a failed stream at constant memory; an inflated `TShapes` count makes it add a shape
//! per turn. Each entry of a table is at least a few words long, and each word takes at least
//! two bytes (itself and the separator before it), so a count is possible only if
//! `count * 2 * min_words <= bytes after the count`.
//!
//! This file depends on `std` only: the fuzz targets in `rust/occt/fuzz` include it as is.
use std::fmt;

/// A table of an OCCT BREP file and the fewest words one of its entries can take.
///
/// Entries, in the order OCCT writes them (`TopTools_ShapeSet::Write`,
/// `BRepTools_ShapeSet::WriteGeometry`):
/// - `Locations`: `1` + 12 matrix values, or `2 (index power)* 0`: at least 2 words.
/// - `Curve2ds`: the shortest is a line, `1 x y dx dy`: 5 words.
/// - `Curves`: a 3D line, `1 x y z dx dy dz`: 7 words.
/// - `Polygon3D`: `nbnodes hasparams deflection` + nodes: 3 words.
/// - `PolygonOnTriangulations`: `nbnodes` + nodes + `p deflection hasparams`: 4 words.
/// - `Surfaces`: an extrusion, `type dx dy dz` + a 3D curve (7): 11 words.
/// - `Triangulations`: `nbnodes nbtriangles hasuv deflection` + data: 4 words.
/// - `TShapes`: `Ve`/`Ed`/... + flags + `*`: 3 words.
///
/// OCCT matches `Polygon3D`, `PolygonOnTriangulations` and `Triangulations` by substring
/// (`strstr`), so any word containing a table name counts as its header here too.
pub const BREP_TABLES: [(&str, usize); 8] = [
    ("PolygonOnTriangulations", 4),
    ("Triangulations", 4),
    ("Locations", 2),
    ("Curve2ds", 5),
    ("Curves", 7),
    ("Polygon3D", 3),
    ("Surfaces", 11),
    ("TShapes", 3),
];

/// The longest word OCCT reads safely where it expects a table name or a shape code: it reads
/// them into `char buffer[255]` with `>>`, which writes past the buffer on a longer word.
pub const BREP_MAX_WORD: usize = 254;

/// Why a BREP text is refused before OCCT reads it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BrepPrecheckError {
    /// A table declares more entries than the bytes after its count can hold.
    CountTooLarge {
        /// The table (`Curve2ds`, `TShapes`, ...).
        section: &'static str,
        /// The count as written (its sign and digits, at most 40 characters).
        count: String,
        /// 1-based line of the table header.
        line: usize,
        /// Bytes from the end of the count to the end of the text.
        remaining: usize,
        /// The fewest bytes one entry can take.
        min_entry_bytes: usize,
    },
    /// A word longer than [`BREP_MAX_WORD`] bytes.
    WordTooLong {
        /// 1-based line of the word.
        line: usize,
        /// Its length in bytes.
        len: usize,
    },
}

impl fmt::Display for BrepPrecheckError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BrepPrecheckError::CountTooLarge { section, count, line, remaining, min_entry_bytes } => write!(
                f,
                "corrupt BREP: table `{section}` (line {line}) declares {count} entries, but only {remaining} bytes \
                 follow and each entry takes at least {min_entry_bytes}"
            ),
            BrepPrecheckError::WordTooLong { line, len } => {
                write!(f, "corrupt BREP: a word of {len} bytes at line {line} (OCCT reads at most {BREP_MAX_WORD})")
            }
        }
    }
}

impl std::error::Error for BrepPrecheckError {}

/// C's `isspace`, which is what `operator>>` skips.
fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c)
}

/// The whitespace-separated words of `data` with their start offsets, as `operator>>` sees them.
struct Words<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Iterator for Words<'a> {
    type Item = (usize, &'a [u8]);
    fn next(&mut self) -> Option<Self::Item> {
        let d = self.data;
        while self.pos < d.len() && is_space(d[self.pos]) {
            self.pos += 1;
        }
        if self.pos >= d.len() {
            return None;
        }
        let start = self.pos;
        while self.pos < d.len() && !is_space(d[self.pos]) {
            self.pos += 1;
        }
        Some((start, &d[start..self.pos]))
    }
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.len() >= needle.len() && hay.windows(needle.len()).any(|w| w == needle)
}

/// What `int` extraction reads from the start of `word`: an optional sign and digits. Returns
/// the value (saturated at `u128::MAX`, 0 for a negative or missing number: OCCT's loops then
/// do not run) and the text read.
fn leading_count(word: &[u8]) -> (u128, &[u8]) {
    let sign = usize::from(matches!(word.first(), Some(b'+') | Some(b'-')));
    let digits = word[sign..].iter().take_while(|b| b.is_ascii_digit()).count();
    let text = &word[..sign + digits];
    if digits == 0 || word[0] == b'-' {
        return (0, text);
    }
    let value =
        word[sign..sign + digits].iter().fold(0u128, |v, &b| v.saturating_mul(10).saturating_add(u128::from(b - b'0')));
    (value, text)
}

/// Checks that no table of an OCCT BREP text declares more entries than the text can hold,
/// and that no word would overflow OCCT's word buffer.
///
/// Text that is not BREP at all passes (OCCT then refuses it with its own message). O(n) in the
/// length of `data`, no allocation beyond the error.
///
/// # Errors
/// [`BrepPrecheckError::CountTooLarge`] for the first impossible count,
/// [`BrepPrecheckError::WordTooLong`] for the first over-long word.
///
/// # Examples
/// ```
/// use asbuilt_occt::precheck::check_brep_counts;
/// let ok = b"CASCADE Topology V1, (c) Matra-Datavision\nLocations 0\nCurve2ds 1\n1 0 0 1 0\n";
/// assert!(check_brep_counts(ok).is_ok());
/// let bad = b"CASCADE Topology V1, (c) Matra-Datavision\nLocations 0\nCurve2ds 92000000000\n1 0 0 1 0\n";
/// let e = check_brep_counts(bad).unwrap_err().to_string();
/// assert!(e.contains("`Curve2ds` (line 3) declares 92000000000 entries"), "{e}");
/// ```
pub fn check_brep_counts(data: &[u8]) -> Result<(), BrepPrecheckError> {
    let mut words = Words { data, pos: 0 };
    // Lines are counted only up to the words looked at, so the whole scan stays O(n).
    let (mut line, mut line_pos) = (1usize, 0usize);
    let mut line_at = |pos: usize| {
        line += data[line_pos..pos].iter().filter(|&&b| b == b'\n').count();
        line_pos = pos;
        line
    };
    while let Some((start, word)) = words.next() {
        if word.len() > BREP_MAX_WORD {
            return Err(BrepPrecheckError::WordTooLong { line: line_at(start), len: word.len() });
        }
        if !word.iter().any(|b| b.is_ascii_alphabetic()) {
            continue;
        }
        let Some(&(section, min_words)) = BREP_TABLES.iter().find(|(name, _)| contains(word, name.as_bytes())) else {
            continue;
        };
        let Some((count_start, count_word)) = words.next() else {
            return Ok(());
        };
        let (count, text) = leading_count(count_word);
        let end = count_start + text.len();
        let remaining = data.len() - end;
        let min_entry_bytes = 2 * min_words;
        if count.saturating_mul(min_entry_bytes as u128) > remaining as u128 {
            let mut shown = String::from_utf8_lossy(&text[..text.len().min(40)]).into_owned();
            if text.len() > 40 {
                shown.push('…');
            }
            return Err(BrepPrecheckError::CountTooLarge {
                section,
                count: shown,
                line: line_at(start),
                remaining,
                min_entry_bytes,
            });
        }
        if count_word.len() > BREP_MAX_WORD {
            return Err(BrepPrecheckError::WordTooLong { line: line_at(count_start), len: count_word.len() });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "DBRep_DrawableShape\n\nCASCADE Topology V1, (c) Matra-Datavision\n";

    #[test]
    fn counts_within_the_text_pass() {
        let t = format!("{HEAD}Locations 0\nCurve2ds 2\n1 0 0 1 0\n1 0 0 0 1\nCurves 0\nPolygon3D 0\nTShapes 1\nCo\n\n1100000\n*\n\n+1 0");
        assert_eq!(check_brep_counts(t.as_bytes()), Ok(()));
        // Exactly enough bytes for the shortest entries.
        assert_eq!(check_brep_counts(b"Curve2ds 1 a b c d e"), Ok(()));
        assert!(check_brep_counts(b"Curve2ds 1 a b c d").is_err());
    }

    #[test]
    fn each_table_is_checked() {
        for (name, min_words) in BREP_TABLES {
            let t = format!("{HEAD}{name} 3\n{}", "1 ".repeat(3 * min_words - 1));
            match check_brep_counts(t.as_bytes()) {
                Err(BrepPrecheckError::CountTooLarge { section, count, line: 4, .. }) => {
                    assert_eq!((section, count.as_str()), (name, "3"))
                }
                other => panic!("{name}: {other:?}"),
            }
            let t = format!("{HEAD}{name} 3\n{}", "1 ".repeat(3 * min_words));
            assert_eq!(check_brep_counts(t.as_bytes()), Ok(()), "{name}");
        }
    }

    #[test]
    fn overflowing_signed_and_odd_counts() {
        let e = check_brep_counts(b"TShapes 99999999999999999999999999999999999999999999999 x").unwrap_err();
        assert!(e.to_string().contains("declares 9999999999999999999999999999999999999999… entries"), "{e}");
        // What `>> int` does: a negative count or no number at all runs no loop.
        assert_eq!(check_brep_counts(b"TShapes -99999999999"), Ok(()));
        assert_eq!(check_brep_counts(b"TShapes abc"), Ok(()));
        assert_eq!(check_brep_counts(b"TShapes"), Ok(()));
        assert!(check_brep_counts(b"TShapes +5000").is_err());
        assert!(check_brep_counts(b"TShapes 5000e0").is_err());
        // Substring match, as OCCT's strstr.
        assert!(check_brep_counts(b"xTriangulationsx 500").is_err());
    }

    #[test]
    fn long_words_are_refused() {
        let t = format!("{HEAD}Locations 0\n{}\n", "C".repeat(300));
        assert_eq!(check_brep_counts(t.as_bytes()), Err(BrepPrecheckError::WordTooLong { line: 5, len: 300 }));
    }
}
