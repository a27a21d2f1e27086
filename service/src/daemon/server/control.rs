//! The daemon's control service: status, the list of memories, creating and dropping one.

use sdm_proto::prelude::*;

use super::{Daemon, DaemonError};
use crate::daemon::convert::spec_to_config;
use crate::daemon::ports::Incoming;
use crate::durability::{DurableMemory, FsStorage};

impl Daemon {
    pub(super) fn serve_control(&mut self) -> Result<bool, DaemonError> {
        let mut busy = false;
        loop {
            match self.control.server.receive() {
                Ok(Some(incoming)) => {
                    busy = true;
                    self.handle_control(Incoming::Local(incoming))?;
                }
                Ok(None) => return Ok(busy),
                Err(e) => {
                    tracing::warn!(error = ?e, "receiving a control request failed");
                    return Ok(busy);
                }
            }
        }
    }

    fn handle_control(&mut self, incoming: Incoming) -> Result<(), DaemonError> {
        self.requests += 1;
        let request = *incoming.payload();
        let response = match self.control_response(&request) {
            Ok(r) => r,
            Err(refusal) => {
                self.errors_refused += 1;
                request.refuse_with(&refusal)
            }
        };
        self.control.answer(incoming, &response);
        Ok(())
    }

    fn control_response(&mut self, request: &Request) -> Result<Response, Refusal> {
        let op = request.validate_envelope()?;
        if !op.served_on_control() {
            return Err(Refusal {
                code: ErrorCode::InvalidRequest,
                message: format!(
                    "{op} is served on sdm/<memory>/rpc, not on {}",
                    names::CONTROL
                ),
            });
        }
        let mut response = request.reply();
        match op {
            Op::Hello | Op::Status => {
                response.info = self.facts().info;
                if op == Op::Hello && request.memory.len != 0 {
                    let name = request.memory.as_str().map_err(|e| Refusal {
                        code: ErrorCode::InvalidRequest,
                        message: e.to_string(),
                    })?;
                    let m = self
                        .memories
                        .iter()
                        .find(|m| m.name == name)
                        .ok_or_else(|| Refusal {
                            code: ErrorCode::UnknownMemory,
                            message: format!("no memory named {name:?} on this daemon"),
                        })?;
                    response.stats = m.shared.stats();
                }
            }
            Op::ListMemories => {
                let names: Vec<WireName> = self.memories.iter().map(|m| m.wire_name).collect();
                let n = response.set_names(&names);
                for (slot, m) in response.states[..n].iter_mut().zip(&self.memories) {
                    *slot = m.state_code();
                }
            }
            Op::CreateMemory | Op::DropMemory if self.follow.is_some() => {
                return Err(Refusal {
                    code: ErrorCode::ReadOnly,
                    message: format!(
                        "this daemon is a read-only replica (sdmd --follow): {op} on its leader"
                    ),
                });
            }
            Op::CreateMemory => {
                let name = request.memory.as_str().map_err(|e| Refusal {
                    code: ErrorCode::InvalidRequest,
                    message: e.to_string(),
                })?;
                let name = name.to_owned();
                if self.memories.iter().any(|m| m.name == name) {
                    return Err(Refusal {
                        code: ErrorCode::AlreadyExists,
                        message: format!("memory {name:?} already exists"),
                    });
                }
                if self.memories.len() >= MAX_MEMORIES {
                    return Err(Refusal {
                        code: ErrorCode::LimitReached,
                        message: format!("this daemon serves at most {MAX_MEMORIES} memories"),
                    });
                }
                let c = spec_to_config(&request.spec)?;
                let (budget, committed, wanted) =
                    (self.budget_bytes(), self.committed_bytes(), c.max_bytes());
                if committed.saturating_add(wanted) > budget {
                    return Err(Refusal {
                        code: ErrorCode::LimitReached,
                        message: format!(
                            "memory {name:?} needs up to {} MiB at full capacity; {} MiB of this daemon's budget of {} MiB are taken",
                            wanted >> 20,
                            committed >> 20,
                            budget >> 20
                        ),
                    });
                }
                let dir = self.memory_dir(&name);
                let store =
                    DurableMemory::create(FsStorage::new(), &dir, c).map_err(|e| Refusal {
                        code: ErrorCode::StorageFailure,
                        message: format!("creating memory {name:?}: {e}"),
                    })?;
                self.attach(&name, store).map_err(|e| Refusal {
                    code: ErrorCode::Internal,
                    message: format!("serving memory {name:?}: {e:#}"),
                })?;
                if let Some(m) = self.memories.last() {
                    response.stats = m.shared.stats();
                }
                self.save_manifest();
                tracing::info!(memory = %name, "memory created");
            }
            Op::DropMemory => {
                let name = request.memory.as_str().map_err(|e| Refusal {
                    code: ErrorCode::InvalidRequest,
                    message: e.to_string(),
                })?;
                let index = self
                    .memories
                    .iter()
                    .position(|m| m.name == name)
                    .ok_or_else(|| Refusal {
                        code: ErrorCode::UnknownMemory,
                        message: format!("no memory named {name:?} on this daemon"),
                    })?;
                self.drop_memory(index).map_err(|message| Refusal {
                    code: ErrorCode::StorageFailure,
                    message,
                })?;
                tracing::info!(memory = %name, "memory dropped and its data deleted");
            }
            _ => unreachable_refusal(op)?,
        }
        Ok(response)
    }
}

fn unreachable_refusal(op: Op) -> Result<(), Refusal> {
    Err(Refusal {
        code: ErrorCode::InvalidRequest,
        message: format!("{op} is not served on {}", names::CONTROL),
    })
}
