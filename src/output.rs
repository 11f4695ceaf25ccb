//! Writing output files so that a reader never sees half of one: every
//! model, CSV and results file is written to a temporary file in the same
//! directory and renamed over the target (a rename within one file system
//! is atomic). A run killed while writing leaves the old file, or none, and
//! at most a hidden temporary file.

use crate::error::{Error, Result};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The directory a path's file lives in ("." for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// A hidden sibling of `path` for writing: `.name.<tag>.<pid>.tmp`.
fn sibling(path: &Path, tag: &str) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    parent_dir(path).join(format!(".{name}.{tag}.{}.tmp", std::process::id()))
}

/// Checks, before any work, that `path` can be written: its directory
/// exists and accepts a new file, and `path` itself is not a directory.
/// Nothing is left behind.
pub fn check_writable(path: &Path) -> Result<()> {
    if path.as_os_str().is_empty() {
        return Err(Error::Io { path: String::new(), source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "empty output path") });
    }
    if path.is_dir() {
        return Err(Error::Io {
            path: path.display().to_string(),
            source: std::io::Error::new(std::io::ErrorKind::IsADirectory, "is a directory, expected a file name"),
        });
    }
    let dir = parent_dir(path);
    if !dir.is_dir() {
        return Err(Error::Io {
            path: path.display().to_string(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, format!("cannot write: directory {} does not exist", dir.display())),
        });
    }
    let probe = sibling(path, "check");
    std::fs::File::create(&probe)
        .map_err(|e| Error::Io { path: path.display().to_string(), source: std::io::Error::new(e.kind(), format!("cannot write: {e}")) })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Checks that `dir` is, or can be created as, a directory whose files can
/// be written (for commands that write several files into a folder).
pub fn check_writable_dir(dir: &Path) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::Io {
            path: dir.display().to_string(),
            source: std::io::Error::new(std::io::ErrorKind::AlreadyExists, "exists and is not a directory"),
        });
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    check_writable(&dir.join("lpvsid-check"))
}

/// Writes a JSON document and a final newline to `path` (atomically).
pub fn save_json(path: &Path, json: String) -> Result<()> {
    let text = json + "\n";
    atomic_write(path, |w| w.write_all(text.as_bytes()))
}

/// Reads a JSON document from `path` with `parse`, its format errors
/// prefixed with the file's name.
pub fn load_json<T>(path: &Path, parse: impl FnOnce(&str) -> Result<T>) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse(&text).map_err(|e| match e {
        Error::ModelFormat(msg) => Error::ModelFormat(format!("{}: {msg}", path.display())),
        other => other,
    })
}

/// Writes `path` atomically: `write` fills a buffered temporary file in the
/// same directory, which is synced and renamed over `path`. On any error the
/// temporary file is removed and `path` is untouched.
pub fn atomic_write(path: &Path, write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let tmp = sibling(path, "write");
    let result = (|| -> std::io::Result<()> {
        let mut w = BufWriter::new(std::fs::File::create(&tmp)?);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}
