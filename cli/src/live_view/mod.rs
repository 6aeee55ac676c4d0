//! `--live-view ADDR`: a Foxglove WebSocket server that shows a run while it is recorded
//! (`record --realtime`, `capture`) or a recording played back (`play`).
//!
//! What it publishes comes from one seam, the recorder's [`Tap`]: the same channels,
//! JSON Schemas and message bytes as the file. The tap never blocks the run: it copies
//! each message into a bounded [`Ring`] that drops its oldest item when full, and a
//! publisher thread hands the messages to the server. The server's per-viewer queues
//! (the SDK's `message_backlog_size`, 1024 messages) also drop the oldest for a slow
//! viewer; SDK 0.30 does not expose those drops, so the counts in `formlog.end` are the
//! ring's (see [`LiveViewStats`]).

mod addr;
mod ring;
mod server;

use formlog_core::recording::Tap;
use formlog_schemas::end::LiveViewStats;
use ring::Ring;
use server::Server;
use std::sync::Arc;
use std::thread::JoinHandle;

/// Messages waiting for the publisher at most: about 5 s of a periodic capture (≈ 1800
/// messages per second), as the recorder's own queue.
pub(crate) const RING_CAPACITY: usize = 10_000;

/// A message on its way to the viewers.
struct Item {
    channel: u16,
    log_time_ns: u64,
    data: Vec<u8>,
}

/// A running live view. [`LiveView::finish`] stops it and gives its counts.
pub(crate) struct LiveView {
    server: Arc<Server>,
    ring: Arc<Ring<Item>>,
    publisher: JoinHandle<u64>,
}

impl LiveView {
    /// Binds `addr` and starts serving; prints the bound address on stderr (one line,
    /// `live view: ws://IP:PORT`), after a warning when it is off loopback.
    pub(crate) fn start(addr: &str) -> anyhow::Result<LiveView> {
        let want = addr::parse(addr)?;
        if let Some(w) = addr::warning(want) {
            eprintln!("{w}");
        }
        let server = Arc::new(Server::bind(want)?);
        eprintln!("live view: ws://{}", server.addr());
        let ring = Arc::new(Ring::new(RING_CAPACITY));
        let publisher = {
            let (server, ring) = (Arc::clone(&server), Arc::clone(&ring));
            std::thread::Builder::new()
                .name("live-view".into())
                .spawn(move || publish(&server, &ring))
                .expect("a thread starts")
        };
        Ok(LiveView { server, ring, publisher })
    }

    /// The tap to give the recorder (or a player): announces channels, queues messages.
    pub(crate) fn tap(&self) -> Box<dyn Tap> {
        Box::new(LiveTap { server: Arc::clone(&self.server), ring: Arc::clone(&self.ring) })
    }

    /// Viewers connected now (for the progress line).
    pub(crate) fn viewers(&self) -> usize {
        self.server.viewers()
    }

    /// Publishes what is still queued, stops the server and gives the counts.
    pub(crate) fn finish(self) -> LiveViewStats {
        self.ring.close();
        let published = self.publisher.join().expect("the publisher does not panic");
        let stats =
            LiveViewStats { viewers_max: self.server.viewers_max(), published, dropped: self.ring.dropped() };
        self.server.stop();
        stats
    }
}

/// The publisher thread: every queued message to the server, in order; returns the count.
fn publish(server: &Server, ring: &Ring<Item>) -> u64 {
    let mut batch = Vec::new();
    let mut published = 0;
    while ring.take_all(&mut batch) {
        for item in batch.drain(..) {
            server.log(item.channel, item.log_time_ns, &item.data);
            published += 1;
        }
    }
    published
}

struct LiveTap {
    server: Arc<Server>,
    ring: Arc<Ring<Item>>,
}

impl Tap for LiveTap {
    fn channel(&mut self, id: u16, topic: &str, schema: &str, schema_data: &[u8]) {
        // Advertised at once (a few per run), outside the ring, so no drop can lose one.
        self.server.add_channel(id, topic, schema, schema_data);
    }
    fn message(&mut self, id: u16, log_time_ns: u64, data: &[u8]) {
        self.ring.push(Item { channel: id, log_time_ns, data: data.to_vec() });
    }
}

/// "1 viewer", "2 viewers": for progress lines.
pub(crate) fn viewers_text(n: usize) -> String {
    format!("{n} viewer{}", if n == 1 { "" } else { "s" })
}

/// The closing line of a verb that served a live view.
pub(crate) fn summary(s: &LiveViewStats) -> String {
    let why = if s.dropped > 0 { " (the publisher fell behind; the recording has them all)" } else { "" };
    format!(
        "live view: {} at most, {} messages published, {} dropped{why}",
        viewers_text(s.viewers_max as usize),
        s.published,
        s.dropped
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_states_the_counts_and_why_any_were_dropped() {
        let s = LiveViewStats { viewers_max: 1, published: 797, dropped: 0 };
        assert_eq!(summary(&s), "live view: 1 viewer at most, 797 messages published, 0 dropped");
        let s = LiveViewStats { viewers_max: 2, published: 5, dropped: 3 };
        assert!(summary(&s).starts_with(
            "live view: 2 viewers at most, 5 messages published, 3 dropped (the publisher fell behind"
        ));
    }

    #[test]
    fn viewers_are_counted_in_words() {
        assert_eq!(viewers_text(0), "0 viewers");
        assert_eq!(viewers_text(1), "1 viewer");
        assert_eq!(viewers_text(3), "3 viewers");
    }
}
