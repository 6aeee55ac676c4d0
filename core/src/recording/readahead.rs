//! A [`RecordingReader`] on a thread of its own: the file is read, decompressed and split
//! into records on one core while the caller works on the items before them on another.
//! Items come in file order, errors at the point they happened, so a caller sees exactly
//! what a [`RecordingReader`] would give it. It can also parse the messages of chosen
//! schemas on its thread ([`ReadAhead::parsing`]), for a caller that would parse each of
//! them anyway: the same [`parse_message`] result, moved to the other core.

use super::reader::{parse_message, ChannelInfo, Item, RecordingReader};
use super::LogError;
use formlog_schemas::{Message, MessageKind};
use mcap::records::{MessageHeader, Metadata};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Items per hand-over.
const BATCH: usize = 1024;
/// Batches in flight: the reader waits when it is this far ahead (memory stays bounded).
const IN_FLIGHT: usize = 4;

/// An item that owns its data (a message's payload is a range of its batch's bytes).
enum Owned {
    Message {
        channel: Arc<ChannelInfo>,
        header: MessageHeader,
        data: Range<usize>,
        /// Parsed on the reading thread when its schema was asked for; taken once.
        parsed: Option<Result<Message, LogError>>,
    },
    Metadata(Metadata),
    Attachment {
        name: String,
        data: Vec<u8>,
    },
    Failed(LogError),
    /// Already handed out.
    Taken,
}

#[derive(Default)]
struct Batch {
    items: Vec<Owned>,
    raw: Vec<u8>,
}

impl Batch {
    /// Hands the batch over, leaving an empty one with room for as much again: a batch's
    /// payloads are never copied by growing.
    fn take_sized(&mut self) -> Batch {
        let next = Batch { items: Vec::with_capacity(BATCH), raw: Vec::with_capacity(self.raw.len()) };
        std::mem::replace(self, next)
    }
}

/// Reads a recording front to back, ahead of its caller.
pub struct ReadAhead {
    rx: Receiver<Batch>,
    batch: Batch,
    next: usize,
    /// The reading thread and its file: joined once its channel closes, so that a panic
    /// there is an error here, never an early end of the file.
    reader: Option<(JoinHandle<()>, PathBuf)>,
}

impl ReadAhead {
    /// Opens a recording (errors opening it are returned here) and starts reading it.
    #[cfg(test)]
    pub fn open(path: &Path) -> Result<Self, LogError> {
        Self::parsing(path, &[])
    }

    /// The same, also parsing every message of one of the `kinds` on the reading thread
    /// (see [`ReadAhead::next_parsed`]).
    pub fn parsing(path: &Path, kinds: &'static [MessageKind]) -> Result<Self, LogError> {
        let reader = RecordingReader::open(path)?;
        let (tx, rx) = sync_channel(IN_FLIGHT);
        let file = path.to_path_buf();
        // The thread ends at the end of the file, at its first error, or when the caller
        // drops its end (the next hand-over fails).
        let handle = std::thread::spawn(move || read_all(reader, &file, kinds, tx));
        Ok(ReadAhead { rx, batch: Batch::default(), next: 0, reader: Some((handle, path.to_path_buf())) })
    }

    /// The next item, `None` at the end of the file (or after an error).
    #[cfg(test)]
    #[allow(clippy::should_implement_trait)] // a lending iterator, as RecordingReader's
    pub fn next(&mut self) -> Option<Result<Item<'_>, LogError>> {
        Some(self.next_parsed()?.map(|(item, _)| item))
    }

    /// The next item and, for a message of a schema given to [`ReadAhead::parsing`], what
    /// [`parse_message`] makes of it (an error in it is the caller's to report or not).
    pub fn next_parsed(&mut self) -> Option<Result<ItemParsed<'_>, LogError>> {
        // A batch may be empty (the last one, when the items filled the ones before).
        while self.next == self.batch.items.len() {
            match self.rx.recv() {
                Ok(batch) => self.batch = batch,
                Err(_) => return self.reader_stopped().map(Err),
            }
            self.next = 0;
        }
        let i = self.next;
        self.next += 1;
        if matches!(self.batch.items[i], Owned::Message { .. }) {
            let Owned::Message { channel, header, data, parsed } = &mut self.batch.items[i] else {
                unreachable!()
            };
            let item = Item::Message { channel, header: *header, data: &self.batch.raw[data.clone()] };
            return Some(Ok((item, parsed.take())));
        }
        // Everything else is handed out by value, once.
        Some(match std::mem::replace(&mut self.batch.items[i], Owned::Taken) {
            Owned::Failed(e) => Err(e),
            Owned::Metadata(m) => Ok((Item::Metadata(m), None)),
            Owned::Attachment { name, data } => Ok((Item::Attachment { name, data }, None)),
            Owned::Message { .. } | Owned::Taken => unreachable!("each item is read once"),
        })
    }
}

impl ReadAhead {
    /// The reading thread has handed over its last batch: `None` when it ended as it
    /// should, the error when it panicked (once; `None` after).
    fn reader_stopped(&mut self) -> Option<LogError> {
        let (handle, path) = self.reader.take()?;
        let panicked = handle.join().is_err();
        panicked.then(|| LogError::Io {
            path,
            source: std::io::Error::other("the thread reading the recording stopped before its end"),
        })
    }
}

/// An item, and its message parsed when its schema was asked for.
pub type ItemParsed<'a> = (Item<'a>, Option<Result<Message, LogError>>);

fn read_all(mut reader: RecordingReader, path: &Path, kinds: &[MessageKind], tx: SyncSender<Batch>) {
    let mut channels: std::collections::BTreeMap<u16, Arc<ChannelInfo>> = Default::default();
    let mut batch = Batch::default();
    while let Some(item) = reader.next() {
        let owned = match item {
            Ok(Item::Message { channel, header, data }) => {
                let channel = channels.entry(channel.id).or_insert_with(|| Arc::new(channel.clone())).clone();
                let parsed = channel
                    .kind
                    .is_some_and(|k| kinds.contains(&k))
                    .then(|| parse_message(path, &channel, data));
                let at = batch.raw.len();
                batch.raw.extend_from_slice(data);
                Owned::Message { channel, header, data: at..batch.raw.len(), parsed }
            }
            Ok(Item::Metadata(m)) => Owned::Metadata(m),
            Ok(Item::Attachment { name, data }) => Owned::Attachment { name, data },
            Err(e) => {
                batch.items.push(Owned::Failed(e));
                let _ = tx.send(batch);
                return;
            }
        };
        batch.items.push(owned);
        if batch.items.len() == BATCH && tx.send(batch.take_sized()).is_err() {
            return;
        }
    }
    let _ = tx.send(batch);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reading_thread_that_panics_is_an_error_not_an_end() {
        let (tx, rx) = sync_channel::<Batch>(1);
        let handle = std::thread::spawn(move || {
            let _hands_over_nothing = tx;
            panic!("a parse that panics");
        });
        let mut ahead =
            ReadAhead { rx, batch: Batch::default(), next: 0, reader: Some((handle, "x.mcap".into())) };
        match ahead.next() {
            Some(Err(LogError::Io { path, source })) => {
                assert_eq!(path, Path::new("x.mcap"));
                assert!(source.to_string().contains("stopped before its end"), "{source}");
            }
            Some(Ok(_)) => panic!("an item out of nowhere"),
            other => panic!("expected the error, got {:?}", other.map(|r| r.map(|_| ()))),
        }
        assert!(ahead.next().is_none(), "reported once");
    }
    use crate::{config, Strategy};

    /// What a reader yields, item by item, up to its first error: a message as (topic, log
    /// time, payload); other items by name; the error by its text.
    fn items(mut next: impl FnMut(&mut dyn FnMut(Result<Item<'_>, LogError>)) -> bool) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        while !out.last().is_some_and(|l| l.starts_with("error "))
            && next(&mut |item| {
                out.push(match item {
                    Ok(Item::Message { channel, header, data }) => {
                        format!("{} {} {}", channel.topic, header.log_time, String::from_utf8_lossy(data))
                    }
                    Ok(Item::Metadata(m)) => format!("metadata {}", m.name),
                    Ok(Item::Attachment { name, data }) => format!("attachment {name} {}", data.len()),
                    Err(e) => format!("error {e}"),
                })
            })
        {}
        out
    }

    fn both(path: &Path) -> (Vec<String>, Vec<String>) {
        let mut direct = RecordingReader::open(path).unwrap();
        let a = items(|f| direct.next().map(f).is_some());
        let mut ahead = ReadAhead::open(path).unwrap();
        let b = items(|f| ahead.next().map(f).is_some());
        (a, b)
    }

    #[test]
    fn yields_what_the_reader_yields_errors_included() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let cfg = config::load("paper-lab", &["run.duration=3".into()]).unwrap();
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        crate::recording::record_simulation(&path, file, &cfg, Strategy::Periodic, None).unwrap();

        let (direct, ahead) = both(&path);
        // Several batches, the attachment and both metadata records.
        assert!(direct.len() > 3 * BATCH, "{} items", direct.len());
        assert_eq!(direct.iter().filter(|i| i.starts_with("metadata ")).count(), 2);
        assert!(direct.iter().any(|i| i.starts_with("attachment ")));
        assert_eq!(direct, ahead);

        // Cut in the middle of a chunk: the same items, then the same error, then nothing.
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let (direct, ahead) = both(&cut);
        assert!(direct.last().unwrap().starts_with("error "), "{:?}", direct.last());
        assert_eq!(direct, ahead);
        let mut after = ReadAhead::open(&cut).unwrap();
        while let Some(Ok(_)) = after.next() {}
        assert!(after.next().is_none(), "nothing after the error");
    }

    /// An MCAP of `n` messages on one channel.
    fn messages(path: &Path, n: usize) {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap())).unwrap();
        let ch = w.add_channel(0, "/x", "json", &Default::default()).unwrap();
        for i in 0..n as u64 {
            let h = MessageHeader { channel_id: ch, sequence: i as u32, log_time: i, publish_time: i };
            w.write_to_known_channel(&h, format!("{{\"i\":{i}}}").as_bytes()).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn parses_ahead_what_parse_message_makes_of_the_chosen_schemas_errors_included() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("inputs.mcap");
        // Two channels of one schema and one of another; one payload that is not the schema.
        let mut w =
            mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
        let chosen = w.add_schema(MessageKind::CentreInput.schema_name(), "jsonschema", b"{}").unwrap();
        let other = w.add_schema(MessageKind::UkfState.schema_name(), "jsonschema", b"{}").unwrap();
        let a = w.add_channel(chosen, "/centre/input", "json", &Default::default()).unwrap();
        let b = w.add_channel(other, "/other", "json", &Default::default()).unwrap();
        let good = br#"{"seq":1,"at_ns":5,"kind":"tick","late_ns":0,"measurement":null}"#;
        let payloads: [(u16, &[u8]); 4] = [(a, good), (b, b"{}"), (a, b"{\"at_ns\":"), (a, good)];
        for (i, (ch, data)) in payloads.iter().enumerate() {
            let h =
                MessageHeader { channel_id: *ch, sequence: i as u32, log_time: i as u64, publish_time: 0 };
            w.write_to_known_channel(&h, data).unwrap();
        }
        w.finish().unwrap();
        drop(w);

        let mut direct = RecordingReader::open(&path).unwrap();
        let mut ahead = ReadAhead::parsing(&path, &[MessageKind::CentreInput]).unwrap();
        let mut seen = Vec::new();
        while let Some(item) = direct.next() {
            let Item::Message { channel, data, .. } = item.unwrap() else { continue };
            let want = (channel.kind == Some(MessageKind::CentreInput))
                .then(|| format!("{:?}", parse_message(&path, channel, data)));
            let (_, parsed) = ahead.next_parsed().unwrap().unwrap();
            let got = parsed.map(|p| format!("{p:?}"));
            assert_eq!(got, want);
            seen.push(got.map(|g| g.starts_with("Ok")));
        }
        assert!(ahead.next_parsed().is_none());
        // Parsed, not asked for, failed to parse, parsed.
        assert_eq!(seen, [Some(true), None, Some(false), Some(true)]);
    }

    #[test]
    fn regression_a_last_batch_left_empty_ends_the_items() {
        // Exactly one or two batches' worth, and nothing: the reader's last hand-over is
        // then an empty batch, which must read as "go on", not as an item.
        let dir = tempfile::tempdir().unwrap();
        for n in [0, BATCH, 2 * BATCH] {
            let path = dir.path().join(format!("{n}.mcap"));
            messages(&path, n);
            let (direct, ahead) = both(&path);
            assert_eq!(direct.len(), n);
            assert_eq!(direct, ahead);
        }
    }
}
