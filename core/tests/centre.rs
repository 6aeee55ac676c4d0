//! The Centre driven directly, without any engine or world: the driver contract
//! (docs/RULES.md §1, §3). paper-lab's delays: τ_s = 70 ms, τ_t = 20 ms, τ_c = 10 ms,
//! τ_r = 100 ms, so a measurement is acquired 220 ms before its update, the Centre decides
//! 130 ms before it, and a run started at t = 0 has its first update at t_0 = 240 ms
//! (decided at 110 ms, leaving at 120 ms).

use formlog_core::analysis::MetricsAccumulator;
use formlog_core::config;
use formlog_core::controller::{Centre, Emitted, Output, Telemetry};
use formlog_core::Strategy;
use formlog_schemas::{
    CameraMeasurement, InputKind, MeasurementRequest, Pose2D, RobotId, TriggerDecision, TriggerReason,
};

const MS: u64 = 1_000_000;

fn centre(strategy: Strategy) -> Centre {
    Centre::new(&config::load("paper-lab", &[]).unwrap(), strategy)
}

fn requests(out: &[Emitted]) -> Vec<MeasurementRequest> {
    out.iter()
        .filter_map(|e| match &e.output {
            Output::Request(r) => Some(r.clone()),
            _ => None,
        })
        .collect()
}

fn decisions(out: &[Emitted]) -> Vec<(u64, TriggerDecision)> {
    out.iter()
        .filter_map(|e| match &e.output {
            Output::Telemetry(Telemetry::Decision(d)) => Some((e.at_ns, d.clone())),
            _ => None,
        })
        .collect()
}

fn rejections(out: &[Emitted]) -> Vec<(InputKind, String)> {
    out.iter()
        .filter_map(|e| match &e.output {
            Output::Telemetry(Telemetry::Rejected(r)) => Some((r.kind, r.reason.clone())),
            _ => None,
        })
        .collect()
}

/// The measurement of `robot` (0-based) that answers `request`, near its initial pose.
fn answer(request: &MeasurementRequest, robot: usize) -> CameraMeasurement {
    let initial = [(-2.84, -0.06), (-1.84, 0.34), (-1.84, -0.46)][robot];
    CameraMeasurement {
        camera_id: 1,
        robot_id: RobotId::from_index(robot),
        request_id: request.request_id,
        acquired_at_ns: request.acquire_at_ns,
        pose: Pose2D { x: initial.0, y: initial.1, theta: 0.0 },
    }
}

#[test]
fn the_first_update_is_240_ms_after_start_and_decided_130_ms_before_it() {
    let mut c = centre(Strategy::Centralized);
    let start = c.start(0);
    let req = requests(&start);
    assert_eq!(req.len(), 1, "one request for all three robots");
    assert_eq!((req[0].for_update_at_ns, req[0].acquire_at_ns), (240 * MS, 20 * MS));
    assert_eq!(c.next_tick_ns(), Some(110 * MS));
    assert!(c.on_tick(100 * MS).is_empty(), "nothing is due before 110 ms");
}

#[test]
fn a_measurement_that_arrives_after_its_decision_gives_measured_false() {
    for late_robot in [None, Some(2)] {
        let mut c = centre(Strategy::Centralized);
        let req = requests(&c.start(0)).remove(0);
        for robot in 0..3 {
            if Some(robot) != late_robot {
                c.on_measurement(50 * MS, &answer(&req, robot));
            }
        }
        let out = c.on_tick(110 * MS);
        let d = decisions(&out);
        assert_eq!(d.len(), 1);
        assert_eq!((d[0].0, d[0].1.t_ns), (120 * MS, 240 * MS), "leaves τ_c after the tick, for t_0");
        assert_eq!(d[0].1.measured, late_robot.is_none(), "late robot {late_robot:?}");
        if let Some(robot) = late_robot {
            // Arriving after the decision, it still corrects the UKF (for later updates),
            // but it cannot make the decision it was for measured.
            let late = c.on_measurement(120 * MS, &answer(&req, robot));
            assert!(matches!(late[..], [Emitted { output: Output::Telemetry(Telemetry::Ukf(_)), .. }]));
        }
    }
}

#[test]
fn a_late_tick_catches_up_every_due_decision_in_order() {
    // Periodic: updates every Δ = 10 ms from 240 ms, decided 130 ms ahead. A tick 55 ms
    // after the first due one (at 165 ms) owes the decisions due at 110, 120, …, 160 ms.
    let mut c = centre(Strategy::Periodic);
    c.start(0);
    assert_eq!(c.lateness_ns(165 * MS), 55 * MS);
    let out = c.on_tick(165 * MS);
    let d = decisions(&out);
    let instants: Vec<u64> = d.iter().map(|(_, d)| d.t_ns / MS).collect();
    assert_eq!(instants, [240, 250, 260, 270, 280, 290], "every due decision, in order, on the grid");
    assert!(d.iter().all(|(at, _)| *at == 175 * MS), "all leave τ_c after the late tick");
    assert_eq!(c.next_tick_ns(), Some(170 * MS), "the next one is due on its own instant");
    assert_eq!(c.lateness_ns(170 * MS), 0);

    // Centralized STC: a tick 10 s late catches up a chain of predicted instants, each
    // decision starting where the previous one said the next would be. (Measured at t_0;
    // the unmeasured update after it brings the next forward to the first instant a request
    // sent now can serve, which ends the chain.)
    let mut c = centre(Strategy::Centralized);
    let req = requests(&c.start(0)).remove(0);
    for robot in 0..3 {
        c.on_measurement(100 * MS, &answer(&req, robot));
    }
    let now = 10_110 * MS;
    let d = decisions(&c.on_tick(now));
    assert!(d.len() >= 2, "{} decisions", d.len());
    assert_eq!(d[0].1.t_ns, 240 * MS);
    for w in d.windows(2) {
        assert_eq!(w[1].1.t_ns, w[0].1.next_t_ns, "no decision skipped");
    }
    assert!(d.iter().all(|(_, x)| x.t_ns - 130 * MS <= now), "only decisions due by then");
    assert!(d.last().unwrap().1.next_t_ns - 130 * MS > now, "and all of them");
}

#[test]
fn start_twice_and_a_tick_before_start_are_refused() {
    let mut c = centre(Strategy::Centralized);
    let before = c.on_tick(110 * MS);
    assert_eq!(rejections(&before), [(InputKind::Tick, "tick before start".to_string())]);
    assert_eq!(requests(&c.start(0)).len(), 1);
    let again = c.start(30 * MS);
    assert_eq!(rejections(&again).len(), 1);
    assert_eq!(rejections(&again)[0].0, InputKind::Start);
    assert!(requests(&again).is_empty(), "a second start requests nothing");
    assert_eq!(c.next_tick_ns(), Some(110 * MS), "the schedule of the first start stands");
}

#[test]
fn decentralized_groups_due_at_the_same_instant_decide_in_robot_order() {
    let mut c = centre(Strategy::Decentralized);
    let start = c.start(0);
    assert_eq!(requests(&start).len(), 3, "one request per robot");
    let d = decisions(&c.on_tick(110 * MS));
    let robots: Vec<Vec<u32>> =
        d.iter().map(|(_, d)| d.robot_ids.iter().map(|r| r.get()).collect()).collect();
    assert_eq!(robots, [vec![1], vec![2], vec![3]]);
    assert!(d.iter().all(|(_, d)| d.t_ns == 240 * MS && !d.measured), "no measurement arrived");
}

#[test]
fn a_measurement_of_an_unknown_robot_is_rejected_and_counted() {
    let mut c = centre(Strategy::Centralized);
    let req = requests(&c.start(0)).remove(0);
    let mut stranger = answer(&req, 0);
    stranger.robot_id = RobotId::try_from(7).unwrap();
    let out = c.on_measurement(40 * MS, &stranger);
    let rejected = rejections(&out);
    assert_eq!(rejected.len(), 1);
    assert_eq!(rejected[0].0, InputKind::Measurement);
    assert!(rejected[0].1.contains("robot 7") && rejected[0].1.contains("1–3"), "{}", rejected[0].1);
    let mut metrics = MetricsAccumulator::new();
    for e in out {
        metrics.add(&e.output.into_message());
    }
    assert_eq!(metrics.finish().rejected_inputs, 1);
}

#[test]
fn a_centre_started_later_keeps_its_schedule_relative_to_its_start() {
    let mut c = centre(Strategy::Centralized);
    let req = requests(&c.start(5_000 * MS)).remove(0);
    assert_eq!((req.for_update_at_ns, req.acquire_at_ns), (5_240 * MS, 5_020 * MS));
    assert_eq!(c.next_tick_ns(), Some(5_110 * MS));
    // The run lasts its duration (65 s) from its first update: no decision at or after
    // 5.24 s + 65 s.
    assert_eq!(c.end_ns(), Some(70_240 * MS));
    let d = decisions(&c.on_tick(80_000 * MS));
    let last = &d.last().unwrap().1;
    assert!(last.t_ns < 70_240 * MS && last.next_t_ns >= 70_240 * MS, "{last:?}");
    assert_eq!(c.next_tick_ns(), None, "every decision of the run is made");
}

#[test]
fn an_update_without_a_measurement_asks_again_and_comes_back_when_one_can_arrive() {
    // Centralized, the first request lost: the decision at t_0 = 240 ms (made at 110 ms,
    // leaving at 120 ms) holds every robot still and asks again. The new request reaches
    // the cameras at 140 ms; acquired then, its measurement serves the update at
    // 140 + 220 = 360 ms, which the next update is brought forward to.
    let mut c = centre(Strategy::Centralized);
    c.start(0);
    let out = c.on_tick(110 * MS);
    let d = decisions(&out);
    assert_eq!(d.len(), 1);
    let (at, first) = &d[0];
    assert_eq!((*at, first.t_ns, first.measured), (120 * MS, 240 * MS, false));
    assert_eq!((first.next_t_ns, first.next_reason), (360 * MS, TriggerReason::Remeasure));
    let again = requests(&out);
    assert_eq!(again.len(), 1, "one new request");
    assert_eq!((again[0].acquire_at_ns, again[0].for_update_at_ns), (140 * MS, 360 * MS));
    let holds: Vec<bool> = out
        .iter()
        .filter_map(|e| match &e.output {
            Output::Command(cmd) => Some(cmd.hold && cmd.v == 0.0 && cmd.omega == 0.0),
            _ => None,
        })
        .collect();
    assert_eq!(holds, [true, true, true], "never measured: held still, and marked so");
    // Answered this time: the update at 360 ms is measured and a control update.
    for robot in 0..3 {
        c.on_measurement(300 * MS, &answer(&again[0], robot));
    }
    let out = c.on_tick(230 * MS);
    let d = decisions(&out);
    assert_eq!((d[0].1.t_ns, d[0].1.measured, d[0].1.reason), (360 * MS, true, TriggerReason::Remeasure));
    assert!(out.iter().all(|e| !matches!(&e.output, Output::Command(cmd) if cmd.hold)));
}
