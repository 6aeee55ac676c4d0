//! The contract live capture relies on: whatever order and timing the world hands the
//! Centre its inputs in — measurements late, lost or reordered, ticks that wake up late —
//! a recording of the run re-executes identically (docs/RULES.md §1, §5).
//!
//! A scripted [`World`] stands in for a real one: it answers requests after seeded random
//! delays (some after their decision, some never), swaps arrivals that are close in time,
//! and wakes the Centre's ticks up to 30 ms late.

use formlog_core::config::{self, Config};
use formlog_core::controller::{Centre, Emitted, Output};
use formlog_core::recording::RunInfo;
use formlog_core::recording::{reexecute, source};
use formlog_core::recording::{RunEnd, Session, SessionOptions, Threading};
use formlog_core::runtime::{drive, Ctx, Horizon, Metered, Runtime, Step, World};
use formlog_core::Strategy;
use formlog_core::{NullSink, SinkError};
use formlog_schemas::{CameraMeasurement, Message, Pose2D};
use proptest::prelude::*;

const MS: u64 = 1_000_000;

/// splitmix64: a seeded stream of draws for the script.
struct Draws(u64);

impl Draws {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

struct ScriptedWorld {
    draws: Draws,
    loss_percent: u64,
    now: u64,
    /// Measurements on their way, by arrival time.
    in_flight: Vec<(u64, CameraMeasurement)>,
    late_ticks: u64,
}

impl World for ScriptedWorld {
    fn advance(&mut self, horizon: Horizon, ctx: &mut Ctx<'_, '_>) -> Result<Step, SinkError> {
        self.in_flight.sort_by_key(|(at, m)| (*at, m.request_id, m.robot_id));
        // Arrivals within 2 ms of each other may come in either order.
        if self.in_flight.len() >= 2
            && self.in_flight[1].0 - self.in_flight[0].0 <= 2 * MS
            && self.draws.below(2) == 0
        {
            self.in_flight.swap(0, 1);
        }
        let due = match horizon {
            Horizon::Tick(t) => self.in_flight.first().is_some_and(|(at, _)| *at <= t),
            Horizon::End(t) => self.in_flight.first().is_some_and(|(at, _)| *at < t),
        };
        if due {
            let (at, m) = self.in_flight.remove(0);
            self.now = self.now.max(at);
            ctx.record(self.now, at, &Message::CameraMeasurement(m.clone()))?;
            return Ok(Step::Arrival { at_ns: self.now, measurement: m });
        }
        let late = match horizon {
            Horizon::Tick(_) => self.draws.below(4) * 10 * MS,
            Horizon::End(_) => 0,
        };
        self.late_ticks += u64::from(late > 0);
        self.now = self.now.max(horizon.at_ns() + late);
        Ok(Step::Reached { at_ns: self.now })
    }

    fn send(&mut self, outputs: Vec<Emitted>, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
        for Emitted { at_ns, output } in outputs {
            if let Output::Request(r) = &output {
                for &robot in &r.robot_ids {
                    if self.draws.below(100) < self.loss_percent {
                        continue;
                    }
                    let i = robot.index() as f64;
                    let pose =
                        Pose2D { x: -2.0 + 0.5 * i, y: 0.1 * i, theta: 0.01 * self.draws.below(100) as f64 };
                    let m = CameraMeasurement {
                        camera_id: 1 + robot.index() as u32,
                        robot_id: robot,
                        request_id: r.request_id,
                        acquired_at_ns: r.acquire_at_ns,
                        pose,
                    };
                    // Up to 250 ms after acquisition: most in time, some after their update.
                    let arrival = r.acquire_at_ns.max(at_ns) + self.draws.below(250) * MS;
                    self.in_flight.push((arrival, m));
                }
            }
            ctx.output_left(at_ns, output)?;
        }
        Ok(())
    }
}

fn scenario(strategy: Strategy) -> Config {
    // Periodic makes a decision every 10 ms: a shorter run keeps the test quick.
    let duration = if strategy == Strategy::Periodic { "run.duration=1.5" } else { "run.duration=8" };
    config::load("paper-lab", &[duration.into()]).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 24,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0008),
        ..ProptestConfig::default()
    })]

    #[test]
    fn any_schedule_of_inputs_reexecutes_identically(seed in any::<u64>(), strategy in 0usize..3, loss_percent in 0u64..30) {
        let strategy = Strategy::ALL[strategy];
        let cfg = scenario(strategy);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let info = RunInfo::simulation(&cfg, strategy);
        let mut session = Session::start(&path, file, &cfg, &info, SessionOptions::new(Threading::Direct)).unwrap();
        let mut world = ScriptedWorld { draws: Draws(seed), loss_percent, now: 0, in_flight: Vec::new(), late_ticks: 0 };
        let mut centre = Centre::new(&cfg, strategy);
        let outcome =
            drive(&mut centre, &mut world, 0, &mut Runtime::simulated(), session.sink()).unwrap();
        session.finish(RunEnd::of(&outcome)).unwrap();
        prop_assert!(world.late_ticks > 0, "the script woke no tick late");

        let report = reexecute(&source(&path).unwrap(), &mut Metered::new(NullSink)).unwrap();
        prop_assert!(report.identical(), "{:?}", report.first_divergence);
        prop_assert_eq!(report.inputs.values().sum::<u64>(), outcome.inputs);
        prop_assert_eq!(&report.metrics.formation, &outcome.metrics.formation);
        // Late ticks and late measurements really happened: some updates ran unmeasured.
        prop_assert!(outcome.metrics.unmeasured_updates > 0);
    }
}
