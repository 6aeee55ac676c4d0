//! The emulated ROS 2 lab as the Centre's [`Bus`], in memory on one virtual clock: a ROS 2
//! capture runs against [`Ros2Lab`] with no zenoh and no wall clock, so its behaviour —
//! streaming poses answering requests, a robot that vanishes, a second publisher, a wrong
//! type hash, a lost router — is tested deterministically. Samples cross without delay
//! (the lab's channel still applies the scenario's delay and loss); [`Ros2InMemory::inject`]
//! and [`Ros2InMemory::script`] add what a test needs beyond the lab.

use super::ros2::Ros2Lab;
use crate::config::Config;
use crate::field::ros2::bus::{Bus, BusError, BusEvent, BUS_QUEUE};
use crate::runtime::{Clock, StopToken, VirtualClock};
use crate::sink::NullSink;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::time::Duration;

/// Whether zenoh key expression `pattern` (`*` one chunk, `**` any number) matches `key`.
pub fn key_matches(pattern: &str, key: &str) -> bool {
    fn go(p: &[&str], k: &[&str]) -> bool {
        match (p.first(), k.first()) {
            (None, None) => true,
            (Some(&"**"), _) => go(&p[1..], k) || (!k.is_empty() && go(p, &k[1..])),
            (Some(&"*"), Some(_)) => go(&p[1..], &k[1..]),
            (Some(a), Some(b)) if a == b => go(&p[1..], &k[1..]),
            _ => false,
        }
    }
    let (p, k): (Vec<&str>, Vec<&str>) = (pattern.split('/').collect(), key.split('/').collect());
    go(&p, &k)
}

/// One session's end of the in-memory graph.
#[derive(Debug, Default)]
struct End {
    publishers: Vec<String>,
    subscriptions: Vec<String>,
    watches: Vec<String>,
    queue: VecDeque<BusEvent>,
    dropped: u64,
}

/// The in-memory graph: two sessions (0 the Centre, 1 the lab) and their tokens.
#[derive(Debug, Default)]
struct Graph {
    ends: [End; 2],
    tokens: BTreeMap<String, usize>,
    connected: bool,
}

impl Graph {
    fn deliver(&mut self, to: usize, event: BusEvent) {
        let end = &mut self.ends[to];
        if end.queue.len() >= BUS_QUEUE {
            end.dropped += 1;
        } else {
            end.queue.push_back(event);
        }
    }

    fn put(&mut self, from: usize, key: &str, payload: &[u8], attachment: &[u8], at_ns: u64) {
        if !self.connected {
            return;
        }
        for to in 0..2 {
            let matching: Vec<usize> = (0..self.ends[to].subscriptions.len())
                .filter(|&s| key_matches(&self.ends[to].subscriptions[s], key))
                .collect();
            for subscription in matching {
                let _ = from;
                let event = BusEvent::Sample {
                    subscription,
                    key: key.to_string(),
                    payload: payload.to_vec(),
                    attachment: Some(attachment.to_vec()),
                    at_ns,
                };
                self.deliver(to, event);
            }
        }
    }

    fn token(&mut self, token: &str, alive: bool, at_ns: u64) {
        for to in 0..2 {
            if self.ends[to].watches.iter().any(|w| key_matches(w, token)) {
                self.deliver(to, BusEvent::Token { token: token.to_string(), alive, at_ns });
            }
        }
    }
}

/// A session's [`Bus`] on the in-memory graph.
struct MemoryBus {
    graph: Arc<std::sync::Mutex<Graph>>,
    end: usize,
    clock: Arc<VirtualClock>,
}

impl MemoryBus {
    fn graph(&self) -> std::sync::MutexGuard<'_, Graph> {
        self.graph.lock().unwrap_or_else(|e| e.into_inner())
    }
    fn pop(&mut self) -> Option<BusEvent> {
        let end = self.end;
        self.graph().ends[end].queue.pop_front()
    }
}

impl Bus for MemoryBus {
    fn zid(&self) -> String {
        format!("{:x}", 0xf0 + self.end)
    }
    fn declare_token(&mut self, token: &str) -> Result<(), BusError> {
        let now = self.clock.now_ns();
        let end = self.end;
        let mut g = self.graph();
        g.tokens.insert(token.to_string(), end);
        g.token(token, true, now);
        Ok(())
    }
    fn undeclare_token(&mut self, token: &str) {
        let now = self.clock.now_ns();
        let mut g = self.graph();
        if g.tokens.remove(token).is_some() {
            g.token(token, false, now);
        }
    }
    fn declare_publisher(&mut self, key: &str) -> Result<usize, BusError> {
        let end = self.end;
        let mut g = self.graph();
        g.ends[end].publishers.push(key.to_string());
        Ok(g.ends[end].publishers.len() - 1)
    }
    fn declare_subscription(&mut self, key: &str) -> Result<usize, BusError> {
        let end = self.end;
        let mut g = self.graph();
        g.ends[end].subscriptions.push(key.to_string());
        Ok(g.ends[end].subscriptions.len() - 1)
    }
    fn watch_graph(&mut self, key: &str) -> Result<(), BusError> {
        let (end, now) = (self.end, self.clock.now_ns());
        let mut g = self.graph();
        g.ends[end].watches.push(key.to_string());
        let alive: Vec<String> = g.tokens.keys().filter(|t| key_matches(key, t)).cloned().collect();
        for token in alive {
            g.deliver(end, BusEvent::Token { token, alive: true, at_ns: now });
        }
        Ok(())
    }
    fn put(&mut self, publisher: usize, payload: &[u8], attachment: &[u8]) -> Result<(), BusError> {
        let (end, now) = (self.end, self.clock.now_ns());
        let mut g = self.graph();
        let key = g.ends[end].publishers.get(publisher).cloned().ok_or_else(|| BusError {
            what: format!("put on publisher {publisher}"),
            reason: "not declared".into(),
        })?;
        g.put(end, &key, payload, attachment, now);
        Ok(())
    }
    fn next(&mut self, _timeout: Duration) -> Option<BusEvent> {
        self.pop()
    }
    fn connected(&self) -> bool {
        self.graph().connected
    }
    fn dropped(&self) -> u64 {
        self.graph().ends[self.end].dropped
    }
}

/// A scripted happening, at an instant of the virtual clock.
#[derive(Debug, Clone)]
pub enum Scripted {
    /// A sample put on `key` from outside the lab (a stranger, a second publisher).
    Sample {
        /// Its key.
        key: String,
        /// Its payload.
        payload: Vec<u8>,
        /// Its attachment.
        attachment: Vec<u8>,
    },
    /// A liveliness token appears (a stranger's entity) or vanishes.
    Token {
        /// The token.
        token: String,
        /// Appears (true) or vanishes.
        alive: bool,
    },
    /// Robot `0` leaves the graph.
    Vanish(u32),
    /// The router goes away: nothing crosses from here on.
    RouterLost,
}

/// The lab behind the Centre's bus, on one virtual clock.
pub struct Ros2InMemory {
    centre: MemoryBus,
    lab_bus: MemoryBus,
    lab: Option<Ros2Lab>,
    cfg: Config,
    clock: Arc<VirtualClock>,
    never: StopToken,
    script: BTreeMap<(u64, u64), Scripted>,
    origin_unix_ns: u64,
}

impl Ros2InMemory {
    /// The graph of `cfg`'s ROS 2 `[field]`, its lab declared once the Centre's node is
    /// (so the lab's graph watch sees it); both clocks t = 0 at Unix time
    /// `origin_unix_ns`.
    pub fn new(cfg: &Config, clock: Arc<VirtualClock>, origin_unix_ns: u64) -> Self {
        let graph = Arc::new(std::sync::Mutex::new(Graph { connected: true, ..Graph::default() }));
        let end = |end| MemoryBus { graph: graph.clone(), end, clock: clock.clone() };
        Ros2InMemory {
            centre: end(0),
            lab_bus: end(1),
            lab: None,
            cfg: cfg.clone(),
            clock,
            never: StopToken::new(),
            script: BTreeMap::new(),
            origin_unix_ns,
        }
    }

    /// Declares the lab's entities now (a test may leave it undeclared to see the Centre
    /// wait in vain).
    pub fn start_lab(&mut self) -> Result<(), super::LabError> {
        let lab = Ros2Lab::new(&self.cfg, &mut self.lab_bus, self.origin_unix_ns)?;
        self.lab = Some(lab);
        Ok(())
    }

    /// Schedules `what` at `at_ns`.
    pub fn script(&mut self, at_ns: u64, what: Scripted) {
        let n = self.script.len() as u64;
        self.script.insert((at_ns, n), what);
    }

    /// What the lab did.
    pub fn lab_stats(&self) -> Option<super::LabStats> {
        self.lab.as_ref().map(|l| l.stats())
    }

    fn run_script(&mut self, now: u64) {
        while let Some(entry) = self.script.first_entry() {
            if entry.key().0 > now {
                break;
            }
            match entry.remove() {
                Scripted::Sample { key, payload, attachment } => {
                    self.lab_bus.graph().put(1, &key, &payload, &attachment, now);
                }
                Scripted::Token { token, alive } => {
                    let mut g = self.lab_bus.graph();
                    if alive {
                        g.tokens.insert(token.clone(), 1);
                    } else {
                        g.tokens.remove(&token);
                    }
                    g.token(&token, alive, now);
                }
                Scripted::Vanish(id) => {
                    if let Some(lab) = self.lab.as_mut() {
                        lab.vanish(id, &mut self.lab_bus);
                    }
                }
                Scripted::RouterLost => self.lab_bus.graph().connected = false,
            }
        }
    }

    /// Runs the lab up to `now`: its bus events, then its due events.
    fn run_lab(&mut self, now: u64) {
        let Some(lab) = self.lab.as_mut() else { return };
        while let Some(e) = self.lab_bus.pop() {
            let _ = lab.on_event(now, e, &mut NullSink);
        }
        let _ = lab.poll(now, &mut self.lab_bus, &mut NullSink);
    }

    fn next_instant(&self, until: u64) -> u64 {
        let lab = self.lab.as_ref().map_or(until, |l| l.next_deadline_ns());
        let script = self.script.keys().next().map_or(until, |k| k.0);
        lab.min(script).min(until)
    }
}

impl Bus for Ros2InMemory {
    fn zid(&self) -> String {
        self.centre.zid()
    }
    fn declare_token(&mut self, token: &str) -> Result<(), BusError> {
        self.centre.declare_token(token)
    }
    fn undeclare_token(&mut self, token: &str) {
        self.centre.undeclare_token(token)
    }
    fn declare_publisher(&mut self, key: &str) -> Result<usize, BusError> {
        self.centre.declare_publisher(key)
    }
    fn declare_subscription(&mut self, key: &str) -> Result<usize, BusError> {
        self.centre.declare_subscription(key)
    }
    fn watch_graph(&mut self, key: &str) -> Result<(), BusError> {
        self.centre.watch_graph(key)
    }
    fn put(&mut self, publisher: usize, payload: &[u8], attachment: &[u8]) -> Result<(), BusError> {
        self.centre.put(publisher, payload, attachment)
    }
    /// Runs the lab and the script forward in virtual time until an event reaches the
    /// Centre or `timeout` has passed.
    fn next(&mut self, timeout: Duration) -> Option<BusEvent> {
        let until = self.clock.now_ns() + timeout.as_nanos() as u64;
        loop {
            let now = self.clock.now_ns();
            self.run_script(now);
            self.run_lab(now);
            if let Some(e) = self.centre.pop() {
                return Some(e);
            }
            if now >= until {
                return None;
            }
            let next = self.next_instant(until).max(now + 1);
            self.clock.wait_until(next.min(until), &self.never);
        }
    }
    fn connected(&self) -> bool {
        self.centre.connected()
    }
    fn dropped(&self) -> u64 {
        self.centre.dropped()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_expressions_match_chunk_by_chunk() {
        assert!(key_matches(
            "0/robot1/pose/*/*",
            "0/robot1/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_a"
        ));
        assert!(!key_matches("0/robot1/pose/*/*", "0/robot1/pose/x"));
        assert!(key_matches("@ros2_lv/0/**", "@ros2_lv/0/z/0/0/NN/%/%/n"));
        assert!(!key_matches("@ros2_lv/0/**", "@ros2_lv/1/z/0/0/NN/%/%/n"));
        assert!(key_matches("a/**", "a"));
    }
}
