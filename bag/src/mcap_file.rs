//! MCAP storage: the file read record by record, so that every message has the byte offset
//! of its record, or of the chunk that holds it.

use std::io::Read as _;
use std::path::Path;

use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::{JOINT_STATE, Place, Raw, ReadBagError};

/// The topics of an MCAP file and the messages of `topic`. The file is read as a stream, one
/// record at a time, so that a bag with camera topics takes the memory of its largest record
/// (or chunk), not of the file; only the messages of `topic` are kept.
pub(crate) fn read_mcap(path: &Path, topic: &str) -> Result<(Vec<String>, Vec<Raw>), ReadBagError> {
    let io = |source| ReadBagError::Io {
        path: path.to_owned(),
        source,
    };
    let mut file = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let mut scan = McapScan {
        path,
        topic,
        channels: Default::default(),
        topics: Vec::new(),
        out: Vec::new(),
    };
    // Whole chunk records, decompressed here, so that a message in a chunk is named by the
    // chunk's offset. Each record's offset is the sum of the records before it (MCAP's
    // framing: opcode, u64 length, body, after 8 magic bytes).
    let mut reader =
        LinearReader::new_with_options(LinearReaderOptions::default().with_emit_chunks(true));
    let mut next_at = mcap::MAGIC.len() as u64;
    let mut any = false;
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| {
            // A file that does not start as MCAP is corrupt at its first byte.
            let at = if any || !matches!(e, mcap::McapError::BadMagic) {
                next_at
            } else {
                0
            };
            scan.corrupt(at, &e)
        })?;
        match event {
            LinearReadEvent::ReadRequest(n) => {
                let buf = reader.insert(n);
                let read = file.read(buf).map_err(io)?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { data, opcode } => {
                let at = next_at;
                any = true;
                next_at = at.saturating_add(9).saturating_add(data.len() as u64);
                let record = mcap::parse_record(opcode, data).map_err(|e| scan.corrupt(at, &e))?;
                if let mcap::records::Record::Chunk { header, data } = record {
                    let inner = mcap::read::ChunkReader::new(header, &data)
                        .map_err(|e| scan.corrupt(at, &e))?;
                    for record in inner {
                        let record = record.map_err(|e| scan.corrupt(at, &e))?;
                        scan.record(record, Place::Chunk(at), at)?;
                    }
                } else {
                    scan.record(record, Place::Byte(at), at)?;
                }
            }
        }
    }
    Ok((scan.topics, scan.out))
}

/// What reading an MCAP file has gathered so far.
struct McapScan<'p> {
    path: &'p Path,
    topic: &'p str,
    /// Owned schemas: a chunk's records borrow its decompressed bytes, which go with it.
    channels: mcap::read::ChannelAccumulator<'static>,
    /// The topics with messages, in the order first seen.
    topics: Vec<String>,
    /// The messages of `topic`.
    out: Vec<Raw>,
}

impl McapScan<'_> {
    /// The record at byte `at` cannot be read.
    fn corrupt(&self, at: u64, e: &mcap::McapError) -> ReadBagError {
        ReadBagError::Mcap {
            path: self.path.to_owned(),
            topic: self.topic.to_owned(),
            offset: at,
            messages: self.out.len(),
            detail: e.to_string(),
        }
    }

    /// One record, stored at `place` (inside the record at byte `at`).
    fn record(
        &mut self,
        record: mcap::records::Record<'_>,
        place: Place,
        at: u64,
    ) -> Result<(), ReadBagError> {
        use mcap::records::Record;
        match record {
            Record::Schema { header, data } => self
                .channels
                .add_schema(header, std::borrow::Cow::Owned(data.into_owned()))
                .map_err(|e| self.corrupt(at, &e)),
            Record::Channel(c) => self
                .channels
                .add_channel(c)
                .map_err(|e| self.corrupt(at, &e)),
            Record::Message { header, data } => self.message(&header, &data, place, at),
            _ => Ok(()),
        }
    }

    fn message(
        &mut self,
        header: &mcap::records::MessageHeader,
        data: &[u8],
        place: Place,
        at: u64,
    ) -> Result<(), ReadBagError> {
        let Some(channel) = self.channels.get(header.channel_id) else {
            return Err(self.corrupt(
                at,
                &mcap::McapError::UnknownChannel(header.sequence, header.channel_id),
            ));
        };
        if !self.topics.contains(&channel.topic) {
            self.topics.push(channel.topic.clone());
        }
        if channel.topic != self.topic {
            return Ok(());
        }
        let schema = channel.schema.as_ref().map(|s| s.name.as_str());
        if schema != Some(JOINT_STATE) || channel.message_encoding != "cdr" {
            return Err(ReadBagError::WrongType {
                path: self.path.to_owned(),
                topic: self.topic.to_owned(),
                found: format!(
                    "{} ({})",
                    schema.unwrap_or("no schema"),
                    channel.message_encoding
                ),
            });
        }
        self.out.push(Raw {
            t_ns: header.log_time,
            data: data.to_vec(),
            at: place,
        });
        Ok(())
    }
}
