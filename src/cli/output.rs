//! Files the commands write for the user (report pages, figures, renders, scripts, logs):
//! none of them may land on an experiment. An output path that is, or links to, an SQLite
//! database (a store), one of a database's side files (`-wal`, `-shm`, `-journal`,
//! `.lock`) or a farm checkpoint is refused with exit 2 before anything is written.

use super::UsageError;
use crate::farm::checkpoint;
use crate::farm::store::SIDE_FILES;
use anyhow::{Context, Result};
use std::io::Read;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

const SQLITE_MAGIC: &[u8; 16] = b"SQLite format 3\0";

/// Refuses `path` as an output if writing it could destroy an experiment. `store` is the
/// store the command reads, if any: it is recognised by identity (device and inode, so
/// through symlinks and hard links too) without opening it, because closing any
/// descriptor of a database file drops the SQLite locks this process holds on it.
pub(crate) fn check_output(path: &Path, store: Option<&Path>) -> Result<()> {
    if let Some(reason) = why_protected(path, store) {
        return Err(UsageError(format!(
            "refusing to write {}: it {reason}; choose another output path",
            path.display()
        ))
        .into());
    }
    Ok(())
}

/// Writes `bytes` to `path` (creating its directory) after [`check_output`].
pub(crate) fn write_output(path: &Path, bytes: &[u8], store: Option<&Path>) -> Result<()> {
    check_output(path, store)?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("failed to create {}", parent.display()))?;
    }
    std::fs::write(path, bytes).with_context(|| format!("failed to write {}", path.display()))
}

fn identity(path: &Path) -> Option<(u64, u64)> {
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(suffix);
    PathBuf::from(name)
}

fn why_protected(path: &Path, store: Option<&Path>) -> Option<String> {
    let target = identity(path);
    if let (Some(target), Some(store)) = (target, store) {
        if identity(store) == Some(target) {
            return Some(format!("is the store {}", store.display()));
        }
        for suffix in SIDE_FILES {
            if identity(&with_suffix(store, suffix)) == Some(target) {
                return Some(format!("is the store's {suffix} file"));
            }
        }
    }
    if let Some(store) = store {
        for suffix in SIDE_FILES {
            if path == with_suffix(store, suffix) {
                return Some(format!("is the store's {suffix} file"));
            }
        }
    }
    if target.is_some() {
        match header(path) {
            Some(bytes) if bytes.starts_with(SQLITE_MAGIC) => {
                return Some("is an SQLite database (a farm store?)".into());
            }
            Some(bytes) if bytes.starts_with(checkpoint::MAGIC) => {
                return Some("is a farm checkpoint".into());
            }
            _ => {}
        }
    }
    // A side file of a database, existing or not: writing one corrupts the database or
    // is taken for its journal on the next open.
    let name = path.file_name()?.to_str()?;
    for suffix in SIDE_FILES {
        if let Some(base) = name.strip_suffix(suffix) {
            let base = path.with_file_name(base);
            if store.is_some_and(|store| {
                identity(store).is_some() && identity(store) == identity(&base)
            }) {
                return Some(format!("is the store's {suffix} file"));
            }
            if header(&base).is_some_and(|bytes| bytes.starts_with(SQLITE_MAGIC)) {
                return Some(format!(
                    "is the {suffix} file of the SQLite database {}",
                    base.display()
                ));
            }
        }
    }
    None
}

/// The first 16 bytes of a regular file (fewer if it is shorter), or `None`.
fn header(path: &Path) -> Option<Vec<u8>> {
    if !std::fs::metadata(path).ok()?.is_file() {
        return None;
    }
    let mut bytes = Vec::with_capacity(16);
    std::fs::File::open(path)
        .ok()?
        .take(16)
        .read_to_end(&mut bytes)
        .ok()?;
    Some(bytes)
}
