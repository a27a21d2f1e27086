//! Byte layouts of log segments, records and snapshots (documented in the module docs).

use crate::engine::{DATUM_FIELDS, DEFAULT_JOINTS, MAX_JOINTS, Memory, State};

use super::error::Damage;

/// Magic bytes of a log segment.
pub(crate) const SEGMENT_MAGIC: [u8; 4] = *b"SDMW";
/// Format version of log segments and their records.
pub(crate) const SEGMENT_FORMAT: u32 = 1;
/// Bytes of a segment header: magic, format, first sequence number, CRC.
pub(crate) const SEGMENT_HEADER_LEN: usize = 20;
/// Bytes of a record frame's header: length, sequence number, header CRC, payload CRC.
pub(crate) const FRAME_HEADER_LEN: usize = 20;
/// Largest payload a frame may announce; anything longer is damage, not a record.
pub(crate) const MAX_PAYLOAD: u32 = 1 << 20;

/// Magic bytes of a snapshot file.
pub(crate) const SNAPSHOT_MAGIC: [u8; 4] = *b"SDMS";
/// Format version of snapshot files.
pub(crate) const SNAPSHOT_FORMAT: u32 = 1;
/// Bytes of a snapshot header.
pub(crate) const SNAPSHOT_HEADER_LEN: usize = 40;

const TAG_OBSERVE_V1: u8 = 1;
const TAG_END_SEQUENCE_V1: u8 = 2;
/// A state of up to eight joints: every joint slot, then the pose.
const TAG_OBSERVE_V2: u8 = 3;
/// Six joints and the pose: how a state with nothing past its sixth joint is still logged,
/// so that a six-joint memory's log is byte for byte what it was.
const OBSERVE_V1_LEN: usize = 1 + 4 + 4 + (DEFAULT_JOINTS + 6) * 8;
const OBSERVE_V2_LEN: usize = 1 + 4 + 4 + DATUM_FIELDS * 8;
const END_SEQUENCE_V1_LEN: usize = 1 + 4;

/// One logical operation of the write-ahead log.
///
/// Each variant is encoded under a type tag that also fixes its layout version, so a later
/// version adds variants (or new layouts of old ones) under new tags and still reads old logs.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Record {
    /// A state streamed or written with an acknowledgement ([`Memory::observe`]).
    Observe(State),
    /// The end of a sequence ([`Memory::end_sequence`] of an open sequence).
    EndSequence(u32),
}

impl Record {
    fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Record::Observe(s) => {
                let six = s.used_joints() <= DEFAULT_JOINTS;
                out.push(if six { TAG_OBSERVE_V1 } else { TAG_OBSERVE_V2 });
                out.extend_from_slice(&s.seq_id.to_le_bytes());
                out.extend_from_slice(&s.index.to_le_bytes());
                let joints = if six { DEFAULT_JOINTS } else { MAX_JOINTS };
                for v in s.joints[..joints].iter().chain(&s.pose) {
                    out.extend_from_slice(&v.to_bits().to_le_bytes());
                }
            }
            Record::EndSequence(seq_id) => {
                out.push(TAG_END_SEQUENCE_V1);
                out.extend_from_slice(&seq_id.to_le_bytes());
            }
        }
    }

    fn decode(payload: &[u8]) -> Result<Self, Damage> {
        let tag = payload.first().copied().ok_or(Damage::Length {
            expected: 1,
            found: 0,
        })?;
        let expect = |len: usize| {
            if payload.len() == len {
                Ok(())
            } else {
                Err(Damage::Length {
                    expected: len as u64,
                    found: payload.len() as u64,
                })
            }
        };
        match tag {
            TAG_OBSERVE_V1 | TAG_OBSERVE_V2 => {
                let joints = if tag == TAG_OBSERVE_V1 {
                    expect(OBSERVE_V1_LEN)?;
                    DEFAULT_JOINTS
                } else {
                    expect(OBSERVE_V2_LEN)?;
                    MAX_JOINTS
                };
                let value = |k: usize| f64::from_bits(u64_at(payload, 9 + 8 * k));
                let mut state = State::new(u32_at(payload, 1), u32_at(payload, 5), [], [0.0; 6]);
                for (k, j) in state.joints[..joints].iter_mut().enumerate() {
                    *j = value(k);
                }
                for (k, p) in state.pose.iter_mut().enumerate() {
                    *p = value(joints + k);
                }
                Ok(Record::Observe(state))
            }
            TAG_END_SEQUENCE_V1 => {
                expect(END_SEQUENCE_V1_LEN)?;
                Ok(Record::EndSequence(u32_at(payload, 1)))
            }
            other => Err(Damage::UnknownRecord(other)),
        }
    }
}

/// Little-endian u32 at `at`; the caller has checked the length.
fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}

/// Little-endian u64 at `at`; the caller has checked the length.
fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// `wal-<first seq>.log`, zero-padded to 20 digits so that names sort like numbers.
pub(crate) fn segment_name(first_seq: u64) -> String {
    format!("wal-{first_seq:020}.log")
}

/// `snap-<seq>.bin`.
pub(crate) fn snapshot_name(seq: u64) -> String {
    format!("snap-{seq:020}.bin")
}

/// `snap-<seq>.tmp`, the snapshot before its atomic rename.
pub(crate) fn snapshot_tmp_name(seq: u64) -> String {
    format!("snap-{seq:020}.tmp")
}

/// `wal-<first seq>.tmp`, a segment rewritten by recovery before its atomic rename.
pub(crate) fn segment_tmp_name(first_seq: u64) -> String {
    format!("wal-{first_seq:020}.tmp")
}

/// A file name of the memory's directory, classified.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FileKind {
    Segment(u64),
    Snapshot(u64),
    /// A temporary snapshot or segment: never relied on, removed by recovery.
    Tmp,
}

pub(crate) fn classify(name: &str) -> Option<FileKind> {
    let number = |s: &str| {
        (s.len() == 20 && s.bytes().all(|b| b.is_ascii_digit()))
            .then(|| s.parse::<u64>().ok())
            .flatten()
    };
    if let Some(n) = name
        .strip_prefix("wal-")
        .and_then(|s| s.strip_suffix(".log"))
    {
        return number(n).map(FileKind::Segment);
    }
    if let Some(n) = name
        .strip_prefix("wal-")
        .and_then(|s| s.strip_suffix(".tmp"))
    {
        return number(n).map(|_| FileKind::Tmp);
    }
    if let Some(n) = name
        .strip_prefix("snap-")
        .and_then(|s| s.strip_suffix(".bin"))
    {
        return number(n).map(FileKind::Snapshot);
    }
    if let Some(n) = name
        .strip_prefix("snap-")
        .and_then(|s| s.strip_suffix(".tmp"))
    {
        return number(n).map(|_| FileKind::Tmp);
    }
    None
}

pub(crate) fn segment_header(first_seq: u64) -> [u8; SEGMENT_HEADER_LEN] {
    let mut h = [0; SEGMENT_HEADER_LEN];
    h[0..4].copy_from_slice(&SEGMENT_MAGIC);
    h[4..8].copy_from_slice(&SEGMENT_FORMAT.to_le_bytes());
    h[8..16].copy_from_slice(&first_seq.to_le_bytes());
    let crc = crc32fast::hash(&h[0..16]);
    h[16..20].copy_from_slice(&crc.to_le_bytes());
    h
}

/// Appends one framed record to `out`.
pub(crate) fn encode_frame(seq: u64, record: &Record, out: &mut Vec<u8>) {
    let start = out.len();
    out.resize(start + FRAME_HEADER_LEN, 0);
    record.encode(out);
    let payload_len = (out.len() - start - FRAME_HEADER_LEN) as u32;
    let payload_crc = crc32fast::hash(&out[start + FRAME_HEADER_LEN..]);
    let h = &mut out[start..start + FRAME_HEADER_LEN];
    h[0..4].copy_from_slice(&payload_len.to_le_bytes());
    h[4..12].copy_from_slice(&seq.to_le_bytes());
    let header_crc = crc32fast::hash(&h[0..12]);
    h[12..16].copy_from_slice(&header_crc.to_le_bytes());
    h[16..20].copy_from_slice(&payload_crc.to_le_bytes());
}

/// A valid record found in a segment.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Found {
    pub(crate) seq: u64,
    pub(crate) offset: u64,
    pub(crate) record: Record,
}

/// How the scan of a segment ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum End {
    /// Every byte belongs to a valid record.
    Clean,
    /// The data from `offset` on can only be an interrupted write: an incomplete header or
    /// frame, a frame failing its checksum that reaches the end of the file, or zeros to the
    /// end (space allocated but never written).
    Torn { offset: u64, damage: Damage },
    /// Damage followed by more data.
    Corrupt { offset: u64, damage: Damage },
}

/// The records of a segment.
#[derive(Debug, Clone)]
pub(crate) struct SegmentScan {
    pub(crate) records: Vec<Found>,
    pub(crate) end: End,
}

fn all_zero(b: &[u8]) -> bool {
    b.iter().all(|&x| x == 0)
}

/// Reads a segment whose name says it starts at `first_seq`.
pub(crate) fn scan_segment(data: &[u8], first_seq: u64) -> SegmentScan {
    let mut records = Vec::new();
    let torn = |offset: usize, damage| End::Torn {
        offset: offset as u64,
        damage,
    };
    let corrupt = |offset: usize, damage| End::Corrupt {
        offset: offset as u64,
        damage,
    };
    if data.len() < SEGMENT_HEADER_LEN {
        let end = torn(0, Damage::IncompleteHeader);
        return SegmentScan { records, end };
    }
    let h = &data[..SEGMENT_HEADER_LEN];
    let header_damage = if crc32fast::hash(&h[0..16]) != u32_at(h, 16) {
        Some(Damage::HeaderChecksum)
    } else if h[0..4] != SEGMENT_MAGIC {
        Some(Damage::BadMagic)
    } else if u32_at(h, 4) != SEGMENT_FORMAT {
        Some(Damage::UnsupportedFormat(u32_at(h, 4)))
    } else if u64_at(h, 8) != first_seq {
        Some(Damage::Sequence {
            expected: first_seq,
            found: u64_at(h, 8),
        })
    } else {
        None
    };
    if let Some(damage) = header_damage {
        let end = if all_zero(data) && damage == Damage::HeaderChecksum {
            torn(0, damage)
        } else {
            corrupt(0, damage)
        };
        return SegmentScan { records, end };
    }
    let mut at = SEGMENT_HEADER_LEN;
    let mut expected = first_seq;
    let end = loop {
        let rest = &data[at..];
        if rest.is_empty() {
            break End::Clean;
        }
        if all_zero(rest) {
            break torn(at, Damage::IncompleteRecord);
        }
        if rest.len() < FRAME_HEADER_LEN {
            break torn(at, Damage::IncompleteRecord);
        }
        let len = u32_at(rest, 0);
        let seq = u64_at(rest, 4);
        if crc32fast::hash(&rest[0..12]) != u32_at(rest, 12) {
            // The length is not to be trusted, so only a header that ends the file may be torn.
            break if rest.len() == FRAME_HEADER_LEN {
                torn(at, Damage::HeaderChecksum)
            } else {
                corrupt(at, Damage::HeaderChecksum)
            };
        }
        if len > MAX_PAYLOAD {
            break corrupt(
                at,
                Damage::Length {
                    expected: u64::from(MAX_PAYLOAD),
                    found: u64::from(len),
                },
            );
        }
        let frame_end = FRAME_HEADER_LEN + len as usize;
        if rest.len() < frame_end {
            break torn(at, Damage::IncompleteRecord);
        }
        let payload = &rest[FRAME_HEADER_LEN..frame_end];
        if crc32fast::hash(payload) != u32_at(rest, 16) {
            break if rest.len() == frame_end {
                torn(at, Damage::PayloadChecksum)
            } else {
                corrupt(at, Damage::PayloadChecksum)
            };
        }
        if seq != expected {
            break corrupt(
                at,
                Damage::Sequence {
                    expected,
                    found: seq,
                },
            );
        }
        match Record::decode(payload) {
            Ok(record) => records.push(Found {
                seq,
                offset: at as u64,
                record,
            }),
            Err(damage) => break corrupt(at, damage),
        }
        expected += 1;
        at += frame_end;
    };
    SegmentScan { records, end }
}

/// The header of a snapshot file and the file's bytes.
pub(crate) fn encode_snapshot(seq: u64, unix_ms: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(SNAPSHOT_HEADER_LEN + payload.len());
    out.extend_from_slice(&SNAPSHOT_MAGIC);
    out.extend_from_slice(&SNAPSHOT_FORMAT.to_le_bytes());
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(&unix_ms.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    let header_crc = crc32fast::hash(&out[0..36]);
    out.extend_from_slice(&header_crc.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// A decoded snapshot file.
#[derive(Debug)]
pub(crate) struct LoadedSnapshot {
    pub(crate) memory: Memory,
    pub(crate) unix_ms: u64,
}

/// Decodes a snapshot file whose name says it is at `seq`.
pub(crate) fn decode_snapshot(data: &[u8], seq: u64) -> Result<LoadedSnapshot, Damage> {
    let (unix_ms, payload) = check_snapshot(data, seq)?;
    let memory = Memory::from_bytes(payload).map_err(|e| Damage::Decode(e.to_string()))?;
    Ok(LoadedSnapshot { memory, unix_ms })
}

/// Checks a snapshot file's header and checksums without decoding the memory: its time
/// written and its payload ([`Memory::to_bytes`]).
pub(crate) fn check_snapshot(data: &[u8], seq: u64) -> Result<(u64, &[u8]), Damage> {
    if data.len() < SNAPSHOT_HEADER_LEN {
        return Err(Damage::IncompleteHeader);
    }
    if crc32fast::hash(&data[0..36]) != u32_at(data, 36) {
        return Err(Damage::HeaderChecksum);
    }
    if data[0..4] != SNAPSHOT_MAGIC {
        return Err(Damage::BadMagic);
    }
    if u32_at(data, 4) != SNAPSHOT_FORMAT {
        return Err(Damage::UnsupportedFormat(u32_at(data, 4)));
    }
    if u64_at(data, 8) != seq {
        return Err(Damage::Sequence {
            expected: seq,
            found: u64_at(data, 8),
        });
    }
    let unix_ms = u64_at(data, 16);
    let payload_len = u64_at(data, 24);
    let payload = &data[SNAPSHOT_HEADER_LEN..];
    if payload.len() as u64 != payload_len {
        return Err(Damage::Length {
            expected: payload_len,
            found: payload.len() as u64,
        });
    }
    if crc32fast::hash(payload) != u32_at(data, 32) {
        return Err(Damage::PayloadChecksum);
    }
    Ok((unix_ms, payload))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(i: u32) -> State {
        State::new(
            3,
            i,
            [1.5, -2.0, f64::from(i), 0.0, 45.0, -0.1],
            [0.1, 0.2, 0.3, 10.0, 20.0, 30.0],
        )
    }

    fn segment(records: &[Record]) -> Vec<u8> {
        let mut data = segment_header(7).to_vec();
        for (k, r) in records.iter().enumerate() {
            encode_frame(7 + k as u64, r, &mut data);
        }
        data
    }

    #[test]
    fn records_round_trip_bit_for_bit() {
        let records = [
            Record::Observe(state(1)),
            Record::EndSequence(3),
            Record::Observe(State::new(u32::MAX, 0, [-0.0; 6], [f64::MIN_POSITIVE; 6])),
        ];
        let scan = scan_segment(&segment(&records), 7);
        assert_eq!(scan.end, End::Clean);
        let got: Vec<Record> = scan.records.iter().map(|f| f.record).collect();
        assert_eq!(got.len(), 3);
        for (a, b) in got.iter().zip(&records) {
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
        assert_eq!(scan.records[1].seq, 8);
        assert_eq!(
            scan.records[1].offset as usize,
            SEGMENT_HEADER_LEN + FRAME_HEADER_LEN + OBSERVE_V1_LEN
        );
    }

    #[test]
    fn every_cut_of_the_last_record_is_a_torn_tail_at_its_start() {
        let data = segment(&[Record::Observe(state(1)), Record::Observe(state(2))]);
        let last = SEGMENT_HEADER_LEN + FRAME_HEADER_LEN + OBSERVE_V1_LEN;
        for cut in last + 1..data.len() {
            let scan = scan_segment(&data[..cut], 7);
            assert!(
                matches!(scan.end, End::Torn { offset, .. } if offset as usize == last),
                "cut {cut}: {:?}",
                scan.end
            );
            assert_eq!(scan.records.len(), 1);
        }
    }

    #[test]
    fn a_flipped_byte_before_the_last_record_is_corruption() {
        let data = segment(&[Record::Observe(state(1)), Record::Observe(state(2))]);
        let last = SEGMENT_HEADER_LEN + FRAME_HEADER_LEN + OBSERVE_V1_LEN;
        for at in SEGMENT_HEADER_LEN..last {
            let mut bad = data.clone();
            bad[at] ^= 0x10;
            let scan = scan_segment(&bad, 7);
            assert!(
                matches!(scan.end, End::Corrupt { offset, .. } if offset as usize == SEGMENT_HEADER_LEN),
                "byte {at}: {:?}",
                scan.end
            );
        }
    }

    #[test]
    fn names_sort_numerically_and_classify() {
        assert!(segment_name(9) < segment_name(10));
        assert_eq!(classify(&segment_name(42)), Some(FileKind::Segment(42)));
        assert_eq!(
            classify(&snapshot_name(u64::MAX)),
            Some(FileKind::Snapshot(u64::MAX))
        );
        assert_eq!(classify(&snapshot_tmp_name(1)), Some(FileKind::Tmp));
        assert_eq!(classify(&segment_tmp_name(1)), Some(FileKind::Tmp));
        assert_eq!(classify("wal-1.log"), None);
        assert_eq!(classify("notes.txt"), None);
    }
}
