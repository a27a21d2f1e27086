//! A leader's side of replication over Zenoh (DESIGN.md §12): publishing each memory's
//! durable log records, heartbeats naming the newest, and answering followers that ask for
//! the records they missed.
//!
//! Only durable records leave: a follower never holds an operation that a crash of the
//! leader could take back. Catch-up answers are read from the memory's files (its log
//! segments, or its newest snapshot when the log no longer reaches back), not from the
//! memory's thread, so a follower catching up never delays a prediction here.

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use sdm_proto::names;
use sdm_proto::replication::{
    CATCH_UP_MAX_RECORDS, CatchUp, HEARTBEAT_MS, LeaderId, ReplicaMessage,
};
use zenoh::Wait as _;
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};
use zenoh::sample::SampleKind;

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
    id: LeaderId,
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
            Box::new(move || publish(&session, &domain, &feed, &heads, &stop, id)),
        )?);
    }
    {
        let (domain, heads, stop) = (domain.to_owned(), Arc::clone(&heads), Arc::clone(&stop));
        threads.push(spawn(
            "sdm-zenoh-catchup",
            Box::new(move || answer(&domain, &queries, &heads, &stop, id)),
        )?);
    }
    Ok(Leader {
        stop,
        _catch_up: catch_up,
        threads,
    })
}

fn put(session: &zenoh::Session, key: &str, message: ReplicaMessage, id: LeaderId) {
    // Block, not drop: a record published is a record a follower need not ask for.
    if let Err(e) = session
        .put(key, message.from_leader(id).to_bytes())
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
    id: LeaderId,
) {
    let every = Duration::from_millis(HEARTBEAT_MS);
    let mut last_beat = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        match feed.recv_timeout(every.min(Duration::from_millis(50))) {
            Ok(FeedEvent::Serving { memory, dir, head }) => {
                put(
                    session,
                    &names::zenoh_log(domain, &memory),
                    ReplicaMessage::heartbeat(head),
                    id,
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
                    ReplicaMessage::records(first, last, frames),
                    id,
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
                    ReplicaMessage::heartbeat(head),
                    id,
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
fn answer(
    domain: &str,
    queries: &mpsc::Receiver<Query>,
    heads: &Heads,
    stop: &AtomicBool,
    id: LeaderId,
) {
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
            .reply(query.key_expr().clone(), message.from_leader(id).to_bytes())
            .wait()
        {
            tracing::debug!(error = %e, "answering a catch-up failed");
        }
    }
}

/// How long an isolated leader waits, once no other leader is seen, before it serves the
/// domain over Zenoh again: longer than a restart, so that a leader restarted while another
/// stands by keeps its place.
const TAKE_OVER_AFTER: Duration = Duration::from_secs(10);
/// How often an isolated leader repeats that it is.
const ISOLATED_WARN_EVERY: Duration = Duration::from_secs(30);
/// How long the first look for other leaders waits for their tokens.
const LOOK_FOR: Duration = Duration::from_millis(500);

/// This daemon's claim to lead its domain on the Zenoh network: a liveliness token
/// [`names::zenoh_leader`] while it serves, and a watch on the others'. Dropping it
/// withdraws the token and stops the watch.
pub(crate) struct Leadership {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for Leadership {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::warn!("the leadership thread panicked");
        }
    }
}

/// Claims `domain` for leader `id`. A leader that finds another's token at start is
/// isolated from the start (`isolated` set, no token): the first leader keeps serving and
/// its clients never see this one. Two that meet while both serve (a partition healed)
/// settle it by id: the larger steps back. An isolated leader serves again once no other has
/// been seen for [`TAKE_OVER_AFTER`]. Isolated, it keeps serving its shared-memory clients
/// and publishing its own log (its followers follow it by id, nobody else's).
pub(crate) fn claim(
    session: &zenoh::Session,
    domain: &str,
    id: LeaderId,
    isolated: Arc<AtomicBool>,
) -> Result<Leadership, ZenohError> {
    let pattern = names::zenoh_leader(domain, "*");
    let subscriber = session
        .liveliness()
        .declare_subscriber(pattern.as_str())
        .history(true)
        .wait()
        .map_err(|e| ZenohError::Declare {
            key: pattern.clone(),
            detail: e.to_string(),
        })?;
    let owned = domain.to_owned();
    let parse = move |key: &str| LeaderId::from_token_key(&owned, key);
    let mut others: HashSet<LeaderId> = HashSet::new();
    if let Ok(replies) = session
        .liveliness()
        .get(pattern.as_str())
        .timeout(LOOK_FOR)
        .wait()
    {
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result()
                && let Some(other) = parse(sample.key_expr().as_str())
                && other != id
            {
                others.insert(other);
            }
        }
    }
    let token = if others.is_empty() {
        Some(declare_token(session, domain, id)?)
    } else {
        isolated.store(true, Ordering::Relaxed);
        log_isolated(domain, id, &others);
        None
    };
    let stop = Arc::new(AtomicBool::new(false));
    let thread = {
        let (stop, session, domain) = (Arc::clone(&stop), session.clone(), domain.to_owned());
        std::thread::Builder::new()
            .name("sdm-zenoh-leaders".into())
            .spawn(move || {
                let mut watch = Watch {
                    session,
                    domain,
                    id,
                    isolated,
                    token,
                    others,
                    alone_since: None,
                    warned: Some(Instant::now()),
                };
                while !stop.load(Ordering::Relaxed) {
                    match subscriber.recv_timeout(Duration::from_millis(50)) {
                        Ok(Some(sample)) => {
                            if let Some(other) = parse(sample.key_expr().as_str())
                                && other != id
                            {
                                watch.seen(other, sample.kind() == SampleKind::Put);
                            }
                        }
                        Ok(None) => {}
                        Err(_) => return,
                    }
                    watch.tick();
                }
            })
            .map_err(ZenohError::Thread)?
    };
    Ok(Leadership {
        stop,
        thread: Some(thread),
    })
}

fn declare_token(
    session: &zenoh::Session,
    domain: &str,
    id: LeaderId,
) -> Result<LivelinessToken, ZenohError> {
    let key = names::zenoh_leader(domain, &id.to_hex());
    session
        .liveliness()
        .declare_token(key.as_str())
        .wait()
        .map_err(|e| ZenohError::Declare {
            key,
            detail: e.to_string(),
        })
}

fn log_isolated(domain: &str, id: LeaderId, others: &HashSet<LeaderId>) {
    let others: Vec<String> = others.iter().map(|o| o.to_hex()).collect();
    tracing::error!(
        domain,
        leader = %id,
        others = ?others,
        "another leader serves domain {domain} on this Zenoh network ({}): this one is isolated; it answers no remote client and takes no remote stream until that one has been gone for {} s (its shared-memory clients and its own followers are served as before); give one of them another --domain",
        others.join(", "),
        TAKE_OVER_AFTER.as_secs()
    );
}

/// The leadership thread's state.
struct Watch {
    session: zenoh::Session,
    domain: String,
    id: LeaderId,
    isolated: Arc<AtomicBool>,
    /// Held while this leader serves the domain.
    token: Option<LivelinessToken>,
    others: HashSet<LeaderId>,
    /// Isolated, with no other leader seen since then.
    alone_since: Option<Instant>,
    warned: Option<Instant>,
}

impl Watch {
    fn seen(&mut self, other: LeaderId, alive: bool) {
        if !alive {
            self.others.remove(&other);
            return;
        }
        self.others.insert(other);
        self.alone_since = None;
        // Two serving leaders met: the larger id steps back, so that exactly one does.
        if self.token.is_some() && self.id.0 > other.0 {
            self.token = None;
            self.isolated.store(true, Ordering::Relaxed);
            log_isolated(&self.domain, self.id, &self.others);
            self.warned = Some(Instant::now());
        } else if self.token.is_some() {
            tracing::error!(domain = %self.domain, leader = %self.id, other = %other,
                "another leader appeared on domain {} ({other}); it steps back, this one keeps serving", self.domain);
        }
    }

    fn tick(&mut self) {
        if self.token.is_some() {
            return;
        }
        if !self.others.is_empty() {
            if self
                .warned
                .is_none_or(|t| t.elapsed() >= ISOLATED_WARN_EVERY)
            {
                log_isolated(&self.domain, self.id, &self.others);
                self.warned = Some(Instant::now());
            }
            return;
        }
        let since = *self.alone_since.get_or_insert_with(Instant::now);
        if since.elapsed() < TAKE_OVER_AFTER {
            return;
        }
        match declare_token(&self.session, &self.domain, self.id) {
            Ok(t) => {
                self.token = Some(t);
                self.isolated.store(false, Ordering::Relaxed);
                tracing::warn!(domain = %self.domain, leader = %self.id,
                    "no other leader has been seen on domain {} for {} s: this one serves it over Zenoh again", self.domain, TAKE_OVER_AFTER.as_secs());
            }
            Err(e) => {
                tracing::warn!(error = %e, "declaring the leader's token failed; trying again");
            }
        }
    }
}
