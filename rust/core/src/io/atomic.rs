//! Atomic file replacement: write a sibling temporary file, then rename it over the target.
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, ErrorKind, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::{Error, Result};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `path` through `body`; the target is replaced only once `body` succeeded and the data
/// is flushed to disk. On failure the temporary file is removed and the target is untouched.
pub(crate) fn write_atomic(
    path: &Path,
    source: Option<&Path>,
    overwrite: bool,
    body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    write_atomic_file(path, source, overwrite, |file| {
        let mut w = BufWriter::with_capacity(1 << 20, file);
        body(&mut w)?;
        w.flush()
    })
}

/// As [`write_atomic`], for writers that need the file itself (seek and read back: E57).
pub(crate) fn write_atomic_file(
    path: &Path,
    source: Option<&Path>,
    overwrite: bool,
    body: impl FnOnce(&mut File) -> std::io::Result<()>,
) -> Result<()> {
    if let Some(src) = source {
        if same_file(path, src) {
            return Err(Error::io(
                path,
                std::io::Error::new(
                    ErrorKind::AlreadyExists,
                    "refusing to overwrite the file this cloud was read from",
                ),
            ));
        }
    }
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => {
            return Err(Error::io(path, std::io::Error::new(ErrorKind::InvalidInput, "is a directory")));
        }
        Ok(_) if !overwrite => {
            return Err(Error::io(
                path,
                std::io::Error::new(ErrorKind::AlreadyExists, "file exists (set overwrite to replace it)"),
            ));
        }
        _ => {}
    }
    let (tmp, mut file) = create_temp(path)?;
    let result = (|| {
        body(&mut file)?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

fn create_temp(path: &Path) -> Result<(PathBuf, File)> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
        match OpenOptions::new().read(true).write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(Error::io(path, e)),
        }
    }
}

/// True when both paths name the same existing file.
fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}
