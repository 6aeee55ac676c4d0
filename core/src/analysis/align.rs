//! The message half of `diff`: both recordings read once, side by side in log time (the
//! side behind is read next, so topics that keep pace hold next to nothing), and each
//! topic's n-th message in A compared with its n-th in B. A message waits in its topic's
//! queue ([`SpillQueue`]) until its partner arrives; the queues share one memory budget and
//! spill to disk beyond it, so memory is bounded whatever the recordings' length or drift.
//!
//! Each file's summary says how many messages every topic has: a message whose index is at
//! or past the other file's count can never be paired, so it is counted and not kept (in a
//! periodic against a centralized recording, nearly all of the periodic side). The counts
//! are then checked against what was read; if a summary was wrong the pass is made again
//! without them, so the report never depends on a summary being right.

use crate::analysis::diff::{DiffOptions, FirstDivergence, TopicDiff};
use crate::analysis::spill::{Budget, Pending, SpillQueue};
use crate::recording::jsondiff::{field_deltas, first_difference_with};
use crate::recording::reader::{read_summary, Item, RecordingReader};
use crate::recording::LogError;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// Payload bytes all topics' queues may hold in memory together; beyond it messages wait
/// in temporary files.
pub const MEMORY_BUDGET: usize = crate::config::limits::MAX_DIFF_HELD_BYTES;

/// Messages per topic in A and in B, from the files' summaries.
pub(crate) type Counts = BTreeMap<String, [u64; 2]>;

/// What the pass found: per topic its findings and its first difference (lowest index).
pub(crate) type Findings = BTreeMap<String, (TopicDiff, Option<FirstDivergence>)>;

/// Compares the messages of `a` and `b`, holding at most `budget` bytes of them in memory
/// (beyond one message being read back from disk).
pub(crate) fn align(a: &Path, b: &Path, opts: &DiffOptions, budget: usize) -> Result<Findings, LogError> {
    let counts = summary_counts(a, b);
    align_with(a, b, opts, budget, counts.as_ref())
}

/// [`align`] with the per-topic counts given (`None`: keep every message until paired).
pub(crate) fn align_with(
    a: &Path,
    b: &Path,
    opts: &DiffOptions,
    budget: usize,
    counts: Option<&Counts>,
) -> Result<Findings, LogError> {
    let mut pass = Pass::new(opts, budget, counts);
    pass.run(a, b)?;
    if counts.is_some() && !pass.counts_held() {
        // A summary miscounted: messages were let go that may have had a partner.
        return align_with(a, b, opts, budget, None);
    }
    pass.finish()
}

/// Messages per topic of both files, when both have a summary with statistics.
fn summary_counts(a: &Path, b: &Path) -> Option<Counts> {
    let mut counts = Counts::new();
    for (side, path) in [a, b].into_iter().enumerate() {
        // A summary that cannot be read is no plan; the linear read reports what is wrong.
        let summary = read_summary(path).ok()??;
        let stats = summary.stats.as_ref()?;
        for (id, channel) in &summary.channels {
            let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
            counts.entry(channel.topic.clone()).or_default()[side] += n;
        }
    }
    Some(counts)
}

/// A spill file that cannot be made, written or read: named by its directory.
fn spill_error(e: std::io::Error) -> LogError {
    let at = format!(
        "{} (TMPDIR, where diff keeps messages waiting for their partner)",
        std::env::temp_dir().display()
    );
    LogError::io(Path::new(&at), e)
}

/// One message as read (borrowed from the reader).
#[derive(Clone, Copy)]
struct Msg<'a> {
    log_time: u64,
    json: bool,
    raw: &'a [u8],
}

impl Msg<'_> {
    fn of(p: &Pending) -> Msg<'_> {
        Msg { log_time: p.log_time, json: p.json, raw: &p.raw }
    }

    fn to_pending(self) -> Pending {
        Pending { log_time: self.log_time, json: self.json, raw: self.raw.to_vec() }
    }

    /// The decoded message (null for a payload that is not JSON); decoded only when needed.
    fn value(&self) -> Value {
        if self.json {
            serde_json::from_slice(self.raw).unwrap_or(Value::Null)
        } else {
            Value::Null
        }
    }
}

/// One topic's state during the pass.
struct Topic {
    name: String,
    found: TopicDiff,
    first: Option<FirstDivergence>,
    /// Messages of A and of B waiting for their partner.
    waiting: [SpillQueue; 2],
    /// Pairs compared so far.
    paired: u64,
    /// The summaries' counts of A and B.
    expected: Option<[u64; 2]>,
}

impl Topic {
    /// Messages read so far on `side` (0: A, 1: B).
    fn count(&self, side: usize) -> u64 {
        [self.found.count_a, self.found.count_b][side]
    }

    /// Whether a difference at `index` would come before the first one found so far.
    fn earlier(&self, index: u64) -> bool {
        self.first.as_ref().is_none_or(|f| f.index > index)
    }

    /// A message at `index` that the other file does not have.
    fn unpaired(&mut self, side: usize, index: u64, m: Msg) {
        self.found.differing += 1;
        if self.earlier(index) {
            let (a, b) = if side == 0 { (m.value(), Value::Null) } else { (Value::Null, m.value()) };
            self.first = Some(FirstDivergence {
                topic: self.name.clone(),
                index,
                log_time_ns: m.log_time,
                field: String::new(),
                a,
                b,
            });
        }
    }
}

/// One recording being read.
struct Side {
    reader: RecordingReader,
    done: bool,
    last_time: u64,
    /// Channel id → its topic and the topic's slot (`None`: not compared).
    channels: BTreeMap<u16, (String, Option<usize>)>,
}

struct Pass<'o> {
    opts: &'o DiffOptions,
    check_time: bool,
    budget: Budget,
    counts: Option<&'o Counts>,
    topics: Vec<Topic>,
    slots: BTreeMap<String, usize>,
}

impl<'o> Pass<'o> {
    fn new(opts: &'o DiffOptions, budget: usize, counts: Option<&'o Counts>) -> Self {
        Pass {
            opts,
            check_time: !opts.ignore.iter().any(|i| i == "log_time_ns"),
            budget: Budget::new(budget),
            counts,
            topics: Vec::new(),
            slots: BTreeMap::new(),
        }
    }

    fn run(&mut self, a: &Path, b: &Path) -> Result<(), LogError> {
        let open = |p: &Path| -> Result<Side, LogError> {
            Ok(Side {
                reader: RecordingReader::open(p)?,
                done: false,
                last_time: 0,
                channels: BTreeMap::new(),
            })
        };
        let mut sides = [open(a)?, open(b)?];
        while !(sides[0].done && sides[1].done) {
            // Advance the side that is behind in log time, so both stay close.
            let s = usize::from(sides[0].done || (!sides[1].done && sides[1].last_time < sides[0].last_time));
            let other_done = sides[1 - s].done;
            self.step(&mut sides[s], s, other_done)?;
        }
        Ok(())
    }

    /// Reads one item of side `s` and, for a compared message, pairs or holds it.
    fn step(&mut self, side: &mut Side, s: usize, other_done: bool) -> Result<(), LogError> {
        let Some(item) = side.reader.next() else {
            side.done = true;
            return Ok(());
        };
        let Item::Message { channel, header, data } = item? else { return Ok(()) };
        let slot = match side.channels.get(&channel.id) {
            Some((topic, slot)) if *topic == channel.topic => *slot,
            _ => {
                let slot = self.slot(&channel.topic);
                side.channels.insert(channel.id, (channel.topic.clone(), slot));
                slot
            }
        };
        let Some(t) = slot else { return Ok(()) };
        side.last_time = header.log_time;
        let m = Msg { log_time: header.log_time, json: channel.message_encoding == "json", raw: data };
        self.message(t, s, m, other_done).map_err(spill_error)
    }

    /// The slot of a topic, made on its first message; `None` for a topic not compared.
    fn slot(&mut self, topic: &str) -> Option<usize> {
        if !self.opts.topics.is_empty() && !self.opts.topics.iter().any(|t| t == topic) {
            return None;
        }
        if let Some(&t) = self.slots.get(topic) {
            return Some(t);
        }
        self.topics.push(Topic {
            name: topic.to_string(),
            found: TopicDiff::default(),
            first: None,
            waiting: Default::default(),
            paired: 0,
            expected: self.counts.map(|c| c.get(topic).copied().unwrap_or([0, 0])),
        });
        self.slots.insert(topic.to_string(), self.topics.len() - 1);
        Some(self.topics.len() - 1)
    }

    fn message(&mut self, t: usize, s: usize, m: Msg, other_done: bool) -> std::io::Result<()> {
        let topic = &mut self.topics[t];
        let index = topic.count(s);
        if s == 0 {
            topic.found.count_a += 1;
        } else {
            topic.found.count_b += 1;
        }
        if topic.expected.is_some_and(|n| index >= n[1 - s]) {
            // Past the other file's count: it can never be paired.
            topic.unpaired(s, index, m);
            return Ok(());
        }
        match topic.waiting[1 - s].pop(&mut self.budget)? {
            Some(other) => {
                let (pa, pb) = if s == 0 { (m, Msg::of(&other)) } else { (Msg::of(&other), m) };
                let i = topic.paired;
                topic.paired += 1;
                compare_pair(topic, i, pa, pb, self.opts, self.check_time);
            }
            // The other file has ended: this message can never be paired.
            None if other_done => topic.unpaired(s, index, m),
            None => topic.waiting[s].push(m.to_pending(), &mut self.budget)?,
        }
        Ok(())
    }

    /// True when every topic read as many messages as the summaries said.
    fn counts_held(&self) -> bool {
        self.topics.iter().all(|t| t.expected.is_none_or(|n| n == [t.found.count_a, t.found.count_b]))
    }

    /// The messages still waiting have no partner: each is a difference.
    fn finish(mut self) -> Result<Findings, LogError> {
        let mut out = Findings::new();
        for mut topic in std::mem::take(&mut self.topics) {
            for s in 0..2 {
                let left = topic.waiting[s].len();
                if left == 0 {
                    continue;
                }
                // The oldest waiting message is the one right after the last pair.
                let index = topic.paired;
                let front = topic.waiting[s].front(&mut self.budget);
                let front = front.map_err(spill_error)?;
                let p = front.expect("a message waits").clone();
                topic.unpaired(s, index, Msg::of(&p));
                topic.found.differing += left - 1;
            }
            out.insert(topic.name, (topic.found, topic.first));
        }
        Ok(out)
    }
}

/// Compares the `index`-th pair of a topic: the log time (unless ignored), then the
/// payloads, whose numeric fields' differences go into the topic's largest differences.
fn compare_pair(topic: &mut Topic, index: u64, a: Msg, b: Msg, opts: &DiffOptions, check_time: bool) {
    let mut difference = None;
    if check_time && a.log_time != b.log_time {
        difference = Some(("log_time_ns".to_string(), Value::from(a.log_time), Value::from(b.log_time)));
    }
    if a.raw != b.raw {
        let (va, vb) = (a.value(), b.value());
        let cmp = opts.comparison();
        field_deltas(&va, &vb, &cmp, &mut |path, d| {
            if d.abs > 0.0 {
                let s = topic.found.fields.entry(path.to_string()).or_default();
                s.max_abs = s.max_abs.max(d.abs);
                s.max_rel = s.max_rel.max(d.relative());
            }
        });
        if difference.is_none() {
            difference = if va.is_null() && vb.is_null() {
                Some((String::new(), Value::Null, Value::Null)) // non-JSON payloads that differ
            } else {
                first_difference_with(&va, &vb, &cmp).map(|d| (d.path, d.a, d.b))
            };
        }
    }
    if let Some((field, va, vb)) = difference {
        topic.found.differing += 1;
        if topic.earlier(index) {
            topic.first = Some(FirstDivergence {
                topic: topic.name.clone(),
                index,
                log_time_ns: a.log_time,
                field,
                a: va,
                b: vb,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::diff::{diff, FieldStats};
    use crate::{config, Strategy};
    use mcap::records::MessageHeader;
    use serde_json::json;
    use std::path::PathBuf;

    /// Periodic as A, centralized as B (3 s each), the default options, and their findings
    /// aligned with the counts ignored.
    fn periodic_and_centralized(dir: &Path) -> (PathBuf, PathBuf, DiffOptions, Findings) {
        let a = record(dir, "a.mcap", Strategy::Periodic);
        let b = record(dir, "b.mcap", Strategy::Centralized);
        let opts = DiffOptions::default();
        let plain = align_with(&a, &b, &opts, MEMORY_BUDGET, None).unwrap();
        (a, b, opts, plain)
    }

    fn record(dir: &Path, name: &str, s: Strategy) -> PathBuf {
        let cfg = config::load("paper-lab", &["run.duration=3".into()]).unwrap();
        let path = dir.join(name);
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        crate::recording::record_simulation(&path, file, &cfg, s, None).unwrap();
        path
    }

    /// An MCAP of JSON messages (topic, log time in ms, payload), written in the order given.
    fn write(path: &Path, messages: &[(&str, u64, Value)]) {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap())).unwrap();
        let mut channels = BTreeMap::new();
        for (seq, (topic, ms, v)) in messages.iter().enumerate() {
            let ch = *channels
                .entry(*topic)
                .or_insert_with(|| w.add_channel(0, topic, "json", &Default::default()).unwrap());
            let t = ms * 1_000_000;
            let h = MessageHeader { channel_id: ch, sequence: seq as u32, log_time: t, publish_time: t };
            w.write_to_known_channel(&h, v.to_string().as_bytes()).unwrap();
        }
        w.finish().unwrap();
    }

    /// A: /fast at 0..9 ms, /slow at 20, 600, 1200 ms. B: /fast 12 messages at 500..511 ms
    /// (far behind A's), the 8th (#7) with x = 70; /slow with #2's y = 5; /extra twice.
    fn drifting_pair(dir: &Path) -> (PathBuf, PathBuf) {
        let mut a: Vec<(&str, u64, Value)> = (0..10).map(|k| ("/fast", k, json!({"x": k}))).collect();
        a.extend([20, 600, 1200].into_iter().zip(0..).map(|(ms, k)| ("/slow", ms, json!({"y": k}))));
        a.sort_by_key(|m| m.1);
        let mut b: Vec<(&str, u64, Value)> =
            (0..12).map(|k| ("/fast", 500 + k, json!({"x": if k == 7 { 70 } else { k }}))).collect();
        b.extend([20, 600, 1200].into_iter().zip([0, 1, 5]).map(|(ms, y)| ("/slow", ms, json!({"y": y}))));
        b.extend([("/extra", 30, json!({"z": 1})), ("/extra", 40, json!({"z": 2}))]);
        b.sort_by_key(|m| m.1);
        let (pa, pb) = (dir.join("a.mcap"), dir.join("b.mcap"));
        write(&pa, &a);
        write(&pb, &b);
        (pa, pb)
    }

    fn first(topic: &str, index: u64, ms: u64, field: &str, a: Value, b: Value) -> Option<FirstDivergence> {
        let (topic, field) = (topic.to_string(), field.to_string());
        Some(FirstDivergence { topic, index, log_time_ns: ms * 1_000_000, field, a, b })
    }

    fn stats(field: &str, max_abs: f64, max_rel: f64) -> BTreeMap<String, FieldStats> {
        BTreeMap::from([(field.to_string(), FieldStats { max_abs, max_rel })])
    }

    #[test]
    fn a_difference_on_a_topic_far_behind_is_named_with_its_index() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = drifting_pair(dir.path());
        let opts = DiffOptions { ignore: vec!["log_time_ns".into()], ..Default::default() };
        let expected = Findings::from([
            (
                "/extra".into(),
                (
                    TopicDiff { count_a: 0, count_b: 2, differing: 2, fields: BTreeMap::new() },
                    first("/extra", 0, 30, "", Value::Null, json!({"z": 1})),
                ),
            ),
            (
                // #7 differs (x 7 vs 70: 63, 63/70 relative) and B's #10, #11 have no partner.
                "/fast".into(),
                (
                    TopicDiff { count_a: 10, count_b: 12, differing: 3, fields: stats("x", 63.0, 0.9) },
                    first("/fast", 7, 7, "x", json!(7), json!(70)),
                ),
            ),
            (
                "/slow".into(),
                (
                    TopicDiff { count_a: 3, count_b: 3, differing: 1, fields: stats("y", 3.0, 0.6) },
                    first("/slow", 2, 1200, "y", json!(2), json!(5)),
                ),
            ),
        ]);
        let counts = summary_counts(&a, &b).expect("both files have a summary");
        assert_eq!(counts["/fast"], [10, 12]);
        // Everything in memory, everything on disk (budget 0), with and without the counts.
        for budget in [MEMORY_BUDGET, 0] {
            for c in [None, Some(&counts)] {
                assert_eq!(align_with(&a, &b, &opts, budget, c).unwrap(), expected, "budget {budget}");
            }
        }
        let report = diff(&a, &b, &opts).unwrap();
        assert_eq!(report.first_divergence, first("/fast", 7, 7, "x", json!(7), json!(70)));
    }

    #[test]
    fn spilling_and_summary_counts_give_the_same_findings() {
        // Periodic against centralized: /centre/trigger runs hundreds of messages ahead in A.
        let dir = tempfile::tempdir().unwrap();
        let (a, b, opts, plain) = periodic_and_centralized(dir.path());
        let trigger = &plain["/centre/trigger"].0;
        assert!(trigger.count_a > trigger.count_b + 200, "{trigger:?}");
        let counts = summary_counts(&a, &b).unwrap();
        assert_eq!(counts["/centre/trigger"], [trigger.count_a, trigger.count_b]);
        assert_eq!(align_with(&a, &b, &opts, 0, None).unwrap(), plain);
        assert_eq!(align_with(&a, &b, &opts, 0, Some(&counts)).unwrap(), plain);
        assert_eq!(align(&a, &b, &opts, MEMORY_BUDGET).unwrap(), plain);
    }

    #[test]
    fn a_summary_that_miscounts_is_not_believed() {
        // /viz/reference is identical in both: B said to have one message fewer would make
        // A's last one unpaired (and B's too) if the counts were trusted.
        let dir = tempfile::tempdir().unwrap();
        let (a, b, opts, plain) = periodic_and_centralized(dir.path());
        assert_eq!(plain["/viz/reference"].0.differing, 0);
        for delta in [-1i64, 1] {
            let mut counts = summary_counts(&a, &b).unwrap();
            let n = &mut counts.get_mut("/viz/reference").unwrap()[1];
            *n = n.checked_add_signed(delta).unwrap();
            assert_eq!(align_with(&a, &b, &opts, MEMORY_BUDGET, Some(&counts)).unwrap(), plain, "{delta:+}");
        }
    }
}
