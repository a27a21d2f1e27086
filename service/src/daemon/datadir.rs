//! The data directory: one daemon at a time (an exclusive lock held for the daemon's life)
//! and the list of memories it served (so that a memory whose files vanished is noticed).

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

use crate::durability::{FILE_MODE, create_private_dir_all};

/// The lock file inside the data directory; it holds the holder's pid.
pub(crate) const LOCK_FILE: &str = "sdmd.lock";
/// The memories the daemon served, one name per line.
const MANIFEST: &str = "memories.list";

/// An exclusive `flock` on `<data dir>/sdmd.lock`, released when the process ends (also by
/// `kill -9`: the kernel drops the lock with the descriptor).
#[derive(Debug)]
pub(crate) struct DataDirLock {
    _file: File,
}

/// Why the lock could not be taken.
#[derive(Debug)]
pub(crate) enum LockError {
    /// Another process holds it; its pid as written in the file (0 if unreadable).
    Held(u32),
    /// The lock file could not be opened or locked.
    Io(io::Error),
}

impl DataDirLock {
    /// Creates the data directory (0700) if needed and takes its lock.
    pub(crate) fn acquire(dir: &Path) -> Result<Self, LockError> {
        create_private_dir_all(&dir.join("memories")).map_err(LockError::Io)?;
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(FILE_MODE)
            .open(&path)
            .map_err(LockError::Io)?;
        // SAFETY: flock on a descriptor this function owns; no memory is touched.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            let e = io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                return Err(LockError::Held(text.trim().parse().unwrap_or(0)));
            }
            return Err(LockError::Io(e));
        }
        let pid = std::process::id().to_string();
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(pid.as_bytes()))
            .and_then(|()| file.sync_data())
            .map_err(LockError::Io)?;
        Ok(Self { _file: file })
    }
}

/// The names the manifest lists (none if it does not exist).
pub(crate) fn read_manifest(dir: &Path) -> io::Result<Vec<String>> {
    match std::fs::read_to_string(dir.join(MANIFEST)) {
        Ok(text) => Ok(text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .map(str::to_owned)
            .collect()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(e),
    }
}

/// Replaces the manifest atomically (temporary file, fsync, rename, fsync of the directory).
pub(crate) fn write_manifest(dir: &Path, names: &[&str]) -> io::Result<()> {
    let tmp: PathBuf = dir.join(format!("{MANIFEST}.tmp"));
    let mut file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(FILE_MODE)
        .open(&tmp)?;
    for n in names {
        writeln!(file, "{n}")?;
    }
    file.sync_data()?;
    std::fs::rename(&tmp, dir.join(MANIFEST))?;
    File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_names_the_holder() {
        let dir = tempfile::tempdir().unwrap();
        let first = DataDirLock::acquire(dir.path()).unwrap();
        // flock locks belong to open file descriptions: a second open in the same process
        // conflicts just as another process would.
        match DataDirLock::acquire(dir.path()) {
            Err(LockError::Held(pid)) => assert_eq!(pid, std::process::id()),
            other => panic!("expected the lock to be held, got {other:?}"),
        }
        drop(first);
        assert!(DataDirLock::acquire(dir.path()).is_ok(), "released on drop");
    }

    #[test]
    fn the_manifest_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read_manifest(dir.path()).unwrap().is_empty());
        write_manifest(dir.path(), &["arm", "sc"]).unwrap();
        assert_eq!(read_manifest(dir.path()).unwrap(), ["arm", "sc"]);
    }
}
