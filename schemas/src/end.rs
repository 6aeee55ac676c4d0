//! What `formlog.end` (the metadata record written when a recording is finished) carries
//! beyond the run's metrics: objects a reader can check against a schema.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// `live_view` in `formlog.end`: what a `--live-view` served while the run was recorded.
/// Absent when the run had no live view. The counts are of the recorder's messages as they
/// passed the live view's own queue (between the recorder and the publisher thread); the
/// WebSocket server's per-viewer queues drop the oldest messages too, without telling, so
/// a viewer may have seen fewer than `published`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LiveViewStats {
    /// The most viewers (WebSocket clients) connected at once during the run.
    pub viewers_max: u64,
    /// Messages handed to the WebSocket server (sent to each viewer subscribed to their
    /// topic, or to none).
    pub published: u64,
    /// Messages dropped, oldest first, because the live view's queue was full when the
    /// recorder wrote a newer one (the publisher fell behind); never sent to any viewer.
    pub dropped: u64,
}

/// `field` in `formlog.end`: what a capture says of its devices, network and timing.
/// Every key has a default, so a report written by an older capture (without the datagram
/// counts, say) still reads.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct FieldReport {
    /// How the control loop was scheduled ("SCHED_FIFO 10", "normal").
    pub scheduling: String,
    /// Whether the process's memory was locked (no page faults in the loop).
    pub memory_locked: bool,
    /// Datagrams through the Centre's socket.
    pub datagrams: DatagramCounts,
    /// How late the control loop woke for its due decisions, ns.
    pub tick_lateness_ns: LatenessSummary,
    /// The most messages waiting in the recorder's queue at once.
    pub queue_high_water: u64,
    /// Datagrams refused before the Centre.
    pub rejected: RejectedCounts,
    /// Robots not heard from for longer than the silence bound (ids, once each).
    pub silent_robots: Vec<u32>,
    /// Robots that acknowledged no stop within 1 s.
    pub unstopped_robots: Vec<u32>,
    /// Commands acknowledged by their robots.
    pub acks: u64,
    /// Measurements that arrived after the run, not fed to the Centre.
    pub measurements_after_end: u64,
    /// Each device's clock as the Centre measured it.
    pub clocks: Vec<DeviceClockReport>,
}

/// Datagrams sent and accepted by the Centre's socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct DatagramCounts {
    /// Datagrams the socket took (pings, requests, commands, hellos, goodbyes).
    pub sent: u64,
    /// Datagrams the gate admitted.
    pub accepted: u64,
    /// Datagrams the kernel dropped, its socket buffer full, before the Centre read them
    /// (`SO_RXQ_OVFL`); null where the platform cannot tell.
    pub kernel_dropped: Option<u64>,
}

/// Quantiles of the tick lateness, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct LatenessSummary {
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
    /// Ticks sampled.
    pub ticks: u64,
}

/// Refused datagrams, in all and by reason (`unknown_sender`, `session`, …).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct RejectedCounts {
    /// Every refused datagram.
    pub total: u64,
    /// By the reason's name.
    pub by_reason: std::collections::BTreeMap<String, u64>,
}

/// One device's clock against Unix time at the Centre.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct DeviceClockReport {
    /// The device's wire name.
    pub device: String,
    /// Its clock less Unix time at the Centre, from the best ping (≈ 0 when synchronized), ns.
    pub offset_from_unix_ns: Option<i64>,
    /// That ping's round trip, ns.
    pub round_trip_ns: Option<i64>,
    /// The measured offset less the one in use, ns (0 when estimating).
    pub disagreement_ns: Option<i64>,
}

/// The schemas of the objects in `formlog.end`, by name (checked in under `schemas/json/`).
pub fn end_schemas() -> Vec<(&'static str, schemars::schema::RootSchema)> {
    vec![
        ("formlog.end.Field", schemars::schema_for!(FieldReport)),
        ("formlog.end.LiveView", schemars::schema_for!(LiveViewStats)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn live_view_stats_round_trip_with_their_documented_keys() {
        let s = LiveViewStats { viewers_max: 2, published: 10, dropped: 3 };
        let v = serde_json::to_value(s).unwrap();
        assert_eq!(v, serde_json::json!({"viewers_max": 2, "published": 10, "dropped": 3}));
        assert_eq!(serde_json::from_value::<LiveViewStats>(v).unwrap(), s);
    }

    #[test]
    fn an_unknown_key_is_refused() {
        let v = serde_json::json!({"viewers_max": 0, "published": 0, "dropped": 0, "lost": 1});
        assert!(serde_json::from_value::<LiveViewStats>(v).is_err());
    }
}
