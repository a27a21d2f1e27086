//! `sdmctl status`: the daemon's version, uptime and memories, and a follower's lag.

use sdm_client::{DaemonInfo, DaemonState, MemoryState, ReplicaStats};
use serde_json::{Value, json};

use super::{replica_json, replica_line, since};
use crate::{Cli, Failure, control, outln};

/// `sdmctl status`; exit status 5 for a follower out of touch with its leader.
pub(crate) fn status(cli: &Cli) -> Result<(), Failure> {
    let mut c = control(cli)?;
    let info = c.status()?;
    let memories = c.memories()?;
    // A follower's memories are replicas: their lag is part of the daemon's status.
    let replicas: Vec<Option<ReplicaStats>> = memories
        .iter()
        .map(|(n, _)| c.memory_stats(n).ok().and_then(|s| s.replica))
        .collect();
    let names: Vec<String> = memories
        .iter()
        .map(|(n, st)| match st {
            Some(MemoryState::Failed) => format!("{n} (FAILED)"),
            _ => n.clone(),
        })
        .collect();
    if cli.json {
        let list: Vec<Value> = memories
            .iter()
            .zip(&replicas)
            .map(|((n, st), r)| {
                let mut m = json!({ "name": n, "state": st.map(|s| s.name()) });
                if let Some(r) = r {
                    m["replica"] = replica_json(r);
                }
                m
            })
            .collect();
        outln!(
            "{}",
            json!({ "daemon": info_json(&info), "memories": list })
        );
    } else {
        outln!(
            "sdmd {} (pid {}) on domain {}: {}, up {:.1} s",
            info.version,
            info.pid,
            cli.domain,
            info.state,
            info.uptime.as_secs_f64()
        );
        outln!(
            "requests {}  refused {}  clients {}",
            info.requests,
            info.errors_refused,
            info.clients
        );
        if info.state == DaemonState::NotConnected.name() {
            outln!("leader: {}", not_connected(&info));
        }
        outln!("memories ({}): {}", names.len(), names.join(", "));
        for ((n, _), r) in memories.iter().zip(&replicas) {
            if let Some(r) = r {
                outln!("  {n}: {}", replica_line(r));
            }
        }
    }
    if info.state == DaemonState::NotConnected.name() {
        return Err(Failure {
            code: 5,
            error: anyhow::anyhow!(
                "this follower is {}; its replicas are not updated",
                not_connected(&info)
            ),
            answered: true,
        });
    }
    Ok(())
}

/// "not connected to its leader since `<time>` (`<n>` s)".
fn not_connected(i: &DaemonInfo) -> String {
    format!(
        "not connected to its leader{} ({:.1} s)",
        since(i.leader_silent),
        i.leader_silent.as_secs_f64()
    )
}

fn info_json(i: &DaemonInfo) -> Value {
    json!({
        "version": i.version,
        "pid": i.pid,
        "state": i.state,
        "memories": i.memories,
        "uptime_ms": i.uptime.as_millis() as u64,
        "requests": i.requests,
        "errors_refused": i.errors_refused,
        "clients": i.clients,
        "memories_failed": i.memories_failed,
        "budget_bytes": i.budget_bytes,
        "committed_bytes": i.committed_bytes,
        "leader_silent_ms": i.leader_silent.as_millis() as u64,
    })
}
