//! The simulated devices: robots (unicycle (1) behind a first-order velocity servo), the
//! camera network (fields of view, noise, acquisition + processing delay) and the wireless
//! channel (bounded delay, optional loss). Every random draw is counter-based ([`crate::sim::noise`]).

use super::Empirical;
use crate::config::{CameraConfig, Config};
use crate::controller::control::{integrate_arc, ArcState};
use crate::sim::noise::{DrawKey, Noise, Stream};
use crate::time::secs;
use formlog_schemas::{NetworkMessageKind, Pose2D, ReferenceState, RobotId, TruePose};

/// The longest constant-velocity piece when a servo is simulated, ns.
const SERVO_STEP_NS: u64 = 1_000_000;

/// One simulated robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimRobot {
    /// True pose.
    pub pose: Pose2D,
    /// Actual linear velocity, m/s.
    pub v: f64,
    /// Actual angular velocity, rad/s.
    pub omega: f64,
    /// The command the servo tracks.
    pub cmd: (f64, f64),
}

impl SimRobot {
    /// Robot `index`'s true pose at `t_ns` as recorded on `/robot_{n}/truth`, with its
    /// distance error (2) against `reference` (the simulated world and the emulator's truth
    /// record it alike).
    pub fn true_pose(&self, index: usize, t_ns: u64, reference: ReferenceState) -> TruePose {
        TruePose {
            robot_id: RobotId::from_index(index),
            stamp_ns: t_ns,
            pose: self.pose,
            v: self.v,
            omega: self.omega,
            reference,
            distance_error: crate::controller::control::errors(self.pose, &reference).d,
        }
    }
}

/// The outcome of putting one message on the channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transmission {
    /// Unique id of the message.
    pub message_id: u64,
    /// Delivery instant, ns; `None` when lost.
    pub delivered_at_ns: Option<u64>,
}

/// A device's datagram that no simulated message is: an emulated device sends it to the
/// Centre on the same channel (uplink), with a draw of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceMessage {
    /// A robot's ack of a command.
    Ack,
    /// A hello or a pong, the session's own.
    Session,
}

/// The simulated robots, cameras and wireless channel of one run (the physics; [`super::world::SimWorld`] schedules it).
#[derive(Debug, Clone)]
pub struct Devices {
    robots: Vec<SimRobot>,
    t_ns: u64,
    servo_tau: f64,
    /// The robots' actuator gain: they track gain × the command.
    gain: f64,
    /// The servo's response over one full step (see [`ServoStep`]), computed once.
    full_step: ServoStep,
    cameras: Vec<CameraConfig>,
    noise: Noise,
    noise_xy: f64,
    noise_theta: f64,
    sensor_delay: (u64, u64),
    network_delay: (u64, u64),
    /// The loss of a message to the Centre, and of one from it.
    loss: (f64, f64),
    /// What a field recording showed, resampled instead of the distributions above.
    empirical: Option<std::sync::Arc<super::Empirical>>,
    next_message_id: u64,
}

/// The exact first-order response of the velocity servo over a piece of `h` seconds: the
/// velocity error decays by `decay`, and the mean velocity over the piece is the command
/// plus `mean_gain` times the error at its start.
#[derive(Debug, Clone, Copy)]
struct ServoStep {
    h: f64,
    decay: f64,
    mean_gain: f64,
}

impl ServoStep {
    fn new(h: f64, tau: f64) -> Self {
        let decay = libm::exp(-h / tau);
        ServoStep { h, decay, mean_gain: tau / h * (1.0 - decay) }
    }
}

fn uniform_ns(range: (u64, u64), u: f64) -> u64 {
    range.0 + libm::floor(u * (range.1 - range.0 + 1) as f64).min((range.1 - range.0) as f64) as u64
}

impl Devices {
    /// The world of a validated config: robots at their initial poses, at rest.
    pub fn new(cfg: &Config) -> Self {
        Devices {
            robots: cfg
                .robots
                .iter()
                .map(|r| SimRobot {
                    pose: Pose2D {
                        x: r.initial[0],
                        y: r.initial[1],
                        theta: crate::controller::angle::wrap(r.initial[2]),
                    },
                    v: 0.0,
                    omega: 0.0,
                    cmd: (0.0, 0.0),
                })
                .collect(),
            t_ns: 0,
            servo_tau: cfg.world.servo_tau,
            gain: cfg.world.gain.unwrap_or(1.0),
            full_step: ServoStep::new(secs(SERVO_STEP_NS), cfg.world.servo_tau),
            cameras: cfg.cameras.clone(),
            noise: Noise::new(cfg.run.seed),
            noise_xy: cfg.world.noise_xy,
            noise_theta: cfg.world.noise_theta,
            sensor_delay: (
                cfg.ns(cfg.world.sensor_delay_min),
                cfg.ns(cfg.world.sensor_delay_max.unwrap_or(cfg.delays.tau_s)),
            ),
            network_delay: (
                cfg.ns(cfg.world.network_delay_min),
                cfg.ns(cfg.world.network_delay_max.unwrap_or(cfg.delays.tau_t)),
            ),
            loss: (cfg.world.uplink_loss(), cfg.world.downlink_loss()),
            empirical: cfg.world.empirical.clone(),
            next_message_id: 1,
        }
    }

    /// The robots now.
    pub fn robots(&self) -> &[SimRobot] {
        &self.robots
    }

    /// Advances every robot to `t_ns` (never backwards).
    pub fn advance_to(&mut self, t_ns: u64) {
        if t_ns <= self.t_ns {
            return;
        }
        let tau = self.servo_tau;
        for r in &mut self.robots {
            if tau == 0.0 {
                r.v = r.cmd.0;
                r.omega = r.cmd.1;
                r.pose = integrate_arc(r.pose, r.v, r.omega, secs(t_ns - self.t_ns));
                continue;
            }
            let mut arc = ArcState::new(r.pose.x, r.pose.y, r.pose.theta);
            let mut t = self.t_ns;
            while t < t_ns {
                let step = (t_ns - t).min(SERVO_STEP_NS);
                let servo =
                    if step == SERVO_STEP_NS { self.full_step } else { ServoStep::new(secs(step), tau) };
                let ServoStep { h, decay, mean_gain } = servo;
                // The pose follows the mean velocity over the piece.
                let v_mean = r.cmd.0 + (r.v - r.cmd.0) * mean_gain;
                let w_mean = r.cmd.1 + (r.omega - r.cmd.1) * mean_gain;
                arc.step(v_mean, w_mean, h, crate::controller::angle::sin_cos(w_mean * h));
                r.v = r.cmd.0 + (r.v - r.cmd.0) * decay;
                r.omega = r.cmd.1 + (r.omega - r.cmd.1) * decay;
                t += step;
            }
            r.pose = Pose2D { x: arc.x, y: arc.y, theta: crate::controller::angle::wrap(arc.theta) };
        }
        self.t_ns = t_ns;
    }

    /// The robot (0-based) starts tracking a new command now (times the world's gain).
    pub fn apply_command(&mut self, index: usize, v: f64, omega: f64) {
        self.robots[index].cmd = (self.gain * v, self.gain * omega);
    }

    /// The camera (1-based id) that answers for a robot at this position: among those that
    /// see it, the one whose view centre is nearest (ties: lowest id). `None` if unseen.
    pub fn camera_for(&self, x: f64, y: f64) -> Option<u32> {
        let mut best: Option<(f64, u32)> = None;
        for (i, c) in self.cameras.iter().enumerate() {
            if !c.sees(x, y) {
                continue;
            }
            let dx = x - 0.5 * (c.x_min + c.x_max);
            let dy = y - 0.5 * (c.y_min + c.y_max);
            let d2 = dx * dx + dy * dy;
            if best.is_none_or(|(b, _)| d2 < b) {
                best = Some((d2, i as u32 + 1));
            }
        }
        best.map(|(_, id)| id)
    }

    /// A camera measures robot `index` now: (camera id, noisy pose, ready instant), or
    /// `None` when no camera sees it.
    pub fn measure(&self, index: usize) -> Option<(u32, Pose2D, u64)> {
        let truth = self.robots[index].pose;
        let camera = self.camera_for(truth.x, truth.y)?;
        let robot = RobotId::from_index(index).get();
        let key = DrawKey { stream: Stream::CameraNoise, robot, channel: camera, instant: self.t_ns };
        let (error, delay_ns) = self.camera_error(key);
        let pose = Pose2D {
            x: truth.x + error[0],
            y: truth.y + error[1],
            theta: crate::controller::angle::wrap(truth.theta + error[2]),
        };
        Some((camera, pose, self.t_ns + delay_ns))
    }

    /// A camera's pose error and its delay (acquisition to ready, ns) for the draw `key`:
    /// Gaussian and uniform, or resampled from a recording's.
    fn camera_error(&self, key: DrawKey) -> ([f64; 3], u64) {
        let Some(e) = self.empirical.as_deref() else {
            let (error, u) = self.gaussian(key);
            return (error, uniform_ns(self.sensor_delay, u));
        };
        // Each part resampled where the recording has samples of it, else the fitted draw.
        let [u_pose, u_delay] = self.noise.uniforms::<2>(key);
        let error = Empirical::pick(&e.pose_noise, u_pose).unwrap_or_else(|| self.gaussian(key).0);
        let delay = Empirical::pick(&e.sensor_delay_ns, u_delay)
            .unwrap_or_else(|| uniform_ns(self.sensor_delay, u_delay));
        (error, delay)
    }

    /// The fitted Gaussian camera error for `key`, and the draw's spare uniform.
    fn gaussian(&self, key: DrawKey) -> ([f64; 3], f64) {
        let [n0, n1, n2, u] = self.noise.normals3_and_uniform(key);
        ([self.noise_xy * n0, self.noise_xy * n1, self.noise_theta * n2], u)
    }

    /// Puts a message on the wireless channel at `sent_ns`. Its delay and loss are drawn for
    /// (kind, robot, `about_ns`): the update instant a request or command is for, or the
    /// acquisition instant of a measurement, so every message has its own draw and the
    /// same message in two strategies' runs has the same one. A measurement goes to the
    /// Centre (lost with `world.uplink_loss`), a request or a command from it
    /// (`world.downlink_loss`); both ways have the one delay.
    pub fn transmit(
        &mut self,
        kind: NetworkMessageKind,
        robot_id: RobotId,
        sent_ns: u64,
        about_ns: u64,
    ) -> Transmission {
        let (channel, uplink) = match kind {
            NetworkMessageKind::Request => (1, false),
            NetworkMessageKind::Measurement => (2, true),
            NetworkMessageKind::Command => (3, false),
        };
        self.draw(channel, uplink, robot_id, sent_ns, about_ns)
    }

    /// Puts an emulated device's own datagram (`what`) on the channel to the Centre, as
    /// [`Devices::transmit`] a measurement, with a draw of its own for (`what`, robot,
    /// `about_ns`).
    pub fn transmit_device(
        &mut self,
        what: DeviceMessage,
        robot_id: RobotId,
        sent_ns: u64,
        about_ns: u64,
    ) -> Transmission {
        let channel = match what {
            DeviceMessage::Ack => 4,
            DeviceMessage::Session => 5,
        };
        self.draw(channel, true, robot_id, sent_ns, about_ns)
    }

    fn draw(
        &mut self,
        channel: u32,
        uplink: bool,
        robot_id: RobotId,
        sent_ns: u64,
        about_ns: u64,
    ) -> Transmission {
        let message_id = self.next_message_id;
        self.next_message_id += 1;
        let key = DrawKey { stream: Stream::Network, robot: robot_id.get(), channel, instant: about_ns };
        let [u, u_loss] = self.noise.uniforms::<2>(key);
        let lost = u_loss < if uplink { self.loss.0 } else { self.loss.1 };
        let resampled = self.empirical.as_deref().and_then(|e| Empirical::pick(&e.network_delay_ns, u));
        let delay = resampled.unwrap_or_else(|| uniform_ns(self.network_delay, u));
        Transmission { message_id, delivered_at_ns: (!lost).then(|| sent_ns + delay) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;

    #[test]
    fn servo_reaches_63_percent_after_one_time_constant() {
        let mut c = config::load("paper-lab", &[]).unwrap();
        c.world.servo_tau = 0.1;
        let mut w = Devices::new(&c);
        w.apply_command(0, 0.5, 0.0);
        w.advance_to(100_000_000);
        let v = w.robots()[0].v;
        assert!((v - 0.5 * (1.0 - libm::exp(-1.0))).abs() < 1e-12, "{v}");
        // Distance: ∫ 0.5(1 − e^{−t/τ}) dt over [0, τ] = 0.5·τ·e^{−1}.
        let dx = w.robots()[0].pose.x - c.robots[0].initial[0];
        assert!((dx - 0.5 * 0.1 * libm::exp(-1.0)).abs() < 1e-9, "{dx}");
    }

    #[test]
    fn kinematic_robot_drives_the_commanded_arc() {
        let c = config::load("paper-sim", &[]).unwrap();
        let mut w = Devices::new(&c);
        w.apply_command(1, 0.2, 0.1);
        w.advance_to(3_000_000_000);
        let start = Pose2D { x: -1.84, y: 0.34, theta: 0.0 };
        assert_eq!(w.robots()[1].pose, integrate_arc(start, 0.2, 0.1, 3.0));
    }

    #[test]
    fn handover_picks_the_nearest_view_centre() {
        let c = config::load("paper-lab", &[]).unwrap();
        let w = Devices::new(&c);
        assert_eq!(w.camera_for(-3.0, -2.0), Some(1));
        assert_eq!(w.camera_for(-0.9, -2.0), Some(2), "overlap, nearer camera 2's centre");
        assert_eq!(w.camera_for(-1.3, -2.0), Some(1), "overlap, nearer camera 1's centre");
        assert_eq!(w.camera_for(1.0, 2.0), Some(4));
        assert_eq!(w.camera_for(10.0, 10.0), None);
    }

    #[test]
    fn delays_stay_within_bounds_and_loss_rate_matches() {
        let mut c = config::load("paper-lab", &["world.loss=0.2".into()]).unwrap();
        c.run.seed = 9;
        let mut w = Devices::new(&c);
        let mut lost = 0;
        for k in 0..5000u64 {
            let t = k * 10_000_000;
            match w.transmit(NetworkMessageKind::Command, RobotId::from_index(0), t, t).delivered_at_ns {
                Some(d) => assert!(d >= t + 2_000_000 && d <= t + 20_000_000),
                None => lost += 1,
            }
        }
        assert!((lost as f64 / 5000.0 - 0.2).abs() < 0.02, "{lost}");
    }

    #[test]
    fn each_direction_loses_at_its_own_rate_and_world_loss_is_both() {
        // Measurements go up, requests and commands come down; a rate within 2 points of
        // what was set, over 5000 draws each (a binomial σ under 0.6 points).
        let rates = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            let mut w = Devices::new(&config::load("paper-lab", &sets).unwrap());
            let mut share = |kind| {
                let lost = (0..5000u64)
                    .filter(|k| {
                        w.transmit(kind, RobotId::from_index(1), k * 7, k * 7).delivered_at_ns.is_none()
                    })
                    .count();
                lost as f64 / 5000.0
            };
            let up = share(NetworkMessageKind::Measurement);
            let (request, command) = (share(NetworkMessageKind::Request), share(NetworkMessageKind::Command));
            let mut w = Devices::new(&config::load("paper-lab", &sets).unwrap());
            let ack = (0..5000u64)
                .filter(|k| {
                    let tx = w.transmit_device(DeviceMessage::Ack, RobotId::from_index(1), *k, *k);
                    tx.delivered_at_ns.is_none()
                })
                .count() as f64
                / 5000.0;
            [up, ack, request, command]
        };
        let near = |got: [f64; 4], want: [f64; 4]| got.iter().zip(want).all(|(g, w)| (g - w).abs() < 0.02);
        let got = rates(&["world.uplink_loss=0.3", "world.downlink_loss=0.05"]);
        assert!(near(got, [0.3, 0.3, 0.05, 0.05]), "{got:?}");
        let got = rates(&["world.loss=0.2"]);
        assert!(near(got, [0.2; 4]), "{got:?}");
        let got = rates(&["world.loss=0.2", "world.downlink_loss=0"]);
        assert_eq!((got[2], got[3]), (0.0, 0.0), "{got:?}");
        assert!(near(got, [0.2, 0.2, 0.0, 0.0]), "{got:?}");
    }

    #[test]
    fn an_empirical_world_draws_only_its_samples_each_about_equally_often() {
        let mut c = config::load("paper-lab", &[]).unwrap();
        c.world.empirical = Some(std::sync::Arc::new(Empirical {
            sensor_delay_ns: vec![41_000_000, 43_000_000],
            network_delay_ns: vec![3_000_000, 7_000_000, 11_000_000],
            pose_noise: vec![[0.01, -0.02, 0.003]],
        }));
        let mut w = Devices::new(&c);
        let mut seen = std::collections::BTreeMap::new();
        for k in 0..3000u64 {
            let t = k * 10_000_000;
            let d = w.transmit(NetworkMessageKind::Measurement, RobotId::from_index(0), t, t).delivered_at_ns;
            *seen.entry(d.unwrap() - t).or_insert(0) += 1;
        }
        assert_eq!(seen.keys().copied().collect::<Vec<u64>>(), vec![3_000_000, 7_000_000, 11_000_000]);
        assert!(seen.values().all(|&n| (n as f64 / 3000.0 - 1.0 / 3.0).abs() < 0.03), "{seen:?}");
        // Robot 1 starts at the scenario's pose; its measurement is that pose plus the one error.
        let truth = w.robots()[0].pose;
        let (_, pose, ready) = w.measure(0).unwrap();
        assert_eq!((pose.x, pose.y), (truth.x + 0.01, truth.y - 0.02));
        assert!((pose.theta - (truth.theta + 0.003)).abs() < 1e-15);
        assert!(ready == 41_000_000 || ready == 43_000_000, "{ready}");
    }
}
