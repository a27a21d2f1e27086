//! Checks every documented size, alignment and offset: the field lists below are compared
//! with the compiler's layout and with the tables in `LAYOUT.md`, so the two cannot drift.

// Test helpers outside #[test] fns may unwrap too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use core::mem::{align_of, offset_of, size_of, size_of_val};

use sdm_proto::{
    Request, Response, StreamSample, WireField, WireInfo, WireMemorySpec, WireName, WirePrediction,
    WireState, WireStats, WireStreamReport,
};

const LAYOUT_MD: &str = include_str!("../LAYOUT.md");

#[derive(Debug, Clone, PartialEq, Eq)]
struct FieldLayout {
    name: String,
    offset: usize,
    size: usize,
    ty: String,
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct StructLayout {
    name: String,
    size: usize,
    align: usize,
    fields: Vec<FieldLayout>,
}

/// `sdm_proto::messages::WireState` → `WireState`, `[sdm_proto::messages::WireField; 14]` →
/// `[WireField; 14]`.
fn short_type_name(full: &str) -> String {
    let mut out = String::new();
    let mut ident = String::new();
    let mut chars = full.chars().peekable();
    while let Some(c) = chars.next() {
        if c.is_alphanumeric() || c == '_' {
            ident.push(c);
        } else if c == ':' && chars.peek() == Some(&':') {
            chars.next();
            ident.clear(); // drop the path segment
        } else {
            out.push_str(&ident);
            ident.clear();
            out.push(c);
        }
    }
    out.push_str(&ident);
    out
}

fn type_name_of<T>(_: &T) -> &'static str {
    core::any::type_name::<T>()
}

/// Lists a type's fields in declaration order, with the compiler's offsets and sizes.
macro_rules! layout {
    ($ty:ident { $($field:ident),* $(,)? }) => {{
        let value = $ty::zeroed();
        StructLayout {
            name: stringify!($ty).to_string(),
            size: size_of::<$ty>(),
            align: align_of::<$ty>(),
            fields: vec![$(FieldLayout {
                name: stringify!($field).to_string(),
                offset: offset_of!($ty, $field),
                size: size_of_val(&value.$field),
                ty: short_type_name(type_name_of(&value.$field)),
            }),*],
        }
    }};
}

fn code_layouts() -> Vec<StructLayout> {
    vec![
        layout!(WireName { len, bytes }),
        layout!(WireState {
            seq_id,
            index,
            joint_count,
            _reserved,
            joints_deg,
            pose
        }),
        layout!(StreamSample {
            version,
            flags,
            stream_id,
            stream_seq,
            confirmed,
            state
        }),
        layout!(WireField {
            min,
            max,
            resolution
        }),
        layout!(WireMemorySpec {
            mode,
            storage,
            read,
            fallback,
            reallocation,
            allocation,
            jump,
            present,
            capacity,
            min_active,
            folds,
            joint_count,
            radius,
            learning_rate,
            seed,
            novelty,
            read_gain,
            min_step,
            max_step,
            fields,
        }),
        layout!(Request {
            version,
            op,
            request_id,
            memory,
            flags,
            timeout_ms,
            stream_id,
            stream_seq,
            reply_listener,
            state,
            history_len,
            _reserved,
            history,
            spec,
        }),
        layout!(WirePrediction {
            has_state,
            fell_back,
            neighbours,
            flags,
            state,
            nearest,
            second_nearest,
            mean_distance,
            engine_ns,
            step,
            max_step,
        }),
        layout!(WireStats {
            locations,
            capacity,
            writes,
            predictions,
            stream_samples,
            stream_gaps,
            stream_lost,
            errors_refused,
            wal_records,
            applied_seq,
            durable_seq,
            snapshot_seq,
            snapshot_unix_ms,
            uptime_ms,
            memory_bytes,
            address_bits,
            streams,
            clients,
            publishers,
            state,
            role,
            merged,
            duplicates,
            stream_refused,
            snapshot_failures,
            max_step_limit,
            leader_seq,
            leader_unix_ms,
            spec,
            derived,
            scale_seq_id,
            scale_states,
            _reserved,
            scale_extent,
        }),
        layout!(WireInfo {
            daemon_version_len,
            pid,
            daemon_version,
            memories,
            max_memories,
            uptime_ms,
            started_unix_ms,
            requests,
            errors_refused,
            clients,
            state,
            memories_failed,
            leader_silent_ms,
            budget_bytes,
            committed_bytes,
        }),
        layout!(WireStreamReport {
            stream_id,
            first_seq,
            next_seq,
            missing,
            refused,
            applied,
            ranges_count,
            refused_count,
            ranges,
            refused_seqs,
        }),
        layout!(Response {
            version,
            op,
            request_id,
            status,
            message_len,
            message,
            prediction,
            stats,
            info,
            report,
            names_count,
            seq_id,
            names,
            states,
        }),
    ]
}

/// Parses `### \`Name\` — N bytes, align A` headings and `| offset | size | field | type | …`
/// rows.
fn doc_layouts() -> Vec<StructLayout> {
    let mut out: Vec<StructLayout> = Vec::new();
    let mut in_section = false;
    for line in LAYOUT_MD.lines() {
        if let Some(rest) = line.strip_prefix("### `") {
            in_section = true;
            let (name, rest) = rest.split_once('`').expect("heading: closing backtick");
            let nums: Vec<usize> = rest
                .split(|c: char| !c.is_ascii_digit())
                .filter(|s| !s.is_empty())
                .map(|s| s.parse().unwrap())
                .collect();
            assert_eq!(
                nums.len(),
                2,
                "heading of {name} must give size and align: {line}"
            );
            out.push(StructLayout {
                name: name.to_string(),
                size: nums[0],
                align: nums[1],
                fields: Vec::new(),
            });
        } else if line.starts_with('#') {
            in_section = false;
        } else if in_section && line.starts_with('|') {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            let Ok(offset) = cells[0].parse::<usize>() else {
                continue;
            };
            let current = out.last_mut().expect("a section is open");
            current.fields.push(FieldLayout {
                offset,
                size: cells[1].parse().expect("size cell"),
                name: cells[2].trim_matches('`').to_string(),
                ty: cells[3].trim_matches('`').to_string(),
            });
        }
    }
    out
}

#[test]
fn no_implicit_padding() {
    for s in code_layouts() {
        let mut end = 0;
        for f in &s.fields {
            assert_eq!(f.offset, end, "{}: gap before {}", s.name, f.name);
            end = f.offset + f.size;
        }
        assert_eq!(end, s.size, "{}: trailing padding", s.name);
    }
}

#[test]
fn sizes_and_alignment() {
    assert_eq!(size_of::<WireName>(), 64);
    assert_eq!(size_of::<WireState>(), 128);
    assert_eq!(size_of::<StreamSample>(), 160);
    assert_eq!(size_of::<WireField>(), 24);
    assert_eq!(size_of::<WireMemorySpec>(), 440);
    assert_eq!(size_of::<Request>(), 1144);
    assert_eq!(size_of::<WirePrediction>(), 192);
    assert_eq!(size_of::<WireStats>(), 720);
    assert_eq!(size_of::<WireInfo>(), 96);
    assert_eq!(size_of::<WireStreamReport>(), 248);
    assert_eq!(size_of::<Response>(), 2616);
    assert_eq!(align_of::<WireName>(), 4);
    for a in [
        align_of::<WireState>(),
        align_of::<StreamSample>(),
        align_of::<Request>(),
        align_of::<Response>(),
    ] {
        assert_eq!(a, 8);
    }
    for s in code_layouts() {
        assert_eq!(s.size % s.align, 0, "{}", s.name);
    }
}

#[test]
fn layout_md_matches_code() {
    let code = code_layouts();
    let doc = doc_layouts();
    let names = |v: &[StructLayout]| v.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&doc), names(&code), "LAYOUT.md sections");
    for (c, d) in code.iter().zip(&doc) {
        assert_eq!(
            (c.size, c.align),
            (d.size, d.align),
            "{}: size, align",
            c.name
        );
        assert_eq!(c.fields, d.fields, "{}: fields", c.name);
    }
}

/// The rows of the table under the heading that starts with `heading`, as trimmed cells.
fn table_rows(heading: &str) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    let mut inside = false;
    for line in LAYOUT_MD.lines() {
        if line.starts_with('#') {
            inside = line.starts_with(heading);
            continue;
        }
        if inside && line.starts_with('|') && !line.starts_with("|---") {
            let cells = line.trim_matches('|').split('|');
            rows.push(cells.map(|c| c.trim().to_string()).collect());
        }
    }
    assert!(!rows.is_empty(), "LAYOUT.md has a table under {heading:?}");
    rows
}

/// `(code, name)` of a code table's rows: the first cell a number, the second a name in
/// backticks (rows such as "0 | — | never valid" are skipped).
fn documented_codes(heading: &str) -> Vec<(u32, String)> {
    table_rows(heading)
        .iter()
        .filter_map(|r| {
            let code = r[0].parse().ok()?;
            let name = r[1].strip_prefix('`')?.strip_suffix('`')?;
            Some((code, name.to_string()))
        })
        .collect()
}

#[test]
fn every_error_code_and_op_is_documented_with_its_number_and_name() {
    use sdm_proto::{ErrorCode, Op};
    let errors: Vec<(u32, String)> = ErrorCode::ALL
        .iter()
        .map(|e| (e.code(), e.name().to_string()))
        .collect();
    assert_eq!(documented_codes("### ErrorCode"), errors);
    // The Op table gives the Rust names (`Hello`); the codes are what the wire carries.
    let ops: Vec<u32> = Op::ALL.iter().map(|o| o.code()).collect();
    let documented: Vec<u32> = documented_codes("### Op").iter().map(|c| c.0).collect();
    assert_eq!(documented, ops);
}

#[test]
fn the_services_table_names_every_op_where_it_is_served() {
    use sdm_proto::Op;
    let rows = table_rows("## Services");
    let ops_of = |service: &str| {
        let row = rows
            .iter()
            .find(|r| r[0] == service)
            .unwrap_or_else(|| panic!("a row for {service}"));
        row[3].clone()
    };
    let (control, memory) = (ops_of("`sdm/control`"), ops_of("`sdm/<m>/rpc`"));
    for op in Op::ALL {
        // `Hello` → "Hello", `NewSequence` → "NewSequence": the table uses the Rust names.
        let name = format!("`{op:?}`");
        assert_eq!(
            control.contains(&name),
            op.served_on_control(),
            "{name} on sdm/control: {control}"
        );
        assert_eq!(
            memory.contains(&name),
            op.served_on_memory(),
            "{name} on sdm/<m>/rpc: {memory}"
        );
    }
}
