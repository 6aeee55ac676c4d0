//! [`Bus`]: a zenoh session as the ROS 2 side of a capture or an emulator uses it, sans
//! IO — declare keys and tokens, put samples, wait for the next sample or graph change.
//! The zenoh session (crate `formlog-ros2-live`) and the in-memory lab of the tests
//! ([`crate::field::emulator::Ros2InMemory`]) are its two implementations.

use std::time::Duration;

/// The most samples and graph changes a bus holds unread; beyond it they are dropped
/// and counted ([`Bus::dropped`]), as a full socket buffer drops datagrams.
pub const BUS_QUEUE: usize = 4096;

/// The largest sample payload taken, bytes: a `/tf` message of a few hundred frames fits;
/// anything larger is dropped unread and counted.
pub const MAX_PAYLOAD: usize = 64 * 1024;

/// What a bus hands over.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusEvent {
    /// A sample on a declared subscription.
    Sample {
        /// The subscription (index, in declaration order).
        subscription: usize,
        /// The key it was put on (a subscription may match several).
        key: String,
        /// Its bytes (the CDR payload).
        payload: Vec<u8>,
        /// Its attachment, when it had one.
        attachment: Option<Vec<u8>>,
        /// When it arrived, ns on the clock the bus was given.
        at_ns: u64,
    },
    /// A liveliness token of the watched graph appeared (`alive`) or vanished.
    Token {
        /// The token's key.
        token: String,
        /// Appeared (true) or vanished.
        alive: bool,
        /// When it was learnt, ns.
        at_ns: u64,
    },
}

/// A bus operation failed: the session is closed or zenoh refused a key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: {reason}")]
pub struct BusError {
    /// What was being done (`declare publisher 0/robot1/cmd_vel/...`).
    pub what: String,
    /// Why, as zenoh said it.
    pub reason: String,
}

/// A ROS 2 graph on zenoh, seen from one session.
pub trait Bus: Send {
    /// The session's zenoh id as rmw_zenoh writes it in tokens (hex).
    fn zid(&self) -> String;
    /// Declares a liveliness token, alive until the bus is dropped.
    fn declare_token(&mut self, token: &str) -> Result<(), BusError>;
    /// Withdraws a token this bus declared (the entity leaves the graph); unknown: nothing.
    fn undeclare_token(&mut self, token: &str);
    /// Declares a publisher on `key`; its index, in declaration order.
    fn declare_publisher(&mut self, key: &str) -> Result<usize, BusError>;
    /// Declares a subscription on `key` (which may hold `*` wildcards); its index.
    fn declare_subscription(&mut self, key: &str) -> Result<usize, BusError>;
    /// Watches the liveliness tokens under `key`: those alive now, then every change.
    fn watch_graph(&mut self, key: &str) -> Result<(), BusError>;
    /// Puts one sample on publisher `publisher`.
    fn put(&mut self, publisher: usize, payload: &[u8], attachment: &[u8]) -> Result<(), BusError>;
    /// Waits up to `timeout` for the next event.
    fn next(&mut self, timeout: Duration) -> Option<BusEvent>;
    /// True while the session has a router (a client without one hears nothing).
    fn connected(&self) -> bool;
    /// Events dropped so far because [`BUS_QUEUE`] was full or a payload too large.
    fn dropped(&self) -> u64;
}
