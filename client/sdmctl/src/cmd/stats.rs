//! `sdmctl stats` and `sdmctl snapshot`, and the statistics' text and JSON that `create`
//! prints too.

use sdm_client::{
    Effective, EffectiveSettings, MEAN_DISTANCE_EXACT_LIMIT, MemorySettings, MemoryState, Mode,
    SettingSource, Stats,
};
use serde_json::{Value, json};

use super::{replica_json, replica_line};
use crate::{Cli, Failure, client, outln};

/// `sdmctl stats`.
pub(crate) fn stats(cli: &Cli, memory: &str) -> Result<(), Failure> {
    let stats = client(cli, memory)?.stats()?;
    print_stats(cli.json, memory, &stats);
    Ok(())
}

/// `sdmctl snapshot`.
pub(crate) fn snapshot(cli: &Cli, memory: &str) -> Result<(), Failure> {
    let stats = client(cli, memory)?.snapshot()?;
    if cli.json {
        outln!("{}", stats_json(memory, &stats));
    } else {
        outln!(
            "memory {memory}: snapshot written at write {} ({} locations)",
            stats.snapshot_seq,
            stats.locations
        );
    }
    Ok(())
}

fn settings_json(s: &MemorySettings) -> Value {
    json!({
        "mode": s.mode.map(|m| m.name()),
        "radius": s.radius,
        "capacity": s.capacity,
        "min_active": s.min_active,
        "novelty": s.novelty,
        "learning_rate": s.learning_rate,
        "storage": s.storage.map(|m| m.name()),
        "read": s.read.map(|m| m.name()),
        "fallback": s.fallback.map(|m| m.name()),
        "reallocation": s.reallocation.map(|m| m.name()),
        "seed": s.seed,
        "joints": s.joints,
        "joint_range": s.joint_range.map(|(a, b, c)| [a, b, c]),
        "per_joint": s.per_joint.iter().map(|r| r.map(|(a, b, c)| [a, b, c])).collect::<Vec<_>>(),
        "folds": s.folds,
        "read_gain": s.read_gain,
        "min_step": s.min_step,
        "max_step": s.max_step,
        "jump": s.jump.map(|j| j.name()),
    })
}

pub(super) fn stats_json(memory: &str, s: &Stats) -> Value {
    json!({
        "memory": memory,
        "locations": s.locations,
        "capacity": s.capacity,
        "writes": s.writes,
        "predictions": s.predictions,
        "stream_samples": s.stream_samples,
        "stream_gaps": s.stream_gaps,
        "stream_lost": s.stream_lost,
        "errors_refused": s.errors_refused,
        "wal_records": s.wal_records,
        "applied_seq": s.applied_seq,
        "durable_seq": s.durable_seq,
        "snapshot_seq": s.snapshot_seq,
        "memory_bytes": s.memory_bytes,
        "address_bits": s.address_bits,
        "clients": s.clients,
        "publishers": s.publishers,
        "uptime_ms": s.uptime.as_millis() as u64,
        "state": s.state.map(|m| m.name()),
        "merged": s.merged,
        "duplicates": s.duplicates,
        "stream_refused": s.stream_refused,
        "snapshot_failures": s.snapshot_failures,
        "max_step_limit": s.max_step_limit,
        "replica": s.replica.as_ref().map(replica_json),
        "mean_distance_by_default": s.mean_distance_by_default(),
        "mean_distance_exact_limit": MEAN_DISTANCE_EXACT_LIMIT,
        "settings": settings_json(&s.settings),
        "effective": effective_json(&s.effective),
    })
}

fn effective_json(e: &EffectiveSettings) -> Value {
    let one = |x: &Effective| json!({"value": x.value, "source": x.source.name()});
    json!({
        "radius": one(&e.radius),
        "min_step": one(&e.min_step),
        "max_step": one(&e.max_step),
        "resolution": one(&e.resolution),
        "write": e.write_name(),
        "scale": e.scale.as_ref().map(|t| json!({
            "seq_id": t.seq_id,
            "states": t.states,
            "extent_deg": t.extent,
        })),
    })
}

fn effective_line(x: &Effective) -> String {
    match x.value {
        Some(v) => format!("{v} ({})", x.source.name()),
        None => format!("none yet ({})", x.source.name()),
    }
}

pub(super) fn print_stats(as_json: bool, memory: &str, s: &Stats) {
    if as_json {
        outln!("{}", stats_json(memory, s));
        return;
    }
    let st = &s.settings;
    let e = &s.effective;
    outln!(
        "memory {memory}: {} mode, radius {}, capacity {}",
        st.mode.map_or("?", |m| m.name()),
        effective_line(&e.radius),
        s.capacity
    );
    outln!(
        "  steps           min_step {}  jump limit {}",
        effective_line(&e.min_step),
        effective_line(&e.max_step)
    );
    outln!(
        "  write           {}",
        if e.writes_locally() {
            "local: at the state's own address (the radius is derived, the read's)"
        } else {
            "radius: into every location within the radius (the paper's)"
        }
    );
    if st.mode.is_some_and(|m| m != Mode::Arithmetic) {
        outln!(
            "  levels          resolution {}, degrees per level",
            effective_line(&e.resolution)
        );
    }
    match &e.scale {
        Some(t) => {
            let extent: Vec<String> = t.extent.iter().map(|x| format!("{x:.3}")).collect();
            outln!(
                "  scale           from seq_id {} ({} states): range per joint [{}]°",
                t.seq_id,
                t.states,
                extent.join(", ")
            );
        }
        None if [e.radius.source, e.min_step.source].contains(&SettingSource::Provisional) => {
            outln!("  scale           none yet: states are held until the first sequence ends");
        }
        None => {}
    }
    if s.state == Some(MemoryState::Failed) {
        outln!("  state           FAILED (its storage failed; restart sdmd to recover it)");
    }
    if let Some(r) = &s.replica {
        outln!("  replica         {}", replica_line(r));
    }
    outln!("  locations       {}", s.locations);
    outln!("  writes          {}", s.writes);
    outln!("  predictions     {}", s.predictions);
    outln!(
        "  stream samples  {} (gaps {}, lost {})",
        s.stream_samples,
        s.stream_gaps,
        s.stream_lost
    );
    outln!(
        "  conditioning    {} merged  (resent duplicates dropped {})",
        s.merged,
        s.duplicates
    );
    outln!(
        "  errors refused  {}  (stream samples {})",
        s.errors_refused,
        s.stream_refused
    );
    if s.snapshot_failures > 0 {
        outln!("  snapshots failed {} (retried)", s.snapshot_failures);
    }
    outln!(
        "  log             applied {}  durable {}  snapshot {}  ({} records since)",
        s.applied_seq,
        s.durable_seq,
        s.snapshot_seq,
        s.wal_records
    );
    outln!(
        "  memory          {:.1} KiB",
        s.memory_bytes as f64 / 1024.0
    );
    if st.mode == Some(Mode::Arithmetic) {
        let now = if s.mean_distance_by_default() {
            "computed"
        } else {
            "skipped unless asked (--mean-distance)"
        };
        outln!(
            "  mean distance   {now}: exact by default up to {MEAN_DISTANCE_EXACT_LIMIT} locations"
        );
    }
}
