//! What became of every stream's samples, and which stream owns which open sequence.
//!
//! A stream is the samples of one client publisher (`stream_id`), numbered 0, 1, 2, … by
//! `stream_seq`. The daemon notes, per stream, where the numbers had holes and which samples
//! it refused, and hands that to the stream's next barrier (`Flush`, `EndSequence`) as a
//! [`WireStreamReport`], each event once. Nothing refused or lost is only a counter.

use std::collections::BTreeMap;
use std::time::Instant;

use iceoryx2::identifiers::UniquePublisherId;
use sdm_proto::{REPORT_RANGES, REPORT_REFUSED, WireStreamReport};

/// Streams remembered at most; the least recently active is forgotten first (a client that
/// comes back after that is treated as a stream joining under way).
const MAX_STREAMS: usize = 4096;
/// Refusal reasons kept for a report's message.
const MAX_REASONS: usize = 3;

/// Events of one stream not yet reported.
#[derive(Debug, Default, Clone)]
struct Pending {
    missing: u64,
    ranges: Vec<[u64; 2]>,
    refused: u64,
    refused_seqs: Vec<u64>,
    reasons: Vec<String>,
    applied: u64,
}

#[derive(Debug, Clone)]
struct Track {
    /// The `stream_seq` expected next.
    next: u64,
    /// The first `stream_seq` this process received.
    first: u64,
    /// The publisher the samples come from (to tell whether the stream is still alive).
    publisher: UniquePublisherId,
    /// Samples from `next` on are owed: this process met the stream with a sample numbered
    /// above the publisher's `confirmed` (it restarted under the stream, and the ones in
    /// between went to its predecessor). Nothing is applied until `next` comes again.
    owed: bool,
    /// The highest sample held back (dropped unapplied) while owed.
    held_last: u64,
    /// A barrier has answered `resend-needed`: the next that finds the stream still owed
    /// gives up on the owed samples (the publisher does not have them) and calls them lost.
    resend_asked: bool,
    last_active: Instant,
    pending: Pending,
}

/// How a sample's number relates to what the stream sent before.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Arrival {
    /// The next number (or the first sample of a stream this process has not seen).
    InOrder,
    /// Numbers before this one never arrived.
    AfterGap {
        /// How many are missing.
        lost: u64,
    },
    /// A number at or below one already seen: out of order, refused — unless it is resent.
    Late {
        /// The highest number seen before.
        last: u64,
    },
    /// The first samples this process gets of a stream start above the publisher's
    /// `confirmed`: the samples in between are owed, and this one is held back — dropped
    /// unapplied, to come again after them.
    Owed {
        /// The first owed number.
        from: u64,
    },
}

/// The streams of one memory.
#[derive(Debug, Default)]
pub(crate) struct Streams {
    tracks: BTreeMap<u64, Track>,
    /// Open sequence → the stream that opened it.
    owners: BTreeMap<u32, u64>,
}

impl Streams {
    /// Streams seen (and still remembered).
    pub(crate) fn len(&self) -> usize {
        self.tracks.len()
    }

    /// Notes the arrival of sample `seq` of `stream_id` from `publisher`, whose samples
    /// below `confirmed` are done (confirmed by a barrier, here or in an earlier process).
    pub(crate) fn arrive(
        &mut self,
        stream_id: u64,
        seq: u64,
        confirmed: u64,
        publisher: UniquePublisherId,
    ) -> Arrival {
        let now = Instant::now();
        if !self.tracks.contains_key(&stream_id) && self.tracks.len() >= MAX_STREAMS {
            self.forget_least_active();
        }
        // A stream met for the first time starts where its publisher's unconfirmed samples
        // start, not at whatever sample happens to arrive first: a daemon that restarted
        // under a stream must get the samples its predecessor never confirmed, and a stream
        // whose first sample is 5 has not silently begun at 5.
        let new = !self.tracks.contains_key(&stream_id);
        let track = self.tracks.entry(stream_id).or_insert_with(|| Track {
            next: confirmed,
            first: seq,
            publisher,
            owed: false,
            held_last: 0,
            resend_asked: false,
            last_active: now,
            pending: Pending::default(),
        });
        track.last_active = now;
        track.publisher = publisher;
        track.first = track.first.min(seq);
        let mut lost = 0;
        if confirmed > track.next {
            // The publisher calls samples confirmed that this process never received (only
            // a publisher that breaks the contract does): they are a gap, not owed.
            lost = confirmed - track.next;
            let p = &mut track.pending;
            p.missing = p.missing.saturating_add(lost);
            if p.ranges.len() < REPORT_RANGES {
                p.ranges.push([track.next, confirmed - 1]);
            }
            track.next = confirmed;
            track.owed = false;
        }
        if seq > track.next && (new || track.owed) {
            // The publisher still holds `next` (it is at or above `confirmed`): ask for it
            // again rather than apply this one out of order.
            track.owed = true;
            track.held_last = track.held_last.max(seq);
            return Arrival::Owed { from: track.next };
        }
        if seq < track.next {
            // A resent sample this process has had (applied, or dropped as a duplicate of
            // what its predecessor applied).
            return Arrival::Late {
                last: track.next - 1,
            };
        }
        track.owed = false;
        track.resend_asked = false;
        if seq > track.next {
            // Samples lost on the way on a stream this process follows: a gap.
            let skipped = seq - track.next;
            lost += skipped;
            let p = &mut track.pending;
            p.missing = p.missing.saturating_add(skipped);
            if p.ranges.len() < REPORT_RANGES {
                p.ranges.push([track.next, seq - 1]);
            }
        }
        // Saturating: a stream never sends 2^64 samples, but a hostile one may claim to.
        track.next = seq.saturating_add(1);
        if lost == 0 {
            Arrival::InOrder
        } else {
            Arrival::AfterGap { lost }
        }
    }

    /// Whether the barrier at `seq` must answer `resend-needed`, and from which sample: the
    /// stream owes samples (this process met it above its `confirmed`), or this process has
    /// no sample of it at all (0: "from your first unconfirmed one"; samples of it still on
    /// their way then arrive twice, and the second copy, flagged resent, is dropped as a
    /// duplicate).
    ///
    /// A second barrier that finds the stream still owed, with nothing sent again since the
    /// first, gives up on the owed samples — the publisher does not have them (it started
    /// late, or lost them): they and the held-back ones become a gap, reported by this
    /// barrier, and `None` is returned.
    pub(crate) fn resend_needed(&mut self, stream_id: u64, seq: u64) -> Option<u64> {
        let Some(t) = self.tracks.get_mut(&stream_id) else {
            return Some(0);
        };
        if !t.owed || t.next > seq {
            return None;
        }
        if !t.resend_asked {
            t.resend_asked = true;
            return Some(t.next);
        }
        let last = t.held_last.max(t.next);
        let p = &mut t.pending;
        p.missing = p.missing.saturating_add(last + 1 - t.next);
        if p.ranges.len() < REPORT_RANGES {
            p.ranges.push([t.next, last]);
        }
        t.next = last.saturating_add(1);
        t.owed = false;
        t.resend_asked = false;
        None
    }

    fn forget_least_active(&mut self) {
        if let Some((&id, _)) = self.tracks.iter().min_by_key(|(_, t)| t.last_active) {
            self.tracks.remove(&id);
            self.owners.retain(|_, owner| *owner != id);
        }
    }

    /// The sample was applied (or merged, or dropped as a duplicate).
    pub(crate) fn applied(&mut self, stream_id: u64) {
        if let Some(t) = self.tracks.get_mut(&stream_id) {
            t.pending.applied += 1;
        }
    }

    /// The sample `seq` was refused for `reason`.
    pub(crate) fn refused(&mut self, stream_id: u64, seq: u64, reason: &str) {
        let Some(t) = self.tracks.get_mut(&stream_id) else {
            return;
        };
        let p = &mut t.pending;
        p.refused += 1;
        if p.refused_seqs.len() < REPORT_REFUSED {
            p.refused_seqs.push(seq);
        }
        if p.reasons.len() < MAX_REASONS {
            p.reasons.push(format!("#{seq}: {reason}"));
        }
    }

    /// Whether every sample of `stream_id` up to `seq` (inclusive) has arrived or is known
    /// to be missing.
    pub(crate) fn reached(&self, stream_id: u64, seq: u64) -> bool {
        self.tracks.get(&stream_id).is_some_and(|t| t.next > seq)
    }

    /// The samples of `stream_id` from `next` up to `seq` that have not arrived yet, as text.
    pub(crate) fn outstanding(&self, stream_id: u64, seq: u64) -> String {
        match self.tracks.get(&stream_id) {
            Some(t) => format!("samples {}..={seq} of stream {stream_id:#x}", t.next),
            None => format!("no sample of stream {stream_id:#x}"),
        }
    }

    /// Takes the stream's unreported events as a report and a text of the first reasons.
    pub(crate) fn take_report(&mut self, stream_id: u64) -> (WireStreamReport, String) {
        let mut r = WireStreamReport::zeroed();
        r.stream_id = stream_id;
        let Some(t) = self.tracks.get_mut(&stream_id) else {
            return (r, String::new());
        };
        let p = std::mem::take(&mut t.pending);
        r.first_seq = t.first;
        r.next_seq = t.next;
        r.missing = p.missing;
        r.refused = p.refused;
        r.applied = p.applied;
        r.ranges_count = p.ranges.len() as u32;
        r.ranges[..p.ranges.len()].copy_from_slice(&p.ranges);
        r.refused_count = p.refused_seqs.len() as u32;
        r.refused_seqs[..p.refused_seqs.len()].copy_from_slice(&p.refused_seqs);
        let mut text = Vec::new();
        if p.missing > 0 {
            let ranges: Vec<String> = p.ranges.iter().map(|[a, b]| format!("{a}..={b}")).collect();
            text.push(format!(
                "{} sample(s) never arrived ({}{})",
                p.missing,
                ranges.join(", "),
                if p.ranges.len() < REPORT_RANGES {
                    ""
                } else {
                    ", …"
                }
            ));
        }
        if p.refused > 0 {
            text.push(format!(
                "{} sample(s) refused: {}",
                p.refused,
                p.reasons.join("; ")
            ));
        }
        (r, text.join("; "))
    }

    /// The stream that owns open sequence `seq_id`, if one does.
    pub(crate) fn owner(&self, seq_id: u32) -> Option<u64> {
        self.owners.get(&seq_id).copied()
    }

    /// `stream_id` owns `seq_id` from now on.
    pub(crate) fn set_owner(&mut self, seq_id: u32, stream_id: u64) {
        self.owners.insert(seq_id, stream_id);
    }

    /// `seq_id` is no longer open.
    pub(crate) fn release(&mut self, seq_id: u32) {
        self.owners.remove(&seq_id);
    }

    /// The publisher of a stream, if it is remembered.
    pub(crate) fn publisher(&self, stream_id: u64) -> Option<UniquePublisherId> {
        self.tracks.get(&stream_id).map(|t| t.publisher)
    }
}
