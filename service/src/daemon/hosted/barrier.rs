//! Barriers of a hosted memory: a `Flush` or an `EndSequence` parked until the stream
//! has brought every sample up to it, then answered with what became of them.

use std::time::{Duration, Instant};

use sdm_proto::prelude::*;

use super::{Hosted, MAX_BARRIER_DRAIN_ROUNDS, MAX_BARRIER_WAIT, MAX_PARKED, Parked};
use crate::daemon::ports::Incoming;

impl Hosted {
    /// `Flush` and `EndSequence`: answered once every sample of the stream up to the barrier
    /// has arrived (or the request's timeout has passed), with what became of them.
    pub(super) fn barrier(&mut self, incoming: Incoming, request: Request) {
        if request.stream_id != 0 && !self.streams.reached(request.stream_id, request.stream_seq) {
            // Samples published just before this request may have reached the stream after
            // it was last read: take all of them (a round is bounded; the buffers are too).
            for _ in 0..MAX_BARRIER_DRAIN_ROUNDS {
                if !self.drain_stream() {
                    break;
                }
            }
        }
        if request.stream_id == 0 || self.streams.reached(request.stream_id, request.stream_seq) {
            return self.complete_barrier(incoming, &request);
        }
        if let Some(from) = self
            .streams
            .resend_needed(request.stream_id, request.stream_seq)
        {
            return self.resend_needed(incoming, &request, from);
        }
        if self.streams.reached(request.stream_id, request.stream_seq) {
            // The owed samples were given up on: a gap, which this barrier reports.
            return self.complete_barrier(incoming, &request);
        }
        let wait = Duration::from_millis(u64::from(request.timeout_ms)).min(MAX_BARRIER_WAIT);
        if wait.is_zero() {
            let msg = format!(
                "{} had not arrived when the barrier was asked for",
                self.streams
                    .outstanding(request.stream_id, request.stream_seq)
            );
            return self.refuse_barrier(incoming, &request, ErrorCode::StreamGap, &msg);
        }
        if self.parked.len() >= MAX_PARKED {
            return self.refuse(
                incoming,
                ErrorCode::Busy,
                "too many flushes are waiting for their samples",
            );
        }
        self.parked.push(Parked {
            incoming,
            request,
            deadline: Instant::now() + wait,
        });
    }

    /// Answers the parked barriers whose samples arrived or whose time is up.
    pub(super) fn check_parked(&mut self) {
        let now = Instant::now();
        let parked = std::mem::take(&mut self.parked);
        for p in parked {
            if self
                .streams
                .reached(p.request.stream_id, p.request.stream_seq)
            {
                self.complete_barrier(p.incoming, &p.request);
            } else if let Some(from) = self
                .streams
                .resend_needed(p.request.stream_id, p.request.stream_seq)
            {
                self.resend_needed(p.incoming, &p.request, from);
            } else if self
                .streams
                .reached(p.request.stream_id, p.request.stream_seq)
            {
                self.complete_barrier(p.incoming, &p.request);
            } else if now >= p.deadline {
                let msg = format!(
                    "{} did not arrive within {} ms (lost on the way?)",
                    self.streams
                        .outstanding(p.request.stream_id, p.request.stream_seq),
                    p.request.timeout_ms
                );
                self.refuse_barrier(p.incoming, &p.request, ErrorCode::StreamGap, &msg);
            } else {
                self.parked.push(p);
            }
        }
    }

    /// Whether a barrier waits, so that the main loop keeps looking (its deadline is a timer).
    pub(crate) fn has_parked(&self) -> bool {
        !self.parked.is_empty()
    }

    /// Answers a barrier whose stream is held back for owed samples: `resend-needed` with
    /// the first of them. The stream's unreported events stay for the barrier that follows
    /// the resend.
    fn resend_needed(&mut self, incoming: Incoming, request: &Request, from: u64) {
        let msg = format!(
            "this daemon joined stream {:#x} under way (it restarted): send its unconfirmed samples again from {from} on",
            request.stream_id
        );
        let mut r = request.refuse(ErrorCode::ResendNeeded, &msg);
        r.report.stream_id = request.stream_id;
        r.report.next_seq = from;
        self.rpc.answer(incoming, &r);
    }

    fn refuse_barrier(
        &mut self,
        incoming: Incoming,
        request: &Request,
        code: ErrorCode,
        msg: &str,
    ) {
        self.counters.errors_refused += 1;
        let mut r = request.refuse(code, msg);
        if request.stream_id != 0 {
            r.report = self.streams.take_report(request.stream_id).0;
        }
        self.rpc.answer(incoming, &r);
    }

    fn complete_barrier(&mut self, incoming: Incoming, request: &Request) {
        let mut response = request.reply();
        if request.stream_id != 0 {
            let (report, text) = self.streams.take_report(request.stream_id);
            if !report.is_clean() {
                let code = if report.missing > 0 {
                    ErrorCode::StreamGap
                } else {
                    ErrorCode::SamplesRefused
                };
                self.counters.errors_refused += 1;
                let mut r =
                    request.refuse(code, &format!("stream {:#x}: {text}", request.stream_id));
                r.report = report;
                return self.rpc.answer(incoming, &r);
            }
            response.report = report;
        }
        if request.op == Op::EndSequence.code() {
            let seq_id = request.state.seq_id;
            match self.store.end_sequence(seq_id) {
                Ok(Some(_)) => {}
                // Idempotent (LAYOUT.md, `EndSequence`): the stream's end flag may have
                // ended it, or this is a resend; the answer says so rather than nothing.
                Ok(None) => {
                    let text = format!("sequence {seq_id} was not open: nothing to end");
                    response.set_message(&text);
                }
                Err(p) => {
                    let detail = format!("its storage failed earlier: {}", p.cause());
                    self.fail(&detail);
                    let r = request.refuse(ErrorCode::StorageFailure, &detail);
                    return self.rpc.answer(incoming, &r);
                }
            }
            self.streams.release(seq_id);
        }
        self.deferred.push((incoming, response));
    }
}
