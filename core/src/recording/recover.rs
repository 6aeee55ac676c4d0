//! Recovery of a truncated or corrupt recording: every message of every intact chunk is
//! copied to a new, valid, indexed MCAP; a corrupt chunk is skipped (its message index
//! says how many messages it held) and reading goes on after it; a truncated tail ends
//! the salvage, and bytes after the end (a second recording appended) are reported, not
//! copied. Messages keep their channel's original sequence numbers, so a lost chunk shows
//! as a gap.

use super::reader::open_mcap;
use super::writer::write_options;
use super::LogError;
use mcap::records::{MessageHeader, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use mcap::{Attachment, Writer};
use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};
use std::path::Path;

/// What a recovery salvaged and lost.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecoverReport {
    /// Messages copied.
    pub recovered_messages: u64,
    /// Intact chunks.
    pub chunks_ok: u64,
    /// Chunks skipped because they failed their CRC or did not decompress.
    pub chunks_corrupt: u64,
    /// Messages known to be lost: those of corrupt chunks (from their message indexes) and
    /// the orphaned ones.
    pub lost_messages: u64,
    /// Intact messages dropped because their channel was announced only in a lost chunk
    /// (and the file has no summary to learn it from).
    pub orphaned_messages: u64,
    /// Where the file was cut, if it was (byte offset of the first unreadable record).
    pub truncated_at_byte: Option<u64>,
    /// Bytes after the recording's end magic (for example a second recording appended to
    /// the first), not salvaged; `None` when the file ends at its end magic.
    pub trailing_bytes: Option<u64>,
    /// Where those trailing bytes start (byte offset), when there are any.
    pub trailing_at_byte: Option<u64>,
    /// Log time of the last recovered message, ns.
    pub last_log_time_ns: Option<u64>,
    /// Metadata records copied.
    pub metadata_records: u64,
    /// Attachments copied.
    pub attachments: u64,
}

impl RecoverReport {
    /// True when nothing was lost.
    pub fn lossless(&self) -> bool {
        self.chunks_corrupt == 0 && self.truncated_at_byte.is_none() && self.trailing_bytes.is_none()
    }
}

struct Copier<W: Write + Seek> {
    writer: Writer<W>,
    /// Source schema id → (name, encoding, data).
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    /// Source channel id → destination channel id, or the source channel not yet added.
    channels: BTreeMap<u16, (String, u16, String)>,
    added: BTreeMap<u16, u16>,
}

impl<W: Write + Seek> Copier<W> {
    fn take(&mut self, record: Record<'_>, report: &mut RecoverReport) -> Result<(), mcap::McapError> {
        match record {
            Record::Schema { header, data } => {
                self.schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(c) => {
                self.channels.insert(c.id, (c.topic, c.schema_id, c.message_encoding));
            }
            Record::Message { header, data } => {
                let Some(dest) = self.channel(header.channel_id)? else {
                    // Its channel was announced only in a chunk that is lost.
                    report.orphaned_messages += 1;
                    report.lost_messages += 1;
                    return Ok(());
                };
                // The original sequence: a gap left by a lost chunk stays visible.
                let h = MessageHeader { channel_id: dest, ..header };
                self.writer.write_to_known_channel(&h, &data)?;
                report.recovered_messages += 1;
                report.last_log_time_ns =
                    Some(report.last_log_time_ns.map_or(header.log_time, |t| t.max(header.log_time)));
            }
            // The end state of a run only holds for a lossless copy.
            Record::Metadata(m) if m.name == super::END_METADATA && !report.lossless() => {}
            Record::Metadata(m) => {
                self.writer.write_metadata(&m)?;
                report.metadata_records += 1;
            }
            Record::Attachment { header, data, .. } => {
                self.writer.attach(&Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })?;
                report.attachments += 1;
            }
            _ => {}
        }
        Ok(())
    }

    fn channel(&mut self, source: u16) -> Result<Option<u16>, mcap::McapError> {
        if let Some(d) = self.added.get(&source) {
            return Ok(Some(*d));
        }
        let Some((topic, schema_id, encoding)) = self.channels.get(&source).cloned() else {
            return Ok(None);
        };
        let dest_schema = match self.schemas.get(&schema_id) {
            Some((name, enc, data)) => self.writer.add_schema(name, enc, data)?,
            None => 0,
        };
        let id = self.writer.add_channel(dest_schema, &topic, &encoding, &BTreeMap::new())?;
        self.added.insert(source, id);
        Ok(Some(id))
    }
}

/// The records of a chunk, or `None` when it does not decompress, fails its CRC or does
/// not parse (nothing of it is trusted then).
fn chunk_records(header: &mcap::records::ChunkHeader, data: &[u8]) -> Option<Vec<Record<'static>>> {
    let size = usize::try_from(header.uncompressed_size)
        .ok()
        .filter(|s| *s <= super::reader::RECORD_LENGTH_LIMIT)?;
    let plain = match header.compression.as_str() {
        "zstd" => zstd::bulk::decompress(data, size).ok()?,
        "lz4" => lz4_frame(data, size)?,
        "" => data.to_vec(),
        _ => return None,
    };
    if plain.len() != size
        || (header.uncompressed_crc != 0 && crc32fast::hash(&plain) != header.uncompressed_crc)
    {
        return None;
    }
    let mut records = Vec::new();
    let mut at = 0usize;
    while at < plain.len() {
        let opcode = *plain.get(at)?;
        let len = u64::from_le_bytes(plain.get(at + 1..at + 9)?.try_into().ok()?);
        let end = (at + 9).checked_add(usize::try_from(len).ok()?)?;
        let body = plain.get(at + 9..end)?;
        records.push(mcap::parse_record(opcode, body).ok()?.into_owned());
        at = end;
    }
    Some(records)
}

/// An LZ4 frame (MCAP's `lz4` chunks) decompressed, `None` unless it holds exactly `size`
/// bytes.
fn lz4_frame(data: &[u8], size: usize) -> Option<Vec<u8>> {
    let mut plain = Vec::with_capacity(size);
    let decoder = lz4::Decoder::new(data).ok()?;
    // One byte more than announced is read, so a longer stream is caught.
    decoder.take(size as u64 + 1).read_to_end(&mut plain).ok()?;
    Some(plain)
}

/// Salvages `input` into `out` (a fresh file). Fails only when `input` is not an MCAP at all.
/// `out_path` names `out` in errors.
pub fn recover<W: Write + Seek>(
    input: &Path,
    out: W,
    out_path: &Path,
) -> Result<(RecoverReport, W), LogError> {
    let mut file = open_mcap(input)?;
    let file_len = file.metadata().map_err(|e| LogError::io(input, e))?.len();
    let werr = |e: mcap::McapError| LogError::Write { path: out_path.to_path_buf(), source: e };
    let mut copier = Copier {
        writer: write_options().create(out).map_err(werr)?,
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        added: BTreeMap::new(),
    };
    // Channels and schemas from the summary when there is one: a corrupt chunk may be the
    // only place a channel was announced in the data section.
    if let Ok(Some(summary)) = super::reader::read_summary(input) {
        for (id, schema) in &summary.schemas {
            copier.schemas.insert(*id, (schema.name.clone(), schema.encoding.clone(), schema.data.to_vec()));
        }
        for (id, ch) in &summary.channels {
            let schema_id = ch.schema.as_ref().map_or(0, |s| s.id);
            copier.channels.insert(*id, (ch.topic.clone(), schema_id, ch.message_encoding.clone()));
        }
    }
    let options = super::reader::reader_options()
        .with_emit_chunks(true)
        .with_validate_chunk_crcs(false)
        .with_validate_data_section_crc(false)
        .with_validate_summary_section_crc(false);
    let mut reader = LinearReader::new_with_options(options);
    let mut report = RecoverReport::default();
    // Byte offset of the next record: after the 8-byte magic.
    let mut consumed: u64 = mcap::MAGIC.len() as u64;
    let mut last_chunk_corrupt = false;
    let mut in_summary = false;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(mcap::McapError::BytesAfterEndMagic) => {
                // `consumed` ends at the footer; the end magic follows it.
                let end = consumed + mcap::MAGIC.len() as u64;
                report.trailing_at_byte = Some(end);
                report.trailing_bytes = Some(file_len.saturating_sub(end));
                break;
            }
            Err(_) => {
                report.truncated_at_byte = Some(consumed);
                break;
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(|e| LogError::io(input, e))?;
                reader.notify_read(n);
            }
            LinearReadEvent::Record { data, opcode } => {
                consumed += 9 + data.len() as u64;
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(_) => {
                        report.truncated_at_byte = Some(consumed);
                        break;
                    }
                };
                match record {
                    Record::Chunk { header, data } => match chunk_records(&header, &data) {
                        Some(records) => {
                            last_chunk_corrupt = false;
                            report.chunks_ok += 1;
                            for r in records {
                                copier.take(r, &mut report).map_err(werr)?;
                            }
                        }
                        None => {
                            last_chunk_corrupt = true;
                            report.chunks_corrupt += 1;
                        }
                    },
                    Record::MessageIndex(idx) if last_chunk_corrupt => {
                        report.lost_messages += idx.records.len() as u64
                    }
                    Record::DataEnd(_) => in_summary = true,
                    // The summary repeats schemas, channels and metadata indexes; nothing new.
                    _ if in_summary => {}
                    other => copier.take(other, &mut report).map_err(werr)?,
                }
            }
        }
    }
    copier.writer.finish().map_err(werr)?;
    Ok((report, copier.writer.into_inner()))
}
