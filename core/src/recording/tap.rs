//! A tap on the [`Recorder`](super::writer::Recorder): sees every channel and message
//! exactly as it is written to the file (same topic, schema and bytes), so a live view
//! shows what the recording holds without encoding anything a second time.

/// Told of each channel before its first message, then of every message written.
/// Implementations must not block: the recorder calls them inline.
pub trait Tap: Send {
    /// A new channel: its MCAP id, topic, schema name and the schema's JSON bytes
    /// (`jsonschema` encoding; the messages are `json`).
    fn channel(&mut self, id: u16, topic: &str, schema: &str, schema_data: &[u8]);
    /// A message written on channel `id` at `log_time_ns`, with its bytes.
    fn message(&mut self, id: u16, log_time_ns: u64, data: &[u8]);
}
