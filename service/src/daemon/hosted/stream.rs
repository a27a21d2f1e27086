//! The stream of a hosted memory: samples taken off the subscriber, checked against the
//! sequence they claim, and written.

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::prelude::CallbackProgression;
use sdm_proto::prelude::*;

use super::{Hosted, MAX_STREAM_ROUND};
use crate::daemon::convert::state_from_wire;
use crate::daemon::streams::Arrival;
use crate::durability::ObserveError;

impl Hosted {
    /// Applies the pending stream samples, at most [`MAX_STREAM_ROUND`] at a time so that a
    /// fast writer cannot hold off the requests (a barrier waits for its samples anyway).
    pub(super) fn drain_stream(&mut self) -> bool {
        let mut busy = false;
        for _ in 0..MAX_STREAM_ROUND {
            let (sample, origin) = match self.stream.subscriber.receive() {
                Ok(Some(sample)) => (*sample.payload(), sample.origin()),
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(memory = %self.name, error = ?e, "receiving a stream sample failed");
                    break;
                }
            };
            busy = true;
            self.apply_sample(&sample, origin);
        }
        busy
    }

    fn refuse_sample(&mut self, stream_id: u64, seq: u64, reason: &str) {
        self.counters.errors_refused += 1;
        self.counters.stream_refused += 1;
        self.streams.refused(stream_id, seq, reason);
        self.refused_logged += 1;
        // A misbehaving publisher must not flood the log: the first few in full, then a
        // reminder at every power of two.
        if self.refused_logged <= 5 || self.refused_logged.is_power_of_two() {
            tracing::warn!(memory = %self.name, refused = self.refused_logged, "stream sample refused: {reason}");
        }
    }

    fn publisher_connected(&self, id: UniquePublisherId) -> bool {
        let mut found = false;
        self.stream.factory_publishers(|p| {
            if p == id {
                found = true;
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        found
    }

    fn apply_sample(&mut self, sample: &StreamSample, origin: UniquePublisherId) {
        let (stream_id, seq) = (sample.stream_id, sample.stream_seq);
        if stream_id == 0 {
            // No stream to report it to: counted, and logged.
            return self.refuse_sample(stream_id, seq, "stream_id must not be 0");
        }
        // Every sample of a stream counts as arrived, refused or not, so that a barrier
        // answers `samples-refused` for it instead of waiting for it (or calling it missing).
        // A `confirmed` above `stream_seq` is refused below; here it must not move the stream.
        let arrival = self
            .streams
            .arrive(stream_id, seq, sample.confirmed.min(seq), origin);
        if let Arrival::Owed { from } = arrival {
            if self.held_logged < 5 || self.held_logged.is_power_of_two() {
                tracing::info!(memory = %self.name, stream = stream_id, from, seq, "holding a stream back until its unconfirmed samples come again");
            }
            self.held_logged += 1;
            return;
        }
        if let Err(r) = sample.validate_envelope() {
            return self.refuse_sample(stream_id, seq, &r.message);
        }
        if self.failed.is_some() {
            return self.refuse_sample(stream_id, seq, "the memory failed");
        }
        if self.replica.is_some() {
            return self.refuse_sample(stream_id, seq, "the memory is a read-only replica");
        }
        let resent = sample.flags & STREAM_FLAG_RESENT != 0;
        let state = match state_from_wire(&sample.state, self.store.memory().joint_count()) {
            Ok(s) => s,
            Err(r) => return self.refuse_sample(stream_id, seq, &r.message),
        };
        match arrival {
            Arrival::InOrder => {}
            Arrival::AfterGap { lost } => {
                self.counters.stream_gaps += 1;
                self.counters.stream_lost = self.counters.stream_lost.saturating_add(lost);
                tracing::warn!(memory = %self.name, stream = stream_id, lost, "stream gap: samples were lost");
                // No write spans the gap: the sequence starts a new pairing here.
                if self.streams.owner(state.seq_id) == Some(stream_id) {
                    self.end_sequence(state.seq_id);
                }
            }
            Arrival::Late { last } if !resent => {
                let msg = format!("sample {seq} arrived after {last}");
                return self.refuse_sample(stream_id, seq, &msg);
            }
            Arrival::Late { .. } | Arrival::Owed { .. } => {}
        }
        if resent
            && self
                .store
                .memory()
                .seen_index(state.seq_id)
                .is_some_and(|i| i >= state.index)
        {
            self.counters.duplicates += 1;
            self.streams.applied(stream_id);
            return;
        }
        if let Err(reason) = self.claim(state.seq_id, stream_id) {
            return self.refuse_sample(stream_id, seq, &reason);
        }
        match self.store.observe(&state) {
            Ok(_) => {
                self.counters.stream_samples += 1;
                self.streams.applied(stream_id);
            }
            Err(ObserveError::Refused(e)) => {
                if self.store.memory().last_state(state.seq_id).is_none() {
                    self.streams.release(state.seq_id);
                }
                return self.refuse_sample(stream_id, seq, &e.to_string());
            }
            Err(ObserveError::Poisoned(p)) => {
                self.fail(&format!("its storage failed earlier: {}", p.cause()));
                return self.refuse_sample(stream_id, seq, "the memory failed");
            }
        }
        if sample.ends_sequence() {
            self.end_sequence(state.seq_id);
        }
    }

    /// Makes `stream_id` the owner of sequence `seq_id`, or says why it cannot be. An open
    /// sequence belongs to the stream that opened it while that stream's publisher is
    /// connected; a sequence left open by a publisher that went away (a client that died
    /// mid-demonstration) is ended, so that its last state is never paired with another
    /// stream's.
    fn claim(&mut self, seq_id: u32, stream_id: u64) -> Result<(), String> {
        let open = self.store.memory().last_state(seq_id).is_some();
        match self.streams.owner(seq_id) {
            Some(owner) if owner == stream_id => return Ok(()),
            Some(owner) if open => {
                let alive = self
                    .streams
                    .publisher(owner)
                    .is_some_and(|p| self.publisher_connected(p));
                if alive {
                    return Err(format!(
                        "sequence {seq_id} is open on another stream ({owner:#x}); use a fresh seq_id (NewSequence)"
                    ));
                }
                tracing::info!(memory = %self.name, seq_id, "ending a sequence left open by a stream that went away");
                self.end_sequence(seq_id);
            }
            _ => {}
        }
        self.streams.set_owner(seq_id, stream_id);
        Ok(())
    }

    fn end_sequence(&mut self, seq_id: u32) {
        if let Err(p) = self.store.end_sequence(seq_id) {
            self.fail(&format!("its storage failed earlier: {}", p.cause()));
        }
        self.streams.release(seq_id);
    }
}
