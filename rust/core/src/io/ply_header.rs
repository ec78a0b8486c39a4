//! PLY header: scalar types, elements, properties, and the checks made before any data is read.
use super::source::Source;
use crate::Result;

/// A PLY scalar type (`char`..`double`, or the `int8`..`float64` aliases).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ScalarType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl ScalarType {
    pub fn parse(s: &str) -> Option<ScalarType> {
        Some(match s {
            "char" | "int8" => ScalarType::I8,
            "uchar" | "uint8" => ScalarType::U8,
            "short" | "int16" => ScalarType::I16,
            "ushort" | "uint16" => ScalarType::U16,
            "int" | "int32" => ScalarType::I32,
            "uint" | "uint32" => ScalarType::U32,
            "float" | "float32" => ScalarType::F32,
            "double" | "float64" => ScalarType::F64,
            _ => return None,
        })
    }

    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            ScalarType::I8 | ScalarType::U8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::F64 => 8,
        }
    }

    pub fn is_float(self) -> bool {
        matches!(self, ScalarType::F32 | ScalarType::F64)
    }

    /// Decodes one value from the first `size()` bytes of `b` (caller guarantees the length).
    #[inline(always)]
    pub fn get<const BE: bool>(self, b: &[u8]) -> f64 {
        macro_rules! rd {
            ($t:ty, $n:literal) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if BE { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as f64
            }};
        }
        match self {
            ScalarType::I8 => b[0] as i8 as f64,
            ScalarType::U8 => b[0] as f64,
            ScalarType::I16 => rd!(i16, 2),
            ScalarType::U16 => rd!(u16, 2),
            ScalarType::I32 => rd!(i32, 4),
            ScalarType::U32 => rd!(u32, 4),
            ScalarType::F32 => rd!(f32, 4),
            ScalarType::F64 => rd!(f64, 8),
        }
    }
}

/// Data encoding of the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

/// A property: one scalar or a counted list.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Kind {
    Scalar(ScalarType),
    List { count: ScalarType, item: ScalarType },
}

/// One `property` line.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Property {
    pub name: String,
    pub kind: Kind,
}

/// One `element` line and its properties.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Element {
    pub name: String,
    pub count: u64,
    pub props: Vec<Property>,
    /// Header line of the `element` statement.
    pub line: u64,
}

impl Element {
    /// Record size in bytes when no property is a list.
    pub fn fixed_size(&self) -> Option<usize> {
        self.props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(t) => Some(t.size()),
                Kind::List { .. } => None,
            })
            .sum()
    }

    /// Smallest possible size of one record in the given encoding (lists empty).
    pub fn min_record_size(&self, enc: Encoding) -> u64 {
        match enc {
            // Each value is at least one character plus one separator or line end.
            Encoding::Ascii => (2 * self.props.len() as u64).max(1),
            _ => self
                .props
                .iter()
                .map(|p| match p.kind {
                    Kind::Scalar(t) => t.size() as u64,
                    Kind::List { count, .. } => count.size() as u64,
                })
                .sum(),
        }
    }
}

/// A parsed header.
#[derive(Debug, Clone)]
pub(crate) struct Header {
    pub encoding: Encoding,
    pub elements: Vec<Element>,
    /// Byte offset where the body starts.
    pub body_start: u64,
    /// Header lines (the body's first text line is `lines + 1`).
    pub lines: u64,
    /// `comment` lines: (line number, text after `comment `).
    pub comments: Vec<(u64, String)>,
}

/// Parses the header; `src` is left at the first body byte.
pub(crate) fn parse_header(src: &mut Source) -> Result<Header> {
    let head = src.fill(64)?;
    if head.is_empty() {
        return Err(src.err_at_byte(0, "empty file"));
    }
    if !is_magic(head) {
        return Err(src.err_at_byte(0, "not a PLY file: it must start with a line `ply`"));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut comments = Vec::new();
    loop {
        let (n, text) = match src.line()? {
            Some(l) => (l.no, std::str::from_utf8(l.text).map(str::to_owned)),
            None => {
                let n = src.line_no;
                return Err(src.err_at_line(n, "file ends inside the header (no `end_header`)"));
            }
        };
        let Ok(text) = text else {
            return Err(src.err_at_line(n, "header line is not text"));
        };
        let words: Vec<&str> = text.split_ascii_whitespace().collect();
        match words.as_slice() {
            ["ply"] if n == 1 => {}
            ["end_header"] => break,
            [] => {}
            ["comment", ..] => comments.push((n, text.trim_start()["comment".len()..].trim().to_owned())),
            ["obj_info", ..] => {}
            ["format", enc, _version] => {
                if encoding.is_some() {
                    return Err(src.err_at_line(n, "second `format` line"));
                }
                encoding = Some(match *enc {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLe,
                    "binary_big_endian" => Encoding::BinaryBe,
                    other => return Err(src.err_at_line(n, format!("unknown format `{other}`"))),
                });
            }
            ["element", name, count] => {
                let count: u64 = count
                    .parse()
                    .map_err(|_| src.err_at_line(n, format!("element count `{count}` is not a number")))?;
                if elements.iter().any(|e| e.name == *name) {
                    return Err(src.err_at_line(n, format!("second element `{name}`")));
                }
                elements.push(Element { name: name.to_string(), count, props: Vec::new(), line: n });
            }
            ["property", "list", count, item, name] => {
                let (Some(c), Some(i)) = (ScalarType::parse(count), ScalarType::parse(item)) else {
                    return Err(src.err_at_line(n, format!("unknown type in `{text}`")));
                };
                if c.is_float() {
                    return Err(src.err_at_line(n, format!("list count type `{count}` must be an integer type")));
                }
                add_property(src, &mut elements, n, name, Kind::List { count: c, item: i })?;
            }
            ["property", ty, name] => {
                let Some(t) = ScalarType::parse(ty) else {
                    return Err(src.err_at_line(n, format!("unknown property type `{ty}`")));
                };
                add_property(src, &mut elements, n, name, Kind::Scalar(t))?;
            }
            _ => {
                let shown: String = text.chars().take(60).collect();
                return Err(src.err_at_line(n, format!("unrecognised header line `{shown}`")));
            }
        }
    }
    let lines = src.line_no;
    let Some(encoding) = encoding else {
        return Err(src.err_at_line(lines, "header has no `format` line"));
    };
    Ok(Header { encoding, elements, body_start: src.pos(), lines, comments })
}

/// Whether `head` starts with the magic line `ply`, which may end in spaces, tabs or `\r`
/// (PDAL's `simple_text.ply` has `ply `, and PDAL and plyfile read it).
pub(crate) fn is_magic(head: &[u8]) -> bool {
    let Some(rest) = head.strip_prefix(b"ply") else {
        return false;
    };
    match rest.iter().position(|&b| b == b'\n') {
        Some(k) => rest[..k].iter().all(|&b| matches!(b, b' ' | b'\t' | b'\r')),
        None => false,
    }
}

fn add_property(src: &Source, elements: &mut [Element], n: u64, name: &str, kind: Kind) -> Result<()> {
    let Some(e) = elements.last_mut() else {
        return Err(src.err_at_line(n, "`property` before any `element`"));
    };
    if e.props.iter().any(|p| p.name == name) {
        return Err(src.err_at_line(n, format!("second property `{name}` in element `{}`", e.name)));
    }
    e.props.push(Property { name: name.to_string(), kind });
    Ok(())
}
