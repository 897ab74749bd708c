//! The data directory's lock: one gimbald per directory, so two processes never write the same
//! database (an OS file lock, released by the kernel when the process dies, even by `kill -9`).

use std::fs::{File, OpenOptions};
use std::path::Path;

use super::open::OpenError;

/// Name of the lock file in the data directory.
pub const LOCK_FILE: &str = "gimbald.lock";

/// A held lock on a data directory (released on drop or process exit).
#[derive(Debug)]
pub struct DirLock {
    _file: File,
}

impl DirLock {
    /// Create `dir` if needed and lock it, or say who holds it.
    pub fn acquire(dir: &Path) -> Result<Self, OpenError> {
        std::fs::create_dir_all(dir).map_err(|e| {
            OpenError::Io(format!(
                "cannot create data directory {}: {e}",
                dir.display()
            ))
        })?;
        let path = dir.join(LOCK_FILE);
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| OpenError::Io(format!("cannot open {}: {e}", path.display())))?;
        match file.try_lock() {
            Ok(()) => Ok(Self { _file: file }),
            Err(std::fs::TryLockError::WouldBlock) => Err(OpenError::Locked {
                dir: dir.to_path_buf(),
                lock: path,
            }),
            Err(std::fs::TryLockError::Error(e)) => Err(OpenError::Io(format!(
                "cannot lock {}: {e}",
                path.display()
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_directory_is_refused_until_the_first_is_dropped() {
        let dir = std::env::temp_dir().join(format!("gimbald-lock-{}", uuid::Uuid::new_v4()));
        let first = DirLock::acquire(&dir).unwrap();
        assert!(matches!(
            DirLock::acquire(&dir),
            Err(OpenError::Locked { .. })
        ));
        drop(first);
        assert!(DirLock::acquire(&dir).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
