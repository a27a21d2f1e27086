//! Requests handed straight to a memory's thread by another thread of the daemon (the Zenoh
//! bridge), beside those that arrive through the memory's iceoryx2 server.
//!
//! A remote request relayed through the daemon's own shared-memory service crossed two more
//! threads (a forwarder, awake twice per request) than one handed to the memory's thread, and
//! on a pinned core each of those wake-ups is paid in full. The memory's thread answers both
//! kinds through one `handle`, so the contract's validation, refusals, barriers and group
//! commit are the same. This file has no Zenoh in it: a remote request carries its own way of
//! being answered.

use std::collections::HashMap;
use std::sync::mpsc;
use std::sync::{Arc, Mutex, PoisonError};

use sdm_proto::{Request, Response};

/// How a remote request is answered: called once, on the memory's thread, with the response.
/// It must not wait for the network (the memory's other clients wait behind it).
pub(crate) type Answer = Box<dyn FnOnce(&Response) + Send>;

/// A request from outside the memory's iceoryx2 server, with its way back.
pub(crate) struct RemoteRequest {
    pub(crate) request: Request,
    pub(crate) answer: Answer,
}

impl std::fmt::Debug for RemoteRequest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RemoteRequest")
            .field("op", &self.request.op)
            .field("request_id", &self.request.request_id)
            .finish_non_exhaustive()
    }
}

/// Each served memory's inbox: its generation (which memory of that name opened it) and
/// sender. Requests are boxed: a `Request` is over a kilobyte, a channel slot a pointer.
type OpenInboxes = HashMap<String, (u64, mpsc::Sender<Box<RemoteRequest>>)>;

/// The inboxes of the memories served now, by name: shared by the control thread (which
/// starts memories), their threads (which open and close their own) and the bridge.
#[derive(Debug, Clone, Default)]
pub(crate) struct Inboxes {
    open: Arc<Mutex<OpenInboxes>>,
    next: Arc<std::sync::atomic::AtomicU64>,
    stopping: Arc<std::sync::atomic::AtomicBool>,
}

impl Inboxes {
    /// Opens `memory`'s inbox (replacing one left by an earlier memory of that name).
    pub(crate) fn open(&self, memory: &str) -> Inbox {
        let generation = self.next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let (tx, rx) = mpsc::channel();
        self.lock().insert(memory.to_owned(), (generation, tx));
        Inbox {
            inboxes: self.clone(),
            memory: memory.to_owned(),
            generation,
            rx,
        }
    }

    /// Puts `request` into `memory`'s inbox; gives it back when no such memory is served.
    /// The caller then wakes the memory's thread.
    pub(crate) fn deliver(
        &self,
        memory: &str,
        request: Box<RemoteRequest>,
    ) -> Result<(), Box<RemoteRequest>> {
        let open = self.lock();
        match open.get(memory) {
            Some((_, tx)) => tx.send(request).map_err(|mpsc::SendError(r)| r),
            None => Err(request),
        }
    }

    /// The daemon is stopping: its memories close their inboxes, and a request for one of
    /// them is no sign that the memory does not exist.
    pub(crate) fn stop(&self) {
        self.stopping
            .store(true, std::sync::atomic::Ordering::Relaxed);
    }

    pub(crate) fn stopping(&self) -> bool {
        self.stopping.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, OpenInboxes> {
        self.open.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// A memory's own end: closed when dropped, so that nothing more is delivered to it.
#[derive(Debug)]
pub(crate) struct Inbox {
    inboxes: Inboxes,
    memory: String,
    generation: u64,
    rx: mpsc::Receiver<Box<RemoteRequest>>,
}

impl Inbox {
    /// The next waiting request, without waiting.
    pub(crate) fn take(&self) -> Option<Box<RemoteRequest>> {
        self.rx.try_recv().ok()
    }
}

impl Drop for Inbox {
    fn drop(&mut self) {
        let mut open = self.inboxes.lock();
        // A memory of the same name started since owns the entry now.
        if open
            .get(&self.memory)
            .is_some_and(|(g, _)| *g == self.generation)
        {
            open.remove(&self.memory);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ask(id: u64) -> Box<RemoteRequest> {
        let mut request = Request::zeroed();
        request.request_id = id;
        Box::new(RemoteRequest {
            request,
            answer: Box::new(|_| {}),
        })
    }

    #[test]
    fn a_request_reaches_the_open_inbox_of_its_memory_only() {
        let inboxes = Inboxes::default();
        assert!(inboxes.deliver("m", ask(1)).is_err(), "no memory m yet");
        let inbox = inboxes.open("m");
        assert!(inboxes.deliver("m", ask(2)).is_ok());
        assert!(inboxes.deliver("other", ask(3)).is_err());
        assert_eq!(inbox.take().map(|r| r.request.request_id), Some(2));
        assert!(inbox.take().is_none());
        drop(inbox);
        assert!(
            inboxes.deliver("m", ask(4)).is_err(),
            "closed with its memory"
        );
    }

    #[test]
    fn stopping_is_seen_through_every_copy() {
        let inboxes = Inboxes::default();
        let bridge = inboxes.clone();
        assert!(!bridge.stopping());
        inboxes.stop();
        assert!(bridge.stopping());
    }

    #[test]
    fn closing_an_old_inbox_leaves_a_newer_one_of_the_same_name_open() {
        let inboxes = Inboxes::default();
        let old = inboxes.open("m");
        let new = inboxes.open("m");
        drop(old);
        assert!(inboxes.deliver("m", ask(5)).is_ok());
        assert_eq!(new.take().map(|r| r.request.request_id), Some(5));
    }
}
