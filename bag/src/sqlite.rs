//! SQLite3 storage (the `.db3` files of rosbag2 before Iron): the `topics` and `messages`
//! tables.

use std::path::Path;

use crate::{JOINT_STATE, Place, Raw, ReadBagError};

/// The topics of a rosbag2 SQLite3 file and the messages of `topic`, by time.
pub(crate) fn read_sqlite(
    path: &Path,
    topic: &str,
) -> Result<(Vec<String>, Vec<Raw>), ReadBagError> {
    let fail = |e: rusqlite::Error| ReadBagError::Sqlite {
        path: path.to_owned(),
        detail: e.to_string(),
    };
    if !path.is_file() {
        return Err(ReadBagError::Io {
            path: path.to_owned(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        });
    }
    let db = rusqlite::Connection::open_with_flags(
        path,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(fail)?;
    let mut topics = Vec::new();
    let mut wanted: Option<(i64, String, String)> = None;
    {
        let mut q = db
            .prepare("SELECT id, name, type, serialization_format FROM topics")
            .map_err(fail)?;
        let rows = q
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(fail)?;
        for row in rows {
            let (id, name, kind, format) = row.map_err(fail)?;
            if name == topic {
                wanted = Some((id, kind, format));
            }
            topics.push(name);
        }
    }
    let Some((id, kind, format)) = wanted else {
        return Ok((topics, Vec::new()));
    };
    if kind != JOINT_STATE || format != "cdr" {
        return Err(ReadBagError::WrongType {
            path: path.to_owned(),
            topic: topic.to_owned(),
            found: format!("{kind} ({format})"),
        });
    }
    let mut q = db
        .prepare(
            "SELECT timestamp, data, id FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id",
        )
        .map_err(fail)?;
    let rows = q
        .query_map([id], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, Vec<u8>>(1)?,
                r.get::<_, i64>(2)?,
            ))
        })
        .map_err(fail)?;
    let mut out = Vec::new();
    for row in rows {
        let (t, data, row) = row.map_err(fail)?;
        out.push(Raw {
            t_ns: u64::try_from(t).unwrap_or(0),
            data,
            at: Place::Row(row),
        });
    }
    Ok((topics, out))
}
