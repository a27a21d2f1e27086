//! Memories in a running `sdmd`, over the client library: the same [`Backend`] the
//! in-process engine implements. (A private daemon for `sim-arm demo` comes from
//! [`sdm_service::launch`].)
//!
//! Learning streams the demonstration's states (publish-subscribe, no round trip per sample)
//! and ends with a flush, which returns once every streamed state is applied and durable.

use std::time::Duration;

use sdm_client::{Client, Control, MemorySettings, Poll, RequestError, StreamError};
use sdm_service::engine::{FieldRange, JumpPolicy, Mode, State};

use crate::arm::{MAX_JOINTS, TASK_JOINTS};
use crate::eval::{Backend, BackendFactory, MemorySpec, PredictionInfo};

/// Streamed samples between two flushes: well below the daemon's stream buffer (256), so that
/// a fast learner never overruns it.
const FLUSH_EVERY: u64 = 128;

/// Why talking to the daemon failed.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The daemon or the memory could not be reached.
    #[error("connecting to the daemon")]
    Connect(#[from] sdm_client::ConnectError),
    /// A request failed.
    #[error(transparent)]
    Request(#[from] RequestError),
    /// A streamed state reached no daemon.
    #[error(transparent)]
    Stream(#[from] StreamError),
    /// A private daemon could not be started or stopped.
    #[error("the private daemon")]
    Private(#[from] sdm_service::launch::LaunchError),
}

impl DaemonError {
    /// True when the daemon refused a value as invalid (NaN, out of range, wrong dimension)
    /// or an endpoint is unusable: bad input rather than a failure.
    pub fn is_bad_input(&self) -> bool {
        use sdm_client::ErrorCode;
        matches!(
            self,
            DaemonError::Request(RequestError::Refused {
                code: ErrorCode::InvalidNumber
                    | ErrorCode::OutOfRange
                    | ErrorCode::WrongDimension
                    | ErrorCode::SequenceNotIncreasing,
                ..
            }) | DaemonError::Request(RequestError::InvalidInput(_))
                | DaemonError::Connect(sdm_client::ConnectError::InvalidEndpoint(_))
        )
    }
}

/// One memory of a daemon.
#[derive(Debug)]
pub struct DaemonBackend {
    client: Client,
    streamed: u64,
    /// The memory's joint count: how many of a state's slots go on the wire.
    joints: usize,
}

impl DaemonBackend {
    /// Connects to `memory` on `domain`.
    pub fn connect(domain: &str, memory: &str, timeout: Duration) -> Result<Self, DaemonError> {
        Self::connect_via(domain, None, memory, timeout)
    }

    /// Connects to `memory` on `domain`, over Zenoh at `zenoh` (the daemon's
    /// `--zenoh-listen`) when given, else over shared memory.
    pub fn connect_via(
        domain: &str,
        zenoh: Option<&str>,
        memory: &str,
        timeout: Duration,
    ) -> Result<Self, DaemonError> {
        let mut b = Client::builder()
            .domain(domain)
            .memory(memory)
            .timeout(timeout)
            .poll(Poll::Blocking);
        if let Some(e) = zenoh {
            b = b.zenoh_connect(e);
        }
        let client = b.connect()?;
        let joints = client
            .settings()
            .joints
            .map_or(TASK_JOINTS, |n| n as usize)
            .min(MAX_JOINTS);
        Ok(Self {
            client,
            streamed: 0,
            joints,
        })
    }

    /// The client, for statistics and the like.
    pub fn client(&mut self) -> &mut Client {
        &mut self.client
    }

    /// The memory's joint count.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// Waits until everything streamed is applied and durable.
    pub fn flush(&mut self) -> Result<sdm_client::Stats, DaemonError> {
        Ok(self.client.flush()?)
    }
}

/// A state for a memory of `joints` joints: every slot goes, so that a value past the count
/// is refused by the daemon rather than dropped here.
fn to_client(s: &State, joints: usize) -> sdm_client::State {
    let mut c = sdm_client::State::new(s.seq_id, s.index, s.joints, s.pose);
    c.joint_count = joints;
    c
}

impl Backend for DaemonBackend {
    type Error = DaemonError;

    fn observe(&mut self, state: &State) -> Result<(), DaemonError> {
        self.client.stream(&to_client(state, self.joints))?;
        self.streamed += 1;
        if self.streamed.is_multiple_of(FLUSH_EVERY) {
            self.client.flush()?;
        }
        Ok(())
    }

    fn end_sequence(&mut self, seq_id: u32) -> Result<(), DaemonError> {
        self.client.end_sequence(seq_id)?;
        self.client.flush()?;
        Ok(())
    }

    fn predict(&mut self, joints: &[f64; MAX_JOINTS]) -> Result<PredictionInfo, DaemonError> {
        // The client keeps the history a k-fold memory needs (one fold: a plain predict).
        let p = self.client.predict_next(&joints[..self.joints])?;
        Ok(PredictionInfo {
            state: p.state.map(|s| State {
                seq_id: s.seq_id,
                index: s.index,
                joints: s.joints,
                pose: s.pose,
            }),
            fell_back: p.fell_back,
            neighbours: p.neighbours,
            nearest: p.nearest,
            second_nearest: p.second_nearest,
            mean_distance: p.mean_distance,
            predict_time: p.round_trip,
            jump: p.jump.is_some(),
        })
    }

    fn begin_run(&mut self) {
        self.client.reset_history();
    }
}

/// The settings of a daemon memory for a [`MemorySpec`]: every setting the spec states is
/// sent (the client carries them all with explicit presence), the rest is the daemon's
/// default.
pub fn settings(spec: &MemorySpec) -> MemorySettings {
    MemorySettings {
        mode: Some(match spec.mode {
            Mode::Arithmetic => sdm_client::Mode::Arithmetic,
            Mode::Binary => sdm_client::Mode::Binary,
            Mode::SumCode => sdm_client::Mode::SumCode,
        }),
        radius: spec.radius,
        seed: Some(spec.seed),
        folds: Some(spec.folds),
        read_gain: spec.read_gain,
        min_step: spec.min_step,
        max_step: spec.max_step,
        jump: spec.jump.map(|j| match j {
            JumpPolicy::Flag => sdm_client::JumpPolicy::Flag,
            JumpPolicy::Clamp => sdm_client::JumpPolicy::Clamp,
            JumpPolicy::Refuse => sdm_client::JumpPolicy::Refuse,
        }),
        joints: (spec.joints != TASK_JOINTS as u32).then_some(spec.joints),
        joint_range: spec.joint_range.map(|r| (r.min, r.max, r.resolution)),
        per_joint: if spec.per_joint.iter().any(Option::is_some) {
            spec.per_joint
                .iter()
                .take(spec.joints as usize)
                .map(|r| r.map(|r| (r.min, r.max, r.resolution)))
                .collect()
        } else {
            Vec::new()
        },
        ..MemorySettings::default()
    }
}

/// The [`MemorySpec`] of a daemon memory's settings (what `stats` reports), for labels and
/// checks; a setting the daemon does not report is left to the engine's default.
pub fn spec_of(s: &MemorySettings) -> MemorySpec {
    let mode = match s.mode {
        Some(sdm_client::Mode::Binary) => Mode::Binary,
        Some(sdm_client::Mode::SumCode) => Mode::SumCode,
        _ => Mode::Arithmetic,
    };
    MemorySpec {
        seed: s.seed.unwrap_or(0),
        folds: s.folds.unwrap_or(1),
        read_gain: s.read_gain,
        min_step: s.min_step,
        max_step: s.max_step,
        jump: s.jump.map(|j| match j {
            sdm_client::JumpPolicy::Clamp => JumpPolicy::Clamp,
            sdm_client::JumpPolicy::Refuse => JumpPolicy::Refuse,
            _ => JumpPolicy::Flag,
        }),
        joint_range: s
            .joint_range
            .map(|(min, max, resolution)| FieldRange::new(min, max, resolution)),
        per_joint: {
            let mut per_joint = [None; MAX_JOINTS];
            for (p, r) in per_joint.iter_mut().zip(&s.per_joint) {
                *p = r.map(|(min, max, resolution)| FieldRange::new(min, max, resolution));
            }
            per_joint
        },
        radius: s.radius,
        joints: s.joints.unwrap_or(TASK_JOINTS as u32),
        ..MemorySpec::defaults(mode)
    }
}

/// The control connection of `domain`'s daemon, over Zenoh at `zenoh` when given.
pub fn control(
    domain: &str,
    zenoh: Option<&str>,
    timeout: Duration,
) -> Result<Control, sdm_client::ConnectError> {
    match zenoh {
        Some(e) => Control::connect_zenoh(e, domain, timeout),
        None => Control::connect_with(domain, timeout, Poll::Blocking),
    }
}

/// Creates memories in a daemon. With `keep` = n, creating a memory beyond the n-th drops the
/// oldest one created here first (Table I runs 18 cells on a daemon that serves 16 memories).
#[derive(Debug)]
pub struct DaemonFactory {
    domain: String,
    control: Control,
    timeout: Duration,
    prefix: String,
    keep: usize,
    created: Vec<String>,
}

impl DaemonFactory {
    /// A factory on `domain`; memory names start with `prefix`.
    pub fn new(
        domain: &str,
        prefix: &str,
        keep: usize,
        timeout: Duration,
    ) -> Result<Self, DaemonError> {
        Ok(Self {
            domain: domain.to_owned(),
            control: Control::connect_with(domain, timeout, Poll::Blocking)?,
            timeout,
            prefix: prefix.to_owned(),
            keep: keep.max(1),
            created: Vec::new(),
        })
    }

    /// Drops every memory this factory created.
    pub fn drop_all(&mut self) -> Result<(), DaemonError> {
        for name in std::mem::take(&mut self.created) {
            self.control.drop_memory(&name)?;
        }
        Ok(())
    }
}

impl BackendFactory for DaemonFactory {
    type Backend = DaemonBackend;
    type Error = DaemonError;

    fn create(&mut self, name: &str, spec: &MemorySpec) -> Result<DaemonBackend, DaemonError> {
        let wanted = settings(spec);
        while self.created.len() >= self.keep {
            let old = self.created.remove(0);
            self.control.drop_memory(&old)?;
        }
        let full: String = format!("{}{name}", self.prefix)
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '-'
                }
            })
            .take(48)
            .collect();
        self.control.create(&full, &wanted)?;
        self.created.push(full.clone());
        DaemonBackend::connect(&self.domain, &full, self.timeout)
    }
}
