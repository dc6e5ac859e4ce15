//! One writer per results folder: advisory locks (`flock`) held for as long as a command writes
//! into the folder, released when the process ends, however it ends.
//!
//! The lock files live in the hidden folder `.locks/` of the results folder:
//!
//! - A whole sweep holds `folder.lock` exclusively: nothing else writes the folder meanwhile.
//! - Shard K of N holds `folder.lock` shared and `shard-KKKK-of-NNNN.lock` exclusively:
//!   shards of one sweep run side by side, each shard once.
//! - A merge holds `folder.lock` shared and `merge.lock` exclusively.
//!
//! Each holder writes its pid, host and command into the lock file it holds exclusively, so
//! a process that is refused can name the holder. The lock files stay (removing one that
//! another process holds would break the lock).

use crate::error::Error;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The folder of lock files in a results folder.
pub const LOCK_DIR: &str = ".locks";
/// The lock file of the whole folder.
pub const FOLDER_LOCK: &str = "folder.lock";
/// The lock file of merges.
pub const MERGE_LOCK: &str = "merge.lock";

/// The lock file `name` of the results folder `out`.
pub fn lock_path(out: &Path, name: &str) -> PathBuf {
    out.join(LOCK_DIR).join(name)
}

/// What a process locks a results folder for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LockPurpose {
    /// A whole sweep (run, resume, merge, traces): alone in the folder.
    Sweep,
    /// Shard K of N, beside the other shards.
    Shard(u64, u64),
    /// `ffsweep merge`: beside finished shards, one merge at a time.
    Merge,
    /// A design study (`ffsweep optimize`, `ffsweep sensitivity`: the command's name): alone
    /// in the folder.
    Study(&'static str),
}

impl LockPurpose {
    fn describe(self) -> String {
        match self {
            LockPurpose::Sweep => "ffsweep sweep".into(),
            LockPurpose::Shard(k, n) => format!("ffsweep sweep --shard {k}/{n}"),
            LockPurpose::Merge => "ffsweep merge".into(),
            LockPurpose::Study(command) => format!("ffsweep {command}"),
        }
    }
}

/// Locks held on a results folder; released on drop (or when the process ends).
#[derive(Debug)]
pub struct FolderLock {
    _files: Vec<File>,
}

/// The lock file of shard `k` of `n`.
pub fn shard_lock_path(out: &Path, k: u64, n: u64) -> PathBuf {
    lock_path(out, &format!("shard-{k:04}-of-{n:04}.lock"))
}

fn open(path: &Path) -> Result<File, Error> {
    if let Some(parent) = path.parent() {
        let _ = std::fs::create_dir_all(parent);
    }
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| {
            Error::input(
                path.display().to_string(),
                None,
                format!(
                    "cannot open the lock file of the results folder: {}",
                    crate::output::parquet::describe_io(&e)
                ),
            )
        })
}

/// Who holds the lock file at `path` exclusively, as its holder wrote it, if it is held.
fn holder(path: &Path) -> Option<String> {
    let file = File::open(path).ok()?;
    match file.try_lock_shared() {
        Ok(()) => None,
        Err(_) => Some(
            std::fs::read_to_string(path)
                .ok()
                .map(|t| t.trim().to_string())
                .filter(|t| !t.is_empty())
                .unwrap_or_else(|| "another process".into()),
        ),
    }
}

/// Everyone who holds a lock on `out` now (exclusive holders of the lock files).
fn holders(out: &Path) -> Vec<String> {
    let mut found = Vec::new();
    let mut candidates = vec![lock_path(out, MERGE_LOCK)];
    if let Ok(entries) = std::fs::read_dir(out.join(LOCK_DIR)) {
        let mut shards: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("shard-"))
            })
            .collect();
        shards.sort();
        candidates.extend(shards);
    }
    for c in candidates {
        if let Some(h) = holder(&c) {
            found.push(h);
        }
    }
    if found.is_empty() {
        // The folder lock's exclusive holder wrote its name into it.
        if let Some(h) = holder(&lock_path(out, FOLDER_LOCK)) {
            found.push(h);
        }
    }
    found
}

fn refused(out: &Path, purpose: LockPurpose, held_by: Vec<String>) -> Error {
    let who = if held_by.is_empty() {
        "another process".to_string()
    } else {
        held_by.join("; ")
    };
    Error::input(
        out.display().to_string(),
        None,
        format!(
            "the results folder is in use by {who}; one process writes a results folder at a time (shards of one sweep excepted): wait for it to finish, or use --out for another folder (refused: {})",
            purpose.describe()
        ),
    )
}

fn write_holder(file: &mut File, purpose: LockPurpose) {
    let text = format!(
        "pid {} on host {} ({})\n",
        std::process::id(),
        crate::output::parquet::hostname(),
        purpose.describe()
    );
    let _ = file.set_len(0);
    let _ = file.write_all(text.as_bytes());
    let _ = file.flush();
}

/// Lock the results folder `out` (which must exist) for `purpose`, or refuse (exit code 2)
/// naming the holder. Held until the returned value is dropped.
pub fn lock_folder(out: &Path, purpose: LockPurpose) -> Result<FolderLock, Error> {
    let folder_path = lock_path(out, FOLDER_LOCK);
    let mut folder = open(&folder_path)?;
    let try_lock = |f: &File, exclusive: bool| {
        if exclusive {
            f.try_lock()
        } else {
            f.try_lock_shared()
        }
    };
    let failed = |e: TryLockError| match e {
        TryLockError::WouldBlock => refused(out, purpose, holders(out)),
        TryLockError::Error(e) => Error::Runtime(format!(
            "{}: cannot lock the results folder: {e}",
            folder_path.display()
        )),
    };
    match purpose {
        LockPurpose::Sweep | LockPurpose::Study(_) => {
            try_lock(&folder, true).map_err(failed)?;
            write_holder(&mut folder, purpose);
            Ok(FolderLock {
                _files: vec![folder],
            })
        }
        LockPurpose::Shard(..) | LockPurpose::Merge => {
            try_lock(&folder, false).map_err(failed)?;
            let own_path = match purpose {
                LockPurpose::Shard(k, n) => shard_lock_path(out, k, n),
                _ => lock_path(out, MERGE_LOCK),
            };
            let mut own = open(&own_path)?;
            own.try_lock().map_err(|e| match e {
                TryLockError::WouldBlock => {
                    refused(out, purpose, holder(&own_path).into_iter().collect())
                }
                TryLockError::Error(e) => {
                    Error::Runtime(format!("{}: cannot lock: {e}", own_path.display()))
                }
            })?;
            write_holder(&mut own, purpose);
            Ok(FolderLock {
                _files: vec![folder, own],
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(e: Error) -> String {
        assert_eq!(e.exit_code(), 2);
        e.to_string()
    }

    #[test]
    fn a_second_writer_is_refused_naming_the_first_and_shards_coexist() {
        let out = crate::output::test_dir("lock");
        let whole = lock_folder(&out, LockPurpose::Sweep).unwrap();
        let pid = format!("pid {}", std::process::id());
        let e = message(lock_folder(&out, LockPurpose::Sweep).unwrap_err());
        assert!(e.contains(&pid) && e.contains("in use"), "{e}");
        let e = message(lock_folder(&out, LockPurpose::Shard(1, 2)).unwrap_err());
        assert!(e.contains(&pid) && e.contains("ffsweep sweep"), "{e}");
        drop(whole);

        let one = lock_folder(&out, LockPurpose::Shard(1, 2)).unwrap();
        let two = lock_folder(&out, LockPurpose::Shard(2, 2)).unwrap();
        let e = message(lock_folder(&out, LockPurpose::Shard(2, 2)).unwrap_err());
        assert!(e.contains("--shard 2/2"), "{e}");
        let e = message(lock_folder(&out, LockPurpose::Sweep).unwrap_err());
        assert!(
            e.contains("--shard 1/2") && e.contains("--shard 2/2"),
            "{e}"
        );
        let merge = lock_folder(&out, LockPurpose::Merge).unwrap();
        let e = message(lock_folder(&out, LockPurpose::Merge).unwrap_err());
        assert!(e.contains("ffsweep merge"), "{e}");
        drop((one, two, merge));
        lock_folder(&out, LockPurpose::Sweep).unwrap();
        std::fs::remove_dir_all(&out).unwrap();
    }
}
