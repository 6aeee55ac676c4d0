//! What a field recording says of its world, gathered in one read: every measurement with
//! its three instants, every command with its fate, the link's last counts.

use crate::recording::reader::{parse_message, Item, RecordingReader};
use crate::recording::replay::Source;
use crate::recording::LogError;
use formlog_schemas::{CameraMeasurement, CommandAck, LinkCounts, Message, VelocityCommand};
use std::collections::BTreeMap;

/// A measurement as the Centre saw it, every instant on its clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Seen {
    /// The camera's measurement (pose, acquisition instant).
    pub measurement: CameraMeasurement,
    /// When the camera sent it (the message's publish time).
    pub sent_ns: u64,
    /// When the Centre read it (the message's log time).
    pub received_ns: u64,
}

/// A command the Centre sent and what became of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Commanded {
    /// The command (v, ω, the instant it was to apply).
    pub command: VelocityCommand,
    /// Its ack record, when the link recorded one.
    pub ack: Option<CommandAck>,
}

/// The evidence of one field recording.
#[derive(Debug, Clone, Default)]
pub struct Evidence {
    /// Per robot (0-based index), its measurements in arrival order.
    pub measurements: Vec<Vec<Seen>>,
    /// Per robot, its commands in the order sent.
    pub commands: Vec<Vec<Commanded>>,
    /// The link's counts at the end (the last `/network/counts`).
    pub counts: Option<LinkCounts>,
}

impl Evidence {
    /// Reads the measurements, commands, acks and counts of `src`'s recording.
    pub fn read(src: &Source) -> Result<Evidence, LogError> {
        let robots = src.config.robots.len();
        let mut e = Evidence {
            measurements: vec![Vec::new(); robots],
            commands: vec![Vec::new(); robots],
            counts: None,
        };
        let mut acks: BTreeMap<(usize, u64), CommandAck> = BTreeMap::new();
        let mut reader = RecordingReader::open(&src.path)?;
        while let Some(item) = reader.next() {
            let Item::Message { channel, header, data } = item? else { continue };
            if !wanted(&channel.topic) {
                continue;
            }
            match parse_message(&src.path, channel, data)? {
                Message::CameraMeasurement(m) if m.robot_id.index() < robots => {
                    let seen = Seen {
                        measurement: m.clone(),
                        sent_ns: header.publish_time,
                        received_ns: header.log_time,
                    };
                    e.measurements[m.robot_id.index()].push(seen);
                }
                Message::VelocityCommand(c) if c.robot_id.index() < robots => {
                    e.commands[c.robot_id.index()].push(Commanded { command: c, ack: None });
                }
                Message::CommandAck(a) if a.robot_id.index() < robots => {
                    acks.insert((a.robot_id.index(), a.apply_at_ns), a);
                }
                Message::LinkCounts(c) => e.counts = Some(c),
                _ => {}
            }
        }
        // An ack names its command by the instant it was to apply, unique per robot.
        for (i, commands) in e.commands.iter_mut().enumerate() {
            for c in commands {
                c.ack = acks.remove(&(i, c.command.apply_at_ns));
            }
        }
        Ok(e)
    }

    /// True when the recording holds a command record with an ack field: format 4 or later.
    pub fn has_link_records(&self) -> bool {
        self.counts.is_some()
    }
}

fn wanted(topic: &str) -> bool {
    topic.ends_with("/measurement")
        || topic.ends_with("/cmd_vel")
        || topic.ends_with("/ack")
        || topic == "/network/counts"
}
