//! [`ZenohBus`]: the [`Bus`] of a ROS 2 capture or emulator on a real zenoh session — a
//! client of the lab's router (rmw_zenohd), or, for `formlog emulate` on loopback, the
//! router itself. Multicast and gossip scouting are off: the session talks only to the
//! endpoints the scenario lists. Samples and token changes arrive on zenoh's threads and
//! are queued (at most [`BUS_QUEUE`]; beyond, dropped and counted) for the control loop.

use formlog_core::field::ros2::bus::{Bus, BusError, BusEvent, BUS_QUEUE, MAX_PAYLOAD};
use formlog_core::runtime::Clock;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Config, Session, Wait};

/// How the session joins the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A client of the routers listed (the Centre, and a lab's devices).
    Client,
    /// The router, listening on the endpoints listed (the emulator on loopback, when no
    /// router runs there).
    Router,
}

/// How often the router connection is looked at, ns (the call asks zenoh's runtime).
const CONNECTED_EVERY_NS: u64 = 100_000_000;

/// A zenoh session as a [`Bus`].
pub struct ZenohBus {
    session: Session,
    clock: Arc<dyn Clock>,
    role: Role,
    sender: SyncSender<BusEvent>,
    receiver: Receiver<BusEvent>,
    dropped: Arc<AtomicU64>,
    tokens: BTreeMap<String, LivelinessToken>,
    publishers: Vec<Publisher<'static>>,
    subscriptions: Vec<Subscriber<()>>,
    connected: AtomicBool,
    connected_checked_ns: AtomicU64,
}

/// The session's configuration: `file` (a zenoh JSON5 configuration, for TLS or access
/// control) or the defaults, then the role, the endpoints and no scouting.
fn config(role: Role, endpoints: &[String], file: Option<&str>) -> Result<Config, String> {
    let mut c = match file {
        Some(path) => Config::from_file(path).map_err(|e| format!("{path}: {e}"))?,
        None => Config::default(),
    };
    let list = serde_json::to_string(endpoints).map_err(|e| e.to_string())?;
    let (mode, key) = match role {
        Role::Client => ("\"client\"", "connect/endpoints"),
        Role::Router => ("\"router\"", "listen/endpoints"),
    };
    for (k, v) in [
        ("mode", mode),
        (key, list.as_str()),
        ("scouting/multicast/enabled", "false"),
        ("scouting/gossip/enabled", "false"),
    ] {
        c.insert_json5(k, v).map_err(|e| format!("{k}: {e}"))?;
    }
    Ok(c)
}

impl ZenohBus {
    /// Opens the session; events are stamped on `clock`. Fails, naming the endpoints, when
    /// no router answers (a client) or an endpoint cannot be listened on (a router).
    pub fn open(
        role: Role,
        endpoints: &[String],
        file: Option<&str>,
        clock: Arc<dyn Clock>,
    ) -> Result<ZenohBus, String> {
        let c = config(role, endpoints, file)?;
        // zenoh appends where in its sources it failed: the reader needs only the reason.
        let session = zenoh::open(c)
            .wait()
            .map_err(|e| e.to_string().split("  at ").next().unwrap_or_default().to_string())?;
        let (sender, receiver) = sync_channel(BUS_QUEUE);
        Ok(ZenohBus {
            session,
            clock,
            role,
            sender,
            receiver,
            dropped: Arc::new(AtomicU64::new(0)),
            tokens: BTreeMap::new(),
            publishers: Vec::new(),
            subscriptions: Vec::new(),
            connected: AtomicBool::new(true),
            connected_checked_ns: AtomicU64::new(0),
        })
    }

    /// A callback that queues what zenoh hands over, stamped with its arrival.
    fn queue(&self) -> impl Fn(BusEvent) + Send + Sync + 'static {
        let (sender, dropped) = (self.sender.clone(), self.dropped.clone());
        move |event| {
            if let Err(TrySendError::Full(_)) = sender.try_send(event) {
                dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

fn failed(what: String) -> impl FnOnce(zenoh::Error) -> BusError {
    move |e| BusError { what, reason: e.to_string() }
}

impl Bus for ZenohBus {
    fn zid(&self) -> String {
        self.session.zid().to_string()
    }

    fn declare_token(&mut self, token: &str) -> Result<(), BusError> {
        let t = self
            .session
            .liveliness()
            .declare_token(token.to_string())
            .wait()
            .map_err(failed(format!("declare token {token}")))?;
        self.tokens.insert(token.to_string(), t);
        Ok(())
    }

    fn undeclare_token(&mut self, token: &str) {
        if let Some(t) = self.tokens.remove(token) {
            let _ = t.undeclare().wait();
        }
    }

    fn declare_publisher(&mut self, key: &str) -> Result<usize, BusError> {
        let p = self
            .session
            .declare_publisher(key.to_string())
            .wait()
            .map_err(failed(format!("declare publisher {key}")))?;
        self.publishers.push(p);
        Ok(self.publishers.len() - 1)
    }

    fn declare_subscription(&mut self, key: &str) -> Result<usize, BusError> {
        let index = self.subscriptions.len();
        let (queue, clock, dropped) = (self.queue(), self.clock.clone(), self.dropped.clone());
        let callback = move |sample: Sample| {
            if sample.payload().len() > MAX_PAYLOAD {
                dropped.fetch_add(1, Ordering::Relaxed);
                return;
            }
            queue(BusEvent::Sample {
                subscription: index,
                key: sample.key_expr().as_str().to_string(),
                payload: sample.payload().to_bytes().into_owned(),
                attachment: sample.attachment().map(|a| a.to_bytes().into_owned()),
                at_ns: clock.now_ns(),
            })
        };
        let s = self
            .session
            .declare_subscriber(key.to_string())
            .callback(callback)
            .wait()
            .map_err(failed(format!("declare subscription {key}")))?;
        self.subscriptions.push(s);
        Ok(index)
    }

    fn watch_graph(&mut self, key: &str) -> Result<(), BusError> {
        let (queue, clock) = (self.queue(), self.clock.clone());
        let callback = move |sample: Sample| {
            queue(BusEvent::Token {
                token: sample.key_expr().as_str().to_string(),
                alive: sample.kind() == SampleKind::Put,
                at_ns: clock.now_ns(),
            })
        };
        let s = self
            .session
            .liveliness()
            .declare_subscriber(key.to_string())
            .history(true)
            .callback(callback)
            .wait()
            .map_err(failed(format!("watch {key}")))?;
        self.subscriptions.push(s);
        Ok(())
    }

    fn put(&mut self, publisher: usize, payload: &[u8], attachment: &[u8]) -> Result<(), BusError> {
        let p = self.publishers.get(publisher).ok_or_else(|| BusError {
            what: format!("put on publisher {publisher}"),
            reason: "not declared".into(),
        })?;
        p.put(payload.to_vec())
            .attachment(attachment.to_vec())
            .wait()
            .map_err(failed(format!("put on {}", p.key_expr())))
    }

    fn next(&mut self, timeout: Duration) -> Option<BusEvent> {
        self.receiver.recv_timeout(timeout).ok()
    }

    /// A client is connected while it has a router; a router always is.
    fn connected(&self) -> bool {
        if self.role == Role::Router {
            return true;
        }
        let now = self.clock.now_ns();
        if now >= self.connected_checked_ns.load(Ordering::Relaxed) + CONNECTED_EVERY_NS {
            self.connected_checked_ns.store(now, Ordering::Relaxed);
            let any = self.session.info().routers_zid().wait().next().is_some();
            self.connected.store(any, Ordering::Relaxed);
        }
        self.connected.load(Ordering::Relaxed)
    }

    fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}
