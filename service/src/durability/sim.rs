//! A simulated disk that forgets what was not synced, for crash tests.

use std::collections::{BTreeMap, BTreeSet};
use std::io;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::storage::Storage;

/// An in-memory disk that distinguishes what is durable from what is merely written, so that
/// a test can pull the plug ([`SimDisk::crash`]) at any point and see what a real machine
/// could be left with.
///
/// A `SimDisk` is a handle: clones share one disk, so a test keeps a clone while a
/// [`DurableMemory`](super::DurableMemory) owns another.
///
/// # The crash model
///
/// It is POSIX's promise, not a particular file system's (ext4 with `data=ordered` usually
/// keeps more; nothing may rely on that):
///
/// - **File contents.** Bytes appended or written become durable only when the file is
///   synced with [`Storage::sync_data`]; truncation likewise. A crash resets every file to its
///   content at its last sync. With [`CrashOptions::torn_tails`], a file whose unsynced changes
///   are pure appends keeps a random prefix of them (a torn write: the first bytes reached the
///   disk, the rest did not).
/// - **Names.** Creating a file, renaming it or removing it changes the directory; the change
///   becomes durable only when that directory is synced with [`Storage::sync_dir`]. A crash
///   restores each directory to its last sync: a created file vanishes, a renamed file has its
///   old name, a removed file is back (with its durable content). With
///   [`CrashOptions::metadata_prefix`], a random prefix of each directory's unsynced changes
///   survives, in order, as a journalling file system may have committed them on its own.
///   Each rename is atomic. Directories created by [`Storage::create_dir_all`] are entries of
///   their parent in the same way; a directory whose parent is not on the disk is a durable
///   root. Syncing such an outside directory succeeds and does nothing.
/// - **Failures** ([`SimDisk::inject`], [`SimDisk::set_full`]). A failed append or write leaves the first half of its
///   bytes written; a failed rename, removal, truncation or directory creation changes nothing;
///   a failed directory sync makes nothing durable. A failed [`Storage::sync_data`] behaves like
///   Linux after a writeback error: the dirty bytes stay readable but are never written, and a
///   later sync reports success while those bytes read back, after a crash, as what was on the
///   disk before (zeros past its old end). This is why a failed sync must never be retried.
///
/// Only renames within one directory are supported; reads never fail.
#[derive(Debug, Clone, Default)]
pub struct SimDisk {
    state: Arc<Mutex<SimState>>,
}

/// What survives a [`SimDisk::crash_with`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CrashOptions {
    /// Keep a random prefix of each file's unsynced appends (a torn tail) instead of none.
    pub torn_tails: bool,
    /// Keep a random prefix of each directory's unsynced changes (creations, renames,
    /// removals) instead of none.
    pub metadata_prefix: bool,
    /// Seed of the random choices.
    pub seed: u64,
}

/// Which operations an injected fault may hit (see [`SimDisk::inject`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// [`Storage::append`], [`Storage::write_file`] or [`Storage::truncate`].
    Write,
    /// [`Storage::sync_data`] or [`Storage::sync_dir`].
    Sync,
    /// Any operation that changes the disk: writes, syncs, renames, removals, directory
    /// creation.
    Any,
}

impl FaultKind {
    fn matches(self, op: SimOp) -> bool {
        match self {
            FaultKind::Write => matches!(op, SimOp::Append | SimOp::WriteFile | SimOp::Truncate),
            FaultKind::Sync => matches!(op, SimOp::SyncData | SimOp::SyncDir),
            FaultKind::Any => op != SimOp::Read,
        }
    }
}

/// The kinds of operation a [`SimDisk`] performs, as counted in [`SimStats`] and recorded in
/// its trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SimOp {
    /// [`Storage::create_dir_all`].
    CreateDir,
    /// [`Storage::list_dir`], [`Storage::read`] or [`Storage::len`].
    Read,
    /// [`Storage::append`].
    Append,
    /// [`Storage::sync_data`].
    SyncData,
    /// [`Storage::write_file`].
    WriteFile,
    /// [`Storage::rename`].
    Rename,
    /// [`Storage::sync_dir`].
    SyncDir,
    /// [`Storage::remove`].
    Remove,
    /// [`Storage::truncate`].
    Truncate,
}

/// Operations performed on a [`SimDisk`] (failed ones included), for tests that count
/// system calls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SimStats {
    /// Appends.
    pub appends: u64,
    /// File syncs (`fdatasync`).
    pub data_syncs: u64,
    /// Whole-file writes.
    pub file_writes: u64,
    /// Directory syncs.
    pub dir_syncs: u64,
    /// Renames.
    pub renames: u64,
    /// Removals.
    pub removes: u64,
    /// Truncations.
    pub truncates: u64,
    /// Crashes.
    pub crashes: u64,
}

/// The visible and the durable content of every file of a [`SimDisk`], to compare a disk
/// before and after an operation that must not change it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct DiskImage {
    /// What reads return now.
    pub visible: BTreeMap<PathBuf, Vec<u8>>,
    /// What a crash (without torn tails or metadata prefixes) would leave.
    pub durable: BTreeMap<PathBuf, Vec<u8>>,
}

#[derive(Debug, Clone, Default)]
struct SimState {
    inodes: BTreeMap<u64, Inode>,
    next_inode: u64,
    dirs: BTreeMap<PathBuf, Dir>,
    fault: Option<(FaultKind, u32)>,
    /// Every write fails with `ENOSPC` while set.
    full: bool,
    stats: SimStats,
    trace: Vec<(SimOp, PathBuf)>,
}

#[derive(Debug, Clone, Default)]
struct Inode {
    data: Vec<u8>,
    durable: Vec<u8>,
    /// Byte ranges whose writeback failed: readable, never to be written (see the model).
    lost: Vec<Range<usize>>,
}

#[derive(Debug, Clone, Default)]
struct Dir {
    entries: BTreeMap<String, Entry>,
    durable: BTreeMap<String, Entry>,
    /// Changes since the last sync, in order.
    pending: Vec<DirOp>,
    /// Not an entry of a directory on this disk: durable by assumption.
    root: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Entry {
    File(u64),
    Dir,
}

#[derive(Debug, Clone)]
enum DirOp {
    Insert(String, Entry),
    Remove(String),
    Rename(String, String),
}

impl DirOp {
    fn apply(&self, entries: &mut BTreeMap<String, Entry>) {
        match self {
            DirOp::Insert(name, entry) => {
                entries.insert(name.clone(), *entry);
            }
            DirOp::Remove(name) => {
                entries.remove(name);
            }
            DirOp::Rename(from, to) => {
                if let Some(entry) = entries.remove(from) {
                    entries.insert(to.clone(), entry);
                }
            }
        }
    }
}

fn not_found(path: &Path) -> io::Error {
    io::Error::new(
        io::ErrorKind::NotFound,
        format!("{}: no such file or directory", path.display()),
    )
}

fn injected(op: SimOp, path: &Path) -> io::Error {
    io::Error::other(format!("injected failure of {op:?} on {}", path.display()))
}

/// The directory and the name of a path.
fn split(path: &Path) -> io::Result<(&Path, String)> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "not a file path"))?;
    Ok((path.parent().unwrap_or(Path::new("")), name.to_owned()))
}

impl SimDisk {
    /// An empty disk.
    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> MutexGuard<'_, SimState> {
        // The state is only changed by complete operations; a panic cannot leave half of one.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Power loss: everything not durable is dropped (see the model in [`SimDisk`]).
    pub fn crash(&self) {
        self.crash_with(CrashOptions::default());
    }

    /// Power loss, keeping random parts of what was not yet durable as `options` allow.
    pub fn crash_with(&self, options: CrashOptions) {
        let mut state = self.lock();
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        state.crash(options, &mut rng);
        state.stats.crashes += 1;
    }

    /// Makes one operation of `kind` fail: `after` matching operations succeed first. Replaces
    /// any fault not yet triggered.
    pub fn inject(&self, kind: FaultKind, after: u32) {
        self.lock().fault = Some((kind, after));
    }

    /// A full disk: while `full`, every append and file write fails with `ENOSPC` (leaving
    /// half its bytes, like any failed write); clearing it frees the space.
    pub fn set_full(&self, full: bool) {
        self.lock().full = full;
    }

    /// Removes a fault that has not triggered yet.
    pub fn clear_faults(&self) {
        self.lock().fault = None;
    }

    /// True while an injected fault waits to trigger.
    pub fn fault_pending(&self) -> bool {
        self.lock().fault.is_some()
    }

    /// Operations performed so far.
    pub fn stats(&self) -> SimStats {
        self.lock().stats
    }

    /// The operations performed since the last call, in order, with their paths (reads
    /// excluded).
    pub fn take_trace(&self) -> Vec<(SimOp, PathBuf)> {
        std::mem::take(&mut self.lock().trace)
    }

    /// Every file's visible and durable content.
    pub fn image(&self) -> DiskImage {
        let state = self.lock();
        let mut after = state.clone();
        after.crash(CrashOptions::default(), &mut ChaCha8Rng::seed_from_u64(0));
        DiskImage {
            visible: state.files(),
            durable: after.files(),
        }
    }

    /// Bit rot: XORs `mask` into the byte at `offset` of a file, both in what reads return and
    /// in its durable content.
    pub fn corrupt(&self, path: &Path, offset: usize, mask: u8) -> io::Result<()> {
        let mut state = self.lock();
        let id = state.file(path)?;
        let inode = state.inodes.get_mut(&id).ok_or_else(|| not_found(path))?;
        for bytes in [&mut inode.data, &mut inode.durable] {
            if let Some(b) = bytes.get_mut(offset) {
                *b ^= mask;
            }
        }
        Ok(())
    }
}

impl SimState {
    /// Counts the operation, then fails it if an injected fault is due.
    fn begin(&mut self, op: SimOp, path: &Path) -> Result<(), io::Error> {
        let s = &mut self.stats;
        match op {
            SimOp::Append => s.appends += 1,
            SimOp::SyncData => s.data_syncs += 1,
            SimOp::WriteFile => s.file_writes += 1,
            SimOp::SyncDir => s.dir_syncs += 1,
            SimOp::Rename => s.renames += 1,
            SimOp::Remove => s.removes += 1,
            SimOp::Truncate => s.truncates += 1,
            SimOp::CreateDir | SimOp::Read => {}
        }
        if op != SimOp::Read {
            self.trace.push((op, path.to_path_buf()));
        }
        if self.full && matches!(op, SimOp::Append | SimOp::WriteFile) {
            return Err(io::Error::from_raw_os_error(libc::ENOSPC));
        }
        match &mut self.fault {
            Some((kind, after)) if kind.matches(op) => {
                if *after == 0 {
                    self.fault = None;
                    return Err(injected(op, path));
                }
                *after -= 1;
                Ok(())
            }
            _ => Ok(()),
        }
    }

    fn dir_mut(&mut self, dir: &Path) -> io::Result<&mut Dir> {
        self.dirs.get_mut(dir).ok_or_else(|| not_found(dir))
    }

    fn file(&self, path: &Path) -> io::Result<u64> {
        let (dir, name) = split(path)?;
        match self.dirs.get(dir).and_then(|d| d.entries.get(&name)) {
            Some(Entry::File(id)) => Ok(*id),
            Some(Entry::Dir) => Err(io::Error::new(
                io::ErrorKind::IsADirectory,
                format!("{} is a directory", path.display()),
            )),
            None => Err(not_found(path)),
        }
    }

    fn inode(&mut self, path: &Path) -> io::Result<&mut Inode> {
        let id = self.file(path)?;
        self.inodes.get_mut(&id).ok_or_else(|| not_found(path))
    }

    fn change(&mut self, dir: &Path, op: DirOp) -> io::Result<()> {
        let d = self.dir_mut(dir)?;
        op.apply(&mut d.entries);
        d.pending.push(op);
        Ok(())
    }

    /// Visible files by path.
    fn files(&self) -> BTreeMap<PathBuf, Vec<u8>> {
        let mut out = BTreeMap::new();
        for (path, dir) in &self.dirs {
            for (name, entry) in &dir.entries {
                if let Entry::File(id) = entry
                    && let Some(inode) = self.inodes.get(id)
                {
                    out.insert(path.join(name), inode.data.clone());
                }
            }
        }
        out
    }

    fn crash(&mut self, options: CrashOptions, rng: &mut ChaCha8Rng) {
        // Parents sort before their children, so a directory's survival is known before its
        // entries are looked at.
        let paths: Vec<PathBuf> = self.dirs.keys().cloned().collect();
        for path in &paths {
            if let Some(dir) = self.dirs.get_mut(path) {
                let mut entries = dir.durable.clone();
                if options.metadata_prefix {
                    let keep = rng.random_range(0..=dir.pending.len());
                    for op in &dir.pending[..keep] {
                        op.apply(&mut entries);
                    }
                }
                dir.pending.clear();
                dir.durable = entries.clone();
                dir.entries = entries;
            }
        }
        let mut alive: BTreeSet<PathBuf> = BTreeSet::new();
        for path in &paths {
            let Some(dir) = self.dirs.get(path) else {
                continue;
            };
            let survives = dir.root
                || match (path.parent(), path.file_name().and_then(|n| n.to_str())) {
                    (Some(parent), Some(name)) => {
                        alive.contains(parent)
                            && self
                                .dirs
                                .get(parent)
                                .is_some_and(|p| p.entries.get(name) == Some(&Entry::Dir))
                    }
                    _ => false,
                };
            if survives {
                alive.insert(path.clone());
            }
        }
        self.dirs.retain(|p, _| alive.contains(p));
        let referenced: BTreeSet<u64> = self
            .dirs
            .values()
            .flat_map(|d| d.entries.values())
            .filter_map(|e| match e {
                Entry::File(id) => Some(*id),
                Entry::Dir => None,
            })
            .collect();
        self.inodes.retain(|id, _| referenced.contains(id));
        for inode in self.inodes.values_mut() {
            let mut data = inode.durable.clone();
            let extends = inode.data.len() > data.len() && inode.data.starts_with(&data);
            if options.torn_tails && extends && inode.lost.is_empty() {
                let extra = inode.data.len() - data.len();
                let keep = rng.random_range(0..=extra);
                data.extend_from_slice(&inode.data[inode.durable.len()..][..keep]);
            }
            inode.durable = data.clone();
            inode.data = data;
            inode.lost.clear();
        }
    }

    /// Drops inodes that no name, visible or durable, refers to any more.
    fn collect(&mut self) {
        let referenced: BTreeSet<u64> = self
            .dirs
            .values()
            .flat_map(|d| d.entries.values().chain(d.durable.values()))
            .filter_map(|e| match e {
                Entry::File(id) => Some(*id),
                Entry::Dir => None,
            })
            .collect();
        self.inodes.retain(|id, _| referenced.contains(id));
    }
}

impl Storage for SimDisk {
    fn create_dir_all(&self, dir: &Path) -> io::Result<()> {
        let mut state = self.lock();
        state.begin(SimOp::CreateDir, dir)?;
        let mut ancestors: Vec<&Path> = dir
            .ancestors()
            .filter(|p| !p.as_os_str().is_empty())
            .collect();
        ancestors.reverse();
        for path in ancestors {
            if state.dirs.contains_key(path) {
                continue;
            }
            let parent = path.parent().filter(|p| state.dirs.contains_key(*p));
            match (parent, path.file_name().and_then(|n| n.to_str())) {
                (Some(parent), Some(name)) => {
                    if state
                        .dirs
                        .get(parent)
                        .is_some_and(|d| d.entries.contains_key(name))
                    {
                        return Err(io::Error::new(
                            io::ErrorKind::AlreadyExists,
                            format!("{} exists and is a file", path.display()),
                        ));
                    }
                    state.change(parent, DirOp::Insert(name.to_owned(), Entry::Dir))?;
                    state.dirs.insert(path.to_path_buf(), Dir::default());
                }
                _ => {
                    let root = Dir {
                        root: true,
                        ..Dir::default()
                    };
                    state.dirs.insert(path.to_path_buf(), root);
                }
            }
        }
        Ok(())
    }

    fn list_dir(&self, dir: &Path) -> io::Result<Vec<String>> {
        let mut state = self.lock();
        state.begin(SimOp::Read, dir)?;
        let d = state.dir_mut(dir)?;
        Ok(d.entries.keys().cloned().collect())
    }

    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        let mut state = self.lock();
        state.begin(SimOp::Read, path)?;
        Ok(state.inode(path)?.data.clone())
    }

    fn append(&self, path: &Path, data: &[u8]) -> io::Result<()> {
        let mut state = self.lock();
        state.inode(path)?;
        let outcome = state.begin(SimOp::Append, path);
        let inode = state.inode(path)?;
        match outcome {
            Ok(()) => {
                inode.data.extend_from_slice(data);
                Ok(())
            }
            Err(e) => {
                inode.data.extend_from_slice(&data[..data.len() / 2]);
                Err(e)
            }
        }
    }

    fn sync_data(&self, path: &Path) -> io::Result<()> {
        let mut state = self.lock();
        state.inode(path)?;
        let outcome = state.begin(SimOp::SyncData, path);
        let inode = state.inode(path)?;
        match outcome {
            Ok(()) => {
                let mut durable = inode.data.clone();
                for range in inode.lost.drain(..) {
                    for i in range {
                        if let Some(b) = durable.get_mut(i) {
                            *b = inode.durable.get(i).copied().unwrap_or(0);
                        }
                    }
                }
                inode.durable = durable;
                Ok(())
            }
            Err(e) => {
                let dirty = if inode.data.starts_with(&inode.durable) {
                    inode.durable.len()..inode.data.len()
                } else {
                    0..inode.data.len()
                };
                inode.lost.push(dirty);
                Err(e)
            }
        }
    }

    fn write_file(&self, path: &Path, data: &[u8]) -> io::Result<()> {
        let mut state = self.lock();
        let (dir, name) = split(path)?;
        state.dir_mut(dir)?;
        let outcome = state.begin(SimOp::WriteFile, path);
        let content = match &outcome {
            Ok(()) => data,
            Err(_) => &data[..data.len() / 2],
        };
        match state.file(path) {
            Ok(_) => {
                let inode = state.inode(path)?;
                inode.data = content.to_vec();
                inode.lost.clear();
            }
            Err(_) => {
                let id = state.next_inode;
                state.next_inode += 1;
                let inode = Inode {
                    data: content.to_vec(),
                    ..Inode::default()
                };
                state.inodes.insert(id, inode);
                state.change(dir, DirOp::Insert(name, Entry::File(id)))?;
            }
        }
        outcome
    }

    fn rename(&self, from: &Path, to: &Path) -> io::Result<()> {
        let mut state = self.lock();
        let (dir, from_name) = split(from)?;
        let (to_dir, to_name) = split(to)?;
        if dir != to_dir {
            return Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "SimDisk renames only within one directory",
            ));
        }
        state.file(from)?;
        state.begin(SimOp::Rename, from)?;
        state.change(dir, DirOp::Rename(from_name, to_name))?;
        state.collect();
        Ok(())
    }

    fn sync_dir(&self, dir: &Path) -> io::Result<()> {
        let mut state = self.lock();
        state.begin(SimOp::SyncDir, dir)?;
        if let Some(d) = state.dirs.get_mut(dir) {
            d.durable = d.entries.clone();
            d.pending.clear();
            state.collect();
        }
        Ok(())
    }

    fn remove(&self, path: &Path) -> io::Result<()> {
        let mut state = self.lock();
        let (dir, name) = split(path)?;
        state.file(path)?;
        state.begin(SimOp::Remove, path)?;
        state.change(dir, DirOp::Remove(name))?;
        state.collect();
        Ok(())
    }

    fn truncate(&self, path: &Path, len: u64) -> io::Result<()> {
        let mut state = self.lock();
        state.inode(path)?;
        state.begin(SimOp::Truncate, path)?;
        let inode = state.inode(path)?;
        let len = usize::try_from(len).map_err(|_| io::Error::other("length too large"))?;
        inode.data.resize(len, 0);
        for range in &mut inode.lost {
            range.end = range.end.min(len);
            range.start = range.start.min(range.end);
        }
        Ok(())
    }

    fn len(&self, path: &Path) -> io::Result<u64> {
        let mut state = self.lock();
        state.begin(SimOp::Read, path)?;
        Ok(state.inode(path)?.data.len() as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> PathBuf {
        PathBuf::from(s)
    }

    #[test]
    fn appended_bytes_are_durable_only_after_sync_data() {
        let disk = SimDisk::new();
        disk.create_dir_all(&p("/d")).unwrap();
        disk.sync_dir(&p("/")).unwrap();
        disk.write_file(&p("/d/f"), b"ab").unwrap();
        disk.sync_data(&p("/d/f")).unwrap();
        disk.sync_dir(&p("/d")).unwrap();
        disk.append(&p("/d/f"), b"cd").unwrap();
        assert_eq!(disk.read(&p("/d/f")).unwrap(), b"abcd");
        disk.crash();
        assert_eq!(disk.read(&p("/d/f")).unwrap(), b"ab");
        disk.append(&p("/d/f"), b"ef").unwrap();
        disk.sync_data(&p("/d/f")).unwrap();
        disk.crash();
        assert_eq!(disk.read(&p("/d/f")).unwrap(), b"abef");
    }

    #[test]
    fn a_created_file_needs_its_directory_synced() {
        let disk = SimDisk::new();
        disk.create_dir_all(&p("/d")).unwrap();
        disk.sync_dir(&p("/")).unwrap();
        disk.write_file(&p("/d/f"), b"x").unwrap();
        disk.sync_data(&p("/d/f")).unwrap();
        disk.crash();
        assert!(disk.read(&p("/d/f")).is_err());
        disk.write_file(&p("/d/f"), b"x").unwrap();
        disk.sync_dir(&p("/d")).unwrap();
        disk.crash();
        // The name survived but the content was never synced.
        assert_eq!(disk.read(&p("/d/f")).unwrap(), b"");
    }

    #[test]
    fn renames_and_removals_need_the_directory_synced() {
        let disk = SimDisk::new();
        disk.create_dir_all(&p("/d")).unwrap();
        disk.sync_dir(&p("/")).unwrap();
        for name in ["/d/a", "/d/b"] {
            disk.write_file(&p(name), name.as_bytes()).unwrap();
            disk.sync_data(&p(name)).unwrap();
        }
        disk.sync_dir(&p("/d")).unwrap();
        disk.rename(&p("/d/a"), &p("/d/c")).unwrap();
        disk.remove(&p("/d/b")).unwrap();
        disk.crash();
        let mut names = disk.list_dir(&p("/d")).unwrap();
        names.sort();
        assert_eq!(names, ["a", "b"]);
        assert_eq!(disk.read(&p("/d/b")).unwrap(), b"/d/b");
        disk.rename(&p("/d/a"), &p("/d/c")).unwrap();
        disk.sync_dir(&p("/d")).unwrap();
        disk.crash();
        assert_eq!(disk.read(&p("/d/c")).unwrap(), b"/d/a");
    }

    #[test]
    fn a_directory_needs_its_parent_synced() {
        let disk = SimDisk::new();
        disk.create_dir_all(&p("/data/m")).unwrap();
        disk.sync_dir(&p("/")).unwrap();
        disk.crash();
        assert!(disk.list_dir(&p("/data/m")).is_err());
        assert!(disk.list_dir(&p("/data")).is_ok());
        disk.create_dir_all(&p("/data/m")).unwrap();
        disk.sync_dir(&p("/data")).unwrap();
        disk.crash();
        assert!(disk.list_dir(&p("/data/m")).is_ok());
    }

    #[test]
    fn a_torn_tail_keeps_a_prefix_of_the_unsynced_append() {
        let mut lengths = BTreeSet::new();
        for seed in 0..64 {
            let disk = SimDisk::new();
            disk.create_dir_all(&p("/d")).unwrap();
            disk.sync_dir(&p("/")).unwrap();
            disk.sync_dir(&p("/")).unwrap();
            disk.write_file(&p("/d/f"), b"base").unwrap();
            disk.sync_data(&p("/d/f")).unwrap();
            disk.sync_dir(&p("/d")).unwrap();
            disk.append(&p("/d/f"), b"0123456789").unwrap();
            disk.crash_with(CrashOptions {
                torn_tails: true,
                metadata_prefix: false,
                seed,
            });
            let data = disk.read(&p("/d/f")).unwrap();
            assert!(b"base0123456789".starts_with(&data) && data.len() >= 4);
            lengths.insert(data.len());
        }
        assert!(lengths.len() > 3, "the tear point varies: {lengths:?}");
    }

    #[test]
    fn a_retried_sync_after_a_failed_one_reports_success_but_loses_the_data() {
        let disk = SimDisk::new();
        disk.create_dir_all(&p("/d")).unwrap();
        disk.sync_dir(&p("/")).unwrap();
        disk.write_file(&p("/d/f"), b"ab").unwrap();
        disk.sync_data(&p("/d/f")).unwrap();
        disk.sync_dir(&p("/d")).unwrap();
        disk.append(&p("/d/f"), b"cd").unwrap();
        disk.inject(FaultKind::Sync, 0);
        assert!(disk.sync_data(&p("/d/f")).is_err());
        assert!(disk.sync_data(&p("/d/f")).is_ok());
        assert_eq!(disk.read(&p("/d/f")).unwrap(), b"abcd");
        disk.crash();
        assert_eq!(disk.read(&p("/d/f")).unwrap(), b"ab\0\0");
    }

    #[test]
    fn injected_faults_skip_then_fail_once() {
        let disk = SimDisk::new();
        disk.create_dir_all(&p("/d")).unwrap();
        disk.sync_dir(&p("/")).unwrap();
        disk.write_file(&p("/d/f"), b"").unwrap();
        disk.inject(FaultKind::Write, 1);
        disk.append(&p("/d/f"), b"ab").unwrap();
        assert!(disk.append(&p("/d/f"), b"cdef").is_err());
        disk.append(&p("/d/f"), b"g").unwrap();
        assert_eq!(disk.read(&p("/d/f")).unwrap(), b"abcdg");
        assert!(!disk.fault_pending());
    }
}
