//! A leader's side of replication over Zenoh (DESIGN.md §12): publishing each memory's
//! durable log records, heartbeats naming the newest, and answering followers that ask for
//! the records they missed.
//!
//! Only durable records leave: a follower never holds an operation that a crash of the
//! leader could take back. Catch-up answers are read from the memory's files (its log
//! segments, or its newest snapshot when the log no longer reaches back), not from the
//! memory's thread, so a follower catching up never delays a prediction here.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use sdm_proto::names;
use sdm_proto::replication::{CATCH_UP_MAX_RECORDS, CatchUp, HEARTBEAT_MS, ReplicaMessage};
use zenoh::Wait as _;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};

use super::remote::ZenohError;
use super::replication::FeedEvent;
use crate::durability::{FsStorage, LogRead, read_log};

/// Each served memory's files and newest durable record, as the feed last said.
type Heads = Arc<Mutex<HashMap<String, (PathBuf, u64)>>>;

/// The running leader side; dropping it stops its threads (the session is the bridge's).
pub(crate) struct Leader {
    stop: Arc<AtomicBool>,
    _catch_up: Queryable<()>,
    threads: Vec<JoinHandle<()>>,
}

impl Drop for Leader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            if t.join().is_err() {
                tracing::warn!("a replication thread panicked");
            }
        }
    }
}

/// Starts publishing what `feed` brings and answering catch-up questions on `domain`.
pub(crate) fn start(
    session: &zenoh::Session,
    domain: &str,
    feed: mpsc::Receiver<FeedEvent>,
) -> Result<Leader, ZenohError> {
    let heads: Heads = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let key = names::zenoh_catchup(domain, "*");
    let (tx, queries) = mpsc::channel::<Query>();
    let catch_up = session
        .declare_queryable(key.as_str())
        .callback(move |q| {
            // A closed channel means the daemon is stopping: the follower asks again.
            let _ = tx.send(q);
        })
        .wait()
        .map_err(|e| ZenohError::Declare {
            key: key.clone(),
            detail: e.to_string(),
        })?;
    let mut threads = Vec::new();
    let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
        std::thread::Builder::new()
            .name(name.into())
            .spawn(f)
            .map_err(ZenohError::Thread)
    };
    {
        let (session, domain, heads, stop) = (
            session.clone(),
            domain.to_owned(),
            Arc::clone(&heads),
            Arc::clone(&stop),
        );
        threads.push(spawn(
            "sdm-zenoh-log",
            Box::new(move || publish(&session, &domain, &feed, &heads, &stop)),
        )?);
    }
    {
        let (domain, heads, stop) = (domain.to_owned(), Arc::clone(&heads), Arc::clone(&stop));
        threads.push(spawn(
            "sdm-zenoh-catchup",
            Box::new(move || answer(&domain, &queries, &heads, &stop)),
        )?);
    }
    Ok(Leader {
        stop,
        _catch_up: catch_up,
        threads,
    })
}

fn put(session: &zenoh::Session, key: &str, message: &ReplicaMessage) {
    // Block, not drop: a record published is a record a follower need not ask for.
    if let Err(e) = session
        .put(key, message.to_bytes())
        .congestion_control(CongestionControl::Block)
        .wait()
    {
        tracing::debug!(key, error = %e, "publishing log records failed");
    }
}

/// Publishes the feed's records as they come, and every [`HEARTBEAT_MS`] each memory's head.
fn publish(
    session: &zenoh::Session,
    domain: &str,
    feed: &mpsc::Receiver<FeedEvent>,
    heads: &Heads,
    stop: &AtomicBool,
) {
    let every = Duration::from_millis(HEARTBEAT_MS);
    let mut last_beat = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        match feed.recv_timeout(every.min(Duration::from_millis(50))) {
            Ok(FeedEvent::Serving { memory, dir, head }) => {
                put(
                    session,
                    &names::zenoh_log(domain, &memory),
                    &ReplicaMessage::heartbeat(head),
                );
                lock(heads).insert(memory, (dir, head));
            }
            Ok(FeedEvent::Records {
                memory,
                first,
                last,
                frames,
            }) => {
                if let Some(entry) = lock(heads).get_mut(&memory) {
                    entry.1 = entry.1.max(last);
                }
                put(
                    session,
                    &names::zenoh_log(domain, &memory),
                    &ReplicaMessage::records(first, last, frames),
                );
            }
            Ok(FeedEvent::Gone { memory }) => {
                lock(heads).remove(&memory);
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        }
        if last_beat.elapsed() >= every {
            let beats: Vec<(String, u64)> = lock(heads)
                .iter()
                .map(|(m, (_, h))| (m.clone(), *h))
                .collect();
            for (memory, head) in beats {
                put(
                    session,
                    &names::zenoh_log(domain, &memory),
                    &ReplicaMessage::heartbeat(head),
                );
            }
            last_beat = Instant::now();
        }
    }
}

fn lock(heads: &Heads) -> std::sync::MutexGuard<'_, HashMap<String, (PathBuf, u64)>> {
    heads.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Answers catch-up questions from the memories' files.
fn answer(domain: &str, queries: &mpsc::Receiver<Query>, heads: &Heads, stop: &AtomicBool) {
    let prefix = format!("{}/{domain}/", names::ROOT);
    let storage = FsStorage::new();
    while !stop.load(Ordering::Relaxed) {
        let query = match queries.recv_timeout(Duration::from_millis(50)) {
            Ok(q) => q,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        };
        let memory = query
            .key_expr()
            .as_str()
            .strip_prefix(&prefix)
            .and_then(|r| r.strip_suffix("/catchup"))
            .map(str::to_owned);
        let bytes = query.payload().map(|p| p.to_bytes().into_owned());
        let message = match (
            memory,
            CatchUp::from_bytes(bytes.as_deref().unwrap_or_default()),
        ) {
            (None, _) => ReplicaMessage::error("no memory in this key expression"),
            (_, Err(e)) => ReplicaMessage::error(&format!("not a catch-up question: {e}")),
            (Some(memory), Ok(ask)) => match lock(heads).get(&memory).cloned() {
                None => ReplicaMessage::error(&format!("no memory {memory} is served here")),
                Some((dir, head)) => {
                    match read_log(&storage, &dir, ask.from, head, CATCH_UP_MAX_RECORDS) {
                        Ok(LogRead::Records {
                            first,
                            last,
                            frames,
                        }) => ReplicaMessage::records(first, last, frames),
                        Ok(LogRead::Snapshot { seq, payload }) => {
                            ReplicaMessage::snapshot(seq, payload)
                        }
                        Err(e) => {
                            tracing::warn!(memory = %memory, error = %e, "a follower's catch-up could not be answered");
                            ReplicaMessage::error(&format!("reading the log of {memory}: {e}"))
                        }
                    }
                }
            },
        };
        if let Err(e) = query
            .reply(query.key_expr().clone(), message.to_bytes())
            .wait()
        {
            tracing::debug!(error = %e, "answering a catch-up failed");
        }
    }
}
