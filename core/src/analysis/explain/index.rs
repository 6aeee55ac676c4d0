//! The decision chain read out of a recording, in two streaming passes: first every trigger
//! decision and tick input (small), then, for the decisions asked about, only the messages
//! behind them (measurements, UKF states, commands and their delivery, requests). Nothing
//! else is kept, so memory follows the decisions asked about, not the recording's size.

use crate::recording::reader::{parse_message, Item, RecordingReader};
use crate::recording::LogError;
use formlog_schemas::{
    CameraMeasurement, InputKind, MeasurementRequest, Message, MessageKind, NetworkEvent, NetworkMessageKind,
    RobotId, TriggerDecision, UkfPhase, UkfState, VelocityCommand,
};
use std::collections::BTreeMap;
use std::path::Path;

/// A trigger decision and when it left the Centre.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedDecision {
    /// Log time of the `/centre/trigger` message, ns (the tick's time plus τ_c).
    pub log_time_ns: u64,
    /// The decision as logged.
    pub decision: TriggerDecision,
}

/// The first pass: every decision in log order, the tick inputs and the recording's end.
#[derive(Debug, Clone, Default)]
pub struct Decisions {
    /// Every decision, in file order.
    pub all: Vec<LoggedDecision>,
    /// Tick inputs as (seq, at_ns), in processing order.
    pub ticks: Vec<(u64, u64)>,
    /// The latest log time of any message, ns.
    pub end_ns: u64,
}

impl Decisions {
    /// The decisions that update `robot`, in order (indices into [`Decisions::all`]).
    pub fn of_robot(&self, robot: RobotId) -> Vec<usize> {
        (0..self.all.len()).filter(|&i| self.all[i].decision.robot_ids.contains(&robot)).collect()
    }

    /// The seq of the tick input a decision was computed on: the latest tick handed over at
    /// or before the decision's log time minus τ_c (a late tick runs several decisions).
    pub fn tick_seq(&self, d: &LoggedDecision, tau_c_ns: u64) -> u64 {
        let at = d.log_time_ns.saturating_sub(tau_c_ns);
        let n = self.ticks.partition_point(|&(_, t)| t <= at);
        n.checked_sub(1).map_or(0, |i| self.ticks[i].0)
    }
}

/// Reads every decision and tick input of a recording.
pub fn read_decisions(path: &Path) -> Result<Decisions, LogError> {
    let mut out = Decisions::default();
    let mut reader = RecordingReader::open(path)?;
    while let Some(item) = reader.next() {
        let Item::Message { channel, header, data } = item? else { continue };
        out.end_ns = out.end_ns.max(header.log_time);
        if !matches!(channel.kind, Some(MessageKind::TriggerDecision | MessageKind::CentreInput)) {
            continue;
        }
        match parse_message(path, channel, data)? {
            Message::TriggerDecision(decision) => {
                out.all.push(LoggedDecision { log_time_ns: header.log_time, decision })
            }
            Message::CentreInput(i) if i.kind == InputKind::Tick => out.ticks.push((i.seq, i.at_ns)),
            _ => {}
        }
    }
    Ok(out)
}

/// One decision asked about, for one robot: its update instant, the robots updated with it,
/// and the inputs since the robot's previous decision (seq in `(after_seq, until_seq]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Want {
    /// The robot explained.
    pub robot: RobotId,
    /// t_k, ns.
    pub t_ns: u64,
    /// Every robot of the decision (their commands feed the prediction of the group).
    pub group: Vec<RobotId>,
    /// The tick input of the robot's previous decision (0 for the first).
    pub after_seq: u64,
    /// The tick input of this decision.
    pub until_seq: u64,
}

/// A camera measurement handed to the Centre.
#[derive(Debug, Clone, PartialEq)]
pub struct Handed {
    /// The measurement as the input carried it.
    pub measurement: CameraMeasurement,
    /// When the Centre was handed it, ns.
    pub arrived_at_ns: u64,
    /// The UKF correction it caused (none when it was older than the filter's history).
    pub correction: Option<UkfState>,
}

/// A command as logged, with its wireless delivery when the recording has it (simulation).
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedCommand {
    /// When it left the Centre, ns.
    pub sent_at_ns: u64,
    /// The command.
    pub command: VelocityCommand,
    /// Its `/network/events` record, when there is one.
    pub network: Option<NetworkEvent>,
}

/// A measurement request and when it was sent.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedRequest {
    /// When it left the Centre, ns.
    pub sent_at_ns: u64,
    /// The request.
    pub request: MeasurementRequest,
}

/// The second pass: the messages behind the decisions asked about, keyed by (robot id, t_k).
#[derive(Debug, Clone, Default)]
pub struct Chain {
    /// Measurements handed over in each wanted window.
    pub measurements: BTreeMap<(u32, u64), Vec<Handed>>,
    /// The command of every robot of each wanted decision.
    pub commands: BTreeMap<(u32, u64), LoggedCommand>,
    /// The UKF prediction at t_k of each wanted robot.
    pub predictions: BTreeMap<(u32, u64), UkfState>,
    /// Every request, by id.
    pub requests: BTreeMap<u64, LoggedRequest>,
}

/// What the second pass is looking for.
struct Wanted<'a> {
    /// Per robot id, the windows sorted by `until_seq`.
    windows: BTreeMap<u32, Vec<&'a Want>>,
    /// (robot id, t_k) of every command wanted.
    commands: BTreeMap<(u32, u64), ()>,
    /// (robot id, t_k) of every window.
    windows_at: BTreeMap<(u32, u64), ()>,
}

impl<'a> Wanted<'a> {
    fn new(wants: &'a [Want]) -> Self {
        let mut windows: BTreeMap<u32, Vec<&Want>> = BTreeMap::new();
        let mut commands = BTreeMap::new();
        let mut windows_at = BTreeMap::new();
        for w in wants {
            windows_at.insert((w.robot.get(), w.t_ns), ());
            windows.entry(w.robot.get()).or_default().push(w);
            for r in &w.group {
                commands.insert((r.get(), w.t_ns), ());
            }
        }
        for v in windows.values_mut() {
            v.sort_by_key(|w| w.until_seq);
        }
        Wanted { windows, commands, windows_at }
    }

    /// The window of `robot` an input of sequence number `seq` falls in.
    fn window(&self, robot: u32, seq: u64) -> Option<&'a Want> {
        let ws = self.windows.get(&robot)?;
        let w = ws.get(ws.partition_point(|w| w.until_seq < seq))?;
        (w.after_seq < seq).then_some(*w)
    }
}

/// Reads the messages behind `wants`.
pub fn read_chain(path: &Path, wants: &[Want]) -> Result<Chain, LogError> {
    let wanted = Wanted::new(wants);
    let mut chain = Chain::default();
    // The measurement whose correction may come next, and the wanted command whose network
    // event may come next, per robot id: the recorder writes each right after its cause.
    let mut correction_for: BTreeMap<u32, Vec<(u64, usize)>> = BTreeMap::new();
    let mut delivery_for: BTreeMap<u32, (u32, u64)> = BTreeMap::new();
    let mut reader = RecordingReader::open(path)?;
    while let Some(item) = reader.next() {
        let Item::Message { channel, header, data } = item? else { continue };
        if !matches!(
            channel.kind,
            Some(
                MessageKind::CentreInput
                    | MessageKind::UkfState
                    | MessageKind::VelocityCommand
                    | MessageKind::NetworkEvent
                    | MessageKind::MeasurementRequest
            )
        ) {
            continue;
        }
        match parse_message(path, channel, data)? {
            Message::CentreInput(i) => {
                correction_for.clear();
                let Some(m) = i.measurement else { continue };
                let robot = m.robot_id.get();
                // Folded since the previous decision, or requested for this update (periodic
                // control asks many updates ahead, so it may arrive earlier).
                let folded = wanted.window(robot, i.seq).map(|w| w.t_ns);
                let requested_for = chain
                    .requests
                    .get(&m.request_id)
                    .map(|r| r.request.for_update_at_ns)
                    .filter(|t| Some(*t) != folded && wanted.windows_at.contains_key(&(robot, *t)));
                for t in folded.into_iter().chain(requested_for) {
                    let list = chain.measurements.entry((robot, t)).or_default();
                    list.push(Handed { measurement: m.clone(), arrived_at_ns: i.at_ns, correction: None });
                    correction_for.entry(robot).or_default().push((t, list.len() - 1));
                }
            }
            Message::UkfState(u) => {
                let robot = u.robot_id.get();
                match u.phase {
                    UkfPhase::Predict if wanted.windows.contains_key(&robot) => {
                        if wanted.commands.contains_key(&(robot, u.stamp_ns)) {
                            chain.predictions.insert((robot, u.stamp_ns), u);
                        }
                    }
                    UkfPhase::Correct => {
                        for (t, i) in correction_for.remove(&robot).unwrap_or_default() {
                            let h = &mut chain.measurements.get_mut(&(robot, t)).expect("window listed")[i];
                            if h.measurement.acquired_at_ns == u.stamp_ns {
                                h.correction = Some(u.clone());
                            }
                        }
                    }
                    UkfPhase::Predict => {}
                }
            }
            Message::VelocityCommand(c) => {
                let key = (c.robot_id.get(), c.effective_at_ns);
                delivery_for.remove(&key.0);
                if wanted.commands.contains_key(&key) {
                    delivery_for.insert(key.0, key);
                    let logged = LoggedCommand { sent_at_ns: header.log_time, command: c, network: None };
                    chain.commands.insert(key, logged);
                }
            }
            Message::NetworkEvent(e) if e.kind == NetworkMessageKind::Command => {
                if let Some(key) = delivery_for.remove(&e.robot_id.get()) {
                    chain.commands.get_mut(&key).expect("command stored").network = Some(e);
                }
            }
            Message::MeasurementRequest(r) => {
                chain
                    .requests
                    .insert(r.request_id, LoggedRequest { sent_at_ns: header.log_time, request: r });
            }
            _ => {}
        }
    }
    Ok(chain)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decision(log_time_ns: u64) -> LoggedDecision {
        LoggedDecision {
            log_time_ns,
            decision: TriggerDecision {
                strategy: "centralized".into(),
                robot_ids: vec![RobotId::from_index(0)],
                t_ns: 0,
                next_t_ns: 0,
                reason: formlog_schemas::TriggerReason::Initial,
                next_reason: formlog_schemas::TriggerReason::Lyapunov,
                threshold: 0.0,
                lyapunov: 0.0,
                predicted_next_lyapunov: 0.0,
                measured: true,
            },
        }
    }

    #[test]
    fn a_decision_belongs_to_the_latest_tick_tau_c_before_it() {
        // Ticks (seq, at): two at 200 ns (a late tick runs after an on-time one).
        let d = Decisions { all: vec![], ticks: vec![(2, 100), (5, 200), (9, 200), (12, 300)], end_ns: 400 };
        assert_eq!(d.tick_seq(&decision(230), 30), 9);
        assert_eq!(d.tick_seq(&decision(110), 10), 2);
        assert_eq!(d.tick_seq(&decision(299), 0), 9);
        assert_eq!(d.tick_seq(&decision(50), 0), 0, "before any tick");
    }

    #[test]
    fn an_input_falls_in_the_window_after_the_previous_decision() {
        let want = |robot: usize, t_ns, after_seq, until_seq| Want {
            robot: RobotId::from_index(robot),
            t_ns,
            group: vec![RobotId::from_index(robot)],
            after_seq,
            until_seq,
        };
        let wants = [want(0, 10, 0, 5), want(0, 20, 5, 9), want(1, 30, 3, 7)];
        let w = Wanted::new(&wants);
        let at = |robot: u32, seq| w.window(robot, seq).map(|w| w.t_ns);
        assert_eq!(at(1, 1), Some(10));
        assert_eq!(at(1, 5), Some(10), "the tick's own seq closes the window");
        assert_eq!(at(1, 6), Some(20));
        assert_eq!(at(1, 10), None, "after the last decision");
        assert_eq!(at(2, 3), None, "at or before the previous decision");
        assert_eq!(at(2, 4), Some(30));
        assert_eq!(at(3, 4), None, "a robot not asked about");
    }
}
