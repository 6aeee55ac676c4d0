//! What the live-world tests share: the clocks' constants, a sink that keeps every
//! message, and a built-in scenario with `--set`s.

use formlog_core::config::{self, Config};
use formlog_core::schemas::Message;
use formlog_core::{Sink, SinkError};

/// One millisecond, ns.
pub const MS: u64 = 1_000_000;
/// Unix time of the run's t = 0 (every clock synchronized to it).
pub const UNIX: u64 = 1_800_000_000_000_000_000;

/// Every message with its log and publish times.
#[derive(Default)]
pub struct Log(pub Vec<(u64, u64, Message)>);

impl Sink for Log {
    fn record(&mut self, log: u64, publish: u64, m: &Message) -> Result<(), SinkError> {
        self.0.push((log, publish, m.clone()));
        Ok(())
    }
}

/// The built-in scenario `name` with `sets` applied, as `--set` would.
pub fn scenario_with(name: &str, sets: &[&str]) -> Config {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    config::load(name, &sets).unwrap()
}
