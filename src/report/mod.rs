//! Report writing for `raystream bench` and `raystream accuracy`: Markdown tables, CSV, SVG figures and the
//! machine's description, from the measurements the library returns ([`raystream::bench::run`],
//! [`raystream::accuracy::measure`]).
//!
//! The library measures; this module, part of the binary, writes up. That keeps `git`, `/proc/cpuinfo` and file
//! formats for humans out of the engine.

pub mod accuracy;
pub mod bench;
pub mod machine;
pub mod path;
pub mod replay;
pub mod shutter;
pub mod svg;

use std::path::{Path, PathBuf};

use raystream::output::{check_output_path, write_atomic};
use raystream::{Error, Result};

/// Checks, before any work, that the report folder `dir` can take `files`. An existing folder is fine: the
/// report's own files in it are replaced and anything else is left alone, so a report can be regenerated in place;
/// each of those files must be writable. A missing folder must be creatable: its nearest existing ancestor is a
/// folder where a folder can be made (tried, and removed again, so a run that fails later leaves nothing behind).
/// [`write_files`] creates it.
pub fn check_folder<'a>(dir: &Path, files: impl IntoIterator<Item = &'a str>) -> Result<()> {
    if dir.is_dir() {
        for name in files {
            check_output_path(&dir.join(name))?;
        }
        return Ok(());
    }
    if dir.exists() {
        return Err(Error::invalid(dir, "exists and is not a folder; give a folder for the report"));
    }
    // The outermost missing folder, whose parent exists.
    let mut first_missing = dir;
    while let Some(parent) = first_missing.parent().filter(|p| !p.as_os_str().is_empty() && !p.exists()) {
        first_missing = parent;
    }
    if let Some(parent) = first_missing.parent().filter(|p| !p.as_os_str().is_empty() && !p.is_dir()) {
        return Err(Error::invalid(dir, format!("cannot create the folder: {} is not a folder", parent.display())));
    }
    std::fs::create_dir(first_missing).and_then(|()| std::fs::remove_dir(first_missing)).map_err(|e| Error::io(dir, e))
}

/// Writes each `(name, contents)` into `dir` (created if missing), every file atomically; returns the paths
/// written, in order.
pub fn write_files<N: AsRef<str>>(dir: &Path, files: &[(N, Vec<u8>)]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut written = Vec::new();
    for (name, bytes) in files {
        let path = dir.join(name.as_ref());
        write_atomic(&path, bytes)?;
        written.push(path);
    }
    Ok(written)
}
