//! The Foxglove SDK's WebSocket server, with the channels of one recording and a count of
//! its viewers.

use foxglove::websocket::ServerListener;
use foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// Viewers connected now and at most, kept by the server's connect/disconnect callbacks.
#[derive(Default)]
struct Viewers {
    now: AtomicUsize,
    max: AtomicUsize,
}

impl ServerListener for Viewers {
    fn on_client_connect(&self) {
        let now = self.now.fetch_add(1, Ordering::SeqCst) + 1;
        self.max.fetch_max(now, Ordering::SeqCst);
    }
    fn on_client_disconnect(&self) {
        self.now.fetch_sub(1, Ordering::SeqCst);
    }
}

/// A started server and the channels advertised on it, by recording channel id.
pub(crate) struct Server {
    handle: Mutex<Option<WebSocketServerHandle>>,
    context: Arc<Context>,
    channels: Mutex<BTreeMap<u16, Arc<RawChannel>>>,
    viewers: Arc<Viewers>,
    addr: SocketAddr,
}

impl Server {
    /// Binds `addr` (port 0: a free port) and starts serving.
    pub(crate) fn bind(addr: SocketAddr) -> anyhow::Result<Server> {
        // Its own context: nothing else (no global MCAP sink) sees these channels.
        let context = Context::new();
        let viewers = Arc::new(Viewers::default());
        let handle = WebSocketServer::new()
            .name(format!("formlog {}", env!("CARGO_PKG_VERSION")))
            .bind(addr.ip().to_string(), addr.port())
            .context(&context)
            .listener(Arc::clone(&viewers) as Arc<dyn ServerListener>)
            .start_blocking()
            .map_err(|e| anyhow::anyhow!("--live-view {addr}: cannot serve: {e}"))?;
        let bound = SocketAddr::new(addr.ip(), handle.port());
        Ok(Server {
            handle: Mutex::new(Some(handle)),
            context,
            channels: Mutex::default(),
            viewers,
            addr: bound,
        })
    }

    /// The address it listens on (with the port chosen for port 0).
    pub(crate) fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Advertises a recording channel: its topic, `json` messages, its `jsonschema` schema.
    pub(crate) fn add_channel(&self, id: u16, topic: &str, schema: &str, schema_data: &[u8]) {
        let built = ChannelBuilder::new(topic)
            .context(&self.context)
            .message_encoding("json")
            .schema(Schema::new(schema, "jsonschema", schema_data.to_vec()))
            .build_raw();
        match built {
            Ok(channel) => {
                self.channels.lock().unwrap_or_else(|p| p.into_inner()).insert(id, channel);
            }
            // A topic the server already has (it cannot happen with one recording's
            // channels): its messages are left out of the view, the recording keeps them.
            Err(e) => eprintln!("formlog: warning: live view: {topic}: {e}"),
        }
    }

    /// Sends a message to the viewers subscribed to its channel (none: nothing is sent).
    pub(crate) fn log(&self, id: u16, log_time_ns: u64, data: &[u8]) {
        let channel = self.channels.lock().unwrap_or_else(|p| p.into_inner()).get(&id).cloned();
        if let Some(c) = channel {
            c.log_with_meta(data, PartialMetadata { log_time: Some(log_time_ns) });
        }
    }

    /// Viewers connected now.
    pub(crate) fn viewers(&self) -> usize {
        self.viewers.now.load(Ordering::SeqCst)
    }

    /// The most viewers connected at once so far.
    pub(crate) fn viewers_max(&self) -> u64 {
        self.viewers.max.load(Ordering::SeqCst) as u64
    }

    /// Closes every connection and stops listening.
    pub(crate) fn stop(&self) {
        if let Some(h) = self.handle.lock().unwrap_or_else(|p| p.into_inner()).take() {
            // Not waited for: a viewer that stopped reading could hold a close up; what is
            // left closes when the process ends.
            h.stop().detach_all();
        }
    }
}
