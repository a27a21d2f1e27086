//! The file operations the log and the snapshots need, behind a trait so that crash tests can
//! put a simulated disk ([`SimDisk`](super::SimDisk)) in place of the real one.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// The handful of file operations a [`DurableMemory`](super::DurableMemory) performs.
///
/// Nothing here is durable until it is synced: file contents at [`Storage::sync_data`], the
/// existence, name or absence of a file at [`Storage::sync_dir`] of its directory. The
/// durability layer issues the syncs in the order that makes every crash recoverable; an
/// implementation must not reorder them and must report every failure.
pub trait Storage {
    /// Creates a directory and any missing parents (like `mkdir -p`).
    fn create_dir_all(&self, dir: &Path) -> io::Result<()>;
    /// The names of the entries of a directory, in no particular order.
    fn list_dir(&self, dir: &Path) -> io::Result<Vec<String>>;
    /// The whole content of a file.
    fn read(&self, path: &Path) -> io::Result<Vec<u8>>;
    /// Appends bytes to the end of an existing file (it is not created).
    fn append(&self, path: &Path, data: &[u8]) -> io::Result<()>;
    /// Makes the file's content durable (`fdatasync`).
    fn sync_data(&self, path: &Path) -> io::Result<()>;
    /// Creates a file (or truncates an existing one) holding exactly `data`.
    fn write_file(&self, path: &Path, data: &[u8]) -> io::Result<()>;
    /// Renames a file within its directory, replacing any file of the new name.
    fn rename(&self, from: &Path, to: &Path) -> io::Result<()>;
    /// Makes the directory's entries durable: files created, renamed or removed in it.
    fn sync_dir(&self, dir: &Path) -> io::Result<()>;
    /// Removes a file.
    fn remove(&self, path: &Path) -> io::Result<()>;
    /// Cuts a file to `len` bytes (durable at the next [`Storage::sync_data`]). Recovery does
    /// not need it (it rewrites the last segment instead); tools and tests do.
    fn truncate(&self, path: &Path, len: u64) -> io::Result<()>;
    /// The length of a file in bytes.
    fn len(&self, path: &Path) -> io::Result<u64>;
}

/// Real files through `std::fs`: `fdatasync` via [`File::sync_data`], a directory synced by
/// opening it and calling [`File::sync_all`].
///
/// The file last appended to or written is kept open, so that a write and the sync that
/// follows it go through the same descriptor: Linux reports a writeback error only to
/// descriptors that were open when it happened, and a fresh descriptor could miss it.
#[derive(Debug, Default)]
pub struct FsStorage {
    open: Mutex<Option<(PathBuf, File)>>,
}

impl FsStorage {
    /// A storage on the real file system.
    pub fn new() -> Self {
        Self::default()
    }

    fn cache(&self) -> MutexGuard<'_, Option<(PathBuf, File)>> {
        // A panic while holding the lock leaves nothing half-done: at worst a stale handle.
        self.open.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Forgets the cached handle if it belongs to `path` (the file is renamed or removed).
    fn forget(&self, path: &Path) {
        let mut cache = self.cache();
        if cache.as_ref().is_some_and(|(p, _)| p == path) {
            *cache = None;
        }
    }
}

/// Mode of every directory the daemon creates: its memories are private to its user,
/// whatever the umask.
pub const DIR_MODE: u32 = 0o700;
/// Mode of every file the daemon creates.
pub const FILE_MODE: u32 = 0o600;

/// `mkdir -p` with [`DIR_MODE`] for every directory it creates.
pub fn create_private_dir_all(dir: &Path) -> io::Result<()> {
    use std::os::unix::fs::DirBuilderExt;
    fs::DirBuilder::new()
        .recursive(true)
        .mode(DIR_MODE)
        .create(dir)
}

impl Storage for FsStorage {
    fn create_dir_all(&self, dir: &Path) -> io::Result<()> {
        create_private_dir_all(dir)
    }

    fn list_dir(&self, dir: &Path) -> io::Result<Vec<String>> {
        let mut names = Vec::new();
        for entry in fs::read_dir(dir)? {
            if let Ok(name) = entry?.file_name().into_string() {
                names.push(name);
            }
        }
        Ok(names)
    }

    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        fs::read(path)
    }

    fn append(&self, path: &Path, data: &[u8]) -> io::Result<()> {
        let mut cache = self.cache();
        match cache.as_mut() {
            Some((p, file)) if p == path => file.write_all(data),
            _ => {
                let mut file = OpenOptions::new().append(true).open(path)?;
                let written = file.write_all(data);
                *cache = Some((path.to_path_buf(), file));
                written
            }
        }
    }

    fn sync_data(&self, path: &Path) -> io::Result<()> {
        let cache = self.cache();
        match cache.as_ref() {
            Some((p, file)) if p == path => file.sync_data(),
            _ => OpenOptions::new().append(true).open(path)?.sync_data(),
        }
    }

    fn write_file(&self, path: &Path, data: &[u8]) -> io::Result<()> {
        let mut cache = self.cache();
        *cache = None;
        use std::os::unix::fs::OpenOptionsExt;
        // The mode applies when the file is created; an existing file keeps its own.
        let mut file = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(FILE_MODE)
            .open(path)?;
        let written = file.write_all(data);
        *cache = Some((path.to_path_buf(), file));
        written
    }

    fn rename(&self, from: &Path, to: &Path) -> io::Result<()> {
        self.forget(from);
        self.forget(to);
        fs::rename(from, to)
    }

    fn sync_dir(&self, dir: &Path) -> io::Result<()> {
        File::open(dir)?.sync_all()
    }

    fn remove(&self, path: &Path) -> io::Result<()> {
        self.forget(path);
        fs::remove_file(path)
    }

    fn truncate(&self, path: &Path, len: u64) -> io::Result<()> {
        // A cached handle of `write_file` is not in append mode: after a cut it would keep
        // writing at its old position and leave a hole. The next append opens afresh.
        self.forget(path);
        OpenOptions::new().write(true).open(path)?.set_len(len)
    }

    fn len(&self, path: &Path) -> io::Result<u64> {
        Ok(fs::metadata(path)?.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn appends_after_a_write_and_a_truncation_land_at_the_end() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("f");
        let fs = FsStorage::new();
        fs.write_file(&path, b"header").unwrap();
        fs.append(&path, b"-one").unwrap();
        fs.sync_data(&path).unwrap();
        fs.truncate(&path, 6).unwrap();
        fs.append(&path, b"+two").unwrap();
        fs.sync_data(&path).unwrap();
        assert_eq!(fs.read(&path).unwrap(), b"header+two");
        assert_eq!(fs.len(&path).unwrap(), 10);
        let renamed = tmp.path().join("g");
        fs.rename(&path, &renamed).unwrap();
        fs.append(&renamed, b"!").unwrap();
        fs.sync_dir(tmp.path()).unwrap();
        assert_eq!(fs.list_dir(tmp.path()).unwrap(), ["g"]);
        assert_eq!(fs.read(&renamed).unwrap(), b"header+two!");
        fs.remove(&renamed).unwrap();
        assert!(fs.list_dir(tmp.path()).unwrap().is_empty());
    }
}
