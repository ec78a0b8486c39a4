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
//! The tables whose entries carry counts of their own are walked entry by entry: OCCT allocates
//! an entry's nodes, triangles, poles and knots before reading them and fills them from a
//! failed stream (under an 8 GB cap: a polygon on triangulation of 2e9 nodes took 47 s and
//! 7.8 GB before `bad_alloc`, a B-spline curve of 2e8 poles 13.4 s and 4.7 GB). Polygons and triangulations are walked strictly
//! (a table cut short is refused: where OCCT's stream fails there, every later entry reuses the
//! last counts); curves and surfaces leniently (the walk of a table stops, and the text passes,
//! where the words do not follow the layout of `GeomTools_Curve2dSet`, `GeomTools_CurveSet`
//! and `GeomTools_SurfaceSet`).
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
    /// An entry declares more nodes, triangles, poles or knots than the bytes after it can
    /// hold (each value takes at least one word of two bytes).
    EntryTooLarge {
        /// The table (`Polygon3D`, `PolygonOnTriangulations`, `Triangulations`, `Curve2ds`,
        /// `Curves` or `Surfaces`).
        section: &'static str,
        /// 1-based line of the table header.
        line: usize,
        /// 1-based entry.
        entry: u128,
        /// What the entry declares (`2000000000 nodes and 1 triangles`, `47 poles and 45 knots`).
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
    /// `Curve2ds` (2) or `Curves` (3): geometry entries, walked by [`Walker::curve`].
    Curves(u128),
    /// `Surfaces`: walked by [`Walker::surface`].
    Surfaces,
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

    /// Refuses an entry whose `words` more words (2 bytes each at least) cannot fit the bytes left.
    fn fits(&self, words: u128, declared: String) -> Result<(), BrepPrecheckError> {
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
        Ok(())
    }

    /// Checks that `words` more words fit the bytes left, then skips them.
    fn body(&mut self, words: u128, declared: String) -> Result<(), BrepPrecheckError> {
        self.fits(words, declared)?;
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
                Walk::Curves(dim) => {
                    if !self.curve(dim, 0)? {
                        return Ok(());
                    }
                }
                Walk::Surfaces => {
                    if !self.surface(0)? {
                        return Ok(());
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

/// The geometry tables (`GeomTools_Curve2dSet`, `GeomTools_CurveSet`, `GeomTools_SurfaceSet`),
/// whose entries start with a type code. Where the words do not follow the layout expected
/// (`Ok(false)`), the walk of the table stops and the text passes: only a count that cannot
/// fit is refused, so a layout this walk does not know can never refuse a file.
impl Walker<'_, '_> {
    /// The next word as a whole non-negative integer; `None` if it is not one or the text ends.
    fn int(&mut self) -> Result<Option<u128>, BrepPrecheckError> {
        let data = self.data();
        let Some((at, w)) = self.words.next() else { return Ok(None) };
        if w.len() > BREP_MAX_WORD {
            return Err(BrepPrecheckError::WordTooLong { line: line_of(data, at), len: w.len() });
        }
        let (value, text) = leading_count(w);
        Ok((!text.is_empty() && text.len() == w.len() && w[0] != b'-').then_some(value))
    }

    /// Skips `n` words; `false` at the end of the text.
    fn skip_soft(&mut self, n: u128) -> bool {
        (0..n).all(|_| self.words.next().is_some())
    }

    /// Poles (`dim` values, plus a weight when rational) and knots (value, multiplicity),
    /// checked against the bytes left before they are skipped.
    fn poles(&mut self, poles: u128, per_pole: u128, knots: u128, declared: String) -> Result<bool, BrepPrecheckError> {
        let words = poles.saturating_mul(per_pole).saturating_add(knots.saturating_mul(2));
        self.fits(words, declared)?;
        Ok(self.skip_soft(words))
    }

    /// One curve of dimension `dim` (2 or 3). Types as `GeomTools_Curve(2d)Set` writes them:
    /// 1 line, 2 circle, 3 ellipse, 4 parabola, 5 hyperbola, 6 Bezier, 7 B-spline, 8 trimmed,
    /// 9 offset.
    fn curve(&mut self, dim: u128, depth: u32) -> Result<bool, BrepPrecheckError> {
        let Some(kind) = self.int()? else { return Ok(false) };
        // Values after the code: location, axes (dim - 1 directions in 2D, 3 in 3D), radii.
        let axes = if dim == 3 { 3 * 3 } else { 2 * 2 };
        let fixed = match kind {
            1 => 2 * dim,
            2 | 4 => dim + axes + 1,
            3 | 5 => dim + axes + 2,
            6 => {
                let (Some(rational), Some(degree)) = (self.int()?, self.int()?) else { return Ok(false) };
                let poles = degree.saturating_add(1);
                return self.poles(poles, dim + u128::from(rational != 0), 0, format!("{poles} poles"));
            }
            7 => {
                let mut v = [0u128; 5];
                for x in &mut v {
                    let Some(n) = self.int()? else { return Ok(false) };
                    *x = n;
                }
                let [rational, _periodic, _degree, poles, knots] = v;
                let per_pole = dim + u128::from(rational != 0);
                return self.poles(poles, per_pole, knots, format!("{poles} poles and {knots} knots"));
            }
            8 if depth < 32 => return Ok(self.skip_soft(2) && self.curve(dim, depth + 1)?),
            9 if depth < 32 => {
                let skip = if dim == 3 { 4 } else { 1 };
                return Ok(self.skip_soft(skip) && self.curve(dim, depth + 1)?);
            }
            _ => return Ok(false),
        };
        Ok(self.skip_soft(fixed))
    }

    /// One surface. Types as `GeomTools_SurfaceSet` writes them: 1 plane, 2 cylinder, 3 cone,
    /// 4 sphere, 5 torus, 6 linear extrusion, 7 revolution, 8 Bezier, 9 B-spline,
    /// 10 rectangular trimmed, 11 offset.
    fn surface(&mut self, depth: u32) -> Result<bool, BrepPrecheckError> {
        let Some(kind) = self.int()? else { return Ok(false) };
        let fixed = match kind {
            1 => 12,
            2 | 4 => 13,
            3 | 5 => 14,
            6 => return Ok(self.skip_soft(3) && self.curve(3, depth + 1)?),
            7 => return Ok(self.skip_soft(6) && self.curve(3, depth + 1)?),
            8 => {
                let mut v = [0u128; 4];
                for x in &mut v {
                    let Some(n) = self.int()? else { return Ok(false) };
                    *x = n;
                }
                let [ur, vr, ud, vd] = v;
                let poles = ud.saturating_add(1).saturating_mul(vd.saturating_add(1));
                let per_pole = 3 + u128::from(ur != 0 || vr != 0);
                return self.poles(poles, per_pole, 0, format!("{poles} poles"));
            }
            9 => {
                let mut v = [0u128; 10];
                for x in &mut v {
                    let Some(n) = self.int()? else { return Ok(false) };
                    *x = n;
                }
                let [ur, vr, _up, _vp, _ud, _vd, nu, nv, ku, kv] = v;
                let per_pole = 3 + u128::from(ur != 0 || vr != 0);
                let declared = format!("{nu} x {nv} poles and {ku} + {kv} knots");
                return self.poles(nu.saturating_mul(nv), per_pole, ku.saturating_add(kv), declared);
            }
            10 if depth < 32 => return Ok(self.skip_soft(4) && self.surface(depth + 1)?),
            11 if depth < 32 => return Ok(self.skip_soft(1) && self.surface(depth + 1)?),
            _ => return Ok(false),
        };
        Ok(self.skip_soft(fixed))
    }
}

/// Checks that no table of an OCCT BREP text declares more entries than the text can hold,
/// that no polygon, triangulation, Bezier or B-spline entry declares more nodes, triangles,
/// poles or knots than follow it (OCCT allocates them up front: 2e9 polygon nodes took 47 s and
/// 7.8 GB before failing), and that no word would overflow OCCT's word buffer.
///
/// Text that is not BREP at all passes (OCCT then refuses it with its own message). O(n) in the
/// length of `data`, no allocation beyond the error.
///
/// # Errors
/// [`BrepPrecheckError::CountTooLarge`] for the first impossible table count,
/// [`BrepPrecheckError::EntryTooLarge`] for an entry that declares more than follows it,
/// [`BrepPrecheckError::TableCut`] for a polygon or triangulation table cut short,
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
            "Curve2ds" => Walk::Curves(2),
            "Curves" => Walk::Curves(3),
            "Surfaces" => Walk::Surfaces,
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
        // Two billion nodes in a 200-byte table (a 48 GB allocation in OCCT).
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
    fn bezier_and_b_spline_entries_are_walked() {
        // A line, a trimmed rational B-spline (3 poles + weights, 2 knots), a Bezier; a plane,
        // an extrusion of a line, a B-spline surface (2 x 2 poles, 2 + 2 knots).
        let curves = "Curves 3\n1 0 0 0 1 0 0\n8 0 1\n7 1 0 2 3 2 0 0 0 1 1 0 0 1 2 0 0 1 0 3 1 3\n6 0 1 0 0 0 1 1 1\n";
        let surfaces = "Surfaces 3\n1 0 0 0 0 0 1 1 0 0 0 1 0\n6 0 0 1 1 0 0 0 1 0 0\n\
                        9 0 0 0 0 1 1 2 2 2 2 0 0 0 1 0 0 0 1 0 1 1 0 0 2 1 2 0 2 1 2\nTriangulations 0\n";
        let t = format!("{HEAD}Locations 0\nCurve2ds 1\n7 0 0 1 2 2 0 0 1 1 0 2 1 2\n{curves}{surfaces}");
        assert_eq!(check_brep_counts(t.as_bytes()), Ok(()));
        for (from, to, section, what) in [
            ("7 1 0 2 3 2", "7 1 0 2 3000 2", "Curves", "3000 poles and 2 knots"),
            ("6 0 1 0", "6 0 900 0", "Curves", "901 poles"),
            ("7 0 0 1 2 2", "7 0 0 1 2 2000", "Curve2ds", "2 poles and 2000 knots"),
            ("9 0 0 0 0 1 1 2 2", "9 0 0 0 0 1 1 200 2", "Surfaces", "200 x 2 poles and 2 + 2 knots"),
        ] {
            let e = check_brep_counts(t.replacen(from, to, 1).as_bytes()).unwrap_err();
            assert!(
                matches!(&e, BrepPrecheckError::EntryTooLarge { section: s, entry: 1.., .. } if *s == section),
                "{e:?}"
            );
            assert!(e.to_string().contains(&format!("declares {what}")), "{e}");
        }
        // A layout the walk does not know stops the walk; it never refuses.
        assert_eq!(check_brep_counts(t.replacen("6 0 1 0", "12 0 1 0", 1).as_bytes()), Ok(()));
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
