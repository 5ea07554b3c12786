//! One process per run folder. `train` holds an exclusive advisory lock on `RUN/.lock` for as
//! long as it writes the folder, so that a second `train` (fresh, `--force` or `--resume`)
//! into the same folder fails at once, naming the process that holds it, instead of deleting
//! or overwriting files the first one is writing.
//!
//! The lock is the operating system's (`flock` on Unix, through `std::fs::File::try_lock`): it
//! goes with the process, so a killed run leaves no stale lock behind. The file itself stays
//! (removing it would let a third process lock a new file while the second still holds the old
//! one); it holds the holder's process id and command line, for the message.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use crate::error::CliError;

/// The lock file's name inside a run folder; a folder holding only it counts as empty.
pub const LOCK_FILE: &str = ".lock";

/// Held for as long as the run writes its folder; dropping it releases the lock.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Locks `folder` (which must exist) for this process, or fails naming the process that
    /// holds it.
    pub fn acquire(folder: &Path) -> Result<RunLock, CliError> {
        let path = folder.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| CliError::file(&path, format!("cannot open the run's lock file: {e}")))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                // The holder's description is only for the message: unreadable, it is left out.
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                let holder = if holder.is_empty() {
                    "another process".to_string()
                } else {
                    format!("another process ({holder})")
                };
                return Err(CliError::file(
                    folder,
                    format!("{holder} is writing this run folder; wait for it to finish or stop it, or train into another folder"),
                ));
            }
            Err(TryLockError::Error(e)) => {
                return Err(CliError::file(
                    &path,
                    format!("cannot lock the run folder: {e}"),
                ))
            }
        }
        let me = format!(
            "pid {}: {}",
            std::process::id(),
            std::env::args().collect::<Vec<_>>().join(" ")
        );
        let written = file
            .set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(me.as_bytes()))
            .and_then(|()| file.flush());
        written.map_err(|e| CliError::file(&path, format!("cannot write: {e}")))?;
        Ok(RunLock { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_a_folder_fails_until_the_first_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let first = RunLock::acquire(dir.path()).unwrap();
        let err = RunLock::acquire(dir.path()).unwrap_err().to_string();
        assert!(err.contains(&dir.path().display().to_string()), "{err}");
        assert!(
            err.contains(&format!("pid {}", std::process::id())),
            "{err}"
        );
        drop(first);
        RunLock::acquire(dir.path()).expect("the lock is free again");
    }
}
