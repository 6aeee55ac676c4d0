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

/// The schemas of the objects in `formlog.end`, by name (checked in under `schemas/json/`).
pub fn end_schemas() -> Vec<(&'static str, schemars::schema::RootSchema)> {
    vec![("formlog.end.LiveView", schemars::schema_for!(LiveViewStats))]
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
