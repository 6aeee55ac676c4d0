//! Trigger policies: periodic, centralized STC (26) and decentralized STC (27), and the
//! self-triggered prediction of the next update instant.

use crate::controller::angle::wrap;
use crate::controller::control::{integrate_arc, lyapunov_and_rate};
use crate::controller::trajectory::Formation;
use crate::time::secs;
use formlog_schemas::{Pose2D, TriggerReason};
use std::fmt;
use std::str::FromStr;

/// When the Centre updates the robots' commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Strategy {
    /// Every Δ, all robots.
    Periodic,
    /// STC (26) on the formation's V (10) with threshold V0; all robots at once.
    Centralized,
    /// STC (27) per robot on V_n (9) with threshold V0/N; each robot on its own.
    Decentralized,
}

impl Strategy {
    /// All strategies, in the order of the paper's tables.
    pub const ALL: [Strategy; 3] = [Strategy::Periodic, Strategy::Centralized, Strategy::Decentralized];

    /// The name used on the command line and in logs.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Periodic => "periodic",
            Strategy::Centralized => "centralized",
            Strategy::Decentralized => "decentralized",
        }
    }

    /// The robot groups that trigger together (0-based robot indices).
    pub fn groups(self, robots: usize) -> Vec<Vec<usize>> {
        match self {
            Strategy::Decentralized => (0..robots).map(|i| vec![i]).collect(),
            _ => vec![(0..robots).collect()],
        }
    }

    /// The Lyapunov threshold of a group: V0 for (26), V0/N for (27).
    pub fn threshold(self, v0: f64, robots: usize) -> f64 {
        match self {
            Strategy::Decentralized => v0 / robots as f64,
            _ => v0,
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown strategy name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown strategy `{0}`; allowed are periodic, centralized, decentralized")]
pub struct UnknownStrategy(pub String);

impl FromStr for Strategy {
    type Err = UnknownStrategy;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL.into_iter().find(|st| st.name() == s).ok_or_else(|| UnknownStrategy(s.to_string()))
    }
}

/// Parameters of the self-triggered prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StcParams {
    /// K_v, for Θ_md inside V_n.
    pub kv: f64,
    /// Threshold on V (V0) or V_n (V0/N).
    pub threshold: f64,
    /// Grid Δ, ns.
    pub delta_ns: u64,
    /// t_min, ns.
    pub t_min_ns: u64,
    /// t_max, ns.
    pub t_max_ns: u64,
}

/// One robot of a group in the prediction: its index, estimated pose at t_k and the
/// command (v, ω) it will hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldRobot {
    /// 0-based robot index (for its reference).
    pub index: usize,
    /// Pose at t_k.
    pub pose: Pose2D,
    /// Linear velocity held, m/s.
    pub v: f64,
    /// Angular velocity held, rad/s.
    pub omega: f64,
}

/// The predicted next update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// t_{k+1}, ns.
    pub next_t_ns: u64,
    /// Why then: Lyapunov event or t_max.
    pub reason: TriggerReason,
    /// Predicted Lyapunov function of the group at t_{k+1}.
    pub lyapunov: f64,
}

/// Sum of V_n and of V̇_n over a group at `t_ns` with every robot holding its command.
fn group_lyapunov(formation: &Formation, robots: &[HeldRobot], t_k: u64, t_ns: u64, kv: f64) -> (f64, f64) {
    let dt = secs(t_ns - t_k);
    robots.iter().fold((0.0, 0.0), |(v, dv), r| {
        // No motion at t_k itself: the pose as integrate_arc would leave it, heading wrapped.
        let p = if t_ns == t_k {
            Pose2D { theta: wrap(r.pose.theta), ..r.pose }
        } else {
            integrate_arc(r.pose, r.v, r.omega, dt)
        };
        let (vn, dvn) = lyapunov_and_rate(p, &formation.reference(r.index, t_ns), kv, r.v, r.omega);
        (v + vn, dv + dvn)
    })
}

/// The group's Lyapunov function at `t_ns` when every robot holds its command from `t_k`.
pub fn lyapunov_held(formation: &Formation, robots: &[HeldRobot], t_k: u64, t_ns: u64, kv: f64) -> f64 {
    group_lyapunov(formation, robots, t_k, t_ns, kv).0
}

/// The group's Lyapunov function at `t_ns` from poses at `t_ns` (no motion).
pub fn lyapunov_now(formation: &Formation, robots: &[HeldRobot], t_ns: u64, kv: f64) -> f64 {
    group_lyapunov(formation, robots, t_ns, t_ns, kv).0
}

/// Self-triggered prediction (26)/(27): from the estimates at t_k, integrate the model
/// with the new commands held (ZOH) and the known reference, and return the first grid
/// instant where V̇ ≥ 0 and V ≥ threshold, clamped to [t_k + t_min, t_k + t_max].
pub fn predict_next(formation: &Formation, robots: &[HeldRobot], t_k: u64, p: &StcParams) -> Prediction {
    let mut t = t_k;
    loop {
        t += p.delta_ns;
        let (v, dv) = group_lyapunov(formation, robots, t_k, t, p.kv);
        if t - t_k >= p.t_max_ns {
            return Prediction { next_t_ns: t_k + p.t_max_ns, reason: TriggerReason::TMax, lyapunov: v };
        }
        if dv >= 0.0 && v >= p.threshold {
            let next = t.max(t_k + p.t_min_ns);
            let lyapunov = if next == t { v } else { lyapunov_held(formation, robots, t_k, next, p.kv) };
            return Prediction { next_t_ns: next, reason: TriggerReason::Lyapunov, lyapunov };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;
    use crate::controller::control::{control_law, Gains};
    use proptest::prelude::{prop_assert, prop_assert_eq, proptest, ProptestConfig};

    fn setup() -> (Formation, StcParams) {
        let c = config::load("paper-sim", &[]).unwrap();
        let f = Formation::new(&c.path, &c.robots);
        let p = StcParams {
            kv: 0.8,
            threshold: 1e-4,
            delta_ns: 10_000_000,
            t_min_ns: 10_000_000,
            t_max_ns: 5_000_000_000,
        };
        (f, p)
    }

    fn held(f: &Formation, index: usize, pose: Pose2D, t: u64) -> HeldRobot {
        let u = control_law(pose, &f.reference(index, t), Gains { kv: 0.8, kw: 0.05 });
        HeldRobot { index, pose, v: u.v, omega: u.omega }
    }

    #[test]
    fn names_round_trip_and_unknown_is_rejected() {
        for s in Strategy::ALL {
            assert_eq!(s.name().parse::<Strategy>().unwrap(), s);
        }
        let e = "fast".parse::<Strategy>().unwrap_err().to_string();
        assert_eq!(e, "unknown strategy `fast`; allowed are periodic, centralized, decentralized");
    }

    #[test]
    fn decentralized_threshold_is_v0_over_n() {
        assert_eq!(Strategy::Decentralized.threshold(3.0, 3), 1.0);
        assert_eq!(Strategy::Decentralized.threshold(1e-4, 2), 5e-5);
        assert_eq!(Strategy::Centralized.threshold(3.0, 3), 3.0);
        assert_eq!(Strategy::Decentralized.groups(3), vec![vec![0], vec![1], vec![2]]);
        assert_eq!(Strategy::Centralized.groups(3), vec![vec![0, 1, 2]]);
    }

    #[test]
    fn on_the_reference_below_threshold_holds_until_t_max() {
        // A robot exactly on a straight reference with the feed-forward command: V stays 0.
        let (f, p) = setup();
        let r = f.reference(0, 0);
        let pose = Pose2D { x: r.x, y: r.y, theta: r.theta };
        let pred = predict_next(&f, &[HeldRobot { index: 0, pose, v: r.v, omega: r.omega }], 0, &p);
        assert_eq!(pred.next_t_ns, p.t_max_ns);
        assert_eq!(pred.reason, TriggerReason::TMax);
    }

    #[test]
    fn event_is_where_v_rises_above_threshold() {
        // Stopped robot on the reference that drives away: V grows from 0; the event is
        // the first grid instant with V ≥ V0 (V̇ > 0 throughout). ½(0.2 t)² ≥ 1e-4 at
        // t ≥ 0.0707 s → 80 ms on the 10 ms grid.
        let (f, p) = setup();
        let r = f.reference(0, 0);
        let pose = Pose2D { x: r.x, y: r.y, theta: r.theta };
        let pred = predict_next(&f, &[HeldRobot { index: 0, pose, v: 0.0, omega: 0.0 }], 0, &p);
        assert_eq!(pred.next_t_ns, 80_000_000);
        assert_eq!(pred.reason, TriggerReason::Lyapunov);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_f0e1), ..ProptestConfig::default() })]
        #[test]
        fn next_instant_is_on_the_grid_and_within_bounds(
            dx in -2.0..2.0f64, dy in -2.0..2.0f64, th in -3.1..3.1f64, k in 0u64..6000, robots in 1usize..4,
            t_min_steps in 1u64..30,
        ) {
            let (f, mut p) = setup();
            p.t_min_ns = t_min_steps * p.delta_ns;
            let t_k = k * p.delta_ns;
            let group: Vec<HeldRobot> = (0..robots).map(|i| {
                let r = f.reference(i, t_k);
                held(&f, i, Pose2D { x: r.x + dx, y: r.y + dy * (i as f64 - 1.0), theta: th }, t_k)
            }).collect();
            let pred = predict_next(&f, &group, t_k, &p);
            prop_assert_eq!(pred.next_t_ns % p.delta_ns, 0);
            prop_assert!(pred.next_t_ns >= t_k + p.t_min_ns);
            prop_assert!(pred.next_t_ns <= t_k + p.t_max_ns);
        }
    }
}
