//! Checkpoint files: a running job's [`LearnerState`], so a job stopped mid-training
//! continues where it stopped, bit-identical to a run never stopped.
//!
//! A file is `checkpoints/<store file name>/<job key>.ckpt` beside the store (one
//! directory per store: stores in one directory often hold the same keys, and one store's
//! `farm gc` or finished job must not take another's progress; farms before that wrote
//! `checkpoints/<job key>.ckpt`, which a job still continues from):
//!
//! | bytes | content |
//! |---|---|
//! | 0–7 | magic `FARMCKP\0` |
//! | 8–11 | format version, u32 little-endian ([`FORMAT`]) |
//! | 12–43 | the job key (32 ASCII hex digits) |
//! | 44–51 | payload length, u64 little-endian |
//! | 52–55 | CRC-32 (IEEE) of the payload, u32 little-endian |
//! | 56– | payload: CBOR of (numerics revision, [`Checkpoint`]) |
//!
//! Files are written to a temporary name, fsynced and renamed, so a reader sees an old
//! checkpoint or a new one, never a torn one; a file that is short, corrupt, of another
//! format or of another job is refused with the reason, and the job starts afresh.

use crate::algo::{LearnerState, TrainEvent};
use serde::{Deserialize, Serialize};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file's first eight bytes.
pub const MAGIC: &[u8; 8] = b"FARMCKP\0";
/// The format this build writes and reads (2: the payload carries the numerics revision;
/// 3: update events carry each learner's diagnostics).
pub const FORMAT: u32 = 3;
const HEADER: usize = 56;

/// What a resumed job needs: the learner's state, and every event the run had sent
/// before it (the store's rows of a job that stopped are discarded when it is claimed
/// again, and rewritten from these before the run continues).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The learner at a point it can continue from.
    pub state: LearnerState,
    /// The events sent before that point, in order.
    pub events: Vec<TrainEvent>,
    /// Training wall time before that point (s), for the job's summary.
    pub wall_seconds: f64,
}

/// Why a checkpoint was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CheckpointError {
    /// Not a checkpoint at all.
    #[error("not a farm checkpoint (no FARMCKP magic)")]
    NotACheckpoint,
    /// Shorter than its header says.
    #[error("truncated: {0}")]
    Truncated(String),
    /// Written by a farm with another checkpoint format.
    #[error("checkpoint format {found}, this farm reads format {FORMAT}")]
    Format {
        /// The file's format.
        found: u32,
    },
    /// Another job's checkpoint.
    #[error("it belongs to job {found}")]
    OtherJob {
        /// The key in the file.
        found: String,
    },
    /// Made by a farm of other numerics: continuing it would mix two numerics in one run.
    #[error(
        "made with numerics revision {found}, this farm computes revision {}",
        crate::NUMERICS_REVISION
    )]
    Numerics {
        /// The file's revision.
        found: u32,
    },
    /// The payload does not match its checksum or does not decode.
    #[error("corrupt: {0}")]
    Corrupt(String),
}

/// Job `key`'s `checkpoint` as bytes.
pub fn encode(key: &str, checkpoint: &Checkpoint) -> Vec<u8> {
    assert_eq!(key.len(), 32, "job keys are 32 hex digits");
    let mut payload = Vec::new();
    ciborium::into_writer(&(crate::NUMERICS_REVISION, checkpoint), &mut payload)
        .expect("checkpoints serialise");
    let mut bytes = Vec::with_capacity(HEADER + payload.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT.to_le_bytes());
    bytes.extend_from_slice(key.as_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    bytes.extend_from_slice(&payload);
    bytes
}

/// The checkpoint in `bytes`, if they are a whole, intact checkpoint of job `key`.
pub fn decode(bytes: &[u8], key: &str) -> Result<Checkpoint, CheckpointError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(CheckpointError::NotACheckpoint);
    }
    if bytes.len() < HEADER {
        return Err(CheckpointError::Truncated(format!(
            "{} bytes, the header alone is {HEADER}",
            bytes.len()
        )));
    }
    let u32_at = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
    let format = u32_at(8);
    if format != FORMAT {
        return Err(CheckpointError::Format { found: format });
    }
    let found = String::from_utf8_lossy(&bytes[12..44]).into_owned();
    if found != key {
        return Err(CheckpointError::OtherJob { found });
    }
    let length = u64::from_le_bytes(bytes[44..52].try_into().unwrap());
    let payload = &bytes[HEADER..];
    if payload.len() as u64 != length {
        return Err(CheckpointError::Truncated(format!(
            "{} payload bytes of {length}",
            payload.len()
        )));
    }
    if crc32fast::hash(payload) != u32_at(52) {
        return Err(CheckpointError::Corrupt("checksum mismatch".into()));
    }
    let (numerics, checkpoint): (u32, Checkpoint) =
        ciborium::from_reader(payload).map_err(|e| CheckpointError::Corrupt(e.to_string()))?;
    if numerics != crate::NUMERICS_REVISION {
        return Err(CheckpointError::Numerics { found: numerics });
    }
    Ok(checkpoint)
}

/// Where job `key`'s checkpoint lives under `dir`.
pub fn path(dir: &Path, key: &str) -> PathBuf {
    dir.join(format!("{key}.ckpt"))
}

/// Writes job `key`'s checkpoint into `dir` atomically: a temporary file, fsynced, then
/// renamed over the old one (and the directory fsynced, so the rename survives a crash).
///
/// The temporary file is created under a fresh name with `O_CREAT | O_EXCL`, which fails
/// on any existing name, a symlink included: a name planted in the directory (a link to a
/// file elsewhere) is never followed and never written through. `rename` replaces the
/// target name itself, never what a link there points to.
pub fn write(dir: &Path, key: &str, checkpoint: &Checkpoint) -> std::io::Result<PathBuf> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    fs::create_dir_all(dir)?;
    let target = path(dir, key);
    let bytes = encode(key, checkpoint);
    let (temporary, mut file) = loop {
        let name = format!(
            "{key}.ckpt.{}.{}.tmp",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        );
        let temporary = dir.join(name);
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temporary)
        {
            Ok(file) => break (temporary, file),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    };
    // Held until the file is renamed or removed: a temporary nobody holds locked is one
    // whose writer died ([`abandoned_temporaries`]).
    file.lock()?;
    let written = file
        .write_all(&bytes)
        .and_then(|()| file.sync_all())
        .and_then(|()| fs::rename(&temporary, &target));
    drop(file);
    if let Err(e) = written {
        let _ = fs::remove_file(&temporary);
        return Err(e);
    }
    fs::File::open(dir)?.sync_all()?;
    Ok(target)
}

/// Job `key`'s checkpoint in `dir`: `Ok(None)` if there is none, `Err` with the reason
/// if there is one that cannot be used.
pub fn read(dir: &Path, key: &str) -> Result<Option<Checkpoint>, CheckpointError> {
    match fs::read(path(dir, key)) {
        Ok(bytes) => decode(&bytes, key).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(CheckpointError::Corrupt(format!("unreadable: {e}"))),
    }
}

/// Removes job `key`'s checkpoint (a finished job needs none); a missing one is fine.
pub fn remove(dir: &Path, key: &str) -> std::io::Result<()> {
    match fs::remove_file(path(dir, key)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// A temporary younger than this is never taken for abandoned: its writer may have
/// created it and not yet locked it.
pub const TEMPORARY_GRACE: std::time::Duration = std::time::Duration::from_secs(60);

/// The temporaries in `dir` (`<key>.ckpt.<pid>.<n>.tmp`) left by writes cut short — the
/// writer killed before its rename — and removed with `remove`. A temporary is abandoned
/// when no process holds its lock (a writer locks it from creation to rename, and a dead
/// process holds no lock, whatever its pid now names) and it is older than
/// [`TEMPORARY_GRACE`]; one a live process is writing is never touched.
pub fn abandoned_temporaries(dir: &Path, remove: bool) -> std::io::Result<Vec<PathBuf>> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e),
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(is_temporary)
        })
        .collect();
    paths.sort();
    let mut abandoned = Vec::new();
    for path in paths {
        let Ok(file) = fs::OpenOptions::new().write(true).open(&path) else {
            continue; // gone meanwhile: renamed by its writer, or removed by another gc
        };
        let old_enough = file
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= TEMPORARY_GRACE);
        if !old_enough || file.try_lock().is_err() {
            continue;
        }
        if remove {
            match fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => return Err(e),
            }
        }
        abandoned.push(path);
    }
    Ok(abandoned)
}

/// Whether a file name is a checkpoint temporary: `<32 hex digits>.ckpt.<pid>.<n>.tmp`.
fn is_temporary(name: &str) -> bool {
    let Some((key, rest)) = name.split_once(".ckpt.") else {
        return false;
    };
    let parts: Vec<&str> = rest.split('.').collect();
    key.len() == 32
        && key.bytes().all(|b| b.is_ascii_hexdigit())
        && matches!(parts.as_slice(), [pid, n, "tmp"]
            if pid.bytes().all(|b| b.is_ascii_digit()) && n.bytes().all(|b| b.is_ascii_digit()))
}
