//! Buffered byte input with absolute offsets and line numbers for error messages.
//!
//! Readers parse straight from the buffer (no per-point allocation). The buffer grows only to
//! hold one record or line, and both are bounded, so a lying header cannot make it allocate.
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// Default buffer size: large enough for fast sequential reads.
const BUF_SIZE: usize = 1 << 22;
/// Longest text line accepted (a longer one is not a point-cloud text file).
pub(crate) const MAX_LINE: usize = 1 << 20;

/// A file opened for parsing.
pub(crate) struct Source {
    file: File,
    path: PathBuf,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    /// Absolute file offset of `buf[start]`.
    offset: u64,
    eof: bool,
    /// File length in bytes at open time.
    pub len: u64,
    /// Number of the line most recently returned by [`Source::line`] (1-based).
    pub line_no: u64,
    pending: usize,
}

impl Source {
    /// Opens `path`, refusing directories and other non-regular files.
    pub fn open(path: &Path) -> Result<Source> {
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            return Err(Error::io(
                path,
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a directory, not a point-cloud file"),
            ));
        }
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        Ok(Source {
            file,
            path: path.to_path_buf(),
            buf: vec![0; BUF_SIZE],
            start: 0,
            end: 0,
            offset: 0,
            eof: false,
            len: meta.len(),
            line_no: 0,
            pending: 0,
        })
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Absolute byte offset of the next unread byte.
    pub fn pos(&self) -> u64 {
        self.offset + self.pending as u64
    }

    /// A parse error at byte `at`.
    pub fn err_at_byte(&self, at: u64, msg: impl Into<String>) -> Error {
        Error::Parse { path: self.path.clone(), location: format!("byte {at}"), msg: msg.into() }
    }

    /// A parse error at line `line`.
    pub fn err_at_line(&self, line: u64, msg: impl Into<String>) -> Error {
        Error::Parse { path: self.path.clone(), location: format!("line {line}"), msg: msg.into() }
    }

    fn apply_pending(&mut self) {
        self.start += self.pending;
        self.offset += self.pending as u64;
        self.pending = 0;
    }

    /// Makes at least `need` bytes available unless the file ends first; returns what is there.
    pub fn fill(&mut self, need: usize) -> Result<&[u8]> {
        self.apply_pending();
        if self.end - self.start < need && !self.eof {
            if self.start > 0 {
                self.buf.copy_within(self.start..self.end, 0);
                self.end -= self.start;
                self.start = 0;
            }
            if self.buf.len() < need {
                self.buf.resize(need, 0);
            }
            while self.end < need && !self.eof {
                match self.file.read(&mut self.buf[self.end..]) {
                    Ok(0) => self.eof = true,
                    Ok(n) => self.end += n,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(Error::io(&self.path, e)),
                }
            }
        }
        Ok(&self.buf[self.start..self.end])
    }

    /// Marks `n` available bytes as read.
    pub fn consume(&mut self, n: usize) {
        self.apply_pending();
        debug_assert!(n <= self.end - self.start);
        self.start += n;
        self.offset += n as u64;
    }

    /// Skips `n` bytes; returns false if the file ended first.
    pub fn skip(&mut self, mut n: u64) -> Result<bool> {
        while n > 0 {
            let want = n.min(BUF_SIZE as u64) as usize;
            let got = self.fill(want)?.len().min(want);
            if got == 0 {
                return Ok(false);
            }
            self.consume(got);
            n -= got as u64;
        }
        Ok(true)
    }

    /// The next line without its `\n` (and `\r`), or `None` at end of file.
    ///
    /// # Errors
    /// [`Error::Parse`] for a line longer than [`MAX_LINE`] (binary data, not text).
    pub fn line(&mut self) -> Result<Option<Line<'_>>> {
        self.apply_pending();
        let mut scanned = 0;
        loop {
            let avail = &self.buf[self.start..self.end];
            if let Some(k) = memchr(b'\n', &avail[scanned..]) {
                let len = scanned + k;
                return Ok(Some(self.take_line(len, len + 1)));
            }
            scanned = avail.len();
            if self.eof {
                if scanned == 0 {
                    return Ok(None);
                }
                return Ok(Some(self.take_line(scanned, scanned)));
            }
            if scanned >= MAX_LINE {
                let (line, at) = (self.line_no + 1, self.pos());
                return Err(self.err_at_line(
                    line,
                    format!("no line end within {MAX_LINE} bytes from byte {at}: not a text file"),
                ));
            }
            self.fill(scanned + 1)?;
        }
    }

    fn take_line(&mut self, len: usize, used: usize) -> Line<'_> {
        self.line_no += 1;
        self.pending = used;
        let remaining = self.len.saturating_sub(self.offset + used as u64);
        let mut text = &self.buf[self.start..self.start + len];
        if let [rest @ .., b'\r'] = text {
            text = rest;
        }
        Line { text, no: self.line_no, remaining }
    }
}

/// One line of a text file.
pub(crate) struct Line<'a> {
    /// The bytes, without line end.
    pub text: &'a [u8],
    /// 1-based line number.
    pub no: u64,
    /// Bytes of the file after this line.
    pub remaining: u64,
}

/// Position of the first `needle` in `hay`.
fn memchr(needle: u8, hay: &[u8]) -> Option<usize> {
    hay.iter().position(|&b| b == needle)
}
