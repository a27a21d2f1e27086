//! The subcommands, one module each (`list` and `drop` share one, as do `stats` and
//! `snapshot`), and the replica lines that `status` and `stats` both print.

use sdm_client::ReplicaStats;
use serde_json::{Value, json};

pub(crate) mod create;
pub(crate) mod memories;
pub(crate) mod predict;
pub(crate) mod stats;
pub(crate) mod status;

fn replica_json(r: &ReplicaStats) -> Value {
    json!({
        "leader_seq": r.leader_seq,
        "behind": r.behind,
        "last_heard_ms": r.last_heard().map(|d| d.as_millis() as u64),
        "connected": r.connected(),
    })
}

fn replica_line(r: &ReplicaStats) -> String {
    let heard = match r.last_heard() {
        Some(d) if r.connected() => format!("heard {} ms ago", d.as_millis()),
        Some(d) => format!(
            "NOT CONNECTED{} ({:.1} s): the count behind is as last heard",
            since(d),
            d.as_secs_f64()
        ),
        None => "not heard from yet".to_owned(),
    };
    format!(
        "read-only replica, {} record(s) behind its leader (leader at {}), {heard}",
        r.behind, r.leader_seq
    )
}

/// " since <RFC 3339 time>" for a silence of `d` up to now ("" if that is before 1970).
fn since(d: std::time::Duration) -> String {
    std::time::SystemTime::now()
        .checked_sub(d)
        .map_or_else(String::new, |t| {
            format!(" since {}", humantime::format_rfc3339_seconds(t))
        })
}
