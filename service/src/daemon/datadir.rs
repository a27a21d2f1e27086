//! The data directory: one daemon at a time (an exclusive lock held for the daemon's life)
//! and the list of memories it served (so that a memory whose files vanished is noticed).

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

use sdm_proto::replication::LeaderId;

use crate::durability::{FILE_MODE, create_private_dir_all};

/// The lock file inside the data directory; it holds the holder's pid.
pub(crate) const LOCK_FILE: &str = "sdmd.lock";
/// The memories the daemon served, one name per line.
const MANIFEST: &str = "memories.list";
/// This daemon's identity as a leader (hex), made at its first start.
pub(crate) const LEADER_ID_FILE: &str = "leader.id";
/// A follower: the leader it follows (hex), pinned when it first heard it.
pub(crate) const FOLLOWED_FILE: &str = "followed-leader.id";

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
    let text: String = names.iter().map(|n| format!("{n}\n")).collect();
    replace_file(dir, MANIFEST, &text)
}

/// Replaces `dir/name` atomically with `text` (temporary file, fsync, rename, fsync of the
/// directory).
fn replace_file(dir: &Path, name: &str, text: &str) -> io::Result<()> {
    let tmp: PathBuf = dir.join(format!("{name}.tmp"));
    let mut file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(FILE_MODE)
        .open(&tmp)?;
    file.write_all(text.as_bytes())?;
    file.sync_data()?;
    std::fs::rename(&tmp, dir.join(name))?;
    File::open(dir)?.sync_all()
}

/// An identity file's id; `None` when the file does not exist.
fn read_id(dir: &Path, name: &str) -> io::Result<Option<LeaderId>> {
    match std::fs::read_to_string(dir.join(name)) {
        Ok(text) => LeaderId::from_hex(&text).map(Some).ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "{} does not hold an id (32 hex digits)",
                    dir.join(name).display()
                ),
            )
        }),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

/// This daemon's leader identity, made (16 bytes of /dev/urandom) and kept on its first
/// start: a restart, a snapshot reload or a log replay keeps it; a new data directory is a
/// new leader.
pub(crate) fn leader_id(dir: &Path) -> io::Result<LeaderId> {
    if let Some(id) = read_id(dir, LEADER_ID_FILE)? {
        return Ok(id);
    }
    let mut id = [0; 16];
    File::open("/dev/urandom")?.read_exact(&mut id)?;
    let id = LeaderId(id);
    replace_file(dir, LEADER_ID_FILE, &format!("{id}\n"))?;
    Ok(id)
}

/// The leader a follower follows, if it has heard one.
pub(crate) fn followed_leader(dir: &Path) -> io::Result<Option<LeaderId>> {
    read_id(dir, FOLLOWED_FILE)
}

/// Pins the leader a follower follows.
pub(crate) fn write_followed_leader(dir: &Path, id: LeaderId) -> io::Result<()> {
    replace_file(dir, FOLLOWED_FILE, &format!("{id}\n"))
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
    fn the_leader_id_is_made_once_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let id = leader_id(dir.path()).unwrap();
        assert_ne!(id, LeaderId::NONE);
        assert_eq!(leader_id(dir.path()).unwrap(), id);
        let other = tempfile::tempdir().unwrap();
        assert_ne!(leader_id(other.path()).unwrap(), id);
        assert_eq!(followed_leader(dir.path()).unwrap(), None);
        write_followed_leader(dir.path(), id).unwrap();
        assert_eq!(followed_leader(dir.path()).unwrap(), Some(id));
        std::fs::write(dir.path().join(FOLLOWED_FILE), "garbage").unwrap();
        assert!(followed_leader(dir.path()).is_err());
    }

    #[test]
    fn the_manifest_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read_manifest(dir.path()).unwrap().is_empty());
        write_manifest(dir.path(), &["arm", "sc"]).unwrap();
        assert_eq!(read_manifest(dir.path()).unwrap(), ["arm", "sc"]);
    }
}
