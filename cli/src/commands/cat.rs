//! `formlog cat`: a recording's messages as ndjson (one per line) or csv (per topic).
//! A payload on a `json` channel that is not JSON is refused, never passed through: the
//! output stays one valid JSON object per line.

mod json;

use crate::cli::{CatArgs, CatFormat};
use crate::exit::{Code, InputError};
use formlog_core::recording::WorldKind;
use formlog_core::recording::{formlog_run_info, read_summary, Item, RecordingReader};
use serde_json::Value;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Runs the verb.
pub(crate) fn run(a: CatArgs) -> anyhow::Result<Code> {
    for (flag, v) in [("--start", a.start), ("--end", a.end)] {
        if let Some(v) = v {
            if !(v.is_finite() && v >= 0.0) {
                return Err(InputError(format!("{flag}: must be seconds ≥ 0, got {v}")).into());
            }
        }
    }
    if let (Some(start), Some(end)) = (a.start, a.end) {
        if start >= end {
            return Err(InputError(format!("--start {start} must be before --end {end}")).into());
        }
    }
    // A recording of a newer formlog is refused rather than half understood.
    let run = formlog_run_info(&a.file)?;
    let summary = read_summary(&a.file)?;
    if let Some(s) = &summary {
        // A topic the file does not have is a typo, not an empty answer.
        let mut known: Vec<&str> = s.channels.values().map(|c| c.topic.as_str()).collect();
        known.sort_unstable();
        if let Some(t) = a.topics.iter().find(|t| !known.contains(&t.as_str())) {
            return Err(InputError(format!(
                "--topic {t}: not in {}; its topics are {}",
                a.file.display(),
                known.join(", ")
            ))
            .into());
        }
    }
    // A simulated run's log time is run time (0 at its start), whatever survived of it.
    let simulated = run.as_ref().is_some_and(|r| r.world == WorldKind::Simulation);
    let window =
        Window::new(&a.file, if simulated { Some(0) } else { None }, summary.as_ref(), a.start, a.end)?;
    if let Some(start) = a.start {
        window.check_start(&a.file, summary.as_ref(), start)?;
    }
    // A closed or full stdout is an error `main` reports (quietly for a closed pipe).
    match a.format {
        CatFormat::Ndjson => ndjson(&a.file, &a.topics, &window)?,
        CatFormat::Csv => {
            let mut out = BufWriter::with_capacity(1 << 16, crate::output::stdout());
            csv_per_topic(&a.file, &a.topics, &window, &mut out)?;
            out.flush()?;
        }
    }
    Ok(Code::Ok)
}

/// The log-time window, as offsets from the recording's start.
#[derive(Clone, Copy)]
struct Window {
    base: Option<u64>,
    start: u64,
    end: Option<u64>,
}

impl Window {
    fn new(
        path: &Path,
        run_start: Option<u64>,
        summary: Option<&mcap::Summary>,
        start: Option<f64>,
        end: Option<f64>,
    ) -> anyhow::Result<Window> {
        // The file's first message time: from the summary when present, else read it.
        let base = match (start.is_some() || end.is_some(), run_start, summary.and_then(|s| s.stats.as_ref()))
        {
            (false, _, _) => None,
            (true, Some(t), _) => Some(t),
            (true, None, Some(st)) => Some(st.message_start_time),
            (true, None, None) => first_message_time(path)?,
        };
        let ns = |s: f64| (s * 1e9).round() as u64;
        Ok(Window { base, start: start.map_or(0, ns), end: end.map(ns) })
    }

    /// Refuses a `--start` after the recording's last message: an empty answer would look
    /// like a recording with nothing in that span.
    fn check_start(&self, path: &Path, summary: Option<&mcap::Summary>, start_s: f64) -> anyhow::Result<()> {
        let last = match summary.and_then(|s| s.stats.as_ref()) {
            Some(st) if st.message_count > 0 => Some(st.message_end_time),
            Some(_) => None,
            None => last_message_time(path)?,
        };
        let (Some(base), Some(last)) = (self.base, last) else {
            return Ok(());
        };
        let duration = last.saturating_sub(base);
        if self.start > duration {
            return Err(InputError(format!(
                "--start {start_s}: after the end of {}, whose messages span {:.3} s; give \
                    --start between 0 and {:.3}",
                path.display(),
                duration as f64 / 1e9,
                duration as f64 / 1e9
            ))
            .into());
        }
        Ok(())
    }

    fn contains(&mut self, t: u64) -> bool {
        let base = *self.base.get_or_insert(t);
        let off = t.saturating_sub(base);
        off >= self.start && self.end.is_none_or(|e| off < e)
    }
}

fn first_message_time(path: &Path) -> anyhow::Result<Option<u64>> {
    let mut reader = RecordingReader::open(path)?;
    while let Some(item) = reader.next() {
        if let Item::Message { header, .. } = item? {
            return Ok(Some(header.log_time));
        }
    }
    Ok(None)
}

fn last_message_time(path: &Path) -> anyhow::Result<Option<u64>> {
    let mut reader = RecordingReader::open(path)?;
    let mut last = None;
    while let Some(item) = reader.next() {
        if let Item::Message { header, .. } = item? {
            last = Some(last.map_or(header.log_time, |l: u64| l.max(header.log_time)));
        }
    }
    Ok(last)
}

/// Checks that a `json` channel's payload is JSON.
fn check_json(path: &Path, topic: &str, log_time: u64, data: &[u8]) -> anyhow::Result<()> {
    if let Err(e) = serde_json::from_slice::<serde::de::IgnoredAny>(data) {
        return Err(InputError(format!(
            "{}: the message on {topic} at {log_time} ns is not JSON ({e}) though its \
                channel says json; `formlog recover` does not repair payloads",
            path.display()
        ))
        .into());
    }
    Ok(())
}

/// A JSON payload as one line: its newlines (whitespace between tokens in valid JSON, never
/// inside a string) dropped; `newline` false when the payload is known to have none.
fn one_line(data: &[u8], newline: bool, out: &mut Vec<u8>) {
    let data = data.trim_ascii();
    if newline && data.iter().any(|b| matches!(b, b'\n' | b'\r')) {
        out.extend(data.iter().copied().filter(|b| !matches!(b, b'\n' | b'\r')));
    } else {
        out.extend_from_slice(data);
    }
}

/// Appends `v` in decimal (what `write!` does, without the formatting machinery: one call
/// per line).
fn push_decimal(mut v: u64, out: &mut Vec<u8>) {
    let mut digits = [0u8; 20];
    let mut at = digits.len();
    loop {
        at -= 1;
        digits[at] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[at..]);
}

/// Messages read on one thread and handed to another that checks each payload is JSON and
/// formats the lines (checking and formatting are half of the work; reading the other).
#[derive(Default)]
struct Batch {
    lines: Vec<Line>,
    /// The payloads, as recorded.
    raw: Vec<u8>,
}

/// Messages per batch.
const BATCH: usize = 1024;

impl Batch {
    /// Hands the batch over, leaving an empty one with room for as much again: a batch's
    /// payloads are never copied by growing.
    fn take_sized(&mut self) -> Batch {
        let next = Batch { lines: Vec::with_capacity(BATCH), raw: Vec::with_capacity(self.raw.len()) };
        std::mem::replace(self, next)
    }
}

/// One message: its channel, log time and payload's range in [`Batch::raw`].
struct Line {
    channel: std::sync::Arc<Channel>,
    log_time: u64,
    payload: std::ops::Range<usize>,
}

/// A channel's topic (and the JSON string of it) and encoding.
struct Channel {
    topic: String,
    topic_json: Vec<u8>,
    encoding: String,
}

/// Every message as an ndjson line, in file order; a payload that is not JSON stops the
/// output after the lines before it.
fn ndjson(path: &Path, topics: &[String], window: &Window) -> anyhow::Result<()> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<Batch>(4);
    std::thread::scope(|s| {
        let writer = s.spawn(move || write_lines(path, rx));
        let read = read_messages(path, topics, window, &tx);
        drop(tx);
        // The writer's error is about a message before any the reader failed on.
        let written = writer.join().expect("the writer does not panic");
        written.and(read)
    })
}

/// Checks and writes each batch's lines, up to the first payload that is not JSON.
fn write_lines(path: &Path, rx: std::sync::mpsc::Receiver<Batch>) -> anyhow::Result<()> {
    let mut out = BufWriter::with_capacity(1 << 16, crate::output::stdout());
    let mut line = Vec::with_capacity(1024);
    for batch in rx {
        for Line { channel, log_time, payload } in &batch.lines {
            let data = &batch.raw[payload.clone()];
            line.clear();
            line.extend_from_slice(b"{\"topic\":");
            line.extend_from_slice(&channel.topic_json);
            line.extend_from_slice(b",\"log_time_ns\":");
            push_decimal(*log_time, &mut line);
            line.extend_from_slice(b",\"message\":");
            if channel.encoding == "json" {
                // The fast check decides the plain payloads; serde_json the rest (and words
                // the error).
                let newline = match json::check(data) {
                    json::Verdict::Json { newline } => newline,
                    json::Verdict::Unsure => {
                        if let Err(e) = check_json(path, &channel.topic, *log_time, data) {
                            out.flush()?;
                            return Err(e);
                        }
                        true
                    }
                };
                // The payload is JSON already: copied, not re-encoded.
                one_line(data, newline, &mut line);
            } else {
                line.extend_from_slice(b"null,\"encoding\":");
                serde_json::to_writer(&mut line, &channel.encoding)?;
                write!(line, ",\"bytes\":{}", data.len())?;
            }
            line.extend_from_slice(b"}\n");
            out.write_all(&line)?;
        }
    }
    out.flush()?;
    Ok(())
}

/// Reads the messages, handing them over a batch at a time; stops quietly when the writer
/// has stopped (its error is the one reported).
fn read_messages(
    path: &Path,
    topics: &[String],
    window: &Window,
    tx: &std::sync::mpsc::SyncSender<Batch>,
) -> anyhow::Result<()> {
    let mut window = *window;
    let mut reader = RecordingReader::open(path)?;
    let mut channels: std::collections::BTreeMap<u16, std::sync::Arc<Channel>> = Default::default();
    let mut batch = Batch::default();
    while let Some(item) = reader.next() {
        let item = match item {
            Ok(item) => item,
            Err(e) => {
                // What was read before the damage is printed first, as a reader would expect.
                let _ = tx.send(batch);
                return Err(e.into());
            }
        };
        let Item::Message { channel, header, data } = item else {
            continue;
        };
        if !window.contains(header.log_time) || (!topics.is_empty() && !topics.contains(&channel.topic)) {
            continue;
        }
        let channel = channels.entry(channel.id).or_insert_with(|| {
            std::sync::Arc::new(Channel {
                topic: channel.topic.clone(),
                topic_json: serde_json::to_vec(&channel.topic).expect("a string serializes"),
                encoding: channel.message_encoding.clone(),
            })
        });
        let at = batch.raw.len();
        batch.raw.extend_from_slice(data);
        let payload = at..batch.raw.len();
        batch.lines.push(Line { channel: channel.clone(), log_time: header.log_time, payload });
        if batch.lines.len() == BATCH && tx.send(batch.take_sized()).is_err() {
            return Ok(());
        }
    }
    let _ = tx.send(batch);
    Ok(())
}

/// Flattens a JSON value into dotted field names (`state.x`, `covariance.0`).
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    let key = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        Value::Object(m) => m.iter().for_each(|(k, v)| flatten(&key(k), v, out)),
        Value::Array(a) => a.iter().enumerate().for_each(|(i, v)| flatten(&key(&i.to_string()), v, out)),
        Value::Null => out.push((prefix.to_string(), String::new())),
        Value::String(s) => out.push((prefix.to_string(), s.clone())),
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

fn csv_per_topic(
    path: &Path,
    topics: &[String],
    window: &Window,
    out: &mut impl Write,
) -> anyhow::Result<()> {
    // Which topics: the requested ones, or every topic of the file in name order.
    let mut wanted: Vec<String> = topics.to_vec();
    if wanted.is_empty() {
        let mut reader = RecordingReader::open(path)?;
        let mut seen = std::collections::BTreeSet::new();
        while let Some(item) = reader.next() {
            if let Item::Message { channel, .. } = item? {
                seen.insert(channel.topic.clone());
            }
        }
        wanted = seen.into_iter().collect();
    }
    for (n, topic) in wanted.iter().enumerate() {
        if wanted.len() > 1 {
            if n > 0 {
                writeln!(out)?;
            }
            writeln!(out, "# {topic}")?;
        }
        // One streaming pass per topic keeps memory flat.
        let mut window = *window;
        let mut reader = RecordingReader::open(path)?;
        let mut csv = csv::Writer::from_writer(&mut *out);
        let mut header: Option<Vec<String>> = None;
        while let Some(item) = reader.next() {
            let Item::Message { channel, header: h, data } = item? else {
                continue;
            };
            if &channel.topic != topic || !window.contains(h.log_time) {
                continue;
            }
            let value: Value = serde_json::from_slice(data).map_err(|e| {
                InputError(format!("{}: message on {topic} is not JSON: {e}", path.display()))
            })?;
            let mut fields = vec![("log_time_ns".to_string(), h.log_time.to_string())];
            flatten("", &value, &mut fields);
            if header.is_none() {
                let names: Vec<String> = fields.iter().map(|(k, _)| k.clone()).collect();
                csv.write_record(&names)?;
                header = Some(names);
            }
            let names = header.as_ref().expect("set above");
            let row: Vec<&str> = names
                .iter()
                .map(|k| fields.iter().find(|(f, _)| f == k).map_or("", |(_, v)| v.as_str()))
                .collect();
            csv.write_record(&row)?;
        }
        csv.flush()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_decimal_writes_what_display_writes() {
        let cases = [
            (0, "0"),
            (7, "7"),
            (10, "10"),
            (1_500_000_000, "1500000000"),
            (9_999_999_999_999_999_999, "9999999999999999999"),
            (u64::MAX, "18446744073709551615"),
        ];
        for (v, want) in cases {
            let mut out = b"x".to_vec();
            push_decimal(v, &mut out);
            assert_eq!(out, format!("x{want}").as_bytes());
        }
    }

    #[test]
    fn one_line_drops_newlines_only_when_told_there_may_be_some() {
        let mut out = Vec::new();
        one_line(b" {\n\"a\": 1\r\n} ", true, &mut out);
        assert_eq!(out, b"{\"a\": 1}");
        out.clear();
        one_line(b"\t{\"a\":1}\n", false, &mut out);
        assert_eq!(out, b"{\"a\":1}", "the ends are trimmed either way");
    }
}
