//! Streaming MCAP reader: records one at a time from a file with a bounded buffer, never
//! the whole file in memory; and the summary, read by seeking to the footer.

use super::{EndInfo, LogError, RunInfo, END_METADATA, RUN_METADATA};
use mcap::records::{MessageHeader, Metadata, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader};
use mcap::{McapError, Summary};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

/// A channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Schema name ("" when the channel has none).
    pub schema_name: String,
    /// The formlog message kind of that schema; `None` for any other schema (the
    /// `/viz/*` channels' `foxglove.PosesInFrame`, another program's, none).
    pub kind: Option<formlog_schemas::MessageKind>,
    /// Message encoding.
    pub message_encoding: String,
}

/// One item of a recording, in file order.
#[derive(Debug)]
pub enum Item<'a> {
    /// A message and its channel.
    Message {
        /// Its channel.
        channel: &'a ChannelInfo,
        /// Its header (log and publish times, sequence).
        header: MessageHeader,
        /// Its payload.
        data: &'a [u8],
    },
    /// A metadata record.
    Metadata(Metadata),
    /// An attachment (name and bytes).
    Attachment {
        /// Its name.
        name: String,
        /// Its content.
        data: Vec<u8>,
    },
}

/// Maps an MCAP error to a one-line [`LogError`] naming the file.
pub fn classify(path: &Path, e: McapError) -> LogError {
    let path = path.to_path_buf();
    match e {
        McapError::BadMagic => LogError::NotMcap { path },
        McapError::UnexpectedEof => {
            LogError::Truncated { path, detail: "it ends in the middle of a record".into() }
        }
        McapError::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            LogError::Truncated { path, detail: "it ends in the middle of a record".into() }
        }
        McapError::Io(io) => LogError::Io { path, source: io },
        McapError::BytesAfterEndMagic => LogError::Corrupt {
            path,
            detail: "data after the end of the recording: two recordings concatenated, or trailing bytes"
                .into(),
        },
        other => LogError::Corrupt { path, detail: other.to_string() },
    }
}

/// Opens a file that must start with the MCAP magic.
pub fn open_mcap(path: &Path) -> Result<File, LogError> {
    if path.is_dir() {
        return Err(LogError::IsDirectory { path: path.to_path_buf() });
    }
    let mut file = File::open(path).map_err(|e| LogError::io(path, e))?;
    let len = file.metadata().map_err(|e| LogError::io(path, e))?.len();
    if len == 0 {
        return Err(LogError::Empty { path: path.to_path_buf() });
    }
    let mut magic = [0u8; 8];
    let n = read_full(&mut file, &mut magic).map_err(|e| LogError::io(path, e))?;
    if n < 8 || magic != *mcap::MAGIC {
        return Err(LogError::NotMcap { path: path.to_path_buf() });
    }
    file.rewind().map_err(|e| LogError::io(path, e))?;
    Ok(file)
}

fn read_full(f: &mut File, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// The largest record the readers accept: a corrupt length field fails cleanly instead of
/// asking for an absurd allocation.
pub const RECORD_LENGTH_LIMIT: usize = 1 << 30;

/// The linear reader options of every formlog read: chunks are checked against their CRC
/// before any record in them is parsed, and bytes after the end magic are an error (a
/// second recording appended to the first would otherwise go unread and unreported).
pub fn reader_options() -> LinearReaderOptions {
    LinearReaderOptions::default()
        .with_record_length_limit(RECORD_LENGTH_LIMIT)
        .with_prevalidate_chunk_crcs(true)
        .with_check_finishes_after_end_magic(true)
}

/// Reads a recording front to back.
pub struct RecordingReader {
    path: PathBuf,
    file: File,
    reader: LinearReader,
    /// Schema id → name and bytes.
    schemas: BTreeMap<u16, (String, Vec<u8>)>,
    channels: BTreeMap<u16, ChannelInfo>,
    /// Channel id → schema id.
    channel_schemas: BTreeMap<u16, u16>,
    message: Vec<u8>,
}

impl RecordingReader {
    /// Opens a recording for a linear read; chunk CRCs are checked.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        Self::with_options(path, reader_options())
    }

    /// Opens with explicit reader options.
    pub fn with_options(path: &Path, options: LinearReaderOptions) -> Result<Self, LogError> {
        let file = open_mcap(path)?;
        Ok(RecordingReader {
            path: path.to_path_buf(),
            file,
            reader: LinearReader::new_with_options(options),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            channel_schemas: BTreeMap::new(),
            message: Vec::new(),
        })
    }

    /// The schema bytes of a channel read so far (`None` for a channel without a schema).
    pub fn schema_data(&self, channel_id: u16) -> Option<&[u8]> {
        let schema = self.channel_schemas.get(&channel_id)?;
        self.schemas.get(schema).map(|s| &s.1[..])
    }

    /// The next item, `None` at the end of the file.
    #[allow(clippy::should_implement_trait)] // a lending iterator: items borrow the reader
    pub fn next(&mut self) -> Option<Result<Item<'_>, LogError>> {
        let header = loop {
            let event = match self.reader.next_event()? {
                Ok(e) => e,
                Err(e) => return Some(Err(classify(&self.path, e))),
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need);
                    match self.file.read(buf) {
                        Ok(n) => self.reader.notify_read(n),
                        Err(e) => return Some(Err(LogError::io(&self.path, e))),
                    }
                    continue;
                }
                LinearReadEvent::Record { data, opcode } => (opcode, data),
            };
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r,
                Err(e) => return Some(Err(classify(&self.path, e))),
            };
            match record {
                Record::Schema { header, data } => {
                    self.schemas.insert(header.id, (header.name, data.into_owned()));
                }
                Record::Channel(c) => {
                    let schema_name = self.schemas.get(&c.schema_id).map(|s| s.0.clone()).unwrap_or_default();
                    self.channel_schemas.insert(c.id, c.schema_id);
                    let info = ChannelInfo {
                        id: c.id,
                        topic: c.topic,
                        kind: formlog_schemas::MessageKind::from_schema_name(&schema_name),
                        schema_name,
                        message_encoding: c.message_encoding,
                    };
                    self.channels.insert(c.id, info);
                }
                Record::Message { header, data } => {
                    // Copied out so the item can outlive the reader's buffer borrow.
                    self.message.clear();
                    self.message.extend_from_slice(&data);
                    break header;
                }
                Record::Metadata(m) => return Some(Ok(Item::Metadata(m))),
                Record::Attachment { header, data, .. } => {
                    return Some(Ok(Item::Attachment { name: header.name, data: data.into_owned() }))
                }
                _ => {}
            }
        };
        match self.channels.get(&header.channel_id) {
            Some(channel) => Some(Ok(Item::Message { channel, header, data: &self.message })),
            None => {
                let detail = format!("message on unknown channel {}", header.channel_id);
                Some(Err(LogError::Corrupt { path: self.path.clone(), detail }))
            }
        }
    }
}

/// Bytes of a footer record (opcode, length, summary_start, summary_offset_start, crc) and
/// the end magic after it.
const FOOTER_AND_MAGIC: u64 = 9 + 20 + 8;

/// True when the footer at the end of `file` belongs to a summary that ends there: its
/// summary CRC holds over `[summary_start, CRC field)`. A file too short for a footer, a
/// second recording appended to the first (whose footer points into the first), or trailing
/// bytes all fail, and then the summary is not trusted: a linear read says what is wrong.
fn footer_fits(file: &mut File, len: u64) -> std::io::Result<bool> {
    if len < mcap::MAGIC.len() as u64 + FOOTER_AND_MAGIC {
        return Ok(false);
    }
    let mut tail = [0u8; FOOTER_AND_MAGIC as usize];
    file.seek(std::io::SeekFrom::Start(len - FOOTER_AND_MAGIC))?;
    file.read_exact(&mut tail)?;
    let word = |at: usize| u64::from_le_bytes(tail[at..at + 8].try_into().expect("8 bytes"));
    if tail[0] != mcap::records::op::FOOTER || word(1) != 20 || tail[29..] != *mcap::MAGIC {
        return Ok(false);
    }
    let (summary_start, saved) = (word(9), u32::from_le_bytes(tail[25..29].try_into().expect("4 bytes")));
    let footer_at = len - FOOTER_AND_MAGIC;
    if summary_start == 0 || saved == 0 {
        // No summary, or no CRC to check it by: only its position can be checked.
        return Ok(summary_start < footer_at);
    }
    if summary_start < mcap::MAGIC.len() as u64 || summary_start >= footer_at {
        return Ok(false);
    }
    file.seek(std::io::SeekFrom::Start(summary_start))?;
    let mut hasher = crc32fast::Hasher::new();
    std::io::copy(&mut file.take(footer_at + 25 - summary_start), &mut HashWriter(&mut hasher))?;
    Ok(hasher.finalize() == saved)
}

/// Feeds written bytes to a CRC.
struct HashWriter<'a>(&'a mut crc32fast::Hasher);

impl std::io::Write for HashWriter<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.update(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Reads the summary section by seeking to the footer; `None` when the file has none, or
/// one that does not fit the file (see [`footer_fits`]).
pub fn read_summary(path: &Path) -> Result<Option<Summary>, LogError> {
    let mut file = open_mcap(path)?;
    let len = file.metadata().map_err(|e| LogError::io(path, e))?.len();
    if !footer_fits(&mut file, len).map_err(|e| LogError::io(path, e))? {
        return Ok(None);
    }
    file.rewind().map_err(|e| LogError::io(path, e))?;
    let mut reader = SummaryReader::new();
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            // The start is MCAP (checked above) but the end is not: a cut or unfinished
            // file has no summary; the linear scan says what is wrong with it.
            Err(McapError::BadMagic | McapError::BadFooter | McapError::UnexpectedEof) => return Ok(None),
            Err(e) => return Err(classify(path, e)),
        };
        match event {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(|e| LogError::io(path, e))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(|e| LogError::io(path, e))?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Reads the metadata records named in the summary's metadata index (small seeks).
pub fn read_indexed_metadata(
    path: &Path,
    summary: &Summary,
) -> Result<BTreeMap<String, BTreeMap<String, String>>, LogError> {
    let mut file = open_mcap(path)?;
    let mut out = BTreeMap::new();
    for idx in &summary.metadata_indexes {
        file.seek(std::io::SeekFrom::Start(idx.offset)).map_err(|e| LogError::io(path, e))?;
        let mut buf = vec![0u8; idx.length as usize];
        let n = read_full(&mut file, &mut buf).map_err(|e| LogError::io(path, e))?;
        if n < 9 || buf[0] != mcap::records::op::METADATA {
            return Err(LogError::Corrupt {
                path: path.to_path_buf(),
                detail: "metadata index points at no metadata record".into(),
            });
        }
        match mcap::parse_record(buf[0], &buf[9..n]).map_err(|e| classify(path, e))? {
            Record::Metadata(m) => {
                out.insert(m.name, m.metadata);
            }
            _ => {
                return Err(LogError::Corrupt {
                    path: path.to_path_buf(),
                    detail: "metadata index is wrong".into(),
                })
            }
        }
    }
    Ok(out)
}

/// What a formlog recording says about itself.
#[derive(Debug, Clone)]
pub struct RecordingMeta {
    /// `formlog.run`, `None` for a foreign MCAP.
    pub run: Option<RunInfo>,
    /// `formlog.end`, `None` when the recorder did not finish (killed) or for a foreign MCAP.
    pub end: Option<EndInfo>,
}

impl RecordingMeta {
    /// From the metadata records by name.
    pub fn from_records(
        path: &Path,
        records: &BTreeMap<String, BTreeMap<String, String>>,
    ) -> Result<Self, LogError> {
        let run = records.get(RUN_METADATA).map(|m| RunInfo::from_metadata(path, m)).transpose()?;
        let end = records.get(END_METADATA).and_then(EndInfo::from_metadata);
        Ok(RecordingMeta { run, end })
    }
}

/// Checks that a recording is whole: a summary whose footer fits the file, or else a read
/// to the end that meets no truncation, corruption or trailing data. For verbs that take
/// only the metadata, so they give the same answer as the verbs that read everything.
pub fn require_whole(path: &Path) -> Result<(), LogError> {
    require_whole_given(path, read_summary(path)?.as_ref())
}

/// [`require_whole`] with the file's summary already read (`None`: it has none).
pub(crate) fn require_whole_given(path: &Path, summary: Option<&Summary>) -> Result<(), LogError> {
    if summary.is_some() {
        return Ok(());
    }
    let mut r = RecordingReader::open(path)?;
    while let Some(item) = r.next() {
        item?;
    }
    Ok(())
}

/// The run metadata of a formlog recording: from the summary when there is one, otherwise
/// from the start of the file. Errors for a foreign MCAP or a newer format_version.
pub fn read_run_info(path: &Path) -> Result<RunInfo, LogError> {
    read_run_info_given(path, read_summary(path)?.as_ref())
}

/// [`read_run_info`] with the file's summary already read (`None`: it has none).
pub(crate) fn read_run_info_given(path: &Path, summary: Option<&Summary>) -> Result<RunInfo, LogError> {
    if let Some(summary) = summary {
        let records = read_indexed_metadata(path, summary)?;
        if let Some(run) = RecordingMeta::from_records(path, &records)?.run {
            return Ok(run);
        }
        return Err(LogError::Foreign { path: path.to_path_buf() });
    }
    if ends_with_magic(path)? {
        // It ends as a finished MCAP, yet its footer does not fit (two recordings
        // concatenated?): read it to the end, so every verb gives the reader's one answer.
        let mut r = RecordingReader::open(path)?;
        while let Some(item) = r.next() {
            item?;
        }
    }
    // No summary: formlog writes the run metadata first, before any message.
    let mut r = RecordingReader::open(path)?;
    while let Some(item) = r.next() {
        match item? {
            Item::Metadata(m) if m.name == RUN_METADATA => return RunInfo::from_metadata(path, &m.metadata),
            Item::Message { .. } => break,
            _ => {}
        }
    }
    Err(LogError::Foreign { path: path.to_path_buf() })
}

/// True when the file's last bytes are the MCAP magic.
fn ends_with_magic(path: &Path) -> Result<bool, LogError> {
    let mut file = open_mcap(path)?;
    let len = file.metadata().map_err(|e| LogError::io(path, e))?.len();
    let mut tail = [0u8; 8];
    if len < 16 {
        return Ok(false);
    }
    file.seek(std::io::SeekFrom::Start(len - 8)).map_err(|e| LogError::io(path, e))?;
    file.read_exact(&mut tail).map_err(|e| LogError::io(path, e))?;
    Ok(tail == *mcap::MAGIC)
}

/// The run metadata when the file is a formlog recording, `None` for a foreign MCAP;
/// an error for a recording of a newer format_version (or an unreadable file).
pub fn formlog_run_info(path: &Path) -> Result<Option<RunInfo>, LogError> {
    match read_run_info(path) {
        Ok(run) => Ok(Some(run)),
        Err(LogError::Foreign { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Parses a formlog message from a recording.
pub fn parse_message(
    path: &Path,
    channel: &ChannelInfo,
    data: &[u8],
) -> Result<formlog_schemas::Message, LogError> {
    let corrupt = |detail: String| LogError::Corrupt { path: path.to_path_buf(), detail };
    let Some(kind) = channel.kind else {
        return Err(corrupt(format!(
            "{} has schema {:?}, not a formlog message",
            channel.topic, channel.schema_name
        )));
    };
    formlog_schemas::Message::parse(kind, data).map_err(|e| {
        corrupt(format!("message on {} does not match {}: {e}", channel.topic, channel.schema_name))
    })
}
