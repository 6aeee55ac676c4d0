//! One device engine: the emulator's world and the simulation's, given the same commands
//! and requests at the same instants over a lossless, zero-delay link, produce bit-identical
//! truth. The emulator is driven sans IO (datagrams handed to `Emulator::on_datagram` in
//! memory), the simulation through `World::send`; neither world is told about the other.

use formlog_core::config::{self, Config};
use formlog_core::controller::{Emitted, Output};
use formlog_core::field::encode;
use formlog_core::field::Emulator;
use formlog_core::field::WireClock;
use formlog_core::runtime::{Ctx, Horizon, Metered, Runtime, World};
use formlog_core::sim::SimWorld;
use formlog_core::{Sink, SinkError};
use formlog_schemas::wire::{Body, Envelope, CENTRE, WIRE_VERSION};
use formlog_schemas::{MeasurementRequest, Message, RobotId, TruePose, VelocityCommand};

const MS: u64 = 1_000_000;
/// The wire clocks' Unix time at t = 0 (synchronized devices: wire = UNIX + t).
const UNIX: u64 = 1_800_000_000_000_000_000;

/// Keeps the true poses it is given.
#[derive(Default)]
struct Truths(Vec<TruePose>);

impl Sink for Truths {
    fn record(&mut self, _: u64, _: u64, m: &Message) -> Result<(), SinkError> {
        if let Message::TruePose(p) = m {
            self.0.push(p.clone());
        }
        Ok(())
    }
}

/// field-loopback on a perfect link: no loss, no network delay, no faults.
fn lossless() -> Config {
    let sets = ["world.loss=0", "delays.tau_t=0", "world.network_delay_min=0"].map(String::from);
    config::load("field-loopback", &sets).unwrap()
}

/// What the Centre sends: at `t` ns, an output. One request at 0 (it starts the emulator's
/// truth, as a Centre's first request does), then every robot a command every 100 ms, each
/// applied 20 ms after it is sent.
fn script(cfg: &Config) -> Vec<(u64, Output)> {
    // The first update a request at start serves (τ_t = 0): t_0 = τ_s + τ_c + τ_r.
    let chain = [cfg.delays.tau_s, cfg.delays.tau_c, cfg.delays.tau_r].iter().map(|s| cfg.ns(*s)).sum();
    let request = MeasurementRequest {
        request_id: 1,
        robot_ids: (0..3).map(RobotId::from_index).collect(),
        acquire_at_ns: 0,
        for_update_at_ns: chain,
    };
    let mut out = vec![(0, Output::Request(request))];
    for k in 0..30u64 {
        // Every third on the Δ grid, the others between the servo's 1 ms pieces.
        let t = 100 * MS * k + if k % 3 == 0 { 0 } else { 5_300_000 };
        for robot in 0..3 {
            let command = VelocityCommand {
                robot_id: RobotId::from_index(robot),
                v: 0.05 + 0.01 * (k % 7) as f64 + 0.02 * robot as f64,
                omega: 0.3 * libm::sin((k as f64) * 0.7 + robot as f64),
                effective_at_ns: t + 120 * MS,
                apply_at_ns: t + 20 * MS,
                state: Default::default(),
                reference: Default::default(),
                hold: false,
                stop: false,
            };
            out.push((t, Output::Command(command)));
        }
    }
    out
}

fn simulated(cfg: &Config, script: &[(u64, Output)], end_ns: u64) -> Vec<TruePose> {
    let mut truths = Truths::default();
    let mut out = Metered::new(&mut truths);
    let mut rt = Runtime::simulated();
    let mut ctx = Ctx { rt: &mut rt, out: &mut out };
    let mut world = SimWorld::new(cfg);
    for (t, output) in script {
        while let formlog_core::runtime::Step::Arrival { .. } =
            world.advance(Horizon::Tick(*t), &mut ctx).unwrap()
        {}
        world.send(vec![Emitted { at_ns: *t, output: output.clone() }], &mut ctx).unwrap();
    }
    while let formlog_core::runtime::Step::Arrival { .. } =
        world.advance(Horizon::End(end_ns), &mut ctx).unwrap()
    {}
    drop(out);
    truths.0
}

/// Where a Centre sends `output` and as what: a request to every camera, a command to its
/// robot (device indices in `[field]` order: cameras first).
fn addressed(cfg: &Config, output: &Output) -> (Vec<usize>, Body) {
    let cameras = cfg.field.as_ref().unwrap().cameras.len();
    match output {
        Output::Request(r) => (
            (0..cameras).collect(),
            Body::Request {
                request_id: r.request_id,
                robot_ids: r.robot_ids.clone(),
                acquire_at_ns: UNIX + r.acquire_at_ns,
                for_update_at_ns: UNIX + r.for_update_at_ns,
            },
        ),
        Output::Command(c) => (
            vec![cameras + c.robot_id.index()],
            Body::Command {
                v: c.v,
                omega: c.omega,
                apply_at_ns: UNIX + c.apply_at_ns,
                effective_at_ns: UNIX + c.effective_at_ns,
                stop: false,
            },
        ),
        Output::Telemetry(_) => unreachable!("the script sends requests and commands"),
    }
}

/// The Centre's datagrams sent at `t` to `targets`, each with the next sequence number.
fn datagrams(t: u64, targets: Vec<usize>, body: &Body, seq: &mut u64) -> Vec<(usize, Vec<u8>)> {
    let mut out = Vec::new();
    for i in targets {
        *seq += 1;
        let envelope = Envelope {
            v: WIRE_VERSION,
            sender: CENTRE.into(),
            session: 7,
            seq: *seq,
            sent_at_ns: UNIX + t,
            body: body.clone(),
        };
        out.push((i, encode(&envelope, None)));
    }
    out
}

fn emulated(cfg: &Config, script: &[(u64, Output)], end_ns: u64) -> Vec<TruePose> {
    let centre = cfg.field.as_ref().unwrap().centre_addr();
    let mut emulator = Emulator::new(cfg, WireClock::new(UNIX, 0.0, 0.0), 100, None).unwrap();
    let mut truths = Truths::default();
    let mut seq = 0;
    // The Centre's welcome of every device opens its session.
    let everyone = (0..cfg.field.as_ref().unwrap().devices().len()).collect();
    for (device, bytes) in datagrams(0, everyone, &Body::Hello {}, &mut seq) {
        emulator.on_datagram(0, device, centre, &bytes);
    }
    for (t, output) in script {
        emulator.poll(*t, &mut truths).unwrap();
        let (targets, body) = addressed(cfg, output);
        for (device, bytes) in datagrams(*t, targets, &body, &mut seq) {
            emulator.on_datagram(*t, device, centre, &bytes);
        }
        let refused = emulator.stats().rejected_total();
        assert_eq!(refused, 0, "every datagram of the script is valid: {:?}", emulator.stats().rejected);
    }
    // Everything due before the end (the simulation's horizon is exclusive).
    emulator.poll(end_ns - 1, &mut truths).unwrap();
    truths.0
}

#[test]
fn the_emulators_world_and_the_simulations_give_bit_identical_truth() {
    let cfg = lossless();
    let script = script(&cfg);
    // 0.3 s after the last command: its robot's watchdog (0.5 s) has not fired yet.
    let end_ns = 3_200 * MS;
    let sim = simulated(&cfg, &script, end_ns);
    let emu = emulated(&cfg, &script, end_ns);
    assert_eq!(sim.len(), 320 * 3, "a sample of each robot every 10 ms over 3.2 s");
    assert_eq!(emu.len(), sim.len(), "the same samples");
    for (s, e) in sim.iter().zip(&emu) {
        let bits = |p: &TruePose| {
            (
                p.stamp_ns,
                p.pose.x.to_bits(),
                p.pose.y.to_bits(),
                p.pose.theta.to_bits(),
                p.v.to_bits(),
                p.omega.to_bits(),
            )
        };
        assert_eq!(bits(s), bits(e), "robot {} at {} ns", s.robot_id.get(), s.stamp_ns);
        assert_eq!(s, e);
    }
    // The robots did move: the comparison is not of two robots at rest.
    let last = &sim[sim.len() - 1];
    assert!(last.v > 0.04, "{last:?}");
}
