//! A whole capture on a ROS 2 graph: wait until every robot's velocity topic has a
//! subscriber and its pose topic a publisher of the right type whose first pose arrived,
//! run the Centre against the [`Ros2World`], and on every way out stop the robots.

use super::link::{Arrived, Ros2Link};
use super::world::Ros2World;
use crate::config::Config;
use crate::controller::centre::Centre;
use crate::controller::trigger::Strategy;
use crate::runtime::{drive, RunOutcome, RunSink, Runtime, StopToken};
use crate::sink::SinkError;
use std::time::Duration;

/// How long a topic may show only publishers or subscribers of another type before the
/// wait gives up on it, ns: the graph of a lab is complete well within it.
pub const MISMATCH_AFTER_NS: u64 = 1_000_000_000;

/// Why the graph was not ready.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    /// After `--wait`, some topics still lacked their other end.
    #[error("--wait {wait_s} s: {}", missing.join("; "))]
    Missing {
        /// How long it waited, s.
        wait_s: f64,
        /// Each missing end, as a sentence.
        missing: Vec<String>,
    },
    /// A topic has only entities of another type: they will never match.
    #[error("{0}")]
    Mismatch(String),
    /// Stopped by Ctrl-C before the run began.
    #[error("interrupted while waiting for the ROS 2 graph")]
    Interrupted,
}

/// What is still missing for robot `i`, or a type mismatch that has lasted
/// [`MISMATCH_AFTER_NS`].
fn missing_of(
    link: &Ros2Link,
    i: usize,
    heard: bool,
    mismatched_for_ns: u64,
) -> Result<Vec<String>, GraphError> {
    let (cmd, pose) = link.topics(i);
    let id = link.robots[i].id;
    let mut missing = Vec::new();
    for (what, (matched, others), topic) in
        [("subscriber", link.command_matched(i), &cmd), ("publisher", link.pose_matched(i), &pose)]
    {
        if matched {
            continue;
        }
        if let Some((type_name, hash)) = others.first() {
            if mismatched_for_ns >= MISMATCH_AFTER_NS {
                return Err(GraphError::Mismatch(format!(
                    "robot {id}: no {what} matched {topic}: the graph has one of {type_name} with hash {hash}, another type or another ROS distribution's hash"
                )));
            }
        }
        missing.push(format!("robot {id}: no {what} on {topic}"));
    }
    if missing.is_empty() && !heard {
        missing.push(format!("robot {id}: no pose yet on {pose}"));
    }
    Ok(missing)
}

/// Waits until every robot's ends are matched and its first pose arrived, for at most
/// `wait`. Samples before the run are only looked at (the run has not started).
pub fn await_graph(link: &mut Ros2Link, wait: Duration, stop: &StopToken) -> Result<(), GraphError> {
    let start = link.clock().now_ns();
    let deadline = start + wait.as_nanos() as u64;
    let mut heard = vec![false; link.robots.len()];
    let mut mismatch_since: Vec<Option<u64>> = vec![None; link.robots.len()];
    loop {
        let now = link.clock().now_ns();
        let mut missing = Vec::new();
        for i in 0..link.robots.len() {
            let mismatched = !link.command_matched(i).1.is_empty() || !link.pose_matched(i).1.is_empty();
            let since = *mismatch_since[i].get_or_insert(now);
            if !mismatched {
                mismatch_since[i] = None;
            }
            missing.extend(missing_of(link, i, heard[i], if mismatched { now - since } else { 0 })?);
        }
        if missing.is_empty() {
            return Ok(());
        }
        if stop.is_requested() {
            return Err(GraphError::Interrupted);
        }
        if now >= deadline {
            return Err(GraphError::Missing { wait_s: wait.as_secs_f64(), missing });
        }
        if let Arrived::Poses(poses) =
            link.receive(Duration::from_nanos(deadline - now).min(Duration::from_millis(20)))
        {
            poses.iter().for_each(|p| heard[p.robot] = true);
        }
    }
}

/// What a ROS 2 capture produced besides the recording.
#[derive(Debug)]
pub struct Ros2Capture {
    /// The run or how it failed.
    pub outcome: Result<RunOutcome, SinkError>,
    /// The world after the run.
    pub world: Ros2World,
}

/// Runs the Centre on the graph from now until the run's end (or the runtime's stop),
/// every message through `out`; then stops every robot, also when the run failed.
pub fn run(
    cfg: &Config,
    strategy: Strategy,
    link: Ros2Link,
    rt: &mut Runtime<'_>,
    out: &mut RunSink<'_>,
) -> Ros2Capture {
    let mut world = Ros2World::new(link);
    let mut centre = Centre::new(cfg, strategy);
    let start = world.now_ns();
    let outcome = drive(&mut centre, &mut world, start, rt, out);
    world.stop_robots(&mut &mut *out);
    Ros2Capture { outcome, world }
}
