//! One process per run folder. `train` holds an exclusive advisory lock on the run folder
//! itself for as long as it writes it, so that a second `train` (fresh, `--force` or
//! `--resume`) into the same folder fails at once, naming the process that holds it, instead
//! of deleting or overwriting files the first one is writing.
//!
//! The lock is the operating system's (`flock` on the folder's descriptor, through
//! `std::fs::File::try_lock`): it goes with the process, so a killed run leaves no stale lock
//! behind, and taking it writes nothing, so a refused run leaves the folder as it was. Once the
//! holder has prepared the folder it records its process id and command line in `RUN/.lock`,
//! which only serves the message of a process that finds the folder taken.

use std::fs::{File, TryLockError};
use std::path::Path;

use crate::atomic::write_atomic;
use crate::error::RunError;

/// The holder's description inside a run folder; a folder holding only it counts as empty.
pub const LOCK_FILE: &str = ".lock";

/// Held for as long as the run writes its folder; dropping it releases the lock.
#[derive(Debug)]
pub struct RunLock {
    _folder: File,
}

impl RunLock {
    /// Locks `folder` (which must exist) for this process, or fails naming the process that
    /// holds it.
    pub fn acquire(folder: &Path) -> Result<RunLock, RunError> {
        let dir = File::open(folder)
            .map_err(|e| RunError::file_because(folder, "cannot open the run folder", e))?;
        match dir.try_lock() {
            Ok(()) => Ok(RunLock { _folder: dir }),
            Err(TryLockError::WouldBlock) => {
                // The holder's description is only for the message: unreadable (not yet
                // written), it is left out.
                let holder = std::fs::read_to_string(folder.join(LOCK_FILE)).unwrap_or_default();
                let holder = match holder.trim() {
                    "" => "another process".to_string(),
                    h => format!("another process ({h})"),
                };
                Err(RunError::file(
                    folder,
                    format!("{holder} is writing this run folder; wait for it to finish or stop it, or train into another folder"),
                ))
            }
            Err(TryLockError::Error(e)) => Err(RunError::file_because(
                folder,
                "cannot lock the run folder",
                e,
            )),
        }
    }

    /// Records this process (pid and command line) as the folder's holder in `RUN/.lock`.
    pub fn record_holder(&self, folder: &Path) -> Result<(), RunError> {
        let me = format!(
            "pid {}: {}",
            std::process::id(),
            std::env::args().collect::<Vec<_>>().join(" ")
        );
        write_atomic(&folder.join(LOCK_FILE), me.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_a_folder_fails_until_the_first_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let first = RunLock::acquire(dir.path()).unwrap();
        first.record_holder(dir.path()).unwrap();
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
