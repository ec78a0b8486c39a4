//! BREP text: every table count is checked against the bytes that follow it.
//!
//! OCCT's reader (`BRepTools_ShapeSet`, 7.6) reads a table as `Curve2ds 92` and then loops 92
//! times whatever the stream holds. A count larger than the file (one corrupt word:
//! `Curve2ds 92000000000`, which `int` extraction saturates to 2^31 - 1) makes it loop on a
//! failed stream at constant memory: 10^7 missing entries took 1.0 s here, so 2^31 take minutes
//! per table, and every command seemed to hang. Each entry of a table is at least a few words long, and each word takes at least
//! two bytes (itself and the separator before it), so a count is possible only if
//! `count * 2 * min_words <= bytes after the count`.
//!
//! The polygon and triangulation tables are walked entry by entry: OCCT allocates each entry's
//! nodes and triangles before reading them (`Triangulations 1` / `2000000000 1 0 0.1` took
//! 47 s and 7.8 GB under an 8 GB cap before `bad_alloc`), and where the stream fails inside such a
//! table every later entry reuses the last counts. Curves and surfaces (B-spline pole counts)
//! are not walked: their layout depends on each geometry type.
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
    /// A polygon or triangulation entry declares more nodes or triangles than the bytes after
    /// it can hold (each takes at least one word of two bytes per value).
    EntryTooLarge {
        /// The table (`Polygon3D`, `PolygonOnTriangulations` or `Triangulations`).
        section: &'static str,
        /// 1-based line of the table header.
        line: usize,
        /// 1-based entry.
        entry: u128,
        /// What the entry declares (`2000000000 nodes and 1 triangles`).
        declared: String,
        /// Bytes after the entry's header.
        remaining: usize,
        /// The fewest bytes what it declares takes.
        needed: u128,
    },
    /// A polygon or triangulation table ends, or holds something other than a count where
    /// OCCT reads one, before its last entry: OCCT's stream would fail there and every later
    /// entry reuse the counts of the last one read.
    TableCut {
        /// The table.
        section: &'static str,
        /// 1-based line of the table header.
        line: usize,
        /// 1-based entry being read.
        entry: u128,
        /// Entries the table declares.
        entries: u128,
        /// The offending word (at most 40 bytes) and its line; `None` at the end of the text.
        found: Option<(String, usize)>,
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
            BrepPrecheckError::EntryTooLarge { section, line, entry, declared, remaining, needed } => write!(
                f,
                "corrupt BREP: entry {entry} of table `{section}` (line {line}) declares {declared}, but only \
                 {remaining} bytes follow and they take at least {needed}"
            ),
            BrepPrecheckError::TableCut { section, line, entry, entries, found } => {
                write!(f, "corrupt BREP: table `{section}` (line {line}) is cut in entry {entry} of {entries}: ")?;
                match found {
                    Some((word, at)) => write!(f, "`{word}` at line {at} where a count or flag is expected"),
                    None => write!(f, "the text ends"),
                }
            }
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

/// 1-based line of byte `pos`. O(pos): used only to report an error.
fn line_of(data: &[u8], pos: usize) -> usize {
    1 + data[..pos.min(data.len())].iter().filter(|&&b| b == b'\n').count()
}

/// A table whose entries are described by their counts alone, walked entry by entry.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Walk {
    /// `Polygon3D`: `nbnodes hasparams deflection`, 3 x nbnodes coordinates, nbnodes parameters.
    Polygon3D,
    /// `PolygonOnTriangulations`: `nbnodes`, nbnodes indices, `p deflection hasparams`,
    /// nbnodes parameters.
    PolygonOnTriangulation,
    /// `Triangulations`: `nbnodes nbtriangles hasuv [hasnormals (V3)] deflection`, 3 x nbnodes
    /// coordinates, 2 x nbnodes uv, 3 x nbtriangles indices, 3 x nbnodes normals.
    Triangulation,
}

/// Reads the words of table entries, checking each count against the bytes left.
struct Walker<'a, 'w> {
    words: &'w mut Words<'a>,
    section: &'static str,
    header: usize,
    entries: u128,
    entry: u128,
}

impl<'a> Walker<'a, '_> {
    fn data(&self) -> &'a [u8] {
        self.words.data
    }

    fn cut(&self, at: usize, found: Option<&[u8]>) -> BrepPrecheckError {
        let data = self.data();
        BrepPrecheckError::TableCut {
            section: self.section,
            line: line_of(data, self.header),
            entry: self.entry,
            entries: self.entries,
            found: found.map(|w| (String::from_utf8_lossy(&w[..w.len().min(40)]).into_owned(), line_of(data, at))),
        }
    }

    /// The next word, which must exist (else the table is cut) and not be too long.
    fn word(&mut self) -> Result<(usize, &'a [u8]), BrepPrecheckError> {
        let data = self.data();
        let (at, w) = self.words.next().ok_or_else(|| self.cut(data.len(), None))?;
        if w.len() > BREP_MAX_WORD {
            return Err(BrepPrecheckError::WordTooLong { line: line_of(data, at), len: w.len() });
        }
        Ok((at, w))
    }

    /// The next word as a count (digits only, as OCCT writes them): anything else would fail
    /// OCCT's stream here, and every entry after it would reuse this entry's counts.
    fn count(&mut self) -> Result<u128, BrepPrecheckError> {
        let (at, w) = self.word()?;
        let (value, text) = leading_count(w);
        if text.len() != w.len() || w[0] == b'-' {
            return Err(self.cut(at, Some(w)));
        }
        Ok(value)
    }

    /// `0` or `1`: what `>> bool` reads (OCCT reads its flags as int or bool).
    fn flag(&mut self) -> Result<bool, BrepPrecheckError> {
        let (at, w) = self.word()?;
        match w {
            b"0" => Ok(false),
            b"1" => Ok(true),
            _ => Err(self.cut(at, Some(w))),
        }
    }

    fn skip(&mut self, n: u128) -> Result<(), BrepPrecheckError> {
        for _ in 0..n {
            self.word()?;
        }
        Ok(())
    }

    /// Checks that `words` more words fit the bytes left, then skips them.
    fn body(&mut self, words: u128, declared: String) -> Result<(), BrepPrecheckError> {
        let remaining = self.data().len() - self.words.pos;
        if words.saturating_mul(2) > remaining as u128 {
            return Err(BrepPrecheckError::EntryTooLarge {
                section: self.section,
                line: line_of(self.data(), self.header),
                entry: self.entry,
                declared,
                remaining,
                needed: words.saturating_mul(2),
            });
        }
        self.skip(words)
    }

    fn walk(&mut self, kind: Walk, v3: bool) -> Result<(), BrepPrecheckError> {
        while self.entry < self.entries {
            self.entry += 1;
            match kind {
                Walk::Polygon3D => {
                    let nodes = self.count()?;
                    let params = self.count()? != 0;
                    self.skip(1)?;
                    let per_node = if params { 4 } else { 3 };
                    self.body(nodes.saturating_mul(per_node), format!("{nodes} nodes"))?;
                }
                Walk::PolygonOnTriangulation => {
                    let nodes = self.count()?;
                    self.body(nodes, format!("{nodes} nodes"))?;
                    self.skip(2)?;
                    if self.count()? != 0 {
                        self.body(nodes, format!("{nodes} parameters"))?;
                    }
                }
                Walk::Triangulation => {
                    let nodes = self.count()?;
                    let triangles = self.count()?;
                    let uv = self.flag()?;
                    let normals = v3 && self.flag()?;
                    self.skip(1)?;
                    let per_node = 3 + if uv { 2 } else { 0 } + if normals { 3 } else { 0 };
                    let words = nodes.saturating_mul(per_node).saturating_add(triangles.saturating_mul(3));
                    self.body(words, format!("{nodes} nodes and {triangles} triangles"))?;
                }
            }
        }
        Ok(())
    }
}

/// Checks that no table of an OCCT BREP text declares more entries than the text can hold,
/// that the entries of the polygon and triangulation tables hold the nodes and triangles
/// they declare (OCCT allocates them up front: 2e9 nodes took 47 s and 7.8 GB before failing),
/// and that no word would overflow OCCT's word buffer.
///
/// Text that is not BREP at all passes (OCCT then refuses it with its own message). O(n) in the
/// length of `data`, no allocation beyond the error.
///
/// # Errors
/// [`BrepPrecheckError::CountTooLarge`] for the first impossible table count,
/// [`BrepPrecheckError::EntryTooLarge`] and [`BrepPrecheckError::TableCut`] for a polygon or
/// triangulation entry that declares more than follows or is cut short,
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
    // The version decides whether triangulations carry a normals flag (V3 and later).
    let mut v3 = false;
    let mut after_topology = false;
    while let Some((start, word)) = words.next() {
        if word.len() > BREP_MAX_WORD {
            return Err(BrepPrecheckError::WordTooLong { line: line_of(data, start), len: word.len() });
        }
        if after_topology {
            v3 = word.len() >= 2 && word[0] == b'V' && word[1].is_ascii_digit() && word[1] >= b'3';
        }
        after_topology = word == b"Topology";
        if !word.iter().any(|b| b.is_ascii_alphabetic()) {
            continue;
        }
        let Some(&(section, min_words)) = BREP_TABLES.iter().find(|(name, _)| contains(word, name.as_bytes())) else {
            continue;
        };
        let Some((count_start, count_word)) = words.next() else {
            return Ok(());
        };
        if count_word.len() > BREP_MAX_WORD {
            return Err(BrepPrecheckError::WordTooLong { line: line_of(data, count_start), len: count_word.len() });
        }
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
                line: line_of(data, start),
                remaining,
                min_entry_bytes,
            });
        }
        let kind = match section {
            "Polygon3D" => Walk::Polygon3D,
            "PolygonOnTriangulations" => Walk::PolygonOnTriangulation,
            "Triangulations" => Walk::Triangulation,
            _ => continue,
        };
        // A count OCCT reads only in part (`5x`) leaves the stream where this walk cannot follow.
        if text.len() == count_word.len() && count > 0 {
            Walker { words: &mut words, section, header: start, entries: count, entry: 0 }.walk(kind, v3)?;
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

    /// The shortest entry of each table, as OCCT would read it.
    fn shortest_entry(name: &str, min_words: usize) -> String {
        match name {
            "Polygon3D" => "0 0 0.1\n".into(),
            "PolygonOnTriangulations" => "0 p 0.1 0\n".into(),
            "Triangulations" => "0 0 0 0.1\n".into(),
            _ => "1 ".repeat(min_words),
        }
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
            let t = format!("{HEAD}{name} 3\n{}", shortest_entry(name, min_words).repeat(3));
            assert_eq!(check_brep_counts(t.as_bytes()), Ok(()), "{name}");
        }
    }

    #[test]
    fn polygon_and_triangulation_entries_are_walked() {
        // V1: no normals flag. Two triangles on four nodes with uv, then a polygon on it.
        let tri = "4 2 1 0.1\n0 0 0 1 0 0 1 1 0 0 1 0\n0 0 1 0 1 1 0 1\n1 2 3 1 3 4\n";
        let t = format!("{HEAD}PolygonOnTriangulations 1\n2 1 2 p 0.1 1 0 1\nTriangulations 1\n{tri}TShapes 0\n");
        assert_eq!(check_brep_counts(t.as_bytes()), Ok(()));
        // V3: the normals flag, and 3 normal values per node.
        let v3 = t.replace("V1, (c) Matra-Datavision", "V3, (c) Open Cascade").replace("4 2 1 0.1", "4 2 1 1 0.1");
        let normals = "0 0 1 ".repeat(4);
        let v3 = v3.replace("1 2 3 1 3 4\n", &format!("1 2 3 1 3 4\n{normals}\n"));
        assert_eq!(check_brep_counts(v3.as_bytes()), Ok(()));
        // What cost 47 s and 7.8 GB in OCCT: two billion nodes in a 200-byte table.
        let big = t.replace("4 2 1 0.1", "2000000000 1 0 0.1");
        let e = check_brep_counts(big.as_bytes()).unwrap_err();
        assert!(matches!(e, BrepPrecheckError::EntryTooLarge { section: "Triangulations", entry: 1, .. }), "{e:?}");
        assert!(e.to_string().contains("declares 2000000000 nodes and 1 triangles"), "{e}");
        let e = check_brep_counts(b"Polygon3D 1\n900 1 0.1\n0 0 0\n").unwrap_err().to_string();
        assert!(e.contains("entry 1 of table `Polygon3D` (line 1) declares 900 nodes"), "{e}");
        // Cut short, or junk where a count is: OCCT's stream would fail and later entries
        // reuse the last counts.
        let e = check_brep_counts(b"Polygon3D 2\n1 0 0.1 0 0 0\n").unwrap_err().to_string();
        assert!(e.ends_with("is cut in entry 2 of 2: the text ends"), "{e}");
        let e = check_brep_counts(b"Triangulations 2\n0 0 0 0.1\nx 0 0 0.1\n").unwrap_err().to_string();
        assert!(e.ends_with("entry 2 of 2: `x` at line 3 where a count or flag is expected"), "{e}");
        assert!(check_brep_counts(b"Triangulations 1\n0 0 2 0.1\n").is_err());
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
