//! The manifest: which log segments a memory has and how far its log is known to be durable,
//! so that recovery can tell a deleted or shortened log from a memory that never had more.
//!
//! Without it the directory is all recovery knows: a deleted only segment looks like an empty
//! log and a deleted last segment like a shorter one. The manifest is rewritten at the moments
//! the set of segments or the durable point moves in a way that matters — creation, snapshot
//! (with its rotation), recovery, and a periodic checkpoint — never per write.

use std::path::Path;

use super::error::{Damage, StorageFailure, StorageOp};
use super::storage::Storage;

/// The manifest's file name in a memory's directory.
pub(crate) const MANIFEST_NAME: &str = "MANIFEST";
/// The manifest being replaced (written, synced, then renamed over [`MANIFEST_NAME`]).
pub(crate) const MANIFEST_TMP_NAME: &str = "MANIFEST.tmp";
const MAGIC: [u8; 4] = *b"SDMM";
const FORMAT: u32 = 1;
/// Magic, format, snapshot, durable point, segment count.
const HEADER_LEN: usize = 4 + 4 + 8 + 8 + 4;
/// More segments than a memory ever has live; a larger count is damage.
const MAX_SEGMENTS: u32 = 1 << 16;

/// What a memory's directory held when the manifest was last written.
///
/// Layout (little-endian): `0..4` magic `SDMM` · `4..8` format (u32, 1) · `8..16` the
/// snapshot's sequence number · `16..24` the durable point: every record up to it was synced
/// · `24..28` segment count `n` (u32) · `n` × the first sequence number of a live segment
/// (u64, ascending) · CRC-32 of everything before it (u32).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Manifest {
    pub(crate) snapshot: u64,
    pub(crate) durable: u64,
    pub(crate) segments: Vec<u64>,
}

impl Manifest {
    pub(crate) fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER_LEN + 8 * self.segments.len() + 4);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT.to_le_bytes());
        out.extend_from_slice(&self.snapshot.to_le_bytes());
        out.extend_from_slice(&self.durable.to_le_bytes());
        let n = u32::try_from(self.segments.len()).unwrap_or(u32::MAX);
        out.extend_from_slice(&n.to_le_bytes());
        for first in &self.segments {
            out.extend_from_slice(&first.to_le_bytes());
        }
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    pub(crate) fn decode(data: &[u8]) -> Result<Self, Damage> {
        let u32_at = |i: usize| {
            data.get(i..i + 4)
                .and_then(|b| b.try_into().ok())
                .map(u32::from_le_bytes)
        };
        let u64_at = |i: usize| {
            data.get(i..i + 8)
                .and_then(|b| b.try_into().ok())
                .map(u64::from_le_bytes)
        };
        if data.len() < HEADER_LEN + 4 {
            return Err(Damage::IncompleteHeader);
        }
        if data[..4] != MAGIC {
            return Err(Damage::BadMagic);
        }
        let format = u32_at(4).ok_or(Damage::IncompleteHeader)?;
        if format != FORMAT {
            return Err(Damage::UnsupportedFormat(format));
        }
        let n = u32_at(24).ok_or(Damage::IncompleteHeader)?;
        if n > MAX_SEGMENTS {
            return Err(Damage::Length {
                expected: u64::from(MAX_SEGMENTS),
                found: u64::from(n),
            });
        }
        let body = HEADER_LEN + 8 * n as usize;
        if data.len() != body + 4 {
            return Err(Damage::Length {
                expected: (body + 4) as u64,
                found: data.len() as u64,
            });
        }
        if u32_at(body) != Some(crc32fast::hash(&data[..body])) {
            return Err(Damage::PayloadChecksum);
        }
        let segments: Vec<u64> = (0..n as usize)
            .filter_map(|k| u64_at(HEADER_LEN + 8 * k))
            .collect();
        if segments.windows(2).any(|w| w[0] >= w[1]) {
            return Err(Damage::Decode("segments out of order".into()));
        }
        Ok(Self {
            snapshot: u64_at(8).ok_or(Damage::IncompleteHeader)?,
            durable: u64_at(16).ok_or(Damage::IncompleteHeader)?,
            segments,
        })
    }
}

/// Replaces the manifest atomically: `MANIFEST.tmp` written and synced, renamed over
/// `MANIFEST`, the directory synced. A crash leaves the old manifest or the new one.
pub(crate) fn write_manifest<S: Storage>(
    storage: &S,
    dir: &Path,
    manifest: &Manifest,
) -> Result<(), StorageFailure> {
    let tmp = dir.join(MANIFEST_TMP_NAME);
    let file = dir.join(MANIFEST_NAME);
    let at =
        |r: std::io::Result<()>, op, path: &Path| r.map_err(|e| StorageFailure::new(op, path, e));
    at(
        storage.write_file(&tmp, &manifest.encode()),
        StorageOp::WriteFile,
        &tmp,
    )?;
    at(storage.sync_data(&tmp), StorageOp::SyncData, &tmp)?;
    at(storage.rename(&tmp, &file), StorageOp::Rename, &tmp)?;
    at(storage.sync_dir(dir), StorageOp::SyncDir, dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_manifest_round_trips_and_any_flipped_bit_is_detected() {
        let m = Manifest {
            snapshot: 120,
            durable: 345,
            segments: vec![121, 300],
        };
        let bytes = m.encode();
        assert_eq!(Manifest::decode(&bytes), Ok(m));
        for i in 0..bytes.len() {
            let mut bad = bytes.clone();
            bad[i] ^= 0x10;
            assert!(Manifest::decode(&bad).is_err(), "byte {i}");
        }
        assert!(Manifest::decode(&bytes[..bytes.len() - 1]).is_err());
    }
}
