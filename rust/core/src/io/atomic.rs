//! Atomic file replacement: write a sibling temporary file, then rename it over the target.
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, ErrorKind, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::{Error, Result};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `path` through `body`, refusing it when it is one of `inputs` (whatever the
/// `overwrite` flag); the target is replaced only once `body` succeeded and the data
/// is flushed to disk. On failure the temporary file is removed and the target is untouched.
pub(crate) fn write_atomic(
    path: &Path,
    inputs: &[&Path],
    overwrite: bool,
    body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    write_atomic_file(path, inputs, overwrite, |file| {
        let mut w = BufWriter::with_capacity(1 << 20, file);
        body(&mut w)?;
        w.flush()
    })
}

/// As [`write_atomic`], for writers that need the file itself (seek and read back: E57).
pub(crate) fn write_atomic_file(
    path: &Path,
    inputs: &[&Path],
    overwrite: bool,
    body: impl FnOnce(&mut File) -> std::io::Result<()>,
) -> Result<()> {
    refuse_input(path, inputs)?;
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

/// Refuses `output` when it is one of `inputs`: the same file by any name (symlinks, `..`,
/// hard links), so no flag can make a run replace what it reads.
///
/// # Errors
/// [`Error::Io`] (`AlreadyExists`) naming `output` and the input it would replace.
pub fn refuse_input<P: AsRef<Path>>(output: &Path, inputs: &[P]) -> Result<()> {
    match inputs.iter().map(AsRef::as_ref).find(|i| same_file(output, i)) {
        None => Ok(()),
        Some(input) => Err(Error::io(
            output,
            std::io::Error::new(
                ErrorKind::AlreadyExists,
                format!("refusing to write over an input of this run ({})", input.display()),
            ),
        )),
    }
}

/// True when both paths name the same existing file: the same device and inode (hard links
/// included), or the same canonical path.
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}
