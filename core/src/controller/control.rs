//! The control system of one robot: kinematics (1), errors (2)–(4), the Lyapunov-based
//! control law (5)–(8) and the Lyapunov functions (9)–(10).

use crate::controller::angle::{sin_cos, wrap};
use formlog_schemas::{Pose2D, ReferenceState};

/// Below this |v_md| (m/s) the desired heading Θ_md is undefined; its rate is taken as 0.
pub const V_MD_EPS: f64 = 1e-9;

/// Control gains of (5)–(6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// K_v, 1/s: how fast the distance error is closed (paper: 0.8).
    pub kv: f64,
    /// K_ω, s/m²·(rad/s) scale: weight of the heading error in ω (paper: 0.05).
    pub kw: f64,
}

/// Integrates the unicycle (1) exactly over `dt` seconds with (v, ω) held: an arc.
pub fn integrate_arc(p: Pose2D, v: f64, omega: f64, dt: f64) -> Pose2D {
    let (s0, c0) = sin_cos(p.theta);
    let theta1 = p.theta + omega * dt;
    if (omega * dt).abs() < 1e-12 {
        // Straight line; the arc formula would divide by ~0.
        return Pose2D { x: p.x + v * dt * c0, y: p.y + v * dt * s0, theta: wrap(theta1) };
    }
    let (s1, c1) = sin_cos(theta1);
    let r = v / omega;
    Pose2D { x: p.x + r * (s1 - s0), y: p.y - r * (c1 - c0), theta: wrap(theta1) }
}

/// A pose with the sine and cosine of its heading, for chaining arcs without
/// recomputing them (the simulated servo drives each robot along many short arcs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArcState {
    /// X, metres.
    pub x: f64,
    /// Y, metres.
    pub y: f64,
    /// Heading, radians (not wrapped while chaining).
    pub theta: f64,
    /// sin θ.
    pub sin: f64,
    /// cos θ.
    pub cos: f64,
}

impl ArcState {
    /// From a pose.
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        let (sin, cos) = sin_cos(theta);
        ArcState { x, y, theta, sin, cos }
    }

    /// The same exact arc as [`integrate_arc`], reusing the heading's sine and cosine.
    /// `turn` is (sin, cos) of ω·dt, shared by every state that drives the same command.
    pub fn step(&mut self, v: f64, omega: f64, dt: f64, turn: (f64, f64)) {
        if (omega * dt).abs() < 1e-12 {
            self.x += v * dt * self.cos;
            self.y += v * dt * self.sin;
            self.theta += omega * dt;
            return;
        }
        // sin/cos(θ + ω·dt) by the angle-addition formulas.
        let (sd, cd) = turn;
        let s1 = self.sin * cd + self.cos * sd;
        let c1 = self.cos * cd - self.sin * sd;
        let r = v / omega;
        self.x += r * (s1 - self.sin);
        self.y -= r * (c1 - self.cos);
        self.theta += omega * dt;
        self.sin = s1;
        self.cos = c1;
    }
}

/// The rigid motion of a robot that drives a chain of constant-command arcs, in the frame
/// of its pose at the start: where it ends (dx forward, dy to the left) and how far it
/// turned. The motion does not depend on the start pose, so the UKF composes the chain of
/// scheduled commands once and moves every sigma point by it ([`Motion::apply`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Forward displacement, metres.
    pub dx: f64,
    /// Leftward displacement, metres.
    pub dy: f64,
    /// Turn, radians (not wrapped).
    pub dtheta: f64,
    /// sin of the turn.
    sin: f64,
    /// cos of the turn.
    cos: f64,
}

impl Motion {
    /// No motion.
    pub const NONE: Motion = Motion { dx: 0.0, dy: 0.0, dtheta: 0.0, sin: 0.0, cos: 1.0 };

    /// The motion of one arc of (v, ω) held for `dt` seconds. `turn` must be (sin, cos) of
    /// ω·dt: the caller computes it, because the UKF keeps it per command and piece length.
    pub fn arc(v: f64, omega: f64, dt: f64, turn: (f64, f64)) -> Motion {
        let (sin, cos) = turn;
        // (r·sin φ, r·(1 − cos φ)) with r = v/ω, 1 − cos φ written as sin²φ/(1 + cos φ)
        // where that avoids cancellation.
        let (dx, dy) = if (omega * dt).abs() < 1e-12 {
            (v * dt, 0.0)
        } else {
            let r = v / omega;
            let versine = if cos > 0.0 { sin * sin / (1.0 + cos) } else { 1.0 - cos };
            (r * sin, r * versine)
        };
        Motion { dx, dy, dtheta: omega * dt, sin, cos }
    }

    /// Appends a motion that starts where this one ends.
    pub fn then(&mut self, next: &Motion) {
        // The next motion starts at (dx, dy), heading the turn so far.
        (self.dx, self.dy) = next.apply(self.dx, self.dy, self.sin, self.cos);
        let sin = self.sin * next.cos + self.cos * next.sin;
        self.cos = self.cos * next.cos - self.sin * next.sin;
        self.sin = sin;
        self.dtheta += next.dtheta;
    }

    /// Where a robot at (x, y) with heading sine and cosine (s, c) ends: its (x, y).
    pub fn apply(&self, x: f64, y: f64, s: f64, c: f64) -> (f64, f64) {
        (x + c * self.dx - s * self.dy, y + s * self.dx + c * self.dy)
    }
}

/// The error variables of (2)–(4): distance d, angle α to the target point, heading error e_Θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Errors {
    /// d (2), metres.
    pub d: f64,
    /// α (3), radians, wrapped.
    pub alpha: f64,
    /// e_Θ = Θ_r − Θ, radians, wrapped.
    pub e_theta: f64,
}

/// Errors (2)–(4) of a robot pose with respect to its reference.
pub fn errors(p: Pose2D, r: &ReferenceState) -> Errors {
    let dx = r.x - p.x;
    let dy = r.y - p.y;
    Errors {
        d: libm::hypot(dx, dy),
        alpha: wrap(libm::atan2(dy, dx) - p.theta),
        e_theta: wrap(r.theta - p.theta),
    }
}

/// The desired velocity v_des = v_r·(cos Θ_r, sin Θ_r) + K_v·(p_r − p) whose heading is Θ_md (7)
/// and whose norm is v_md (8), and its time derivative when the robot moves with linear
/// velocity `v` along its heading (v_r, ω_r held, Assumption 1).
struct DesiredVelocity {
    vx: f64,
    vy: f64,
    dvx: f64,
    dvy: f64,
}

/// sin and cos of the reference's heading and of the robot's, computed once for all the
/// terms that need them.
#[derive(Debug, Clone, Copy)]
struct Headings {
    sr: f64,
    cr: f64,
    s: f64,
    c: f64,
}

impl Headings {
    fn of(p: Pose2D, r: &ReferenceState) -> Self {
        let (sr, cr) = sin_cos(r.theta);
        let (s, c) = sin_cos(p.theta);
        Headings { sr, cr, s, c }
    }
}

fn desired_velocity(p: Pose2D, r: &ReferenceState, h: Headings, kv: f64, v: f64) -> DesiredVelocity {
    let Headings { sr, cr, s, c } = h;
    DesiredVelocity {
        vx: r.v * cr + kv * (r.x - p.x),
        vy: r.v * sr + kv * (r.y - p.y),
        dvx: -r.v * r.omega * sr + kv * (r.v * cr - v * c),
        dvy: r.v * r.omega * cr + kv * (r.v * sr - v * s),
    }
}

/// Θ_md (7), v_md (8) and Θ̇_md for a robot moving with linear velocity `v`.
fn heading_terms(p: Pose2D, r: &ReferenceState, h: Headings, kv: f64, v: f64) -> (f64, f64, f64) {
    let dv = desired_velocity(p, r, h, kv, v);
    let v_md2 = dv.vx * dv.vx + dv.vy * dv.vy;
    let v_md = libm::sqrt(v_md2);
    if v_md < V_MD_EPS {
        // Guard: with no desired velocity the desired heading is the robot's own.
        return (p.theta, v_md, 0.0);
    }
    let theta_md = libm::atan2(dv.vy, dv.vx);
    let theta_md_dot = (dv.vx * dv.dvy - dv.vy * dv.dvx) / v_md2;
    (theta_md, v_md, theta_md_dot)
}

/// Everything the control law (5)–(8) computes for one robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawOutput {
    /// Linear velocity command v (5), m/s.
    pub v: f64,
    /// Angular velocity command ω (6), rad/s.
    pub omega: f64,
    /// Modified desired heading Θ_md (7), radians.
    pub theta_md: f64,
    /// v_md (8), m/s.
    pub v_md: f64,
    /// Θ̇_md, rad/s.
    pub theta_md_dot: f64,
}

/// The control law (5)–(8), with Θ̇_md in closed form (docs/MODEL.md, "Control law").
pub fn control_law(p: Pose2D, r: &ReferenceState, g: Gains) -> LawOutput {
    let e = errors(p, r);
    let (sa, ca) = sin_cos(e.alpha);
    let (se, ce) = sin_cos(e.e_theta);
    let v = g.kv * e.d * ca + r.v * ce; // (5)
    let (theta_md, v_md, theta_md_dot) = heading_terms(p, r, Headings::of(p, r), g.kv, v);
    let omega = theta_md_dot + v_md * (g.kw * (g.kv * e.d * sa + r.v * se) + e.d * sa); // (6)
    LawOutput { v, omega, theta_md, v_md, theta_md_dot }
}

/// The robot's Lyapunov function V_n (9) = ½d² + 1 − cos(Θ_md − Θ). Dimensionless (m² + 1).
pub fn lyapunov(p: Pose2D, r: &ReferenceState, kv: f64) -> f64 {
    // Θ_md does not depend on the robot's velocity; any v gives the same heading.
    let (theta_md, _, _) = heading_terms(p, r, Headings::of(p, r), kv, 0.0);
    let d2 = (r.x - p.x) * (r.x - p.x) + (r.y - p.y) * (r.y - p.y);
    0.5 * d2 + 1.0 - libm::cos(theta_md - p.theta)
}

/// V_n (9) and its time derivative V̇_n when the robot moves with (v, ω) held (ZOH) and
/// the reference moves with its own (v_r, ω_r).
pub fn lyapunov_and_rate(p: Pose2D, r: &ReferenceState, kv: f64, v: f64, omega: f64) -> (f64, f64) {
    let h = Headings::of(p, r);
    let (theta_md, _, theta_md_dot) = heading_terms(p, r, h, kv, v);
    let ex = r.x - p.x;
    let ey = r.y - p.y;
    let Headings { sr, cr, s, c } = h;
    let phi = theta_md - p.theta;
    let (sphi, cphi) = sin_cos(phi);
    let value = 0.5 * (ex * ex + ey * ey) + 1.0 - cphi;
    // d·ḋ = e·(ṗ_r − ṗ); d/dt(1 − cos φ) = sin φ·(Θ̇_md − ω).
    let d_ddot = ex * (r.v * cr - v * c) + ey * (r.v * sr - v * s);
    (value, d_ddot + sphi * (theta_md_dot - omega))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    const G: Gains = Gains { kv: 0.8, kw: 0.05 };

    fn pose(x: f64, y: f64, theta: f64) -> Pose2D {
        Pose2D { x, y, theta }
    }
    fn reference(x: f64, y: f64, theta: f64, v: f64, omega: f64) -> ReferenceState {
        ReferenceState { x, y, theta, v, omega }
    }

    #[test]
    fn arc_quarter_circle_by_hand() {
        // v = π/2 m/s, ω = π/2 rad/s for 1 s: a quarter circle of radius 1 m from the origin.
        let p = integrate_arc(pose(0.0, 0.0, 0.0), FRAC_PI_2, FRAC_PI_2, 1.0);
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 1.0).abs() < 1e-12);
        assert!((p.theta - FRAC_PI_2).abs() < 1e-12);
        // A straight step: 0.3 m/s for 2 s heading 90°.
        let p = integrate_arc(pose(1.0, 1.0, FRAC_PI_2), 0.3, 0.0, 2.0);
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 1.6).abs() < 1e-12);
    }

    #[test]
    fn arc_composes_exactly() {
        let p0 = pose(0.3, -0.2, 2.9);
        let once = integrate_arc(p0, 0.4, 0.7, 3.0);
        let twice = integrate_arc(integrate_arc(p0, 0.4, 0.7, 1.0), 0.4, 0.7, 2.0);
        assert!((once.x - twice.x).abs() < 1e-12 && (once.y - twice.y).abs() < 1e-12);
        assert!((wrap(once.theta - twice.theta)).abs() < 1e-12);
    }

    #[test]
    fn chained_arc_state_matches_integrate_arc() {
        let p0 = pose(0.3, -0.2, 2.9);
        let mut a = ArcState::new(p0.x, p0.y, p0.theta);
        let mut p = p0;
        for k in 0..40 {
            let (v, w, dt) = (0.1 + 0.01 * k as f64, 0.5 - 0.03 * k as f64, 0.01);
            a.step(v, w, dt, sin_cos(w * dt));
            p = integrate_arc(p, v, w, dt);
        }
        assert!((a.x - p.x).abs() < 1e-12 && (a.y - p.y).abs() < 1e-12);
        assert!(wrap(a.theta - p.theta).abs() < 1e-12);
    }

    #[test]
    fn motion_quarter_circle_by_hand() {
        // v = π/2 m/s, ω = π/2 rad/s for 1 s: a quarter of the unit circle to the left, so
        // 1 m forward and 1 m left of the start, turned by 90°.
        let mut m = Motion::NONE;
        let phi = FRAC_PI_2;
        m.then(&Motion::arc(FRAC_PI_2, FRAC_PI_2, 1.0, sin_cos(phi)));
        assert!((m.dx - 1.0).abs() < 1e-15 && (m.dy - 1.0).abs() < 1e-15);
        assert_eq!(m.dtheta, FRAC_PI_2);
        // Applied to a robot at (2, 3) heading 90° (+y): forward is +y, left is −x.
        let (x, y) = m.apply(2.0, 3.0, 1.0, 0.0);
        assert!((x - 1.0).abs() < 1e-15 && (y - 4.0).abs() < 1e-15);
    }

    #[test]
    fn motion_of_a_chain_is_the_chain_of_arcs() {
        // A small turn, a straight piece, and turns past 90° (cos φ < 0), from several
        // headings. (Smaller turns lose digits in `integrate_arc`'s r·(sin θ₁ − sin θ₀).)
        let pieces =
            [(0.3, 1e-3, 0.01), (0.2, 0.0, 0.5), (0.4, 0.7, 0.02), (0.1, -2.5, 1.0), (0.3, 4.0, 0.6)];
        for theta0 in [-3.0, -0.4, 0.0, 1.2, 3.1] {
            let p0 = pose(0.3, -0.2, theta0);
            let mut m = Motion::NONE;
            let mut p = p0;
            for (v, w, dt) in pieces {
                m.then(&Motion::arc(v, w, dt, sin_cos(w * dt)));
                p = integrate_arc(p, v, w, dt);
            }
            let (s, c) = sin_cos(theta0);
            let (x, y) = m.apply(p0.x, p0.y, s, c);
            // integrate_arc's r·(sin θ₁ − sin θ₀) with r = 300 m keeps about 3·10⁻¹⁴ m.
            assert!((x - p.x).abs() < 1e-13 && (y - p.y).abs() < 1e-13, "θ0 {theta0}: {x},{y} vs {p:?}");
            assert!(wrap(theta0 + m.dtheta - p.theta).abs() < 1e-14);
        }
    }

    #[test]
    fn motion_of_a_tiny_turn_keeps_its_digits() {
        // φ = 10⁻⁹ over 1 s at 0.3 m/s: r·sin φ = 0.3·(1 − φ²/6) and r·(1 − cos φ) = 0.3·φ/2
        // to 17 digits; the textbook r·(1 − cos φ) with r = 3·10⁸ would keep none of them.
        let mut m = Motion::NONE;
        m.then(&Motion::arc(0.3, 1e-9, 1.0, sin_cos(1e-9)));
        assert!((m.dx - 0.3).abs() < 1e-16, "{}", m.dx);
        assert!((m.dy - 1.5e-10).abs() < 1e-25, "{}", m.dy);
    }

    #[test]
    fn errors_by_hand() {
        // Robot at origin heading 90°, reference at (1, 1) heading 0: d = √2, α = 45° − 90°.
        let e = errors(pose(0.0, 0.0, FRAC_PI_2), &reference(1.0, 1.0, 0.0, 0.2, 0.0));
        assert!((e.d - libm::sqrt(2.0)).abs() < 1e-15);
        assert!((e.alpha + PI / 4.0).abs() < 1e-15);
        assert!((e.e_theta + FRAC_PI_2).abs() < 1e-15);
        // Wrapping: heading error across ±π.
        let e = errors(pose(0.0, 0.0, 3.0), &reference(0.0, 0.0, -3.0, 0.0, 0.0));
        assert!((e.e_theta - (2.0 * PI - 6.0)).abs() < 1e-12);
    }

    #[test]
    fn law_on_the_reference_is_feed_forward() {
        // Zero error: v = v_r, Θ_md = Θ_r, v_md = v_r, ω = ω_r (Θ̇_md = ω_r), V = 0.
        let r = reference(1.0, 2.0, 0.3, 0.2, 0.1);
        let out = control_law(pose(1.0, 2.0, 0.3), &r, G);
        assert!((out.v - 0.2).abs() < 1e-15);
        assert!((out.omega - 0.1).abs() < 1e-12);
        assert!((out.theta_md - 0.3).abs() < 1e-15);
        assert!(lyapunov(pose(1.0, 2.0, 0.3), &r, G.kv).abs() < 1e-15);
    }

    #[test]
    fn law_by_hand_behind_a_straight_reference() {
        // Robot 1 m behind a reference moving along +x at 0.2 m/s, same heading.
        // d = 1, α = 0, e_Θ = 0 → v (5) = 0.8 + 0.2 = 1.0; v_des = (1.0, 0), Θ_md = 0,
        // v_md = 1.0; Θ̇_md = 0 (v_des stays on the x axis); ω = 0.
        let r = reference(1.0, 0.0, 0.0, 0.2, 0.0);
        let out = control_law(pose(0.0, 0.0, 0.0), &r, G);
        assert!((out.v - 1.0).abs() < 1e-15);
        assert!(out.omega.abs() < 1e-15);
        assert!((out.v_md - 1.0).abs() < 1e-15);
        assert_eq!(lyapunov(pose(0.0, 0.0, 0.0), &r, G.kv), 0.5);
    }

    #[test]
    fn law_by_hand_beside_a_reference() {
        // Reference at (0, 1) heading 0 with v_r = 0.2; robot at origin heading 0.
        // d = 1, α = 90°, e_Θ = 0. v (5) = 0.8·cos 90° + 0.2 = 0.2.
        // v_des = (0.2, 0.8): Θ_md = atan2(0.8, 0.2) (7), v_md = √0.68 (8).
        // v̇_des = K_v·(ṗ_r − ṗ) = 0.8·((0.2, 0) − (0.2, 0)) = 0 → Θ̇_md = 0.
        // ω (6) = v_md·(K_ω·(0.8·1 + 0) + 1·1) = √0.68·1.04.
        let r = reference(0.0, 1.0, 0.0, 0.2, 0.0);
        let out = control_law(pose(0.0, 0.0, 0.0), &r, G);
        assert!((out.v - 0.2).abs() < 1e-15);
        assert!((out.theta_md - libm::atan2(0.8, 0.2)).abs() < 1e-15);
        assert!((out.v_md - libm::sqrt(0.68)).abs() < 1e-15);
        assert!(out.theta_md_dot.abs() < 1e-15);
        assert!((out.omega - libm::sqrt(0.68) * 1.04).abs() < 1e-14);
        // V (9) = ½ + 1 − cos(atan2(0.8, 0.2)) = 1.5 − 0.2/√0.68.
        let v = lyapunov(pose(0.0, 0.0, 0.0), &r, G.kv);
        assert!((v - (1.5 - 0.2 / libm::sqrt(0.68))).abs() < 1e-15);
    }

    #[test]
    fn guard_when_desired_velocity_vanishes() {
        // v_r = 0 and d = 0: v_md = 0; the law must stay finite.
        let r = reference(0.0, 0.0, 1.0, 0.0, 0.0);
        let out = control_law(pose(0.0, 0.0, 0.0), &r, G);
        assert!(out.v.is_finite() && out.omega.is_finite());
        assert_eq!(out.theta_md_dot, 0.0);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_f0e1), ..ProptestConfig::default() })]
        /// Under continuous control, V̇_n = −K_v d² − K_ω v_md² sin²(Θ_md − Θ) ≤ 0 (docs/MODEL.md, "Lyapunov functions").
        #[test]
        fn lyapunov_decreases_under_continuous_control(
            x in -3.0..3.0f64, y in -3.0..3.0f64, th in -PI..PI,
            rx in -3.0..3.0f64, ry in -3.0..3.0f64, rth in -PI..PI,
            rv in 0.0..0.5f64, rw in -0.5..0.5f64,
            kv in 0.1..2.0f64, kw in 0.01..1.0f64,
        ) {
            let p = pose(x, y, th);
            let r = reference(rx, ry, rth, rv, rw);
            let g = Gains { kv, kw };
            let u = control_law(p, &r, g);
            prop_assume!(u.v_md > 1e-3);
            let (_, rate) = lyapunov_and_rate(p, &r, kv, u.v, u.omega);
            let e = errors(p, &r);
            let closed = -kv * e.d * e.d - kw * u.v_md * u.v_md * libm::sin(u.theta_md - th) * libm::sin(u.theta_md - th);
            prop_assert!(rate <= 1e-9, "V̇ = {rate}");
            prop_assert!((rate - closed).abs() <= 1e-9 * (1.0 + closed.abs()), "V̇ = {rate}, closed form \
                {closed}");
        }

        /// The analytic V̇ matches a finite difference of V along the held-command motion.
        #[test]
        fn lyapunov_rate_matches_finite_difference(
            x in -3.0..3.0f64, y in -3.0..3.0f64, th in -PI..PI,
            rx in -3.0..3.0f64, ry in -3.0..3.0f64, rth in -PI..PI,
            rv in 0.05..0.5f64, rw in -0.5..0.5f64, v in -0.5..0.5f64, w in -1.0..1.0f64,
        ) {
            let p = pose(x, y, th);
            let r = reference(rx, ry, rth, rv, rw);
            let h = 1e-6;
            let (v0, rate) = lyapunov_and_rate(p, &r, 0.8, v, w);
            let p1 = integrate_arc(p, v, w, h);
            let rp = integrate_arc(pose(rx, ry, rth), rv, rw, h);
            let r1 = reference(rp.x, rp.y, rp.theta, rv, rw);
            prop_assume!(control_law(p, &r, G).v_md > 1e-2);
            let fd = (lyapunov(p1, &r1, 0.8) - v0) / h;
            prop_assert!((fd - rate).abs() < 1e-4 * (1.0 + rate.abs()), "fd {fd} analytic {rate}");
        }
    }
}
